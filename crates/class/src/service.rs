//! The class service: the queue, the sessions, the bookings' bindings and the health checks,
//! applied on a 250 ms tick through the [`RigPool`] and the [`Store`].
//!
//! The decisions are the pure modules' (`queue`, `session`, `booking`, `health`); this module
//! only gathers their inputs and applies their answers. One `std::sync::Mutex` guards the
//! in-memory state; it is never held across an await (the tick is synchronous; a health check's
//! run and fit happen in their own task, which takes the lock again only to record the result).
//! Lock order: this state, then the store's connection, then whatever the pool's methods take;
//! the pool's methods must never call back into the service.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::Duration;

use crate::booking;
use crate::health::{self, CheckPlan, Outcome, SimReferences};
use crate::model::{Group, HealthRecord, Ticket, Verdict};
use crate::pool::{PoolRig, RigPool};
use crate::queue::{self, Avail, Queue, Slot};
use crate::session::{self, EndReason, Live, Timing};
use crate::store::Store;

/// Where the service reads the time, ms since the Unix epoch (tests hand it their own).
pub type Clock = Arc<dyn Fn() -> u64 + Send + Sync>;

/// The wall clock.
pub fn system_clock() -> Clock {
    Arc::new(|| {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64)
    })
}

/// The service's settings. A group the store does not know (e.g. `default` before an admin
/// creates it) gets the `default_*` policy.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassConfig {
    /// Session (and booked slot) length of a group the store does not know, s.
    pub default_session_s: u64,
    /// Bookings a user of such a group may hold starting on one UTC day.
    pub default_bookings_per_day: u32,
    /// How far ahead such a group may book, s.
    pub default_book_ahead_s: u64,
    /// Hours of sessions a user of such a group may use in total.
    pub default_total_hours: f64,
    /// Time a bound user has to acquire the operator lock, s.
    pub show_up_s: u64,
    /// The end-of-session notice goes out this long before the end, s.
    pub warn_s: u64,
    /// The tick's period, ms.
    pub tick_ms: u64,
    /// Most places in the queue (a join beyond it is refused `queue_full`).
    pub max_queue: usize,
}

impl Default for ClassConfig {
    fn default() -> Self {
        Self {
            default_session_s: 600,
            default_bookings_per_day: 2,
            default_book_ahead_s: 7 * 86_400,
            default_total_hours: 20.0,
            show_up_s: 60,
            warn_s: 60,
            tick_ms: 250,
            max_queue: 10_000,
        }
    }
}

/// Bookings looked at on a tick start at most this far ahead (the longest slot), ms.
const BOOKING_HORIZON_MS: u64 = 86_400_000;

/// The in-memory state beside the store.
#[derive(Default)]
pub(crate) struct State {
    pub(crate) queue: Queue,
    /// Running sessions by rig id.
    pub(crate) live: BTreeMap<String, Live>,
    pub(crate) plans: HashMap<String, CheckPlan>,
    pub(crate) suspended: HashSet<String>,
    /// Each rig's newest health record (`None`: checked for, none kept).
    pub(crate) latest: HashMap<String, Option<HealthRecord>>,
    /// A check's fit with no reference to judge it against (at_ms, fit), for an admin.
    pub(crate) unjudged: HashMap<String, (u64, serde_json::Value)>,
    /// Bookings whose slot was used (a session of theirs ended other than by the rig dropping).
    pub(crate) used_bookings: HashSet<i64>,
    pub(crate) groups: HashMap<String, Group>,
    /// The rigs as the last tick saw them.
    pub(crate) slots: Vec<Slot>,
}

/// The class service (see the module's doc).
pub struct Service {
    pub(crate) store: Store,
    pub(crate) pool: Arc<dyn RigPool>,
    pub(crate) cfg: ClassConfig,
    clock: Clock,
    state: Mutex<State>,
    sims: Arc<SimReferences>,
}

/// A check to start once the lock is released.
struct CheckJob {
    rig: String,
    kind: String,
    identity: serde_json::Value,
}

impl Service {
    /// Starts the service on the wall clock, with its ticker every `cfg.tick_ms` (call inside a
    /// tokio runtime). The ticker stops when the last `Arc` is dropped.
    pub fn start(store: Store, pool: Arc<dyn RigPool>, cfg: ClassConfig) -> Arc<Service> {
        let svc = Self::new(store, pool, cfg, system_clock());
        let weak = Arc::downgrade(&svc);
        let period = Duration::from_millis(svc.cfg.tick_ms.max(10));
        tokio::spawn(ticker(weak, period));
        svc
    }

