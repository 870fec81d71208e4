//! The actor's own metrics (`actor run --http-listen`): what it played and how its link
//! fared, as counters and gauges that the episode loop records and `/metrics` exposes.
//! docs/metrics.md lists every name.

use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::registry::Registry;
use std::sync::LazyLock;

/// The instruments; clones share their values.
#[derive(Debug, Default)]
pub struct Instruments {
    pub episodes: Counter,
    pub successful_episodes: Counter,
    /// Simulated moves of the search.
    pub search_steps: Counter,
    /// Calls to the simulator: moves played, and simulated moves not drawn from its past
    /// answers.
    pub simulator_calls: Counter,
    /// Nodes the search expanded: one network evaluation each.
    pub network_evaluations: Counter,
    /// Sessions begun after the first (the link failed, or an experiment ended).
    pub reconnects: Counter,
    /// The weights version the actor plays with.
    pub weights_version: Gauge,
}

/// This process's instruments.
pub static INSTRUMENTS: LazyLock<Instruments> = LazyLock::new(Instruments::default);

/// The actor's registry.
pub fn registry() -> Registry {
    let i = &*INSTRUMENTS;
    let mut registry = Registry::default();
    registry.register("ltlzero_actor_episodes", "Episodes played and sent", i.episodes.clone());
    registry.register(
        "ltlzero_actor_successful_episodes",
        "Episodes that satisfied the task",
        i.successful_episodes.clone(),
    );
    registry.register(
        "ltlzero_actor_search_steps",
        "Simulated moves of the search; rate() gives search steps a second",
        i.search_steps.clone(),
    );
    registry.register(
        "ltlzero_actor_simulator_calls",
        "Calls to the simulator: moves played, and simulated moves not drawn from its past answers",
        i.simulator_calls.clone(),
    );
    registry.register(
        "ltlzero_actor_network_evaluations",
        "Nodes the search expanded, one network evaluation each",
        i.network_evaluations.clone(),
    );
    registry.register("ltlzero_actor_reconnects", "Sessions begun after the first", i.reconnects.clone());
    registry.register(
        "ltlzero_actor_weights_version",
        "The weights version the actor plays with",
        i.weights_version.clone(),
    );
    registry
}

/// Serves `/metrics` and `/healthz` on `address` from a thread of its own, for as long as
/// the process lives; returns the address bound (for a port of 0, the one chosen).
pub fn serve(address: &str, token: Option<String>) -> anyhow::Result<std::net::SocketAddr> {
    use anyhow::Context;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(address))
        .with_context(|| format!("--http-listen {address}: cannot bind"))?;
    let bound = listener.local_addr()?;
    let router = ltlzero::transport::http::router(std::sync::Arc::new(registry()), None, None, token);
    std::thread::Builder::new().name("http".into()).spawn(move || {
        if let Err(e) =
            runtime.block_on(ltlzero::transport::http::serve(listener, router, None, std::future::pending()))
        {
            tracing::error!(error = %e, "the HTTP listener failed");
        }
    })?;
    Ok(bound)
}
