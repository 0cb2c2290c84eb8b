//! The WebSocket side of the UI client registry: how to reach each connected client (its queue
//! of serialised frames, [`Frame`]) and how to close it ([`Kick`]). Who is connected, under which
//! name and role, and what each may do is the rig's ([`crate::drive::Member`]); this module only
//! delivers. Lock order: the rig's lock, then this one, never the other way round. It must never
//! block: a full client queue drops the frame (the client is then dropped as lagging by its own
//! writer).

use sea_protocol::ui::ServerToUi;
use std::collections::HashMap;
use std::sync::Arc;
use tokio::sync::mpsc;

/// A serialised text frame, shared between receivers without copying.
pub type Frame = axum::extract::ws::Utf8Bytes;

/// A request to close a connection, with the close frame's reason (a signed token expired or
/// was revoked).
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

/// How to reach one connection.
#[derive(Debug, Clone)]
pub struct Link {
    /// Direct messages (serialised JSON).
    pub tx: mpsc::Sender<Frame>,
    /// Asks the connection to close.
    pub kick: Arc<Kick>,
}

/// Every connected client's [`Link`], by client id.
#[derive(Debug, Default)]
pub struct Links(HashMap<u64, Link>);

impl Links {
    /// Adds (or replaces) client `id`'s link.
    pub fn insert(&mut self, id: u64, link: Link) {
        self.0.insert(id, link);
    }

    /// Forgets client `id`.
    pub fn remove(&mut self, id: u64) {
        self.0.remove(&id);
    }

    /// Queues `msg` for client `id` (dropped if its queue is full or it is gone).
    pub fn send(&self, id: u64, msg: &ServerToUi) {
        if let (Some(l), Ok(t)) = (self.0.get(&id), serde_json::to_string(msg)) {
            let _ = l.tx.try_send(Frame::from(t));
        }
    }

    /// Tells client `id` why (`msg`, queued first) and closes its connection with `reason`.
    pub fn kick(&self, id: u64, msg: &ServerToUi, reason: &str) {
        self.send(id, msg);
        if let Some(l) = self.0.get(&id) {
            l.kick.kick(reason);
        }
    }
}
