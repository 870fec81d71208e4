//! `learner serve`: the long-running learner behind gRPC.

use crate::cli::ServeArgs;
use crate::experiment::LoopOptions;
use crate::hub::{HubLimits, LearnerHub};
use anyhow::Context;
use ltlzero::transport::grpc::{self, ServerOptions, ServerTls};
use std::io::Write;
use std::sync::Arc;
use std::time::Duration;

pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.checkpoint_seconds > 0.0 && args.checkpoint_seconds <= 86_400.0,
        "--checkpoint-seconds {}: a number of seconds above 0 and at most a day (86400)",
        args.checkpoint_seconds
    );
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(cert), Some(key)) => Some(ServerTls {
            cert_pem: std::fs::read(cert)
                .with_context(|| format!("{}: cannot read the certificate", cert.display()))?,
            key_pem: std::fs::read(key).with_context(|| format!("{}: cannot read the key", key.display()))?,
        }),
        _ => None,
    };
    // The HTTP listener serves the same certificate: HTTPS whenever gRPC is TLS.
    let http_tls = match (&tls, &args.tls_cert) {
        (Some(tls), Some(cert)) => Some(
            ltlzero::transport::http::ListenerTls::from_pem(&tls.cert_pem, &tls.key_pem)
                .with_context(|| format!("--tls-cert {} / --tls-key", cert.display()))?,
        ),
        _ => None,
    };
    if let Some(token) = &args.token {
        anyhow::ensure!(!token.is_empty() && token.is_ascii(), "--token: must be non-empty ASCII");
    }
    let options = LoopOptions {
        checkpoint_every: Duration::from_secs_f64(args.checkpoint_seconds),
        inbound_bytes: (args.inbound_mib as usize) << 20,
        ..LoopOptions::default()
    };
    let limits = HubLimits {
        experiments: args.max_experiments as usize,
        starting: args.max_concurrent_starts as usize,
        table_entries: usize::try_from(args.max_table_entries).unwrap_or(usize::MAX),
    };
    let hub = Arc::new(LearnerHub::open(args.data_dir.clone(), options, limits)?);
    let runtime = tokio::runtime::Runtime::new()?;
    let served = runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(&args.listen)
            .await
            .with_context(|| format!("--listen {}: cannot bind", args.listen))?;
        let address = listener.local_addr()?;
        // The first line on stdout: scripts and tests read the port from it.
        println!("listening on {address}");
        std::io::stdout().flush()?;
        tracing::info!(%address, tls = tls.is_some(), token = args.token.is_some(), data_dir = %args.data_dir.display(), "learner serving");
        // One stop signal ends both listeners.
        let (stopping_tx, stopping) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            crate::signals::stop_signal().await;
            tracing::info!("shutting down: checkpointing every experiment");
            let _ = stopping_tx.send(true);
        });
        let ended = |mut stopping: tokio::sync::watch::Receiver<bool>| async move {
            let _ = stopping.wait_for(|s| *s).await;
        };
        if let Some(address) = &args.http_listen {
            let listener = tokio::net::TcpListener::bind(address)
                .await
                .with_context(|| format!("--http-listen {address}: cannot bind"))?;
            let address = listener.local_addr()?;
            // The second line on stdout, for scripts and tests.
            let scheme = if http_tls.is_some() { "https" } else { "http" };
            println!("dashboard and metrics on {scheme}://{address}");
            std::io::stdout().flush()?;
            let router = crate::http::router(hub.clone(), args.token.clone());
            let shutdown = ended(stopping.clone());
            // The listener fails alone: the gRPC service and the experiments go on.
            tokio::spawn(async move {
                if let Err(e) = ltlzero::transport::http::serve(listener, router, http_tls, shutdown).await {
                    tracing::error!(error = %e, "the HTTP listener failed");
                }
            });
        }
        let shutdown = ended(stopping);
        let health = match &args.health_listen {
            Some(address) => Some(
                tokio::net::TcpListener::bind(address)
                    .await
                    .with_context(|| format!("--health-listen {address}: cannot bind"))?,
            ),
            None => None,
        };
        let options = ServerOptions {
            token: args.token.clone(),
            tls,
            health,
            max_message_bytes: (args.max_message_mib as usize) << 20,
            max_streams: args.max_streams as usize,
            observer: Some(Arc::new(crate::telemetry::CallCounter)),
        };
        grpc::serve(hub.clone(), listener, options, shutdown).await.context("the gRPC server failed")
    });
    tracing::debug!("the gRPC server ended");
    hub.shutdown();
    // Local actors killed while no server watched them (their experiment had ended) left
    // their nodes behind; they are dead by now.
    ltlzero::transport::shm::clean_up_dead_nodes();
    served
}
