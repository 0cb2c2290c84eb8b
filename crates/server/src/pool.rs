//! The pool of rigs: one [`RigSlot`] per rig id (its gateway's `rig.name`), each with its own
//! loop state ([`Rig`] behind its mutex), clients' links, telemetry and event broadcasts,
//! Foxglove hub, recorder thread (into `<runs>/<rig-id>/`), crash journal, flow task and
//! supervisor task. Nothing is shared between two slots but the server's log and audit log, so a
//! fault, a slow gateway or a panic in one slot's task never reaches another: each slot's tasks
//! are restarted if they panic (`keep_running`) and a poisoned mutex is recovered.
//!
//! A slot exists before its rig: the pool starts with one *vacant* slot, which the clients that
//! arrive before any rig watch and which the first rig's hello names; later rigs get fresh slots.
//! A rig stays in the pool (offline) when its gateway leaves, and across restarts (its identity
//! is kept in `<runs>/<rig-id>/rig.identity`). It must never hold a lock across an await or do
//! blocking work on the runtime (a new rig's recorder set-up runs on a blocking thread).

use crate::clients::{Frame, Link, Links};
use crate::clock::unix_ms;
use crate::drive::{Flow, Member, Rig, ToClient};
use crate::{audit_log, recorder, Config};
use sea_protocol::gateway::RigInfo;
use sea_protocol::ui::{Batch, LogEntry, LoopSample, ServerToUi};
use sea_protocol::{ErrorCode, ProtoError, BATCH_LEN};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, RwLock, Weak};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// The file in a rig's directory that keeps its last gateway's `RigInfo` (JSON).
pub const IDENTITY_FILE: &str = "rig.identity";

/// True if `id` may name a rig and its directory: `[A-Za-z0-9_.-]{1,64}`, and not `.` or `..`.
pub fn valid_rig_id(id: &str) -> bool {
    (1..=64).contains(&id.len())
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-'))
        && !id.chars().all(|c| c == '.')
}

/// What every slot shares: the server's configuration, human log and audit log.
#[derive(Clone)]
pub struct Shared {
    /// The server's configuration (`runs_dir` is the pool's root).
    pub cfg: Arc<Config>,
    /// The human log.
    pub log: crate::logging::Log,
    /// The audit log.
    pub audit: audit_log::Sink,
    /// The NATS publisher every rig publishes on (`--nats`), if any.
    pub bus: Option<Arc<sea_bus::Publisher>>,
}

/// One rig's everything.
pub struct RigSlot {
    id: OnceLock<String>,
    /// The rig's configuration: the server's with `runs_dir` = `<runs>/<rig-id>` (set with the id).
    cfg: OnceLock<Arc<Config>>,
    shared: Shared,
    rig: Mutex<Rig>,
    /// How to reach each UI client (locked after the rig, never before).
    links: Mutex<Links>,
    /// Serialised telemetry batches.
    pub telemetry: broadcast::Sender<Frame>,
    /// Serialised events (status, log, run_ended) for every UI client of this rig.
    pub events: broadcast::Sender<Frame>,
    /// The live topics for Foxglove clients.
    pub foxglove: crate::foxglove::Hub,
    /// The recorder's queue (from the id on).
    rec: OnceLock<std::sync::mpsc::Sender<Flow>>,
    /// The last gateway's rig (kept while offline).
    identity: Mutex<Option<RigInfo>>,
    /// A gateway is connected: noted at the end of every [`RigSlot::with_rig`] (every change of
    /// the gateway goes through it), so the bus names the rig without its lock per frame.
    online: AtomicBool,
}

