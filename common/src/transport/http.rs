//! The HTTP listener of a learner or an actor (`--http-listen`): Prometheus metrics at
//! `/metrics` in the OpenMetrics text format, a liveness answer at `/healthz`, and the
//! routes a process adds (the learner's dashboard and its JSON API).
//!
//! `/metrics`, `/healthz` and a process's public routes (the dashboard's page, which holds
//! no data) answer without the token, as scrapers, probes and browsers expect; with a
//! token, every other added route needs `authorization: Bearer <token>` (compared in
//! constant time). Bodies past [`MAX_BODY_BYTES`] are refused before they are read whole, unknown
//! paths are 404, and a failing listener ends only itself: it shares nothing with the gRPC
//! server but the process.

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use prometheus_client::registry::Registry;
use std::sync::Arc;
use subtle::ConstantTimeEq;

/// The largest request body the listener reads (a case file's text fits many times).
pub const MAX_BODY_BYTES: usize = 1 << 20;

/// The content type of the OpenMetrics text format.
const OPENMETRICS: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// The listener's router: `/metrics` from `registry`, `/healthz`, the `public` routes, and
/// the `routes` behind the token when there is one.
pub fn router(
    registry: Arc<Registry>,
    public: Option<Router>,
    routes: Option<Router>,
    token: Option<String>,
) -> Router {
    let open = Router::new()
        .route("/metrics", get(metrics))
        .with_state(registry)
        .route("/healthz", get(|| async { "ok\n" }))
        .merge(public.unwrap_or_default());
    let guarded = match routes {
        Some(routes) if token.is_some() => {
            let expected = Arc::new(format!("Bearer {}", token.unwrap_or_default()));
            routes.route_layer(middleware::from_fn_with_state(expected, authorise))
        }
        Some(routes) => routes,
        None => Router::new(),
    };
    open.merge(guarded)
        .fallback(|| async { (StatusCode::NOT_FOUND, "no such page\n") })
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
}

/// Serves `router` on `listener` until `shutdown` resolves.
pub async fn serve(
    listener: tokio::net::TcpListener,
    router: Router,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, router).with_graceful_shutdown(shutdown).await
}

async fn metrics(State(registry): State<Arc<Registry>>) -> Response {
    let mut text = String::new();
    match prometheus_client::encoding::text::encode(&mut text, &registry) {
        Ok(()) => ([(header::CONTENT_TYPE, HeaderValue::from_static(OPENMETRICS))], text).into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, format!("cannot encode the metrics: {e}\n")).into_response(),
    }
}

async fn authorise(State(expected): State<Arc<String>>, request: Request, next: Next) -> Response {
    let given = request.headers().get(header::AUTHORIZATION).map(|v| v.as_bytes());
    match given {
        // In constant time: how long a guess matched must not show in the answer's time.
        Some(given) if bool::from(given.ct_eq(expected.as_bytes())) => next.run(request).await,
        Some(_) => (StatusCode::UNAUTHORIZED, "wrong bearer token\n").into_response(),
        None => (StatusCode::UNAUTHORIZED, "this page needs `authorization: Bearer <token>`\n").into_response(),
    }
}
