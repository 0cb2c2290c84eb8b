//! The fair first-come queue with late binding: pure data and functions of the time given.
//!
//! A ticket names a kind (any rig of it) or one rig. It holds no rig while it waits; on each tick
//! [`assign`] hands the rigs that are free now to the earliest tickets that can take them. The
//! queue's order is the order places were given: join time, then the store's id (so a user whose
//! rig dropped mid-session, re-queued with the join time of their original place, comes before
//! everyone who joined after them).

use crate::model::Ticket;

/// Whether and when a rig can be handed out, as the scheduler decided it (see `health.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Avail {
    /// Free now: it may be handed out on this tick.
    Free,
    /// In a session, checking, or held for a booking: expected free at this time, ms.
    BusyUntil(u64),
    /// Not handed out (offline, suspended, unhealthy, without a verdict): waits do not count on it.
    Out,
}

/// A rig as the queue sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Slot {
    /// Rig id.
    pub id: String,
    /// Rig kind.
    pub kind: String,
    /// Whether and when it can be handed out.
    pub avail: Avail,
}

/// True if `ticket` may take the rig `slot` (a ticket for rig X only X; a kind ticket any of it).
pub fn wants(ticket: &Ticket, slot: &Slot) -> bool {
    wants_rig(&ticket.kind, ticket.rig.as_deref(), slot)
}

/// True if a place (or a booking) for any rig of `kind`, or for `rig` when it names one, may
/// take the rig `slot`.
pub fn wants_rig(kind: &str, rig: Option<&str>, slot: &Slot) -> bool {
    match rig {
        Some(rig) => rig == slot.id,
        None => kind == slot.kind,
    }
}

/// The waiting tickets in queue order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Queue {
    tickets: Vec<Ticket>,
}

impl Queue {
    /// A queue of `tickets` (any order: they are sorted into the queue's order).
    pub fn new(mut tickets: Vec<Ticket>) -> Self {
        tickets.sort_by_key(|t| (t.joined_ms, t.id));
        Self { tickets }
    }

    /// Adds a ticket at its place in the order.
    pub fn insert(&mut self, t: Ticket) {
        let at = self
            .tickets
            .partition_point(|o| (o.joined_ms, o.id) < (t.joined_ms, t.id));
        self.tickets.insert(at, t);
    }

    /// Removes the ticket `id`; returns it if it was there.
    pub fn remove(&mut self, id: i64) -> Option<Ticket> {
        let at = self.tickets.iter().position(|t| t.id == id)?;
        Some(self.tickets.remove(at))
    }

    /// The user's ticket and its position (1 is the first place).
    pub fn of_user(&self, user: &str) -> Option<(usize, &Ticket)> {
        self.tickets
            .iter()
            .enumerate()
            .find(|(_, t)| t.user == user)
            .map(|(i, t)| (i + 1, t))
    }

    /// The tickets in queue order.
    pub fn tickets(&self) -> &[Ticket] {
        &self.tickets
    }

    /// Number of tickets waiting.
    pub fn len(&self) -> usize {
        self.tickets.len()
    }

    /// True if nobody waits.
    pub fn is_empty(&self) -> bool {
        self.tickets.is_empty()
    }
}

/// Which ticket gets which free rig on this tick: `(ticket id, rig id)` pairs.
///
/// Tickets are served in queue order; each takes a free rig it wants. A kind ticket prefers a rig
/// no later waiting ticket names by id (so the ticket for rig X behind it is not starved by a
/// kind ticket that could have taken any other rig), else the first free rig by id.
pub fn assign(tickets: &[Ticket], slots: &[Slot]) -> Vec<(i64, String)> {
    let mut free: Vec<&Slot> = slots.iter().filter(|s| s.avail == Avail::Free).collect();
    free.sort_by(|a, b| a.id.cmp(&b.id));
    let mut out = Vec::new();
    for (i, t) in tickets.iter().enumerate() {
        if free.is_empty() {
            break;
        }
        let named_later = |s: &Slot| {
            tickets[i + 1..]
                .iter()
                .any(|l| l.rig.as_deref() == Some(s.id.as_str()))
        };
        let pick = free
            .iter()
            .position(|s| wants(t, s) && !named_later(s))
            .or_else(|| free.iter().position(|s| wants(t, s)));
        if let Some(at) = pick {
            out.push((t.id, free.remove(at).id.clone()));
        }
    }
    out
}

