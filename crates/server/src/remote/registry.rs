//! The remote clients of this server's rigs: one entry per `(edge, client)`, each a client of
//! its rig's slot as a WebSocket is ([`RigSlot::add_client`]), with the token it joined with, the
//! last time its edge spoke for it and its rate limit. What the rig sends it alone (hand-over,
//! warnings, a kick) goes out on the rig's `direct` subject ([`direct`]). The map's lock is
//! never held across an await, and is taken before a slot's, never after.

use crate::clients::{Frame, Kick};
use crate::pool::RigSlot;
use bytes::Bytes;
use sea_bus::async_nats;
use sea_bus::remote::{to_header, CLOSE_HEADER, TO_HEADER};
use sea_protocol::ui::{ClientRef, Role};
use sea_protocol::RateLimiter;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// An edge's connection: the edge's name and its id of the browser's connection.
pub type Key = (String, u64);

/// One remote client.
pub struct Entry {
    /// The rig it is a client of.
    pub slot: Arc<RigSlot>,
    /// Its id on this server (`client_id` of its welcome) and name.
    pub who: ClientRef,
    /// Its role (always [`Role::Operator`]: viewers stay on the edge).
    pub role: Role,
    /// The token it joined with: every later request must present the same.
    pub token: Option<String>,
    /// When its edge last spoke for it.
    pub last_seen: Instant,
    /// Its frames' rate limit (as a WebSocket's).
    pub rate: RateLimiter,
}

/// Every remote client of this server, by `(edge, client)`.
#[derive(Default)]
pub struct Registry(Mutex<HashMap<Key, Entry>>);

impl Registry {
    /// Locks the map (never held across an await).
    pub fn lock(&self) -> MutexGuard<'_, HashMap<Key, Entry>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// How many there are.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// True if there is none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Forgets `key` and removes it from its rig (its lock released, the deadman's business):
    /// the entry it was, if it was still the one with id `id` (`None`: any).
    pub fn remove(&self, key: &Key, id: Option<u64>) -> Option<Entry> {
        let e = {
            let mut m = self.lock();
            match m.get(key) {
                Some(e) if id.is_none_or(|id| e.who.id == id) => m.remove(key),
                _ => None,
            }
        }?;
        e.slot.remove_client(e.who.id);
        Some(e)
    }

    /// Removes every client not heard from since `now - expiry`; returns them.
    pub fn sweep(&self, now: Instant, expiry: Duration) -> Vec<(Key, Entry)> {
        let gone: Vec<(Key, Entry)> = {
            let mut m = self.lock();
            let keys: Vec<Key> = m
                .iter()
                .filter(|(_, e)| now.saturating_duration_since(e.last_seen) >= expiry)
                .map(|(k, _)| k.clone())
                .collect();
            keys.into_iter()
                .filter_map(|k| m.remove(&k).map(|e| (k, e)))
                .collect()
        };
        for (_, e) in &gone {
            e.slot.remove_client(e.who.id);
        }
        gone
    }
}

/// Publishes what the rig queues for one remote client on the rig's `direct` subject, addressed
/// with [`TO_HEADER`], until its link is dropped ([`RigSlot::remove_client`]). A kick sends what
/// was queued before it, then an empty message with [`CLOSE_HEADER`] = the reason, and removes
/// the client (`registry`, `key`, `id`).
pub async fn direct(
    nats: async_nats::Client,
    subject: String,
    key: Key,
    id: u64,
    mut rx: mpsc::Receiver<Frame>,
    kick: Arc<Kick>,
    registry: Weak<Registry>,
) {
    let to = to_header(&key.0, key.1);
    let send = |frame: Option<Frame>, close: Option<&str>| {
        let mut h = async_nats::HeaderMap::new();
        h.insert(TO_HEADER, to.as_str());
        if let Some(why) = close {
            h.insert(CLOSE_HEADER, why);
        }
        let payload = frame.map_or_else(Bytes::new, |f| Bytes::copy_from_slice(f.as_bytes()));
        nats.publish_with_headers(subject.clone(), h, payload)
    };
    loop {
        tokio::select! {
            biased;
            f = rx.recv() => match f {
                // NATS down: the client buffers, then refuses; the browser misses the frame.
                Some(f) => { let _ = send(Some(f), None).await; }
                None => return,
            },
            why = kick.kicked() => {
                while let Ok(f) = rx.try_recv() {
                    let _ = send(Some(f), None).await;
                }
                let _ = send(None, Some(&why)).await;
                if let Some(r) = registry.upgrade() {
                    r.remove(&key, Some(id));
                }
                return;
            }
        }
    }
}
