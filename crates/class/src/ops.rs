//! What the routes ask of the service: the views (rigs, one's place) and the actions (join,
//! leave, book, cancel, the admin's). Every input is checked here as well as at the route, so a
//! bad name is a `bad_request`, never a row.

use serde::Serialize;

use crate::booking::{self, Context, Request};
use crate::error::{ClassError, Status};
use crate::health;
use crate::model::{Booking, RigState, Session, Ticket, Verdict};
use crate::pool::PoolRig;
use crate::queue::{self, Avail, Slot};
use crate::service::{latest_verdict, Service, State};
use crate::session::EndReason;

/// The rig kinds a place or a booking may name.
pub const KINDS: [&str; 2] = ["sim", "hardware"];

/// Most health records a rig's history route returns.
pub const HEALTH_HISTORY: usize = 200;

/// Latest time a booking or a usage query may name, ms (year 2200: far beyond any real slot).
pub const MAX_TIME_MS: u64 = 7_258_118_400_000;

/// Checks a rig id or a group name: 1..64 characters of `[A-Za-z0-9_.-]`.
pub fn check_id(what: &str, s: &str) -> Result<(), ClassError> {
    let ok = (1..=64).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(ClassError::bad(format!(
            "{what} must be 1..64 characters of A-Z a-z 0-9 _ . -"
        )))
    }
}

/// What a place or a booking asks for: any rig of a kind, or one rig.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Want {
    /// Any rig of this kind.
    Kind(String),
    /// This rig.
    Rig(String),
}

impl Want {
    /// From a body's optional `kind` and `rig`: exactly one, valid.
    pub fn parse(kind: Option<String>, rig: Option<String>) -> Result<Want, ClassError> {
        match (kind, rig) {
            (Some(k), None) if KINDS.contains(&k.as_str()) => Ok(Want::Kind(k)),
            (Some(k), None) => Err(ClassError::bad(format!(
                "kind must be one of {KINDS:?}, got {k:?}"
            ))),
            (None, Some(r)) => check_id("rig", &r).map(|()| Want::Rig(r)),
            _ => Err(ClassError::bad("name exactly one of kind and rig")),
        }
    }

    /// The kind and rig it takes, the rig's kind from the pool (unknown rig: `no_rig`).
    fn resolve(&self, rigs: &[PoolRig]) -> Result<(String, Option<String>), ClassError> {
        match self {
            Want::Kind(k) => Ok((k.clone(), None)),
            Want::Rig(r) => rigs
                .iter()
                .find(|p| p.id == *r)
                .map(|p| (p.kind.clone(), Some(r.clone())))
                .ok_or_else(|| ClassError::not_found("no_rig", format!("no rig {r} in the pool"))),
        }
    }
}

/// Who is bound to a rig, and until when.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionBrief {
    /// The user.
    pub user: String,
    /// The session ends then, ms.
    pub ends_ms: u64,
}

/// A rig's newest health check, briefly.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HealthBrief {
    /// When it ended, ms.
    pub at_ms: u64,
    /// Its verdict.
    pub verdict: Verdict,
    /// The fitted stiffness `{value, half_width}` (null when the run gave no fit).
    pub k: serde_json::Value,
}

/// One row of `GET /api/rigs`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigView {
    /// Rig id.
    pub id: String,
    /// Rig kind.
    pub kind: String,
    /// Its state.
    pub state: RigState,
    /// The `RigInfo` JSON as the pool reports it.
    pub identity: serde_json::Value,
    /// Who holds its operator lock.
    pub holder: Option<String>,
    /// Its session, if one runs.
    pub session: Option<SessionBrief>,
    /// Its newest health check, if any.
    pub health: Option<HealthBrief>,
}

/// A place given (`POST /api/queue`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Joined {
    /// The place.
    pub ticket: Ticket,
    /// 1 is the first place.
    pub position: usize,
    /// Estimated wait, s (`null`: no rig it wants is in service).
    pub wait_s: Option<u64>,
}

