//! Bookings: the policy a new booking must meet, and which rigs booked slots take or hold.
//! Pure functions of the bookings, the group and the time given.

use std::collections::HashSet;

use crate::model::{Booking, Group};
use crate::queue::{wants_rig, Avail, Slot};

/// One UTC day, ms.
const DAY_MS: u64 = 86_400_000;

/// A booking asked for (its length is the group's `session_s`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request<'a> {
    /// Who asks.
    pub user: &'a str,
    /// Any rig of this kind ...
    pub kind: &'a str,
    /// ... or this rig.
    pub rig: Option<&'a str>,
    /// Slot start, ms.
    pub start_ms: u64,
}

/// Why a booking was refused: a machine code (the JSON error's `code`) and a sentence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// `in_the_past`, `too_far_ahead`, `per_day`, `total_hours`, `overlap`, `full`, `no_rig`.
    pub code: &'static str,
    /// Why, for the user.
    pub message: String,
}

fn refuse(code: &'static str, message: String) -> Result<(), Refusal> {
    Err(Refusal { code, message })
}

/// What the policy check needs besides the request.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The user's group.
    pub group: &'a Group,
    /// Every booking not cancelled whose slot has not ended (all users).
    pub active: &'a [Booking],
    /// The user's bookings not cancelled, ended or not (a day's count includes the used ones).
    pub mine: &'a [Booking],
    /// Seconds the user has used in sessions (the store's `used_s`, open sessions in full).
    pub used_s: f64,
    /// The pool's rigs (their kinds and ids; availability is not looked at).
    pub rigs: &'a [Slot],
    /// Now, ms.
    pub now_ms: u64,
}

/// Checks a booking against the policy of the user's group and the pool's capacity. The rules,
/// in this order:
/// - the slot starts now or later, and at most `book_ahead_s` from now;
/// - the user holds fewer than `bookings_per_day` bookings starting on the slot's UTC day;
/// - used seconds + the slots of the user's bookings not started yet + this slot stay within
///   `total_hours`;
/// - the user has no booking overlapping it;
/// - a rig booking names a rig of the pool, and no other booking of that rig overlaps it;
/// - at no instant of the slot do the bookings of its kind (by kind or by rig) reach the number
///   of rigs of that kind.
pub fn check(req: &Request<'_>, cx: &Context<'_>) -> Result<(), Refusal> {
    let g = cx.group;
    let len_ms = g.session_s.saturating_mul(1000);
    let end_ms = req.start_ms.saturating_add(len_ms);
    if req.start_ms < cx.now_ms {
        return refuse(
            "in_the_past",
            format!(
                "the slot starts {} s ago",
                (cx.now_ms - req.start_ms) / 1000
            ),
        );
    }
    if req.start_ms - cx.now_ms > g.book_ahead_s.saturating_mul(1000) {
        return refuse(
            "too_far_ahead",
            format!("group {} books at most {} s ahead", g.name, g.book_ahead_s),
        );
    }
    let mine: Vec<&Booking> = cx.mine.iter().filter(|b| !b.cancelled).collect();
    let day = req.start_ms / DAY_MS;
    let that_day = mine.iter().filter(|b| b.start_ms / DAY_MS == day).count();
    if that_day >= g.bookings_per_day as usize {
        return refuse(
            "per_day",
            format!(
                "group {} holds at most {} bookings a UTC day",
                g.name, g.bookings_per_day
            ),
        );
    }
    let ahead_ms: u64 = mine
        .iter()
        .filter(|b| b.start_ms > cx.now_ms)
        .map(|b| b.end_ms - b.start_ms)
        .sum();
    let committed_h = (cx.used_s + (ahead_ms + len_ms) as f64 / 1000.0) / 3600.0;
    if committed_h > g.total_hours {
        return refuse(
            "total_hours",
            format!(
                "group {} may use {} h in all; used and booked with this slot: {committed_h:.2} h",
                g.name, g.total_hours
            ),
        );
    }
    let overlaps = |b: &&Booking| b.start_ms < end_ms && req.start_ms < b.end_ms;
    if mine.iter().any(overlaps) {
        return refuse("overlap", "you hold a booking overlapping this slot".into());
    }
    let kind = match req.rig {
        Some(rig) => {
            let Some(s) = cx.rigs.iter().find(|s| s.id == rig) else {
                return refuse("no_rig", format!("no rig {rig} in the pool"));
            };
            if cx
                .active
                .iter()
                .filter(overlaps)
                .any(|b| b.rig.as_deref() == Some(rig))
            {
                return refuse("full", format!("rig {rig} is booked in that slot"));
            }
            s.kind.as_str()
        }
        None => req.kind,
    };
    let rigs = cx.rigs.iter().filter(|s| s.kind == kind).count();
    if rigs == 0 {
        return refuse("no_rig", format!("no rig of kind {kind} in the pool"));
    }
    let same_kind: Vec<&Booking> = cx
        .active
        .iter()
        .filter(overlaps)
        .filter(|b| booked_kind(b, cx.rigs) == kind)
        .collect();
    if peak(&same_kind, req.start_ms, end_ms) >= rigs {
        return refuse(
            "full",
            format!("all {rigs} rigs of kind {kind} are booked in that slot"),
        );
    }
    Ok(())
}