impl RigSlot {
    /// A vacant slot (no id yet) with its flow and supervisor tasks running. Must be called
    /// inside a tokio runtime.
    fn start(shared: &Shared) -> anyhow::Result<Arc<Self>> {
        let cfg = &shared.cfg;
        let mut rig = Rig::with_logger(cfg.clone(), shared.log.clone())?;
        if cfg.database.is_some() {
            // The class service hands the rig out; until it binds a session nobody may operate.
            rig.close_gate();
        }
        let slot = Arc::new(Self {
            id: OnceLock::new(),
            cfg: OnceLock::new(),
            shared: shared.clone(),
            rig: Mutex::new(rig),
            links: Mutex::default(),
            telemetry: broadcast::channel(cfg.telemetry_capacity.max(1)).0,
            events: broadcast::channel(1024).0,
            foxglove: crate::foxglove::Hub::default(),
            rec: OnceLock::new(),
            identity: Mutex::new(None),
            online: AtomicBool::new(false),
        });
        let weak = Arc::downgrade(&slot);
        if let Some(bus) = &shared.bus {
            let weak = weak.clone();
            tokio::spawn(crate::bus_link::forward(
                bus.clone(),
                move || weak.upgrade().and_then(|s| s.bus_rig()),
                slot.telemetry.subscribe(),
                slot.events.subscribe(),
            ));
        }
        keep_running("flow", slot.log(), {
            let weak = weak.clone();
            move || flow_task(weak.clone())
        });
        keep_running("supervisor", slot.log(), move || supervisor(weak.clone()));
        Ok(slot)
    }

    /// Names the slot `id` and starts its recording into `<runs>/<id>/`: the recorder (after
    /// it repaired what a crash left) and a fresh crash journal. Blocking (disk): call it off
    /// the runtime. Does nothing if the slot has an id already.
    fn claim(self: &Arc<Self>, id: &str) {
        if self.id.set(id.to_string()).is_err() {
            return;
        }
        let mut cfg = (*self.shared.cfg).clone();
        cfg.runs_dir = self.shared.cfg.runs_dir.join(id);
        let cfg = Arc::new(cfg);
        let _ = self.cfg.set(cfg.clone());
        let progress = Arc::new(crate::recorder_ring::Progress::default());
        let events = self.events.clone();
        let weak = Arc::downgrade(self);
        let rec = recorder::spawn(
            recorder::Budget {
                dir: cfg.runs_dir.clone(),
                bytes: cfg.runs_budget_bytes,
                reserve: cfg.runs_reserve_bytes,
            },
            progress.clone(),
            move |m: &ServerToUi| {
                if let Ok(t) = serde_json::to_string(m) {
                    let _ = events.send(Frame::from(t));
                }
            },
            self.log(),
            move |cmd: &str, detail: &str| {
                if let Some(s) = weak.upgrade() {
                    s.with_rig(|c| c.log("server", cmd, detail));
                }
            },
        );
        let _ = self.rec.set(rec);
        let ring = std::fs::create_dir_all(&cfg.runs_dir)
            .and_then(|_| {
                crate::recorder_ring::Ring::create(
                    &cfg.runs_dir.join(crate::recorder_ring::FILE),
                    crate::recorder_ring::SLOTS,
                )
            })
            .map_err(|e| {
                self.log().line(format!(
                    "no crash journal in {} ({e}): a kill loses what the recorder had not flushed",
                    cfg.runs_dir.display()
                ));
            })
            .ok();
        self.rig()
            .set_journal(crate::recorder_ring::Journal::new(ring, progress));
    }

    /// The rig's id (`None`: the vacant slot).
    pub fn id(&self) -> Option<&str> {
        self.id.get().map(String::as_str)
    }

    /// The rig's configuration: the server's, with `runs_dir` the rig's own directory.
    pub fn cfg(&self) -> Arc<Config> {
        self.cfg.get().unwrap_or(&self.shared.cfg).clone()
    }

    /// The rig's runs directory (`None` for the vacant slot, which records nothing).
    pub fn runs_dir(&self) -> Option<PathBuf> {
        self.cfg.get().map(|c| c.runs_dir.clone())
    }

    /// The server's human log.
    pub fn log(&self) -> crate::logging::Log {
        self.shared.log.clone()
    }

    /// The human log (for the tests and benchmarks that held the one rig's).
    pub fn logger(&self) -> crate::logging::Log {
        self.log()
    }

