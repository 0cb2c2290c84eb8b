//! The admin's actions: groups, suspending and resuming rigs, asking for a check, making a
//! check the reference, the usage report; and the health history anyone signed in may read.
//! Each one is audited in the store.

use serde::Serialize;

use crate::error::{ClassError, Status};
use crate::model::{Group, HealthRecord, Verdict};
use crate::ops::{check_id, HEALTH_HISTORY, MAX_TIME_MS};
use crate::service::Service;
use crate::session::EndReason;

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

impl Service {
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