/// The kind a booking takes a rig of (a rig booking: its rig's kind as the pool knows it).
fn booked_kind<'a>(b: &'a Booking, rigs: &'a [Slot]) -> &'a str {
    b.rig
        .as_deref()
        .and_then(|r| rigs.iter().find(|s| s.id == r))
        .map_or(b.kind.as_str(), |s| s.kind.as_str())
}

/// The most of `bookings` that overlap at one instant of `[from, to)`.
fn peak(bookings: &[&Booking], from: u64, to: u64) -> usize {
    // The count only rises at a start, so the peak is at `from` or at a booking's start.
    std::iter::once(from)
        .chain(
            bookings
                .iter()
                .map(|b| b.start_ms)
                .filter(|t| (from..to).contains(t)),
        )
        .map(|t| {
            bookings
                .iter()
                .filter(|b| b.start_ms <= t && t < b.end_ms)
                .count()
        })
        .max()
        .unwrap_or(0)
}

/// What the bookings do with the pool's rigs on this tick.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Plan {
    /// Slots running now whose users get these free rigs: `(booking id, rig id)`.
    pub bind: Vec<(i64, String)>,
    /// Rigs held back from the queue for slots starting soon (or running and not yet bound):
    /// `(booking id, rig id)`.
    pub hold: Vec<(i64, String)>,
}