    /// Locks the loop state (never held across an await).
    pub fn rig(&self) -> MutexGuard<'_, Rig> {
        self.rig.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The rig's status now.
    pub fn status(&self) -> sea_protocol::ui::Status {
        self.rig().status()
    }

    /// Runs `f` on the loop state, then broadcasts the events it produced (outside the lock).
    pub fn with_rig<R>(&self, f: impl FnOnce(&mut Rig) -> R) -> R {
        let (r, events, status) = {
            let mut c = self.rig();
            let r = f(&mut c);
            self.online.store(c.rig_info().is_some(), Ordering::Relaxed);
            self.deliver(c.take_to_clients());
            let (events, changed) = c.take_events();
            (r, events, changed.then(|| c.status()))
        };
        for e in &events {
            self.publish(e);
        }
        if let Some(s) = status {
            self.publish(&ServerToUi::Status(s));
        }
        r
    }

    /// Delivers messages for single clients (called with the rig locked: lock order).
    fn deliver(&self, msgs: Vec<ToClient>) {
        if msgs.is_empty() {
            return;
        }
        let links = self.links.lock().unwrap_or_else(|p| p.into_inner());
        for m in msgs {
            match m {
                ToClient::Send(id, msg) => links.send(id, &msg),
                ToClient::Kick(id, msg, reason) => links.kick(id, &msg, &reason),
            }
        }
    }

    /// Registers a UI client ([`Rig::add_client`]: its name, within the limits) and how to reach
    /// it; `then` runs on the rig in the same lock (e.g. the status for its welcome).
    pub fn add_client<R>(
        &self,
        member: Member,
        link: Link,
        then: impl FnOnce(&Rig) -> R,
    ) -> Result<(String, R), ProtoError> {
        let id = member.who.id;
        self.with_rig(|c| {
            let name = c.add_client(member)?;
            self.links
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .insert(id, link);
            Ok((name, then(c)))
        })
    }

    /// Removes a UI client ([`Rig::remove_client`]) and its link.
    pub fn remove_client(&self, id: u64) {
        self.with_rig(|c| {
            c.remove_client(id);
            self.links
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .remove(id);
        });
    }

    /// Serialises once and sends to every UI client of this rig.
    pub fn publish(&self, msg: &ServerToUi) {
        if let Ok(t) = serde_json::to_string(msg) {
            let _ = self.events.send(Frame::from(t));
        }
    }

    /// Notes the rig its connected gateway's hello describes (and keeps it on disk for a
    /// restart). Blocking (disk): call it off the runtime.
    pub fn set_identity(&self, info: &RigInfo) {
        *self.identity.lock().unwrap_or_else(|p| p.into_inner()) = Some(info.clone());
        if let (Some(dir), Ok(text)) = (self.runs_dir(), serde_json::to_string(info)) {
            let write = std::fs::create_dir_all(&dir).and_then(|_| {
                let tmp = dir.join(format!("{IDENTITY_FILE}.tmp"));
                std::fs::write(&tmp, text)?;
                std::fs::rename(tmp, dir.join(IDENTITY_FILE))
            });
            if let Err(e) = write {
                self.log().line(format!("{}: {e}", dir.display()));
            }
        }
    }

    /// The rig as `GET /api/rigs` lists it (`None` for the vacant slot).
    pub fn summary(&self) -> Option<sea_class::pool::PoolRig> {
        let id = self.id()?.to_string();
        let (connected, session, holder, running, drive, live) = {
            let c = self.rig();
            let st = c.status();
            (
                st.gateway.connected,
                st.gateway.session.clone(),
                st.control.holder.map(|h| h.name),
                st.run.is_some(),
                st.drive,
                c.rig_info().cloned(),
            )
        };
        let info = live.or_else(|| {
            self.identity
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone()
        });
        let mut identity = serde_json::to_value(&info).unwrap_or_default();
        if let (Some(o), Some(s)) = (identity.as_object_mut(), session) {
            o.insert("session".into(), s.into());
        }
        let drive = serde_json::to_value(drive)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        Some(sea_class::pool::PoolRig {
            id,
            kind: match info.map(|i| i.kind) {
                Some(sea_protocol::gateway::RigKind::Hardware) => "hardware".into(),
                _ => "sim".into(),
            },
            connected,
            identity,
            holder,
            running,
            drive,
        })
    }

