//! A session's life as a pure transition: bound -> (acquired within the show-up time, or
//! `no_show`) -> running -> a notice `warn` before the end -> `time_up`. It also ends when the
//! user leaves (`released`), when the rig drops (`rig_offline`: the service gives the user their
//! place back) or by an admin (`admin`).

use crate::model::Session;
use crate::pool::PoolRig;

/// Why a session ended (the names the store and the usage report keep).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EndReason {
    /// Its time ran out.
    TimeUp,
    /// The user did not acquire the operator lock within the show-up time.
    NoShow,
    /// The user left.
    Released,
    /// The rig's gateway left.
    RigOffline,
    /// An admin ended it (suspended the rig).
    Admin,
}

impl EndReason {
    /// The reason's name as stored.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::TimeUp => "time_up",
            Self::NoShow => "no_show",
            Self::Released => "released",
            Self::RigOffline => "rig_offline",
            Self::Admin => "admin",
        }
    }
}

/// A session that runs now, with what the service tracks beside the stored record.
#[derive(Debug, Clone, PartialEq)]
pub struct Live {
    /// The stored record.
    pub session: Session,
    /// The kind of the place it came from (for a place given back).
    pub kind: String,
    /// The rig the place named, if it named one.
    pub wanted_rig: Option<String>,
    /// Join time of the place it came from, ms (a place given back keeps it).
    pub joined_ms: u64,
    /// The user must acquire the operator lock by then, ms.
    pub show_up_by_ms: u64,
    /// The user has held the operator lock at least once.
    pub acquired: bool,
    /// The end-of-session notice went out.
    pub warned: bool,
}

/// What the service must do for a session on this tick.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Effect {
    /// Send the user this notice (the session goes on).
    Notify(String),
    /// End the session for this reason (unbind the rig).
    End(EndReason),
}

/// The session's timing, from the service's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    /// Time a bound user has to acquire the operator lock, ms.
    pub show_up_ms: u64,
    /// The notice goes out this long before the end, ms.
    pub warn_ms: u64,
}

/// One tick of a session, given the rig as the pool reports it now (`None`: the pool no longer
/// knows it). Updates `live`'s flags and says what to do. The rig dropping wins over everything,
/// then the end of time, then a no-show, then the notice.
pub fn step(live: &mut Live, rig: Option<&PoolRig>, now_ms: u64, t: Timing) -> Option<Effect> {
    let Some(rig) = rig.filter(|r| r.connected) else {
        return Some(Effect::End(EndReason::RigOffline));
    };
    if rig.holder.as_deref() == Some(live.session.user.as_str()) {
        live.acquired = true;
    }
    if now_ms >= live.session.end_ms {
        return Some(Effect::End(EndReason::TimeUp));
    }
    if !live.acquired && now_ms >= live.show_up_by_ms {
        return Some(Effect::End(EndReason::NoShow));
    }
    if !live.warned && now_ms.saturating_add(t.warn_ms) >= live.session.end_ms {
        live.warned = true;
        let left_s = (live.session.end_ms - now_ms).div_ceil(1000);
        return Some(Effect::Notify(notice(left_s)));
    }
    None
}

/// The end-of-session notice for `left_s` seconds left.
fn notice(left_s: u64) -> String {
    if left_s.is_multiple_of(60) {
        let m = left_s / 60;
        format!("{m} min left in your session")
    } else {
        format!("{left_s} s left in your session")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Timing = Timing {
        show_up_ms: 60_000,
        warn_ms: 60_000,
    };

    fn live(start: u64, len_ms: u64) -> Live {
        Live {
            session: Session {
                id: 1,
                user: "ann".into(),
                group: "default".into(),
                rig: "sim-1".into(),
                start_ms: start,
                end_ms: start + len_ms,
                ended: None,
                booking: None,
            },
            kind: "sim".into(),
            wanted_rig: None,
            joined_ms: 10,
            show_up_by_ms: start + T.show_up_ms,
            acquired: false,
            warned: false,
        }
    }

    fn rig(connected: bool, holder: Option<&str>) -> PoolRig {
        PoolRig {
            id: "sim-1".into(),
            kind: "sim".into(),
            connected,
            identity: serde_json::Value::Null,
            holder: holder.map(Into::into),
            running: false,
            drive: "disabled".into(),
        }
    }

    #[test]
    fn a_session_that_shows_up_is_warned_then_timed_out() {
        let mut l = live(0, 600_000);
        let ann = rig(true, Some("ann"));
        let idle = rig(true, None);
        // (now, rig, expected) in order; the flags carry over from row to row.
        let rows: &[(u64, &PoolRig, Option<Effect>)] = &[
            (0, &idle, None),
            (30_000, &ann, None),
            (90_000, &idle, None), // let go of the lock: still its session
            (539_999, &ann, None),
            (
                540_000,
                &ann,
                Some(Effect::Notify("1 min left in your session".into())),
            ),
            (550_000, &ann, None), // warned once
            (599_999, &ann, None),
            (600_000, &ann, Some(Effect::End(EndReason::TimeUp))),
        ];
        for (now, r, want) in rows {
            assert_eq!(step(&mut l, Some(r), *now, T), *want, "at {now}");
        }
        assert!(l.acquired && l.warned);
    }

    #[test]
    fn no_show_at_the_show_up_time_unless_acquired() {
        let mut l = live(1_000, 600_000);
        assert_eq!(step(&mut l, Some(&rig(true, None)), 60_999, T), None);
        assert_eq!(
            step(&mut l, Some(&rig(true, Some("bob"))), 61_000, T),
            Some(Effect::End(EndReason::NoShow))
        );
        let mut l = live(1_000, 600_000);
        assert_eq!(step(&mut l, Some(&rig(true, Some("ann"))), 61_000, T), None);
    }

    #[test]
    fn the_rig_dropping_ends_it_first() {
        for r in [None, Some(rig(false, Some("ann")))] {
            let mut l = live(0, 600_000);
            assert_eq!(
                step(&mut l, r.as_ref(), 600_000, T),
                Some(Effect::End(EndReason::RigOffline))
            );
        }
    }

    #[test]
    fn a_session_shorter_than_the_notice_is_warned_at_once_in_seconds() {
        let mut l = live(0, 45_000);
        assert_eq!(
            step(&mut l, Some(&rig(true, Some("ann"))), 0, T),
            Some(Effect::Notify("45 s left in your session".into()))
        );
    }

    #[test]
    fn reasons_have_their_stored_names() {
        let names: Vec<&str> = [
            EndReason::TimeUp,
            EndReason::NoShow,
            EndReason::Released,
            EndReason::RigOffline,
            EndReason::Admin,
        ]
        .iter()
        .map(|r| r.as_str())
        .collect();
        assert_eq!(
            names,
            ["time_up", "no_show", "released", "rig_offline", "admin"]
        );
    }
}