/// Which rigs the booked slots take or hold now.
///
/// `pending`: the bookings not cancelled, not used up (no session of theirs ended other than by
/// the rig dropping) and without an open session, in start order. A slot running now binds its
/// user to a free rig it wants before the queue sees it; a slot starting within its own length
/// from now (a session given from the queue now would run into it) holds a rig it wants: a free
/// one if any, else the one that frees first, so the queue does not get it. A slot running now
/// without a free rig holds one the same way.
pub fn plan(pending: &[Booking], slots: &[Slot], now_ms: u64) -> Plan {
    let mut taken: HashSet<&str> = HashSet::new();
    let mut out = Plan::default();
    for b in pending {
        let len = b.end_ms.saturating_sub(b.start_ms);
        if b.end_ms <= now_ms || b.start_ms > now_ms.saturating_add(len) {
            continue;
        }
        let mut cands: Vec<&Slot> = slots
            .iter()
            .filter(|s| !taken.contains(s.id.as_str()) && wants_rig(&b.kind, b.rig.as_deref(), s))
            .filter(|s| s.avail != Avail::Out)
            .collect();
        cands.sort_by_key(|s| match s.avail {
            Avail::Free => (0, 0, s.id.clone()),
            Avail::BusyUntil(t) => (1, t, s.id.clone()),
            Avail::Out => (2, 0, s.id.clone()),
        });
        let Some(s) = cands.first() else { continue };
        taken.insert(s.id.as_str());
        if b.start_ms <= now_ms && s.avail == Avail::Free {
            out.bind.push((b.id, s.id.clone()));
        } else {
            out.hold.push((b.id, s.id.clone()));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: u64 = 3_600_000;

    fn group() -> Group {
        Group {
            name: "lab".into(),
            session_s: 600,
            bookings_per_day: 2,
            book_ahead_s: 7 * 86_400,
            total_hours: 1.0,
        }
    }

    fn booking(id: i64, user: &str, rig: Option<&str>, start: u64) -> Booking {
        Booking {
            id,
            user: user.into(),
            group: "lab".into(),
            kind: "sim".into(),
            rig: rig.map(Into::into),
            start_ms: start,
            end_ms: start + 600_000,
            cancelled: false,
        }
    }

    fn slot(id: &str, avail: Avail) -> Slot {
        Slot {
            id: id.into(),
            kind: if id.starts_with("sim") {
                "sim"
            } else {
                "hardware"
            }
            .into(),
            avail,
        }
    }

    fn req(user: &'static str, rig: Option<&'static str>, start: u64) -> Request<'static> {
        Request {
            user,
            kind: "sim",
            rig,
            start_ms: start,
        }
    }

    /// A table: (request, bookings already held, used seconds, expected refusal code).
    #[test]
    fn the_policy_refuses_with_its_reason() {
        let g = group();
        let now = 10 * 24 * H; // midnight UTC of day 10
        let rigs = [
            slot("sim-1", Avail::Free),
            slot("sim-2", Avail::Out),
            slot("hw-1", Avail::Free),
        ];
        let ann_two = [
            booking(1, "ann", None, now + H),
            booking(2, "ann", None, now + 2 * H),
        ];
        let full = [
            booking(3, "bob", None, now + H),
            booking(4, "cy", Some("sim-2"), now + H + 1),
        ];
        let cases: Vec<(Request, &[Booking], f64, Option<&str>)> = vec![
            (req("ann", None, now + H), &[], 0.0, None),
            (req("ann", None, now - 1_000), &[], 0.0, Some("in_the_past")),
            (
                req("ann", None, now + 8 * 24 * H),
                &[],
                0.0,
                Some("too_far_ahead"),
            ),
            (
                req("ann", None, now + 5 * H),
                &ann_two,
                0.0,
                Some("per_day"),
            ),
            (req("ann", None, now + 24 * H), &ann_two, 0.0, None), // next day
            (
                req("ann", None, now + 24 * H),
                &ann_two[..1],
                3000.0,
                Some("total_hours"),
            ),
            (req("ann", None, now + 24 * H), &[], 3000.0, None), // 50 + 10 min = 1 h
            (
                req("ann", None, now + H + 60_000),
                &ann_two[..1],
                0.0,
                Some("overlap"),
            ),
            (req("ann", None, now + H + 60_000), &full, 0.0, Some("full")),
            (req("ann", None, now + H + 700_000), &full, 0.0, None), // both ended by then
            (req("ann", Some("sim-2"), now + H), &full, 0.0, Some("full")),
            (req("ann", Some("sim-9"), now + H), &[], 0.0, Some("no_rig")),
            (
                Request {
                    kind: "gpu",
                    ..req("ann", None, now + H)
                },
                &[],
                0.0,
                Some("no_rig"),
            ),
        ];
        for (i, (r, active, used_s, want)) in cases.iter().enumerate() {
            let mine: Vec<Booking> = active
                .iter()
                .filter(|b| b.user == r.user)
                .cloned()
                .collect();
            let cx = Context {
                group: &g,
                active,
                mine: &mine,
                used_s: *used_s,
                rigs: &rigs,
                now_ms: now,
            };
            let got = check(r, &cx).err().map(|e| e.code);
            assert_eq!(got, *want, "case {i}: {r:?}");
        }
    }

    #[test]
    fn a_used_slot_still_counts_for_its_day_and_a_cancelled_one_does_not() {
        let g = Group {
            bookings_per_day: 1,
            ..group()
        };
        let now = 10 * 24 * H + 3 * H;
        let used = [booking(1, "ann", None, now - 2 * H)];
        let mut cancelled = used.clone();
        cancelled[0].cancelled = true;
        let rigs = [slot("sim-1", Avail::Free)];
        for (mine, want) in [(&used, Some("per_day")), (&cancelled, None)] {
            let cx = Context {
                group: &g,
                active: &[],
                mine,
                used_s: 0.0,
                rigs: &rigs,
                now_ms: now,
            };
            let got = check(&req("ann", None, now + H), &cx).err().map(|e| e.code);
            assert_eq!(got, want);
        }
    }

    #[test]
    fn the_peak_counts_only_overlaps_at_one_instant() {
        // Two bookings one after the other inside a slot: never two at once.
        let a = booking(1, "a", None, 100);
        let mut b = booking(2, "b", None, 700_100);
        b.end_ms = 900_000;
        assert_eq!(peak(&[&a, &b], 0, 1_000_000), 1);
        assert_eq!(peak(&[&a, &booking(3, "c", None, 200)], 0, 1_000_000), 2);
        assert_eq!(peak(&[], 0, 10), 0);
    }

    #[test]
    fn slots_bind_free_rigs_and_hold_rigs_ahead_of_the_queue() {
        let now = 1_000_000_000;
        let slots = [
            slot("sim-1", Avail::Free),
            slot("sim-2", Avail::BusyUntil(now + 5)),
            slot("sim-3", Avail::Free),
            slot("sim-4", Avail::Out),
        ];
        let pending = [
            booking(1, "a", None, now - 1_000),   // running: binds sim-1
            booking(2, "b", Some("sim-2"), now),  // running, its rig busy: holds it
            booking(3, "c", None, now + 300_000), // soon: holds sim-3
            booking(4, "d", None, now + 300_000), // soon, no rig left: nothing
            booking(5, "e", None, now + 700_000), // beyond one length: nothing
            booking(6, "f", Some("sim-4"), now - 1_000), // its rig is out: nothing
        ];
        let p = plan(&pending, &slots, now);
        assert_eq!(p.bind, vec![(1, "sim-1".to_string())]);
        assert_eq!(
            p.hold,
            vec![(2, "sim-2".to_string()), (3, "sim-3".to_string())]
        );
        let mut ended = booking(7, "g", None, now - 600_000);
        ended.end_ms = now;
        assert_eq!(plan(&[ended], &slots, now), Plan::default());
    }
}
