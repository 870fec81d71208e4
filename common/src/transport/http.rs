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
//!
//! With [`ListenerTls`] (a learner given `--tls-cert` and `--tls-key`) the listener speaks
//! HTTPS only, so that the token and the dashboard's data never cross the network in plain
//! text. Handshakes run beside each other, at most [`MAX_HANDSHAKES`] at once and each for
//! at most [`HANDSHAKE_SECONDS`]: a peer that connects and says nothing holds up no one.

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use prometheus_client::registry::Registry;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use subtle::ConstantTimeEq;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinSet;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};
use tokio_rustls::rustls::{self, ServerConfig};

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

/// TLS handshakes in progress at once; a connection past them is closed at once.
pub const MAX_HANDSHAKES: usize = 64;
/// How long a handshake may take before its connection is closed.
pub const HANDSHAKE_SECONDS: u64 = 10;

/// The listener's certificate and key, checked.
#[derive(Clone)]
pub struct ListenerTls {
    config: Arc<ServerConfig>,
}

/// Why a certificate and key cannot serve HTTPS.
#[derive(Debug, thiserror::Error)]
pub enum ListenerTlsError {
    #[error("the certificate file holds no PEM certificate ({0})")]
    Certificate(String),
    #[error("the key file holds no PEM private key ({0})")]
    Key(String),
    #[error("the certificate and key cannot serve TLS: {0}")]
    Refused(#[from] rustls::Error),
}

impl std::fmt::Debug for ListenerTls {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ListenerTls")
    }
}

impl ListenerTls {
    /// From PEM: a certificate chain (leaf first) and its private key.
    pub fn from_pem(cert_pem: &[u8], key_pem: &[u8]) -> Result<Self, ListenerTlsError> {
        let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(cert_pem)
            .collect::<Result<_, _>>()
            .map_err(|e| ListenerTlsError::Certificate(e.to_string()))?;
        if chain.is_empty() {
            return Err(ListenerTlsError::Certificate("no CERTIFICATE section".into()));
        }
        let key = PrivateKeyDer::from_pem_slice(key_pem).map_err(|e| ListenerTlsError::Key(e.to_string()))?;
        let provider = crypto_provider();
        let mut config = ServerConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()?
            .with_no_client_auth()
            .with_single_cert(chain, key)?;
        config.alpn_protocols = vec![b"http/1.1".to_vec()];
        Ok(ListenerTls { config: Arc::new(config) })
    }
}

/// The TLS implementation both listeners use: *ring*, as tonic's `tls-ring` feature does for
/// gRPC (aws-lc-rs, the post-quantum default rustls now prefers, would add a C build of its
/// own to every machine's first build).
pub fn crypto_provider() -> Arc<rustls::crypto::CryptoProvider> {
    // rustls 0.23.48 deprecates *ring*'s provider for lacking post-quantum key exchange;
    // tonic 0.14 still builds its own from it.
    #[allow(deprecated)]
    Arc::new(rustls::crypto::ring::default_provider())
}

/// Serves `router` on `listener` until `shutdown` resolves: HTTPS with `tls`, else HTTP.
pub async fn serve(
    listener: TcpListener,
    router: Router,
    tls: Option<ListenerTls>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    match tls {
        Some(tls) => {
            let listener =
                TlsListener { tcp: listener, acceptor: TlsAcceptor::from(tls.config), handshakes: JoinSet::new() };
            axum::serve(listener, router).with_graceful_shutdown(shutdown).await
        }
        None => axum::serve(listener, router).with_graceful_shutdown(shutdown).await,
    }
}

/// A TCP listener whose connections come out of a finished TLS handshake.
struct TlsListener {
    tcp: TcpListener,
    acceptor: TlsAcceptor,
    handshakes: JoinSet<Option<(tokio_rustls::server::TlsStream<TcpStream>, SocketAddr)>>,
}

impl axum::serve::Listener for TlsListener {
    type Io = tokio_rustls::server::TlsStream<TcpStream>;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        loop {
            tokio::select! {
                // axum's own accept: it logs and waits out errors such as too many open files.
                (stream, address) = axum::serve::Listener::accept(&mut self.tcp) => {
                    if self.handshakes.len() >= MAX_HANDSHAKES {
                        tracing::warn!(%address, "too many TLS handshakes at once: connection closed");
                        continue;
                    }
                    let acceptor = self.acceptor.clone();
                    self.handshakes.spawn(async move {
                        let handshake = acceptor.accept(stream);
                        match tokio::time::timeout(Duration::from_secs(HANDSHAKE_SECONDS), handshake).await {
                            Ok(Ok(stream)) => Some((stream, address)),
                            Ok(Err(e)) => {
                                tracing::debug!(%address, error = %e, "TLS handshake failed");
                                None
                            }
                            Err(_) => {
                                tracing::debug!(%address, "TLS handshake timed out");
                                None
                            }
                        }
                    });
                }
                Some(finished) = self.handshakes.join_next(), if !self.handshakes.is_empty() => {
                    if let Ok(Some(connection)) = finished {
                        return connection;
                    }
                }
            }
        }
    }

    fn local_addr(&self) -> std::io::Result<Self::Addr> {
        self.tcp.local_addr()
    }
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
