//! The operator control lock: one holder, a queue of requests, an idle timeout.

use sea_protocol::ui::{ClientRef, ControlStatus};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Outcome of [`ControlLock::acquire`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Acquire {
    /// The caller now holds control (or already did).
    Granted,
    /// Someone else holds it; the request is queued and the holder should be told.
    Queued {
        /// The current holder.
        holder: ClientRef,
    },
}

/// One holder at a time.
#[derive(Debug, Clone, Default)]
pub struct ControlLock {
    holder: Option<ClientRef>,
    requests: VecDeque<ClientRef>,
    last_activity: Option<Instant>,
}

impl ControlLock {
    /// The holder, if any.
    pub fn holder(&self) -> Option<&ClientRef> {
        self.holder.as_ref()
    }

    /// True if client `id` holds control.
    pub fn is_holder(&self, id: u64) -> bool {
        self.holder.as_ref().is_some_and(|h| h.id == id)
    }

    /// Records activity of the holder (resets the idle timer).
    pub fn touch(&mut self, id: u64, now: Instant) {
        if self.is_holder(id) {
            self.last_activity = Some(now);
        }
    }

    /// Takes control if free, else queues the request.
    pub fn acquire(&mut self, who: ClientRef, now: Instant) -> Acquire {
        match &self.holder {
            None => {
                self.requests.retain(|r| r.id != who.id);
                self.holder = Some(who);
                self.last_activity = Some(now);
                Acquire::Granted
            }
            Some(h) if h.id == who.id => {
                self.last_activity = Some(now);
                Acquire::Granted
            }
            Some(h) => {
                let holder = h.clone();
                if !self.requests.iter().any(|r| r.id == who.id) {
                    self.requests.push_back(who);
                }
                Acquire::Queued { holder }
            }
        }
    }

    /// The holder gives control up; it stays free (requests stay queued for the page to show).
    pub fn release(&mut self, id: u64) -> bool {
        if self.is_holder(id) {
            self.holder = None;
            true
        } else {
            false
        }
    }

    /// The holder gives control to `to`.
    pub fn handover(&mut self, from: u64, to: ClientRef, now: Instant) -> bool {
        if !self.is_holder(from) {
            return false;
        }
        self.requests.retain(|r| r.id != to.id);
        self.holder = Some(to);
        self.last_activity = Some(now);
        true
    }

    /// A client went away: drop its requests, release control if it held it.
    pub fn disconnected(&mut self, id: u64) -> bool {
        self.requests.retain(|r| r.id != id);
        self.release(id)
    }

    /// If the holder was idle longer than `timeout`, removes it and returns who lost control.
    pub fn expire(&mut self, now: Instant, timeout: Duration) -> Option<ClientRef> {
        let idle = self
            .last_activity
            .is_some_and(|t| now.duration_since(t) > timeout);
        if idle && self.holder.is_some() {
            self.holder.take()
        } else {
            None
        }
    }

    /// For the status message.
    pub fn status(&self) -> ControlStatus {
        ControlStatus {
            holder: self.holder.clone(),
            requests: self.requests.iter().cloned().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(id: u64) -> ClientRef {
        ClientRef {
            id,
            name: format!("c{id}"),
        }
    }

    #[test]
    fn one_holder_queue_handover_idle() {
        let t = Instant::now();
        let mut l = ControlLock::default();
        assert_eq!(l.acquire(c(1), t), Acquire::Granted);
        assert_eq!(l.acquire(c(2), t), Acquire::Queued { holder: c(1) });
        assert!(!l.release(2));
        assert!(l.handover(1, c(2), t));
        assert!(l.is_holder(2) && l.status().requests.is_empty());
        assert_eq!(
            l.expire(t + Duration::from_secs(1), Duration::from_secs(5)),
            None
        );
        assert_eq!(
            l.expire(t + Duration::from_secs(6), Duration::from_secs(5)),
            Some(c(2))
        );
        assert!(l.holder().is_none());
        assert_eq!(l.acquire(c(3), t), Acquire::Granted);
        assert!(l.disconnected(3));
    }
}