    /// The rig's id on the bus: its gateway's rig name, which is the slot's id
    /// ([`Pool::for_gateway`]), `None` while no gateway is connected. Takes no lock: the bus
    /// link asks for every frame.
    pub fn bus_rig(&self) -> Option<String> {
        if self.online.load(Ordering::Relaxed) {
            self.id().map(str::to_string)
        } else {
            None
        }
    }

    fn connected(&self) -> bool {
        self.rig().rig_info().is_some()
    }
}

/// Runs the task `make` builds, and builds and runs it again whenever it panics (logged): a bug
/// in one slot's flow or supervisor never leaves that rig unsupervised, nor touches another.
/// A task that returns (its slot is gone) is not restarted.
fn keep_running<F>(
    what: &'static str,
    log: crate::logging::Log,
    make: impl Fn() -> F + Send + 'static,
) where
    F: std::future::Future<Output = ()> + Send + 'static,
{
    tokio::spawn(async move {
        loop {
            match tokio::spawn(make()).await {
                Err(e) if e.is_panic() => {
                    log.line(format!("a rig's {what} task panicked: restarted"));
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
                _ => return,
            }
        }
    });
}

/// How often the flow task drains the loop's queue.
pub const FLOW_POLL: Duration = Duration::from_millis(5);

/// Every [`FLOW_POLL`]: drains the slot's loop queue, batches samples for its viewers and
/// Foxglove, forwards run samples to its recorder and audit lines to the server's audit log,
/// in loop order.
async fn flow_task(slot: Weak<RigSlot>) {
    let mut buf: Vec<LoopSample> = Vec::with_capacity(BATCH_LEN);
    let mut run: Option<String> = None;
    let flush = |s: &RigSlot, buf: &mut Vec<LoopSample>, run: &Option<String>| {
        if !buf.is_empty() {
            let msg = ServerToUi::Telemetry(Batch::from_samples(run.clone(), buf));
            if let Ok(t) = serde_json::to_string(&msg) {
                let _ = s.telemetry.send(Frame::from(t));
            }
            s.foxglove
                .publish_samples(buf, unix_ms().saturating_mul(1_000_000));
            buf.clear();
        }
    };
    let mut tick = tokio::time::interval(FLOW_POLL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut items: Vec<Flow> = Vec::with_capacity(1024);
    loop {
        tick.tick().await;
        let Some(s) = slot.upgrade() else { return };
        s.rig().take_flow(&mut items);
        let rec = |f: Flow| {
            if let Some(r) = s.rec.get() {
                let _ = r.send(f);
            }
        };
        for f in items.drain(..) {
            match f {
                Flow::Sample(r) => {
                    buf.push(r);
                    if run.is_some() {
                        rec(Flow::Sample(r));
                    }
                    if buf.len() >= BATCH_LEN {
                        flush(&s, &mut buf, &run);
                    }
                }
                Flow::RunStart(meta) => {
                    flush(&s, &mut buf, &run);
                    run = Some(meta.id.clone());
                    rec(Flow::RunStart(meta));
                }
                end @ Flow::RunEnd { .. } => {
                    flush(&s, &mut buf, &run);
                    run = None;
                    rec(end);
                }
                Flow::Audit(line) => {
                    s.foxglove
                        .publish_log(&line, unix_ms().saturating_mul(1_000_000));
                    s.shared.audit.rig_line(s.id(), &line);
                    rec(Flow::Audit(line));
                }
                Flow::Drive { state, fault } => {
                    let msg = serde_json::json!({"state": state, "fault": fault});
                    s.foxglove
                        .publish_drive(&msg, unix_ms().saturating_mul(1_000_000));
                    if let (Some(bus), Some(rig)) = (&s.shared.bus, s.bus_rig()) {
                        crate::bus_link::publish_drive(bus, &rig, &msg);
                    }
                    rec(Flow::Drive { state, fault });
                }
            }
        }
    }
}

/// Every 50 ms: the slot's stale measurements, idle operators and deadman; every 500 ms: its
/// status broadcast.
async fn supervisor(slot: Weak<RigSlot>) {
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut n = 0u64;
    loop {
        tick.tick().await;
        let Some(s) = slot.upgrade() else { return };
        s.with_rig(|c| c.supervise(Instant::now()));
        n += 1;
        if n.is_multiple_of(10) {
            let st = {
                let mut c = s.rig();
                c.roll_rtt();
                c.status()
            };
            s.publish(&ServerToUi::Status(st));
        }
    }
}

/// The rigs of one server.
pub struct Pool {
    shared: Shared,
    named: RwLock<BTreeMap<String, Arc<RigSlot>>>,
    /// The slot the first rig takes (watched by the clients that arrive before any rig).
    vacant: Mutex<Arc<RigSlot>>,
    /// One gateway hello at a time creates or names a slot.
    creating: tokio::sync::Mutex<()>,
}

impl Pool {
    /// A pool with the rigs recorded under `shared.cfg.runs_dir` (offline) and a vacant slot.
    /// Must be called inside a tokio runtime (blocking: reads and repairs the rigs' directories).
    pub fn start(shared: Shared) -> anyhow::Result<Self> {
        let vacant = RigSlot::start(&shared)?;
        let pool = Self {
            named: RwLock::default(),
            vacant: Mutex::new(vacant),
            creating: tokio::sync::Mutex::new(()),
            shared,
        };
        for (id, info) in recorded_rigs(&pool.shared.cfg.runs_dir) {
            let slot = RigSlot::start(&pool.shared)?;
            slot.claim(&id);
            *slot.identity.lock().unwrap_or_else(|p| p.into_inner()) = Some(info);
            pool.write().insert(id, slot);
        }
        Ok(pool)
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, BTreeMap<String, Arc<RigSlot>>> {
        self.named.read().unwrap_or_else(|p| p.into_inner())
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, BTreeMap<String, Arc<RigSlot>>> {
        self.named.write().unwrap_or_else(|p| p.into_inner())
    }

    /// The rig `id`.
    pub fn get(&self, id: &str) -> Option<Arc<RigSlot>> {
        self.read().get(id).cloned()
    }

    /// Every rig, in id order.
    pub fn rigs(&self) -> Vec<Arc<RigSlot>> {
        self.read().values().cloned().collect()
    }

    /// Every slot: the rigs and the vacant one (for what reaches every client).
    pub fn slots(&self) -> Vec<Arc<RigSlot>> {
        let mut all = self.rigs();
        all.push(
            self.vacant
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
        );
        all
    }

    /// The rig a request names with `?rig=ID`; without one, the only rig, else the first
    /// connected one in id order, else (no rig yet) the vacant slot the first rig will take.
    /// Several rigs and none connected, or an unknown id: `not_found`.
    pub fn resolve(&self, rig: Option<&str>) -> Result<Arc<RigSlot>, ProtoError> {
        if let Some(id) = rig {
            return self
                .get(id)
                .ok_or_else(|| ProtoError::new(ErrorCode::NotFound, format!("no rig {id:?}")));
        }
        let named = self.read();
        if named.len() == 1 {
            return Ok(named.values().next().cloned().expect("one rig"));
        }
        if let Some(s) = named.values().find(|s| s.connected()) {
            return Ok(s.clone());
        }
        if named.is_empty() {
            drop(named);
            return Ok(self
                .vacant
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone());
        }
        Err(ProtoError::new(
            ErrorCode::NotFound,
            format!(
                "{} rigs, none connected: name one with ?rig=ID (GET /api/rigs)",
                named.len()
            ),
        ))
    }

    /// The slot of the rig a gateway's hello names (`info.name`, checked by
    /// [`valid_rig_id`]): the existing one, else the vacant slot if the pool has no rig yet,
    /// else a new one. Whether it may connect (`busy`) is the rig's to say.
    pub async fn for_gateway(&self, info: &RigInfo) -> Result<Arc<RigSlot>, ProtoError> {
        let id = info.name.as_str();
        if !valid_rig_id(id) {
            return Err(ProtoError::new(
                ErrorCode::BadRequest,
                format!("rig.name {id:?}: a rig id is 1..64 of A-Z a-z 0-9 _ . - (not . or ..)"),
            ));
        }
        let _one = self.creating.lock().await;
        let slot = match self.get(id) {
            Some(s) => s,
            None => {
                let internal =
                    |e: anyhow::Error| ProtoError::new(ErrorCode::Internal, e.to_string());
                let fresh = RigSlot::start(&self.shared).map_err(internal)?;
                let mut vacant = self.vacant.lock().unwrap_or_else(|p| p.into_inner());
                if self.read().is_empty() {
                    std::mem::replace(&mut *vacant, fresh)
                } else {
                    fresh
                }
            }
        };
        let (s, id) = (slot.clone(), id.to_string());
        tokio::task::spawn_blocking(move || s.claim(&id))
            .await
            .map_err(|e| ProtoError::new(ErrorCode::Internal, e.to_string()))?;
        if let Some(id) = slot.id() {
            self.write()
                .entry(id.to_string())
                .or_insert_with(|| slot.clone());
        }
        Ok(slot)
    }

    /// `GET /api/rigs`'s list, in id order.
    pub fn summaries(&self) -> Vec<sea_class::pool::PoolRig> {
        self.rigs().iter().filter_map(|s| s.summary()).collect()
    }

    /// A line of the server's own (not one rig's) for the audit log, the human log and every
    /// client of every rig.
    pub fn server_log(&self, cmd: &str, detail: &str) {
        let e = LogEntry {
            t_unix_ms: unix_ms(),
            who: "server".into(),
            cmd: cmd.into(),
            detail: detail.into(),
        };
        self.shared.log.line(format!("server {cmd} {detail}"));
        if let Ok(line) = serde_json::to_string(&e) {
            self.shared.audit.line(line);
        }
        let msg = ServerToUi::Log(e);
        for s in self.slots() {
            s.publish(&msg);
        }
    }
}

/// The rigs recorded under `root`: each directory with a valid rig id and an identity file.
fn recorded_rigs(root: &Path) -> Vec<(String, RigInfo)> {
    let mut out: Vec<(String, RigInfo)> = std::fs::read_dir(root)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
        .filter_map(|e| {
            let id = e.file_name().into_string().ok()?;
            if !valid_rig_id(&id) {
                return None;
            }
            let text = std::fs::read_to_string(e.path().join(IDENTITY_FILE)).ok()?;
            let info: RigInfo = serde_json::from_str(&text).ok()?;
            (info.name == id).then_some((id, info))
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[cfg(test)]
mod tests {
    /// A task that panics is built and run again; one that returns is not.
    #[tokio::test]
    async fn a_panicking_task_is_restarted_and_a_finished_one_is_not() {
        use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
        let runs = std::sync::Arc::new(AtomicUsize::new(0));
        let n = runs.clone();
        super::keep_running("test", crate::logging::Log::off(), move || {
            let n = n.clone();
            async move {
                if n.fetch_add(1, SeqCst) < 2 {
                    panic!("a bug in a rig's task");
                }
            }
        });
        for _ in 0..500 {
            if runs.load(SeqCst) >= 3 {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        assert_eq!(runs.load(SeqCst), 3, "two panics, two restarts, then done");
    }

    #[test]
    fn rig_ids_are_safe_path_names() {
        for (id, ok) in [
            ("sim-1", true),
            ("bench_2.a", true),
            (&"x".repeat(64), true),
            (&"x".repeat(65), false),
            ("", false),
            (".", false),
            ("..", false),
            ("a/b", false),
            ("a b", false),
            ("é", false),
            ("..a", true),
        ] {
            assert_eq!(super::valid_rig_id(id), ok, "{id:?}");
        }
    }
}
