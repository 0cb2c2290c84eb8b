//! What the routes ask of the service: the views (rigs, one's place) and the actions (join,
//! leave, book, cancel, the admin's). Every input is checked here as well as at the route, so a
//! bad name is a `bad_request`, never a row.

use serde::Serialize;

use crate::booking::{self, Context, Request};
use crate::error::{ClassError, Status};
use crate::health;
use crate::model::{Booking, Group, HealthRecord, RigState, Session, Ticket, Verdict};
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

/// One row of the usage report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Usage {
    /// The user.
    pub user: String,
    /// Their group.
    pub group: String,
    /// The rig.
    pub rig: String,
    /// Bound at, ms.
    pub start_ms: u64,
    /// Ended (or ends) at, ms.
    pub end_ms: u64,
    /// Minutes bound.
    pub minutes: f64,
    /// Why it ended (`null` while it runs).
    pub ended: Option<String>,
    /// The booking it came from.
    pub booking: Option<i64>,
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
    pub fn join(&self, user: &str, group: &str, want: &Want) -> Result<Joined, ClassError> {
        let rigs = self.pool.rigs();
        let now = self.now_ms();
        let mut st = self.lock();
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

    /// The groups the store holds.
    pub fn groups(&self) -> Result<Vec<Group>, ClassError> {
        Ok(self.store.groups()?)
    }

    /// Creates or replaces a group (by an admin).
    pub fn put_group(&self, by: &str, g: Group) -> Result<Group, ClassError> {
        check_id("group name", &g.name)?;
        let rules = [
            (
                "session_s",
                (60..=86_400).contains(&g.session_s),
                "60..=86400",
            ),
            ("bookings_per_day", g.bookings_per_day <= 100, "0..=100"),
            (
                "book_ahead_s",
                g.book_ahead_s <= 366 * 86_400,
                "0..=31622400",
            ),
            (
                "total_hours",
                g.total_hours.is_finite() && (0.0..=100_000.0).contains(&g.total_hours),
                "0..=100000",
            ),
        ];
        if let Some((what, _, range)) = rules.iter().find(|r| !r.1) {
            return Err(ClassError::bad(format!("{what} must be in {range}")));
        }
        let now = self.now_ms();
        let mut st = self.lock();
        self.store.put_group(&g)?;
        self.store
            .audit(by, &format!("group {}: {g:?}", g.name), now)?;
        st.groups.insert(g.name.clone(), g.clone());
        Ok(g)
    }

    fn known_rig(&self, rig: &str) -> Result<(), ClassError> {
        check_id("rig", rig)?;
        if self.pool.rigs().iter().any(|r| r.id == rig) {
            Ok(())
        } else {
            Err(ClassError::not_found(
                "no_rig",
                format!("no rig {rig} in the pool"),
            ))
        }
    }

    /// Suspends (`true`) or resumes a rig; a session on a suspended rig ends (`admin`).
    pub fn suspend(&self, by: &str, rig: &str, suspended: bool) -> Result<(), ClassError> {
        self.known_rig(rig)?;
        let now = self.now_ms();
        let mut st = self.lock();
        self.store.set_suspended(rig, suspended, by, now)?;
        let what = if suspended { "suspended" } else { "resumed" };
        self.store.audit(by, &format!("{what} rig {rig}"), now)?;
        if suspended {
            st.suspended.insert(rig.to_string());
            self.end(&mut st, rig, EndReason::Admin, now);
        } else {
            st.suspended.remove(rig);
        }
        Ok(())
    }

    /// Makes a health check of `rig` due (it runs when the rig is connected and unbound).
    pub fn request_check(&self, by: &str, rig: &str) -> Result<(), ClassError> {
        self.known_rig(rig)?;
        let now = self.now_ms();
        let mut st = self.lock();
        self.store
            .audit(by, &format!("asked for a health check of rig {rig}"), now)?;
        st.plans.entry(rig.to_string()).or_default().due = true;
        Ok(())
    }

    /// Makes the rig's latest check's fit its reference. A fit that had no reference to be
    /// judged against (a hardware rig's first) is then recorded as healthy against itself.
    pub fn make_reference(&self, by: &str, rig: &str) -> Result<serde_json::Value, ClassError> {
        self.known_rig(rig)?;
        let now = self.now_ms();
        let mut st = self.lock();
        let judged = st
            .latest
            .get(rig)
            .and_then(|h| h.as_ref())
            .filter(|h| !h.fit.is_null())
            .map(|h| (h.at_ms, h.fit.clone()));
        let unjudged = st.unjudged.get(rig).cloned();
        let newest = match (judged, unjudged) {
            (Some(j), Some(u)) if u.0 > j.0 => (u, true),
            (Some(j), _) => (j, false),
            (None, Some(u)) => (u, true),
            (None, None) => {
                return Err(ClassError::new(
                    Status::Conflict,
                    "no_check",
                    format!("rig {rig} has no check with a fit yet: ask for one first"),
                ))
            }
        };
        let ((_, fit), was_unjudged) = newest;
        let r = self.store.set_reference(rig, &fit, now)?;
        self.store
            .audit(by, &format!("set the reference of rig {rig}"), now)?;
        if was_unjudged {
            let why = "the reference was set from this check";
            let rec = self
                .store
                .add_health(rig, now, Verdict::Healthy, why, &fit)?;
            st.latest.insert(rig.to_string(), Some(rec));
            st.unjudged.remove(rig);
        }
        Ok(serde_json::to_value(r).unwrap_or_default())
    }

    /// The sessions overlapping `[from_ms, to_ms)`.
    pub fn usage(&self, from_ms: u64, to_ms: u64) -> Result<Vec<Usage>, ClassError> {
        if from_ms >= to_ms || to_ms > MAX_TIME_MS {
            return Err(ClassError::bad(format!(
                "need from_ms < to_ms <= {MAX_TIME_MS}"
            )));
        }
        Ok(self
            .store
            .sessions_between(from_ms, to_ms)?
            .into_iter()
            .map(|s| Usage {
                minutes: s.end_ms.saturating_sub(s.start_ms) as f64 / 60_000.0,
                user: s.user,
                group: s.group,
                rig: s.rig,
                start_ms: s.start_ms,
                end_ms: s.end_ms,
                ended: s.ended,
                booking: s.booking,
            })
            .collect())
    }

    /// The rig's health history, newest last (at most [`HEALTH_HISTORY`]).
    pub fn health(&self, rig: &str) -> Result<Vec<HealthRecord>, ClassError> {
        check_id("rig", rig)?;
        Ok(self.store.health(rig, HEALTH_HISTORY)?)
    }
}
