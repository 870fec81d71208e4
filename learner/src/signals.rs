//! The signals that stop a process: Ctrl-C and SIGTERM (what a terminal, a service manager
//! and Kubernetes send).

/// Resolves on Ctrl-C or SIGTERM (what a terminal, a service manager and Kubernetes send
/// to stop a process).
pub async fn stop_signal() {
    let terminated = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut terminate) => {
                terminate.recv().await;
            }
            Err(_) => std::future::pending().await,
        }
    };
    let interrupted = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await
        }
    };
    tokio::select! {
        _ = interrupted => {}
        _ = terminated => {}
    }
}
