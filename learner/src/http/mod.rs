//! `learner serve --http-listen`: Prometheus metrics ([`metrics`]) and the live dashboard
//! ([`dashboard`]) on one HTTP listener beside the gRPC one. The listener itself (token,
//! body limit, 404s) is [`ltlzero::transport::http`].

mod dashboard;
mod metrics;

use crate::hub::LearnerHub;
use std::sync::Arc;

/// The listener's router: `/metrics`, `/healthz`, the dashboard's page, and its API
/// behind `token`.
pub fn router(hub: Arc<LearnerHub>, token: Option<String>) -> axum::Router {
    let registry = Arc::new(metrics::registry(hub.clone()));
    ltlzero::transport::http::router(registry, Some(dashboard::page()), Some(dashboard::api(hub)), token)
}