    /// The service on `clock`, without a ticker (a test calls [`Service::tick`]). Loads the
    /// queue, suspensions and groups from the store; sessions left open by a previous process
    /// end as `rig_offline` (their bindings died with it).
    pub fn new(store: Store, pool: Arc<dyn RigPool>, cfg: ClassConfig, clock: Clock) -> Arc<Self> {
        let svc = Arc::new(Service {
            store,
            pool,
            cfg,
            clock,
            state: Mutex::new(State::default()),
            sims: Arc::default(),
        });
        svc.load();
        svc
    }

    fn load(&self) {
        let now = self.now_ms();
        let mut st = self.lock();
        let s = &self.store;
        st.queue = Queue::new(logged(s.tickets(), "load the queue").unwrap_or_default());
        st.suspended = logged(s.suspended(), "load suspensions")
            .unwrap_or_default()
            .into_iter()
            .collect();
        for g in logged(s.groups(), "load groups").unwrap_or_default() {
            st.groups.insert(g.name.clone(), g);
        }
        for open in logged(s.open_sessions(), "load open sessions").unwrap_or_default() {
            let r = EndReason::RigOffline.as_str();
            logged(s.end_session(open.id, now, r), "end a stale session");
        }
        let recent = logged(
            s.sessions_between(now.saturating_sub(2 * BOOKING_HORIZON_MS), now),
            "load recent sessions",
        );
        for done in recent.unwrap_or_default() {
            if done.ended.as_deref() != Some(EndReason::RigOffline.as_str()) {
                st.used_bookings.extend(done.booking);
            }
        }
    }