/// The estimated wait of each ticket (in queue order), ms; `None` if no rig it wants is in the
/// pool's service (all offline, suspended or quarantined).
///
/// The rule: every rig it wants that can be handed out is free at `now_ms` (if free) or at the
/// end of what holds it (a session's end); the tickets are taken in queue order, each one taking
/// the wanted rig that frees first (ties: lowest id) and holding it for its own session length
/// (`session_ms`, its group's). A ticket's wait is the time its rig frees minus `now_ms`. Show-up
/// time, health checks and early releases are not modelled, so it is an upper estimate when
/// sessions end early and a lower one when checks are long.
pub fn estimate(
    tickets: &[Ticket],
    slots: &[Slot],
    session_ms: impl Fn(&Ticket) -> u64,
    now_ms: u64,
) -> Vec<Option<u64>> {
    let mut free_at: Vec<(&Slot, u64)> = slots
        .iter()
        .filter_map(|s| match s.avail {
            Avail::Free => Some((s, now_ms)),
            Avail::BusyUntil(t) => Some((s, t.max(now_ms))),
            Avail::Out => None,
        })
        .collect();
    free_at.sort_by(|a, b| a.0.id.cmp(&b.0.id));
    tickets
        .iter()
        .map(|t| {
            let (at, _) = free_at
                .iter()
                .enumerate()
                .filter(|(_, (s, _))| wants(t, s))
                .min_by_key(|(_, (_, when))| *when)?;
            let when = free_at[at].1;
            free_at[at].1 = when.saturating_add(session_ms(t));
            Some(when - now_ms)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ticket(id: i64, user: &str, kind: &str, rig: Option<&str>) -> Ticket {
        Ticket {
            id,
            user: user.into(),
            group: "default".into(),
            kind: kind.into(),
            rig: rig.map(Into::into),
            joined_ms: 1_000 + id as u64,
        }
    }

    fn slot(id: &str, kind: &str, avail: Avail) -> Slot {
        Slot {
            id: id.into(),
            kind: kind.into(),
            avail,
        }
    }

    #[test]
    fn free_rigs_go_to_the_earliest_tickets_that_want_them() {
        let q = Queue::new(vec![
            ticket(3, "c", "sim", None),
            ticket(1, "a", "hardware", None),
            ticket(2, "b", "sim", None),
        ]);
        let slots = [
            slot("sim-2", "sim", Avail::Free),
            slot("sim-1", "sim", Avail::Free),
            slot("hw-1", "hardware", Avail::BusyUntil(5)),
        ];
        // a wants hardware (busy); b and c take the sims in id order.
        assert_eq!(
            assign(q.tickets(), &slots),
            vec![(2, "sim-1".to_string()), (3, "sim-2".to_string())]
        );
    }

    #[test]
    fn a_rig_ticket_takes_only_its_rig_and_a_kind_ticket_leaves_it_to_it() {
        let q = Queue::new(vec![
            ticket(1, "a", "sim", None),
            ticket(2, "b", "sim", Some("sim-1")),
            ticket(3, "c", "sim", Some("sim-3")),
        ]);
        let slots = [
            slot("sim-1", "sim", Avail::Free),
            slot("sim-2", "sim", Avail::Free),
        ];
        assert_eq!(
            assign(q.tickets(), &slots),
            vec![(1, "sim-2".to_string()), (2, "sim-1".to_string())]
        );
        // Only the named rig free: the kind ticket ahead still takes it (first come).
        let slots = [slot("sim-1", "sim", Avail::Free)];
        assert_eq!(assign(q.tickets(), &slots), vec![(1, "sim-1".to_string())]);
    }

    #[test]
    fn nothing_free_nothing_assigned() {
        let q = Queue::new(vec![ticket(1, "a", "sim", None)]);
        for avail in [Avail::Out, Avail::BusyUntil(9)] {
            assert!(assign(q.tickets(), &[slot("sim-1", "sim", avail)]).is_empty());
        }
    }

    #[test]
    fn order_is_join_time_then_id_and_positions_count_from_one() {
        let mut q = Queue::new(vec![
            ticket(5, "e", "sim", None),
            ticket(2, "b", "sim", None),
        ]);
        let mut back = ticket(9, "z", "sim", None);
        back.joined_ms = 0; // re-queued with an early join time: first
        q.insert(back);
        q.insert(ticket(7, "g", "sim", None));
        let ids: Vec<i64> = q.tickets().iter().map(|t| t.id).collect();
        assert_eq!(ids, [9, 2, 5, 7]);
        assert_eq!(q.of_user("e").map(|(p, t)| (p, t.id)), Some((3, 5)));
        assert_eq!(q.remove(2).map(|t| t.id), Some(2));
        assert_eq!(q.remove(2), None);
        assert_eq!(q.of_user("e").map(|(p, _)| p), Some(2));
        assert_eq!(q.len(), 3);
    }

    #[test]
    fn waits_follow_the_rule() {
        let s = 600_000;
        let now = 1_000_000;
        let tickets: Vec<Ticket> = (1..=5)
            .map(|i| ticket(i, &format!("u{i}"), "sim", None))
            .collect();
        let slots = [
            slot("sim-1", "sim", Avail::BusyUntil(now + 120_000)),
            slot("sim-2", "sim", Avail::Free),
            slot("sim-3", "sim", Avail::Out),
            slot("hw-1", "hardware", Avail::Free),
        ];
        let w = estimate(&tickets, &slots, |_| s, now);
        // sim-2 now, sim-1 at 2 min, sim-2 again at 10 min, sim-1 at 12 min, sim-2 at 20 min.
        assert_eq!(
            w,
            [
                Some(0),
                Some(120_000),
                Some(s),
                Some(120_000 + s),
                Some(2 * s)
            ]
        );
        let lone = [ticket(1, "a", "sim", Some("sim-3"))];
        assert_eq!(estimate(&lone, &slots, |_| s, now), [None]);
        // A session that should have ended already frees "now", not in the past.
        let late = [slot("sim-1", "sim", Avail::BusyUntil(now - 5))];
        assert_eq!(estimate(&tickets[..1], &late, |_| s, now), [Some(0)]);
    }
}
