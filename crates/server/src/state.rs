//! Shared state and the server's background work: the rig ([`Rig`]) behind its mutex and the
//! clients' links beside it (lock order: rig, then links), the telemetry/flow task that drains
//! the loop's queue to the viewers, Foxglove and the recorder, and the supervisor (stale
//! measurements, idle operators, the deadman, signed-token expiry and revocation, periodic
//! status). It must never hold a lock across an await or do blocking work on the runtime.

use crate::clients::{Frame, Link, Links};
use crate::clock::unix_ms;
use crate::drive::{Flow, Member, Rig, ToClient};
use crate::{guard, listen, recorder, tokens, Config};
use sea_protocol::ui::{Batch, LoopSample, ServerToUi};
use sea_protocol::BATCH_LEN;
use std::net::IpAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// Shared server state.
pub struct AppState {
    /// Configuration.
    pub cfg: Arc<Config>,
    rig: Mutex<Rig>,
    /// How to reach each UI client (locked after the rig, never before).
    links: Mutex<Links>,
    /// Serialised telemetry batches.
    pub telemetry: broadcast::Sender<Frame>,
    /// Serialised events (status, log, run_ended) for every UI client.
    pub events: broadcast::Sender<Frame>,
    /// TCP connection counters of the accept loop.
    pub conns: Arc<listen::ConnStats>,
    /// ... and of the gateway's own listener (`Config::gateway_addr`).
    pub gateway_conns: Arc<listen::ConnStats>,
    /// Failed authentications of the UI and REST tokens.
    pub auth: Mutex<guard::AuthThrottle>,
    /// Failed authentications of the gateway token (its own throttle: a wrong UI hello never
    /// holds the gateway back).
    pub gateway_auth: Mutex<guard::AuthThrottle>,
    /// Host/Origin refusals since the last summary.
    refusals: Mutex<crate::refusals::Refusals>,
    /// Revoked signed tokens.
    pub revoked: Mutex<tokens::Revoked>,
    /// TLS for every listener (`Config::tls`).
    pub tls: Option<tokio_rustls::TlsAcceptor>,
    /// The live topics for Foxglove clients (`/ws/foxglove`).
    pub foxglove: crate::foxglove::Hub,
    /// The NATS publisher (`Config::bus`), if any.
    pub bus: Option<Arc<sea_bus::Publisher>>,
    next_client: AtomicU64,
}

impl AppState {
    /// Builds the state and starts its background work (recorder thread, telemetry task,
    /// supervisor task). Must be called inside a tokio runtime.
    pub fn start(cfg: Config) -> anyhow::Result<Arc<Self>> {
        let cfg = Arc::new(cfg);
        let tls = cfg.tls.as_ref().map(crate::tls::acceptor).transpose()?;
        let (telemetry, _) = broadcast::channel(cfg.telemetry_capacity.max(1));
        let (events, _) = broadcast::channel(1024);
        let rig = Rig::new(cfg.clone())?;
        let log = rig.logger().clone();
        let bus = cfg
            .bus
            .clone()
            .map(sea_bus::Publisher::spawn)
            .transpose()?
            .map(Arc::new);
        let state = Arc::new(Self {
            cfg: cfg.clone(),
            rig: Mutex::new(rig),
            links: Mutex::default(),
            telemetry,
            events,
            conns: Arc::default(),
            gateway_conns: Arc::default(),
            auth: Mutex::default(),
            gateway_auth: Mutex::default(),
            refusals: Mutex::default(),
            revoked: Mutex::default(),
            tls,
            foxglove: crate::foxglove::Hub::default(),
            bus,
            next_client: AtomicU64::new(1),
        });
        if let Some(bus) = &state.bus {
            let weak = Arc::downgrade(&state);
            tokio::spawn(crate::bus_link::forward(
                bus.clone(),
                move || weak.upgrade().and_then(|s| s.bus_rig()),
                state.telemetry.subscribe(),
                state.events.subscribe(),
            ));
        }
        let weak = Arc::downgrade(&state);
        let progress = Arc::new(crate::recorder_ring::Progress::default());
        let rec = recorder::spawn(
            recorder::Budget {
                dir: cfg.runs_dir.clone(),
                bytes: cfg.runs_budget_bytes,
                reserve: cfg.runs_reserve_bytes,
                audit_bytes: cfg.audit_budget_bytes,
            },
            progress.clone(),
            {
                let events = state.events.clone();
                move |m: &ServerToUi| {
                    if let Ok(t) = serde_json::to_string(m) {
                        let _ = events.send(Frame::from(t));
                    }
                }
            },
            log,
            move |cmd: &str, detail: &str| {
                if let Some(s) = weak.upgrade() {
                    s.with_rig(|c| c.log("server", cmd, detail));
                }
            },
        );
        // After the recorder's repair read what a crash left in the journal: a fresh one.
        let ring = std::fs::create_dir_all(&cfg.runs_dir)
            .and_then(|_| {
                crate::recorder_ring::Ring::create(
                    &cfg.runs_dir.join(crate::recorder_ring::FILE),
                    crate::recorder_ring::SLOTS,
                )
            })
            .map_err(|e| {
                let c = state.rig();
                c.logger().line(format!(
                    "no crash journal in {} ({e}): a kill loses what the recorder had not flushed",
                    cfg.runs_dir.display()
                ));
            })
            .ok();
        state
            .rig()
            .set_journal(crate::recorder_ring::Journal::new(ring, progress));
        tokio::spawn(flow_task(
            Arc::downgrade(&state),
            state.telemetry.clone(),
            state.foxglove.clone(),
            rec,
            state.bus.clone(),
        ));
        tokio::spawn(supervisor(Arc::downgrade(&state)));
        Ok(state)
    }