/// The caller's standing (`GET /api/queue`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Standing {
    /// `none`, `waiting` or `bound`.
    pub state: &'static str,
    /// The place, while waiting.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ticket: Option<Ticket>,
    /// The position, while waiting.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<usize>,
    /// Estimated wait, s, while waiting (absent: no rig it wants is in service).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wait_s: Option<u64>,
    /// The rig, while bound.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig: Option<String>,
    /// The session, while bound.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub session: Option<Session>,
    /// Acquire the operator lock by then, ms (bound, not yet acquired).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub show_up_by_ms: Option<u64>,
    /// Places in the queue.
    pub queue_len: usize,
}

fn slots_of(rigs: &[PoolRig]) -> Vec<Slot> {
    rigs.iter()
        .map(|r| Slot {
            id: r.id.clone(),
            kind: r.kind.clone(),
            avail: Avail::Out,
        })
        .collect()
}

impl Service {
    fn wait_s(&self, st: &State, upto: usize, now: u64) -> Option<u64> {
        let tickets = &st.queue.tickets()[..upto];
        let len = |t: &Ticket| self.group(st, &t.group).session_s.saturating_mul(1000);
        let waits = queue::estimate(tickets, &st.slots, len, now);
        waits.last().copied().flatten().map(|ms| ms.div_ceil(1000))
    }

    /// Every rig of the pool with its state, session and newest check, by id.
    pub fn rigs(&self) -> Vec<RigView> {
        let mut rigs = self.pool.rigs();
        rigs.sort_by(|a, b| a.id.cmp(&b.id));
        let st = self.lock();
        rigs.into_iter()
            .map(|r| {
                let live = st.live.get(&r.id);
                let checking = st.plans.get(&r.id).is_some_and(|p| p.running);
                let state = health::rig_state(
                    r.connected,
                    st.suspended.contains(&r.id),
                    live.is_some() || checking,
                    latest_verdict(&st, &r.id),
                );
                let latest = st.latest.get(&r.id).and_then(|h| h.as_ref());
                RigView {
                    state,
                    session: live.map(|l| SessionBrief {
                        user: l.session.user.clone(),
                        ends_ms: l.session.end_ms,
                    }),
                    health: latest.map(|h| HealthBrief {
                        at_ms: h.at_ms,
                        verdict: h.verdict,
                        k: h.fit.get("k").cloned().unwrap_or_default(),
                    }),
                    id: r.id,
                    kind: r.kind,
                    identity: r.identity,
                    holder: r.holder,
                }
            })
            .collect()
    }

    /// Gives `user` a place for `want` (one place per user: a second join returns the first).
    /// Refused when one more session would take the user past the group's total hours.
    pub fn join(&self, user: &str, group: &str, want: &Want) -> Result<Joined, ClassError> {
        let rigs = self.pool.rigs();
        let mut st = self.lock();
        // Read under the lock: a place's time orders the queue, so a join acknowledged first
        // must never be overtaken by one that read the clock earlier but locked later.
        let now = self.now_ms();
        if let Some(l) = st.live.values().find(|l| l.session.user == user) {
            let rig = &l.session.rig;
            return Err(ClassError::new(
                Status::Conflict,
                "in_session",
                format!("you are bound to rig {rig}; leave it first"),
            ));
        }
        if st.queue.of_user(user).is_none() {
            if st.queue.len() >= self.cfg.max_queue {
                return Err(ClassError::new(
                    Status::Unavailable,
                    "queue_full",
                    format!("the queue holds {} places; try again later", st.queue.len()),
                ));
            }
            let (kind, rig) = want.resolve(&rigs)?;
            let g = self.group(&st, group);
            let used_s = self.store.used_s(user)?;
            if used_s + g.session_s as f64 > g.total_hours * 3600.0 {
                return Err(ClassError::new(
                    Status::Conflict,
                    "total_hours",
                    format!(
                        "group {} may use {} h in all; you used {:.2} h and a session is {} s",
                        g.name,
                        g.total_hours,
                        used_s / 3600.0,
                        g.session_s
                    ),
                ));
            }
            let t = self
                .store
                .add_ticket(user, group, &kind, rig.as_deref(), now)?;
            if !st.queue.tickets().iter().any(|o| o.id == t.id) {
                st.queue.insert(t);
            }
        }
        let (position, ticket) = st
            .queue
            .of_user(user)
            .map(|(p, t)| (p, t.clone()))
            .ok_or_else(|| ClassError::new(Status::Internal, "store", "the place was lost"))?;
        Ok(Joined {
            wait_s: self.wait_s(&st, position, now),
            ticket,
            position,
        })
    }