    /// Now, ms.
    pub fn now_ms(&self) -> u64 {
        (self.clock)()
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere leaves plain data that every tick re-derives from the pool.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The policy of group `name` (the store's, else the configured default with its name).
    pub(crate) fn group(&self, st: &State, name: &str) -> Group {
        st.groups.get(name).cloned().unwrap_or_else(|| Group {
            name: name.into(),
            session_s: self.cfg.default_session_s,
            bookings_per_day: self.cfg.default_bookings_per_day,
            book_ahead_s: self.cfg.default_book_ahead_s,
            total_hours: self.cfg.default_total_hours,
        })
    }

    pub(crate) fn timing(&self) -> Timing {
        Timing {
            show_up_ms: self.cfg.show_up_s * 1000,
            warn_ms: self.cfg.warn_s * 1000,
        }
    }

    /// One tick at the clock's now: sessions step (notices, ends), checks start, booked slots
    /// bind or hold their rigs, then the queue gets the free rigs.
    pub fn tick(self: &Arc<Self>) {
        let now = self.now_ms();
        let rigs = self.pool.rigs();
        let jobs = {
            let mut st = self.lock();
            self.step(&mut st, &rigs, now)
        };
        for job in jobs {
            self.spawn_check(job);
        }
    }

    fn step(&self, st: &mut State, rigs: &[PoolRig], now: u64) -> Vec<CheckJob> {
        let by_id: HashMap<&str, &PoolRig> = rigs.iter().map(|r| (r.id.as_str(), r)).collect();
        let bound: Vec<String> = st.live.keys().cloned().collect();
        for rig in bound {
            let Some(live) = st.live.get_mut(&rig) else {
                continue;
            };
            match session::step(live, by_id.get(rig.as_str()).copied(), now, self.timing()) {
                None => {}
                Some(session::Effect::Notify(text)) => {
                    self.pool.notify(&rig, &live.session.user, &text);
                }
                Some(session::Effect::End(reason)) => self.end(st, &rig, reason, now),
            }
        }
        let mut jobs = Vec::new();
        for r in rigs {
            self.ensure_latest(st, &r.id);
            let suspended = st.suspended.contains(&r.id);
            let in_session = st.live.contains_key(&r.id);
            let plan = st.plans.entry(r.id.clone()).or_default();
            plan.observe(r.connected);
            if plan.should_start(suspended, in_session) {
                plan.due = false;
                plan.running = true;
                jobs.push(CheckJob {
                    rig: r.id.clone(),
                    kind: r.kind.clone(),
                    identity: r.identity.clone(),
                });
            }
        }
        st.slots = rigs.iter().map(|r| self.slot(st, r, now)).collect();
        st.slots.sort_by(|a, b| a.id.cmp(&b.id));
        self.bind_bookings(st, now);
        let tickets = st.queue.tickets().to_vec();
        for (ticket, rig) in queue::assign(&tickets, &st.slots) {
            if let Some(t) = tickets.iter().find(|t| t.id == ticket) {
                self.bind_ticket(st, t, &rig, now);
            }
        }
        jobs
    }

    /// Whether and when the rig can be handed out (see [`Avail`]).
    fn slot(&self, st: &State, r: &PoolRig, now: u64) -> Slot {
        let plan = st.plans.get(&r.id).copied().unwrap_or_default();
        let avail = if !r.connected || st.suspended.contains(&r.id) {
            Avail::Out
        } else if let Some(l) = st.live.get(&r.id) {
            Avail::BusyUntil(l.session.end_ms)
        } else if plan.running || plan.due {
            Avail::BusyUntil(now)
        } else {
            match latest_verdict(st, &r.id) {
                Some(Verdict::Healthy | Verdict::Degraded) => Avail::Free,
                _ => Avail::Out,
            }
        };
        Slot {
            id: r.id.clone(),
            kind: r.kind.clone(),
            avail,
        }
    }

    fn set_avail(st: &mut State, rig: &str, avail: Avail) {
        if let Some(s) = st.slots.iter_mut().find(|s| s.id == rig) {
            s.avail = avail;
        }
    }

    /// Booked slots bind their users (before the queue) or hold their rigs back from it.
    fn bind_bookings(&self, st: &mut State, now: u64) {
        let ahead = self
            .store
            .bookings_between(now, now.saturating_add(BOOKING_HORIZON_MS));
        let in_use: HashSet<i64> = st.live.values().filter_map(|l| l.session.booking).collect();
        let pending: Vec<_> = logged(ahead, "read bookings")
            .unwrap_or_default()
            .into_iter()
            .filter(|b| !st.used_bookings.contains(&b.id) && !in_use.contains(&b.id))
            .filter(|b| !st.live.values().any(|l| l.session.user == b.user))
            .collect();
        let plan = booking::plan(&pending, &st.slots, now);
        for (id, rig) in plan.hold {
            let until = pending
                .iter()
                .find(|b| b.id == id)
                .map_or(now, |b| b.end_ms);
            Self::set_avail(st, &rig, Avail::BusyUntil(until));
        }
        for (id, rig) in plan.bind {
            let Some(b) = pending.iter().find(|b| b.id == id) else {
                continue;
            };
            let t = Ticket {
                id: 0,
                user: b.user.clone(),
                group: b.group.clone(),
                kind: b.kind.clone(),
                rig: b.rig.clone(),
                joined_ms: b.start_ms,
            };
            if self.bind(st, &t, &rig, now, b.end_ms, Some(b.id)) {
                if let Some((_, mine)) = st.queue.of_user(&b.user) {
                    let mine = mine.id;
                    logged(self.store.remove_ticket(mine), "remove a ticket");
                    st.queue.remove(mine);
                }
            }
        }
    }

    fn bind_ticket(&self, st: &mut State, t: &Ticket, rig: &str, now: u64) {
        let len_ms = self.group(st, &t.group).session_s.saturating_mul(1000);
        if self.bind(st, t, rig, now, now.saturating_add(len_ms), None) {
            logged(self.store.remove_ticket(t.id), "remove a ticket");
            st.queue.remove(t.id);
        }
    }

    /// Binds `t`'s user to `rig` until `end_ms`; false (logged) if the pool or the store refused.
    fn bind(
        &self,
        st: &mut State,
        t: &Ticket,
        rig: &str,
        now: u64,
        end_ms: u64,
        booking: Option<i64>,
    ) -> bool {
        if let Err(why) = self.pool.bind(rig, &t.user, end_ms) {
            // A rig that refuses a binding is checked before it is offered again (so a rig in a
            // bad state is not retried every tick, and a fault quarantines it).
            eprintln!("sea-class: binding {} to {rig} refused: {why}", t.user);
            st.plans.entry(rig.to_string()).or_default().due = true;
            Self::set_avail(st, rig, Avail::BusyUntil(now));
            return false;
        }
        let started = self
            .store
            .start_session(&t.user, &t.group, rig, now, end_ms, booking);
        let Some(session) = logged(started, "start a session") else {
            self.pool.unbind(rig, "the session could not be stored");
            return false;
        };
        st.live.insert(
            rig.to_string(),
            Live {
                session,
                kind: t.kind.clone(),
                wanted_rig: t.rig.clone(),
                joined_ms: t.joined_ms,
                show_up_by_ms: now.saturating_add(self.timing().show_up_ms),
                acquired: false,
                warned: false,
            },
        );
        Self::set_avail(st, rig, Avail::BusyUntil(end_ms));
        true
    }

    /// Ends the session on `rig`: unbinds, records, makes a check due, and gives a user whose
    /// rig dropped their place back (a booked user's slot binds again by itself).
    pub(crate) fn end(&self, st: &mut State, rig: &str, reason: EndReason, now: u64) {
        let Some(live) = st.live.remove(rig) else {
            return;
        };
        self.pool.unbind(rig, reason.as_str());
        let s = &live.session;
        logged(
            self.store.end_session(s.id, now, reason.as_str()),
            "end a session",
        );
        st.plans.entry(rig.to_string()).or_default().due = true;
        match (reason, s.booking) {
            (EndReason::RigOffline, Some(_)) => {}
            (EndReason::RigOffline, None) => {
                let back = self.store.add_ticket(
                    &s.user,
                    &s.group,
                    &live.kind,
                    live.wanted_rig.as_deref(),
                    live.joined_ms,
                );
                if let Some(t) = logged(back, "give a place back") {
                    if !st.queue.tickets().iter().any(|o| o.id == t.id) {
                        st.queue.insert(t);
                    }
                }
            }
            (_, Some(b)) => {
                st.used_bookings.insert(b);
            }
            (_, None) => {}
        }
    }

    fn ensure_latest(&self, st: &mut State, rig: &str) {
        if !st.latest.contains_key(rig) {
            let last = logged(self.store.health(rig, 1), "read health").unwrap_or_default();
            st.latest.insert(rig.to_string(), last.into_iter().last());
        }
    }

    fn spawn_check(self: &Arc<Self>, job: CheckJob) {
        let svc = Arc::clone(self);
        tokio::spawn(async move {
            let outcome = svc.run_check(&job).await;
            svc.finish_check(&job.rig, outcome);
        });
    }

    async fn run_check(&self, job: &CheckJob) -> Outcome {
        let stored = logged(self.store.reference(&job.rig), "read a reference")
            .flatten()
            .map(|r| r.fit);
        let (identity, kind) = (job.identity.clone(), job.kind.clone());
        let sims = Arc::clone(&self.sims);
        // The design and a sim reference's fit take CPU time: off the async threads.
        let prep = tokio::task::spawn_blocking(move || {
            let (e, json) = health::experiment(&identity)?;
            let key = json.to_string();
            let reference = health::reference(&kind, stored.as_ref(), &e, &key, &sims);
            Ok::<_, String>((e, json, reference))
        })
        .await
        .map_err(|e| e.to_string())
        .and_then(|r| r);
        let (e, json, reference) = match prep {
            Ok(p) => p,
            Err(why) => return health::failed(&format!("the check could not be designed: {why}")),
        };
        let run = self.pool.check_run(&job.rig, json).await;
        tokio::task::spawn_blocking(move || health::judge(&e, run, reference))
            .await
            .unwrap_or_else(|e| health::failed(&format!("the check's fit failed: {e}")))
    }

    fn finish_check(&self, rig: &str, o: Outcome) {
        let now = self.now_ms();
        let mut st = self.lock();
        st.plans.entry(rig.to_string()).or_default().running = false;
        let Some(verdict) = o.verdict else {
            st.unjudged.insert(rig.to_string(), (now, o.fit));
            return;
        };
        let reason: String = o.reason.chars().take(2000).collect();
        let rec = self.store.add_health(rig, now, verdict, &reason, &o.fit);
        if let Some(rec) = logged(rec, "keep a health record") {
            st.latest.insert(rig.to_string(), Some(rec));
            st.unjudged.remove(rig);
        }
        if verdict == Verdict::Unhealthy {
            let what = format!("rig {rig} quarantined by its health check: {reason}");
            logged(self.store.audit("health-check", &what, now), "audit");
            eprintln!("sea-class: {what}");
        }
    }
}

async fn ticker(svc: Weak<Service>, period: Duration) {
    let mut every = tokio::time::interval(period);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        every.tick().await;
        let Some(svc) = svc.upgrade() else { break };
        // On a blocking thread: a tick writes to the store (an fsync each), which must not
        // hold up the server's async workers. A panic in one tick (a pool method's, say) must
        // not stop the ticking: the next tick re-derives everything from the pool and the store.
        let ticked = tokio::task::spawn_blocking(move || svc.tick()).await;
        if ticked.is_err() {
            eprintln!("sea-class: a tick panicked; the next one goes on");
        }
    }
}

/// The rig's newest verdict, if it has one.
pub(crate) fn latest_verdict(st: &State, rig: &str) -> Option<Verdict> {
    st.latest
        .get(rig)
        .and_then(|r| r.as_ref())
        .map(|r| r.verdict)
}

/// The value, or `None` after logging what failed (the tick goes on: the next one retries).
pub(crate) fn logged<T, E: std::fmt::Display>(r: Result<T, E>, what: &str) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(e) => {
            eprintln!("sea-class: {what}: {e}");
            None
        }
    }
}