    /// Locks the loop state (never held across an await).
    pub fn rig(&self) -> MutexGuard<'_, Rig> {
        self.rig.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `f` on the loop state, then broadcasts the events it produced (outside the lock).
    pub fn with_rig<R>(&self, f: impl FnOnce(&mut Rig) -> R) -> R {
        let (r, events, status) = {
            let mut c = self.rig();
            let r = f(&mut c);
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
    ) -> Result<(String, R), sea_protocol::ProtoError> {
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

    /// Serialises once and sends to every UI client.
    pub fn publish(&self, msg: &ServerToUi) {
        if let Ok(t) = serde_json::to_string(msg) {
            let _ = self.events.send(Frame::from(t));
        }
    }

    /// The Host/Origin refusals not yet summed up.
    pub fn refusals(&self) -> MutexGuard<'_, crate::refusals::Refusals> {
        self.refusals.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Checks `token_ok` for a peer under the failed-authentication throttle of its credential
    /// (`what == "gateway"`: the gateway token's; else the UI and REST tokens'): a peer that
    /// failed too often lately, or (when it `presented` a token) any peer when all together did,
    /// is refused (`rate_limited`) whatever it presents; a failure is counted and logged
    /// (`auth_failed`, with the peer and what it tried to open).
    pub fn authenticate<R>(
        &self,
        peer: Option<IpAddr>,
        what: &str,
        presented: bool,
        check: impl FnOnce() -> Result<R, sea_protocol::ProtoError>,
    ) -> Result<R, sea_protocol::ProtoError> {
        let now = Instant::now();
        let throttle = if what == "gateway" {
            &self.gateway_auth
        } else {
            &self.auth
        };
        let lock = || throttle.lock().unwrap_or_else(|p| p.into_inner());
        lock().check(peer, now, presented)?;
        let r = check();
        if r.is_err() {
            lock().failed(peer, now, presented);
            let from = peer.map_or("?".to_string(), |p| p.to_string());
            self.with_rig(|c| c.log("server", "auth_failed", &format!("{what} from {from}")));
        }
        r
    }

    /// The revocation list's path.
    pub fn revoked_path(&self) -> std::path::PathBuf {
        self.cfg
            .revoked_file
            .clone()
            .unwrap_or_else(|| self.cfg.runs_dir.join("revoked.txt"))
    }

    /// Verifies a signed token (`None` if `token` is not one or no secret is configured).
    pub fn signed(&self, token: &str) -> Option<Result<tokens::Claims, tokens::TokenError>> {
        let secret = self.cfg.token_secret.as_deref()?;
        if !token.starts_with(tokens::PREFIX) {
            return None;
        }
        let revoked = self.revoked.lock().unwrap_or_else(|p| p.into_inner());
        Some(tokens::verify(secret, token, unix_ms() / 1000, |j| {
            revoked.contains(j)
        }))
    }

    /// The rig's id on the bus: its gateway's rig name (`None` while no gateway is connected).
    pub fn bus_rig(&self) -> Option<String> {
        self.rig().status().gateway.rig.map(|r| r.name)
    }

    /// A fresh client id.
    pub fn next_client_id(&self) -> u64 {
        self.next_client.fetch_add(1, Ordering::Relaxed)
    }
}

/// Every [`FLOW_POLL`]: drains the loop's queue, batches samples for the viewers and forwards run
/// samples to the recorder, in loop order.
async fn flow_task(
    state: std::sync::Weak<AppState>,
    telemetry: broadcast::Sender<Frame>,
    fox: crate::foxglove::Hub,
    rec: std::sync::mpsc::Sender<Flow>,
    bus: Option<Arc<sea_bus::Publisher>>,
) {
    let mut buf: Vec<LoopSample> = Vec::with_capacity(BATCH_LEN);
    let mut run: Option<String> = None;
    let flush = |buf: &mut Vec<LoopSample>, run: &Option<String>| {
        if !buf.is_empty() {
            let msg = ServerToUi::Telemetry(Batch::from_samples(run.clone(), buf));
            if let Ok(t) = serde_json::to_string(&msg) {
                let _ = telemetry.send(Frame::from(t));
            }
            fox.publish_samples(buf, unix_ms().saturating_mul(1_000_000));
            buf.clear();
        }
    };
    let mut tick = tokio::time::interval(FLOW_POLL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut items: Vec<Flow> = Vec::with_capacity(1024);
    loop {
        tick.tick().await;
        match state.upgrade() {
            Some(s) => s.rig().take_flow(&mut items),
            None => return,
        }
        for f in items.drain(..) {
            match f {
                Flow::Sample(r) => {
                    buf.push(r);
                    if run.is_some() {
                        let _ = rec.send(Flow::Sample(r));
                    }
                    if buf.len() >= BATCH_LEN {
                        flush(&mut buf, &run);
                    }
                }
                Flow::RunStart(meta) => {
                    flush(&mut buf, &run);
                    run = Some(meta.id.clone());
                    let _ = rec.send(Flow::RunStart(meta));
                }
                end @ Flow::RunEnd { .. } => {
                    flush(&mut buf, &run);
                    run = None;
                    let _ = rec.send(end);
                }
                Flow::Audit(line) => {
                    fox.publish_log(&line, unix_ms().saturating_mul(1_000_000));
                    let _ = rec.send(Flow::Audit(line));
                }
                Flow::Drive {
                    state: drive,
                    fault,
                } => {
                    let msg = serde_json::json!({"state": drive, "fault": fault});
                    fox.publish_drive(&msg, unix_ms().saturating_mul(1_000_000));
                    let rig = bus.as_ref().and(state.upgrade()).and_then(|s| s.bus_rig());
                    if let (Some(bus), Some(rig)) = (&bus, rig) {
                        crate::bus_link::publish_drive(bus, &rig, &msg);
                    }
                    let _ = rec.send(Flow::Drive {
                        state: drive,
                        fault,
                    });
                }
            }
        }
    }
}

/// How often the telemetry task drains the loop's queue.
pub const FLOW_POLL: Duration = Duration::from_millis(5);

/// Every 50 ms: stale measurements and idle operators; every 500 ms: a status broadcast.
async fn supervisor(state: std::sync::Weak<AppState>) {
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut n = 0u64;
    let mut bus_up: Option<bool> = None;
    loop {
        tick.tick().await;
        let Some(s) = state.upgrade() else { return };
        s.with_rig(|c| c.supervise(Instant::now()));
        n += 1;
        if let Some(bus) = s.bus.as_ref().filter(|_| n.is_multiple_of(20)) {
            // Once a second: the bus's state changes go to the log (the loop never waits for it).
            let b = bus.status();
            if Some(b.connected) != bus_up {
                bus_up = Some(b.connected);
                let detail = if b.connected {
                    format!("connected to {} (lab {})", b.url, b.lab)
                } else {
                    format!(
                        "not connected to {} ({}); {} messages dropped so far",
                        b.url,
                        b.last_error.as_deref().unwrap_or("no answer"),
                        b.dropped
                    )
                };
                s.with_rig(|c| c.log("server", "bus", &detail));
            }
        }
        if n.is_multiple_of(20) {
            let summary = s.refusals().summary(Instant::now());
            if let Some(line) = summary {
                s.with_rig(|c| c.log("server", "refused_requests", &line));
            }
        }
        if n.is_multiple_of(20) && s.cfg.token_secret.is_some() {
            // Once a second: a changed revocation list, and expired tokens, drop connections.
            let path = s.revoked_path();
            let r = tokio::task::spawn_blocking({
                let s = s.clone();
                move || {
                    let mut r = s.revoked.lock().unwrap_or_else(|p| p.into_inner());
                    r.reload(&path);
                }
            });
            let _ = r.await;
            let now_s = unix_ms() / 1000;
            let revoked = s
                .revoked
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .snapshot();
            s.with_rig(|c| c.drop_tokens(now_s, |j| revoked.contains(j)));
        }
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
