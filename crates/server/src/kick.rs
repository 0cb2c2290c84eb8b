//! A request, from the core, that a client connection close, with the reason its close frame
//! carries (a signed token expired or was revoked).

/// A request to close a connection, with the close frame's reason.
#[derive(Debug, Default)]
pub struct Kick {
    reason: std::sync::Mutex<Option<String>>,
    wake: tokio::sync::Notify,
}

impl Kick {
    /// Asks the connection to close, saying `reason`.
    pub fn kick(&self, reason: &str) {
        *self.reason.lock().unwrap_or_else(|p| p.into_inner()) = Some(reason.to_string());
        self.wake.notify_one();
    }

    /// Resolves with the reason once [`Kick::kick`] was called.
    pub async fn kicked(&self) -> String {
        loop {
            let n = self.wake.notified();
            if let Some(r) = self
                .reason
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone()
            {
                return r;
            }
            n.await;
        }
    }
}
