//! Telling every service of a process to stop.

use tokio::sync::watch;

/// The sending side: [`ShutdownHandle::stop`] stops every [`Shutdown`] made from it.
#[derive(Debug, Clone)]
pub struct ShutdownHandle(watch::Sender<bool>);

/// What a service waits on.
#[derive(Debug, Clone)]
pub struct Shutdown(watch::Receiver<bool>);

impl ShutdownHandle {
    #[must_use]
    pub fn new() -> Self {
        Self(watch::channel(false).0)
    }

    #[must_use]
    pub fn subscribe(&self) -> Shutdown {
        Shutdown(self.0.subscribe())
    }

    pub fn stop(&self) {
        self.0.send_replace(true);
    }
}

impl Default for ShutdownHandle {
    fn default() -> Self {
        Self::new()
    }
}

impl Shutdown {
    /// Resolves once stop was called (at once if it already was), or when the handle is gone.
    pub async fn wait(&mut self) {
        let _ = self.0.wait_for(|&stopped| stopped).await;
    }

    #[must_use]
    pub fn is_stopped(&self) -> bool {
        *self.0.borrow()
    }
}
