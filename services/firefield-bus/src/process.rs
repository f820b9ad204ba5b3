//! Process plumbing every service shares: logging and shutdown.

use tracing_subscriber::EnvFilter;

/// Installs the global `tracing` subscriber: human-readable lines with `key=value` fields on
/// stderr, filtered by `RUST_LOG` (default `info`; e.g. `RUST_LOG=debug,zenoh=warn`).
///
/// Idempotent: a second call, or a call after another subscriber was installed, does nothing.
pub fn init_tracing() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    // `try_init` fails only when a global subscriber is already set, which is what
    // idempotence asks for.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Resolves when the process receives SIGINT (Ctrl-C) or SIGTERM.
///
/// The handlers are installed on the first poll: spawn or `select!` on this future early.
/// If a handler cannot be installed, that is logged and the other signal still works.
pub async fn shutdown_signal() {
    let interrupt = async {
        match tokio::signal::ctrl_c().await {
            Ok(()) => "SIGINT",
            Err(e) => {
                tracing::warn!(error = %e, "cannot listen for SIGINT");
                std::future::pending().await
            }
        }
    };
    let terminate = terminate();
    let name = tokio::select! {
        name = interrupt => name,
        name = terminate => name,
    };
    tracing::info!(signal = name, "shutting down");
}

#[cfg(unix)]
async fn terminate() -> &'static str {
    use tokio::signal::unix::{SignalKind, signal};
    match signal(SignalKind::terminate()) {
        Ok(mut stream) => {
            stream.recv().await;
            "SIGTERM"
        }
        Err(e) => {
            tracing::warn!(error = %e, "cannot listen for SIGTERM");
            std::future::pending().await
        }
    }
}

#[cfg(not(unix))]
async fn terminate() -> &'static str {
    std::future::pending().await
}
