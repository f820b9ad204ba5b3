//! `shutdown_signal` resolves on SIGTERM.

use std::time::Duration;

use crate::common::within;

#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_signal_resolves_on_sigterm() {
    use tokio::signal::unix::{SignalKind, signal};
    // Installing a SIGTERM handler first keeps the test process alive whatever the order in
    // which the signal and `shutdown_signal`'s own handler arrive.
    let _guard = signal(SignalKind::terminate()).unwrap();
    let mut shutdown = tokio::spawn(firefield_bus::shutdown_signal());
    let pid = std::process::id().to_string();
    within("shutdown on SIGTERM", async {
        loop {
            let status = std::process::Command::new("kill")
                .args(["-TERM", &pid])
                .status()
                .unwrap();
            assert!(status.success());
            // Re-send until the spawned future has installed its handler and seen one.
            if let Ok(joined) =
                tokio::time::timeout(Duration::from_millis(100), &mut shutdown).await
            {
                joined.unwrap();
                return;
            }
        }
    })
    .await;
}