    /// The caller's standing in the queue or session.
    pub fn standing(&self, user: &str) -> Standing {
        let now = self.now_ms();
        let st = self.lock();
        let mut s = Standing {
            state: "none",
            ticket: None,
            position: None,
            wait_s: None,
            rig: None,
            session: None,
            show_up_by_ms: None,
            queue_len: st.queue.len(),
        };
        if let Some(l) = st.live.values().find(|l| l.session.user == user) {
            s.state = "bound";
            s.rig = Some(l.session.rig.clone());
            s.session = Some(l.session.clone());
            s.show_up_by_ms = (!l.acquired).then_some(l.show_up_by_ms);
        } else if let Some((p, t)) = st.queue.of_user(user) {
            s.state = "waiting";
            s.ticket = Some(t.clone());
            s.position = Some(p);
            s.wait_s = self.wait_s(&st, p, now);
        }
        s
    }

    /// `user` leaves the queue, or ends their session early (`released`).
    pub fn leave(&self, user: &str) -> Result<Standing, ClassError> {
        let now = self.now_ms();
        {
            let mut st = self.lock();
            if let Some((_, t)) = st.queue.of_user(user) {
                let id = t.id;
                self.store.remove_ticket(id)?;
                st.queue.remove(id);
            } else if let Some(rig) = st
                .live
                .iter()
                .find(|(_, l)| l.session.user == user)
                .map(|(r, _)| r.clone())
            {
                self.end(&mut st, &rig, EndReason::Released, now);
            } else {
                return Err(ClassError::not_found(
                    "not_queued",
                    "you hold no place and no session",
                ));
            }
        }
        Ok(self.standing(user))
    }

    /// The caller's bookings (an admin's: everyone's not cancelled).
    pub fn bookings(&self, user: &str, admin: bool) -> Result<Vec<Booking>, ClassError> {
        Ok(if admin {
            self.store.bookings_between(0, MAX_TIME_MS)?
        } else {
            self.store.bookings_of(user)?
        })
    }

    /// Books a slot from `start_ms` for `user` of `group` (policy: [`booking::check`]).
    pub fn book(
        &self,
        user: &str,
        group: &str,
        want: &Want,
        start_ms: u64,
    ) -> Result<Booking, ClassError> {
        if start_ms > MAX_TIME_MS {
            return Err(ClassError::bad(format!(
                "start_ms must be at most {MAX_TIME_MS}"
            )));
        }
        let rigs = self.pool.rigs();
        let (kind, rig) = want.resolve(&rigs)?;
        let now = self.now_ms();
        // The lock makes check-then-add one step: two bookings cannot both take the last rig.
        let st = self.lock();
        let g = self.group(&st, group);
        let active = self.store.bookings_between(now, MAX_TIME_MS)?;
        let mine = self.store.bookings_of(user)?;
        let used_s = self.store.used_s(user)?;
        let slots = slots_of(&rigs);
        let req = Request {
            user,
            kind: &kind,
            rig: rig.as_deref(),
            start_ms,
        };
        let cx = Context {
            group: &g,
            active: &active,
            mine: &mine,
            used_s,
            rigs: &slots,
            now_ms: now,
        };
        booking::check(&req, &cx)
            .map_err(|r| ClassError::new(Status::Conflict, r.code, r.message))?;
        let end_ms = start_ms.saturating_add(g.session_s.saturating_mul(1000));
        Ok(self
            .store
            .add_booking(user, group, &kind, rig.as_deref(), start_ms, end_ms)?)
    }

    /// Cancels booking `id` (its user's or, for an admin, anyone's).
    pub fn cancel(&self, user: &str, admin: bool, id: i64) -> Result<Booking, ClassError> {
        let b = self
            .store
            .booking(id)?
            .ok_or_else(|| ClassError::not_found("no_booking", format!("no booking {id}")))?;
        if b.user != user && !admin {
            return Err(ClassError::new(
                Status::Forbidden,
                "forbidden",
                "that booking is another user's",
            ));
        }
        self.store.cancel_booking(id)?;
        if admin && b.user != user {
            let what = format!("cancelled booking {id} of {}", b.user);
            self.store.audit(user, &what, self.now_ms())?;
        }
        Ok(Booking {
            cancelled: true,
            ..b
        })
    }
}
