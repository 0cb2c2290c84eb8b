//! The loop and the drive state machine (like CiA 402): disabled -> ready -> enabled, and fault
//! from anywhere, left only by an explicit reset. Pure logic behind one mutex: the gateway handler
//! calls [`Core::on_meas`] once per sample, UI handlers call [`Core::command`], the supervisor
//! calls [`Core::supervise`]. Nothing here blocks or does IO; samples leave through a queue
//! ([`Flow`], drained every few ms by the telemetry task, which feeds the recorder).

use crate::config::Config;
use crate::operator_lock::{Acquire, ControlLock};
use crate::recorder::RunMeta;
use crate::state::Frame;
use sea_core::plant::counts_to_rad;
use sea_core::reference::Reference;
use sea_core::telemetry::Row;
use sea_core::{Controller, Measurement, Mode};
use sea_protocol::gateway::{Cmd, GatewayHello, Meas, RigFault, RigInfo, RunInfo, RunMode};
use sea_protocol::ui::{
    ClientRef, DriveState, Fault, GatewayStatus, LogEntry, LoopSample, Role, RunStatus, ServerToUi,
    Status, UiToServer,
};
use sea_protocol::{ErrorCode, ProtoError};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::mpsc;

mod commands;
pub mod on_device;
#[cfg(test)]
mod tests;

/// One loop sample as recorded (its row holds the gateway's clock and raw counts too).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    /// The sample.
    pub sample: LoopSample,
}

/// What leaves the loop, in loop order.
// Samples are nearly every message and travel by value: boxing them would allocate per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Flow {
    /// A sample.
    Record(Record),
    /// A run starts with the next record.
    RunStart(Box<RunMeta>),
    /// The run ended after the previous record.
    RunEnd {
        /// Run id.
        id: String,
        /// Why.
        reason: String,
        /// Samples in the run.
        samples: u64,
    },
    /// An audit-log line.
    Audit(String),
    /// The drive state changed (noted with the next sample, at a run's end and at every drain).
    Drive {
        /// The new state.
        state: DriveState,
        /// The fault code, in `Fault`.
        fault: Option<String>,
    },
}

/// A run validated and built, waiting for its first sample.
#[derive(Debug, Clone)]
pub struct PendingRun {
    /// Meta (seq0 filled in at start).
    pub meta: RunMeta,
    /// The run's controller.
    pub controller: Controller,
    /// The run's reference.
    pub reference: Reference,
    /// External torques (sent to a sim rig).
    pub disturbances: Vec<sea_core::experiment::Disturbance>,
    /// Length in samples.
    pub duration_samples: u64,
    /// Goes on without an operator in control (no deadman).
    pub unattended: bool,
    /// The mode the operator asked for (`None`: the gateway's default); `Core::start_run`
    /// resolves it into `meta.run_mode`.
    pub requested_mode: Option<RunMode>,
}

#[derive(Debug, Clone)]
struct ActiveRun {
    id: String,
    experiment: String,
    seq0: u64,
    duration_samples: u64,
    samples: u64,
    mode: Mode,
    unattended: bool,
    run_mode: RunMode,
}

/// Who a gateway connection is, as the server saw it (shown to operators before `arm`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GatewayIdentity {
    /// Remote address, `ip:port`.
    pub peer: Option<String>,
    /// It presented the gateway token.
    pub authenticated: bool,
}

#[derive(Debug, Clone)]
struct GatewaySession {
    session: String,
    identity: GatewayIdentity,
    connected_unix_ms: u64,
    rig: RigInfo,
    rtt: RttWindow,
    last_seq: Option<u64>,
    samples: u64,
    server_missed: u64,
    gateway_missed: u64,
    late_ticks: u64,
    seq_gaps: u64,
    link: Option<sea_protocol::gateway::LinkCounters>,
    last_meas: Instant,
    q: Option<(f64, f64)>,
}

/// A connected UI client.
#[derive(Debug, Clone)]
pub struct Client {
    /// Id and name.
    pub who: ClientRef,
    /// Role.
    pub role: Role,
    /// Direct messages (serialised JSON).
    pub tx: mpsc::Sender<Frame>,
    /// The signed token it authenticated with: `(jti, exp)` (see [`crate::tokens`]).
    pub token: Option<(String, u64)>,
    /// Asks its connection to close (its token was revoked or expired), with the reason.
    pub kick: Arc<Kick>,
}

pub use crate::kick::Kick;

/// Reply to one measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasReply {
    /// Send this `run` message first, if any.
    pub run: Option<RunInfo>,
    /// The command.
    pub cmd: Cmd,
}

/// The loop's state.
pub struct Core {
    cfg: Arc<Config>,
    logger: crate::logging::Log,
    drive: DriveState,
    fault: Option<Fault>,
    gw: Option<GatewaySession>,
    sessions: u64,
    hold_proto: Controller,
    ctl: Option<Controller>,
    reference: Reference,
    last_r: f64,
    run: Option<ActiveRun>,
    pending: Option<Box<PendingRun>>,
    gw_run_msg: Option<RunInfo>,
    over_torque: u32,
    lock: ControlLock,
    clients: HashMap<u64, Client>,
    flow: Vec<Flow>,
    outbox: Vec<ServerToUi>,
    changed: bool,
    viewer_refusals: u64,
    deadman_since: Option<Instant>,
    /// `(count, when)` of the last periodic viewer-refusal line in the audit log.
    refusals_logged: (u64, Option<Instant>),
    /// Controller-on-device runs ([`on_device`]).
    device: on_device::DeviceMode,
    /// The running run's crash journal ([`crate::recorder_ring`]).
    journal: crate::recorder_ring::Journal,
    /// The drive state last put in the flow ([`Flow::Drive`]).
    flow_drive: Option<DriveState>,
}

/// How often refused viewer commands are summed up in the audit log (at most).
pub const REFUSAL_SUMMARY: std::time::Duration = std::time::Duration::from_secs(10);

/// The gateway's reported round trips over one status period: 1 us buckets up to 5 ms.
#[derive(Debug, Clone)]
struct RttWindow {
    buckets: Vec<u32>,
    max: u64,
    last: Option<[u64; 3]>,
}

impl Default for RttWindow {
    fn default() -> Self {
        Self {
            buckets: vec![0; 5001],
            max: 0,
            last: None,
        }
    }
}

impl RttWindow {
    fn record(&mut self, us: u64) {
        self.buckets[(us as usize).min(5000)] += 1;
        self.max = self.max.max(us);
    }

    /// Ends the period: `last` becomes its `[p50, p99, max]`.
    fn roll(&mut self) {
        let n: u64 = self.buckets.iter().map(|&c| c as u64).sum();
        if n == 0 {
            return;
        }
        let q = |f: f64| {
            let rank = ((f * n as f64).ceil() as u64).max(1);
            let mut seen = 0;
            for (us, &c) in self.buckets.iter().enumerate() {
                seen += c as u64;
                if seen >= rank {
                    return us as u64;
                }
            }
            5000
        };
        self.last = Some([q(0.5), q(0.99), self.max]);
        self.buckets.iter_mut().for_each(|c| *c = 0);
        self.max = 0;
    }
}

/// Largest gap in the gateway's sequence numbers tolerated while enabled (samples).
pub const MAX_SEQ_GAP: u64 = 4;

/// Consecutive samples with |u_unsat| over 10x the limit before a torque-limit fault.
pub const OVER_TORQUE_SAMPLES: u32 = 20;

/// The `run` message to send with this sample: the later of what was pending when the sample
/// came in and what the sample caused (a run that started and ended on the same sample: ended).
/// `run_started.start`: the first sample's measured positions and the state `c` (the run's
/// controller, before its first step) starts from, for the page's twin.
fn run_start(seq: u64, m: &Measurement, c: &Controller) -> sea_protocol::ui::RunStart {
    let mut state = vec![0.0; c.state_len()];
    c.state(&mut state);
    let [dq1, dq2] = c.filtered_velocities();
    sea_protocol::ui::RunStart {
        seq,
        q1_rad: m.q1,
        q2_rad: m.q2,
        dq1_rad_s: dq1,
        dq2_rad_s: dq2,
        held_torque_nm: c.last_torque(),
        controller: state,
    }
}

fn latest(before: Option<RunInfo>, after: Option<RunInfo>) -> Option<RunInfo> {
    after.or(before)
}

fn err(code: ErrorCode, msg: impl Into<String>) -> ProtoError {
    ProtoError::new(code, msg)
}

/// What the limit checks look at in one enabled sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitInput {
    /// The controller flagged a fault (non-finite internals).
    pub controller_fault: bool,
    /// Unsaturated torque, N m.
    pub u_unsat: f64,
    /// Every telemetry value of the sample is finite.
    pub values_finite: bool,
    /// Link angle, rad.
    pub q2: f64,
    /// Velocity estimates (motor, link), rad/s.
    pub velocities: (f64, f64),
    /// Consecutive samples so far with |u_unsat| over 10x the limit (this one included).
    pub over_torque: u32,
}

/// The software limits of one enabled sample, in order: non-finite values, link angle,
/// velocity, sustained over-torque. `Some((fault code, message))` for the first violated. Pure:
/// no state, no clock.
pub fn check_limits(
    i: &LimitInput,
    limits: &sea_protocol::ui::Limits,
) -> Option<(&'static str, String)> {
    let vlim = limits.velocity_rad_s;
    if i.controller_fault || !i.u_unsat.is_finite() || !i.values_finite {
        Some((
            "not_finite",
            "a non-finite value appeared in the controller".to_string(),
        ))
    } else if i.q2.abs() > limits.link_rad {
        Some((
            "link_limit",
            format!(
                "|q2| = {:.4} rad over the limit {}",
                i.q2.abs(),
                limits.link_rad
            ),
        ))
    } else if i.velocities.0.abs() > vlim || i.velocities.1.abs() > vlim {
        Some((
            "velocity_limit",
            format!(
                "velocity {:.1}/{:.1} rad/s over the limit {vlim}",
                i.velocities.0, i.velocities.1
            ),
        ))
    } else if i.over_torque >= OVER_TORQUE_SAMPLES {
        Some((
            "torque_limit",
            format!(
                "unsaturated torque {:.3} N m over 10x the limit for {OVER_TORQUE_SAMPLES} samples",
                i.u_unsat
            ),
        ))
    } else {
        None
    }
}

impl Core {
    /// A core in `disabled`, no gateway.
    pub fn new(cfg: Arc<Config>) -> anyhow::Result<Self> {
        let hold_proto = Controller::new(&cfg.hold, &cfg.nominal)?;
        let target = cfg.log_stderr.then(|| {
            cfg.log_target
                .clone()
                .unwrap_or_else(crate::logging::LogTarget::stderr)
        });
        Ok(Self {
            logger: crate::logging::Log::start(target),
            cfg,
            drive: DriveState::Disabled,
            fault: None,
            gw: None,
            sessions: 0,
            hold_proto,
            ctl: None,
            reference: Reference::Constant { value: 0.0 },
            last_r: 0.0,
            run: None,
            pending: None,
            gw_run_msg: None,
            over_torque: 0,
            lock: ControlLock::default(),
            clients: HashMap::new(),
            flow: Vec::with_capacity(1024),
            outbox: Vec::new(),
            changed: false,
            viewer_refusals: 0,
            deadman_since: None,
            refusals_logged: (0, None),
            device: on_device::DeviceMode::default(),
            journal: Default::default(),
            flow_drive: None,
        })
    }

    /// Journals every run sample into `journal` from now on (set once at start, after the
    /// recorder repaired what a crash left).
    pub fn set_journal(&mut self, journal: crate::recorder_ring::Journal) {
        self.journal = journal;
    }

    /// The human log (non-blocking), for the rest of the server.
    pub fn logger(&self) -> &crate::logging::Log {
        &self.logger
    }

    /// Drive state.
    pub fn drive(&self) -> DriveState {
        self.drive
    }

    /// The connected rig.
    pub fn rig(&self) -> Option<&RigInfo> {
        self.gw.as_ref().map(|g| &g.rig)
    }

    /// Moves what left the loop since the last call into `out` (which should be empty), in loop
    /// order. Polled by the telemetry task, so the loop never wakes another thread per sample.
    pub fn take_flow(&mut self, out: &mut Vec<Flow>) {
        self.note_drive();
        std::mem::swap(&mut self.flow, out);
    }

    /// Puts a [`Flow::Drive`] in the flow if the drive state changed since the last one.
    fn note_drive(&mut self) {
        if self.flow_drive != Some(self.drive) {
            self.flow_drive = Some(self.drive);
            let fault = match self.drive {
                DriveState::Fault => self.fault.as_ref().map(|f| f.code.clone()),
                _ => None,
            };
            self.flow.push(Flow::Drive {
                state: self.drive,
                fault,
            });
        }
    }

    /// Takes the events to broadcast and whether the status changed.
    pub fn take_events(&mut self) -> (Vec<ServerToUi>, bool) {
        (
            std::mem::take(&mut self.outbox),
            std::mem::replace(&mut self.changed, false),
        )
    }

    /// Records an audit-log entry (broadcast as `log`, appended to the audit log).
    pub fn log(&mut self, who: &str, cmd: &str, detail: &str) {
        let e = LogEntry {
            t_unix_ms: crate::state::unix_ms(),
            who: who.into(),
            cmd: cmd.into(),
            detail: detail.into(),
        };
        self.logger
            .line(format!("{} {} {}", e.who, e.cmd, e.detail));
        // One JSON object per line: names and details may contain spaces.
        if let Ok(line) = serde_json::to_string(&e) {
            self.flow.push(Flow::Audit(line));
        }
        self.outbox.push(ServerToUi::Log(e));
    }

    /// Full status.
    pub fn status(&self) -> Status {
        let gateway = match &self.gw {
            None => GatewayStatus::default(),
            Some(g) => GatewayStatus {
                connected: true,
                rig: Some(g.rig.clone()),
                session: Some(g.session.clone()),
                seq: g.last_seq.unwrap_or(0),
                samples: g.samples,
                server_missed: g.server_missed,
                gateway_missed: g.gateway_missed,
                late_ticks: g.late_ticks,
                seq_gaps: g.seq_gaps,
                link: g.link,
                rtt_us: g.rtt.last,
                peer: g.identity.peer.clone(),
                authenticated: g.identity.authenticated,
                connected_unix_ms: Some(g.connected_unix_ms),
                run_modes: self.device.modes(),
                default_run_mode: Some(self.device.default),
            },
        };
        let ts = self.gw.as_ref().map_or(self.cfg.hold.ts_s, |g| g.rig.ts_s);
        let run = self.run.as_ref().map(|r| RunStatus {
            id: r.id.clone(),
            experiment: r.experiment.clone(),
            t_s: r.samples as f64 * ts,
            duration_s: r.duration_samples as f64 * ts,
            samples: r.samples,
            unattended: r.unattended,
            run_mode: r.run_mode,
        });
        let settings = self
            .ctl
            .as_ref()
            .map_or_else(|| self.cfg.hold.clone(), |c| c.config().clone());
        Status {
            drive: self.drive,
            fault: self.fault.clone(),
            gateway,
            control: self.lock.status(),
            run,
            settings,
            limits: self.cfg.limits,
            viewers: self.clients.len(),
            viewer_refusals: self.viewer_refusals,
            deadman_s: self.deadman_since.map(|t| {
                self.cfg
                    .deadman_grace
                    .saturating_sub(t.elapsed())
                    .as_secs_f64()
            }),
        }
    }

    // ----- gateway -----

    /// A gateway said hello; `Err(busy)` if one is connected already.
    pub fn gateway_connect(
        &mut self,
        hello: &GatewayHello,
        identity: GatewayIdentity,
        now: Instant,
    ) -> Result<String, ProtoError> {
        if let Some(g) = &self.gw {
            return Err(err(
                ErrorCode::Busy,
                format!("gateway {} ({}) is connected", g.rig.name, g.session),
            ));
        }
        self.sessions += 1;
        let session = format!("g{}", self.sessions);
        let from = identity.peer.clone().unwrap_or_else(|| "?".into());
        let auth = if identity.authenticated {
            "token"
        } else {
            "no token"
        };
        self.device = on_device::DeviceMode {
            gateway: hello.controller_on_device,
            default: hello.default_run_mode(),
            ..Default::default()
        };
        self.gw = Some(GatewaySession {
            session: session.clone(),
            identity,
            connected_unix_ms: crate::state::unix_ms(),
            rig: hello.rig.clone(),
            last_seq: None,
            samples: 0,
            server_missed: 0,
            gateway_missed: 0,
            late_ticks: 0,
            seq_gaps: 0,
            link: None,
            rtt: RttWindow::default(),
            last_meas: now,
            q: None,
        });
        self.log(
            "gateway",
            "connect",
            &format!(
                "{} rig {} ({:?}) from {from} ({auth})",
                session, hello.rig.name, hello.rig.kind
            ),
        );
        self.changed = true;
        Ok(session)
    }

    /// The gateway connection `session` ended.
    pub fn gateway_lost(&mut self, session: &str) {
        if self.gw.as_ref().is_none_or(|g| g.session != session) {
            return;
        }
        self.gw = None;
        self.log("gateway", "disconnect", session);
        if matches!(self.drive, DriveState::Ready | DriveState::Enabled) {
            self.enter_fault(
                "gateway_lost",
                "the gateway connection was lost",
                "gateway_lost",
            );
        }
        self.pending = None;
        self.changed = true;
    }

    /// The gateway reported a rig error (it has already zeroed the torque and switched the rig
    /// off): the drive faults whatever its state, so nothing enables it before an operator's
    /// `reset`.
    pub fn rig_fault(&mut self, f: &RigFault) {
        if self.gw.is_none() {
            return;
        }
        if self.drive != DriveState::Fault {
            self.enter_fault("rig_fault", &f.message, "fault");
        }
    }

    /// A measurement that could not be used (counted as missed by the server).
    pub fn meas_rejected(&mut self) {
        if let Some(g) = self.gw.as_mut() {
            g.server_missed += 1;
        }
    }

    /// One sample: measurement in, command out. Sequence bookkeeping, the run's start, the
    /// controller step with its telemetry, the limit checks ([`check_limits`], pure) and the run's
    /// end, each in its own function; nothing here blocks.
    pub fn on_meas(&mut self, m: &Meas, now: Instant) -> Result<MeasReply, ProtoError> {
        let (gap, q1, q2, ts) = self.track_sequence(m, now)?;
        let mut run_msg = self.gw_run_msg.take();
        let meas = Measurement {
            q1,
            q2,
            dq1: 0.0,
            dq2: 0.0,
        };
        // A controller-on-device rig first gets the settings; its run starts at its first sample.
        let start = match (self.drive, self.run.is_none(), self.pending.as_deref()) {
            (DriveState::Enabled, true, Some(p)) => self.device.may_start(p, m, &mut run_msg),
            _ => Ok(true),
        };
        if let Err(msg) = &start {
            self.pending = None;
            self.enter_fault("device_start", msg, "fault");
        }
        if start == Ok(true) {
            if let Some(started) = self.start_pending_run(m.seq, &meas) {
                run_msg = Some(started);
            }
        }
        let t_run = self.run.as_ref().map(|r| (m.seq - r.seq0) as f64 * ts);
        let t = t_run.unwrap_or(m.seq as f64 * ts);
        let mut row = Row::measured(t, &meas, self.cfg.nominal.k);
        let mut cmd = Cmd {
            seq: m.seq,
            torque_nm: 0.0,
            enable: matches!(self.drive, DriveState::Ready | DriveState::Enabled),
        };
        let mut fault = None;
        if self.drive == DriveState::Enabled && gap > MAX_SEQ_GAP {
            // The controller's velocity estimate and observer assume one sample between
            // measurements; after a longer gap their state is meaningless.
            let msg = format!("the gateway skipped {gap} samples (more than {MAX_SEQ_GAP})");
            fault = Some(("stale_measurement", msg));
        } else if let Some(f) = self.device.stopped(m) {
            fault = Some(f);
        } else if self.drive == DriveState::Enabled {
            if let Some(u) = self.step_controller(m, &meas, t_run, &mut row) {
                let limits = LimitInput {
                    controller_fault: u.fault,
                    u_unsat: u.u_unsat,
                    values_finite: row.rig_values_finite(),
                    q2,
                    velocities: (row.dq1_est, row.dq2_est),
                    over_torque: self.over_torque,
                };
                fault = check_limits(&limits, &self.cfg.limits);
                if fault.is_none() {
                    cmd.torque_nm = u.u;
                }
            }
        }
        if let Some((code, msg)) = fault {
            row.u = 0.0;
            self.record(m, row.zero_non_finite());
            self.enter_fault(code, &msg, "fault");
            cmd.torque_nm = 0.0;
            cmd.enable = false;
            return Ok(MeasReply {
                run: latest(run_msg, self.gw_run_msg.take()),
                cmd,
            });
        }
        self.record(m, row);
        if let Some(r) = &self.run {
            if r.samples >= r.duration_samples {
                self.end_run("completed");
                self.hold_last_reference();
            }
        }
        let run = latest(run_msg, self.gw_run_msg.take());
        Ok(MeasReply { run, cmd })
    }

    /// Sequence and gateway bookkeeping of one measurement: `(gap, q1, q2, ts)`, or `stale_seq`.
    fn track_sequence(
        &mut self,
        m: &Meas,
        now: Instant,
    ) -> Result<(u64, f64, f64, f64), ProtoError> {
        let Some(g) = self.gw.as_mut() else {
            return Err(err(ErrorCode::Internal, "no gateway session"));
        };
        if let Some(last) = g.last_seq {
            if m.seq <= last {
                g.server_missed += 1;
                return Err(err(
                    ErrorCode::StaleSeq,
                    format!("seq {} after {last}", m.seq),
                ));
            }
            g.seq_gaps += m.seq - last - 1;
        }
        let gap = g.last_seq.map_or(0, |last| m.seq - last - 1);
        g.last_seq = Some(m.seq);
        g.samples += 1;
        g.gateway_missed = m.missed;
        if let Some(r) = m.rtt_us {
            g.rtt.record(r);
        }
        g.late_ticks = m.late;
        if m.link.is_some() {
            g.link = m.link;
        }
        g.last_meas = now;
        let (q1, q2) = (
            counts_to_rad(m.q1, g.rig.motor_counts_per_rev),
            counts_to_rad(m.q2, g.rig.link_counts_per_rev),
        );
        g.q = Some((q1, q2));
        Ok((gap, q1, q2, g.rig.ts_s))
    }

    /// Starts the pending run on this sample if the drive is enabled; its `run` message.
    fn start_pending_run(&mut self, seq: u64, meas: &Measurement) -> Option<RunInfo> {
        if self.drive != DriveState::Enabled || self.run.is_some() {
            return None;
        }
        let mut p = *self.pending.take()?;
        let run_mode = p.meta.run_mode.unwrap_or(RunMode::HostInTheLoop);
        let start = match (&self.ctl, run_mode) {
            // Bumpless: the run's controller continues from the one holding the link (its
            // torque, observer and velocity filters); restarting from zero estimates and zero
            // torque made the link dip by up to ~0.05 rad in the first 0.05 s.
            (Some(held), RunMode::HostInTheLoop) => {
                p.controller.continue_from(held);
                Some(run_start(seq, meas, &p.controller))
            }
            (None, RunMode::HostInTheLoop) => {
                p.controller.reset(meas);
                Some(run_start(seq, meas, &p.controller))
            }
            // The device's controller runs; the server's copy never steps.
            (_, RunMode::OnDevice) => {
                p.controller.reset(meas);
                None
            }
        };
        p.meta.seq0 = Some(seq);
        let id = p.meta.id.clone();
        self.run = Some(ActiveRun {
            id: id.clone(),
            experiment: p.meta.experiment.clone(),
            seq0: seq,
            duration_samples: p.duration_samples,
            samples: 0,
            mode: p.controller.config().mode,
            unattended: p.unattended,
            run_mode: p.meta.run_mode.unwrap_or(RunMode::HostInTheLoop),
        });
        let info = RunInfo {
            run_id: Some(id.clone()),
            seq0: seq,
            disturbances: p.disturbances,
            device: None,
        };
        self.ctl = Some(p.controller);
        self.reference = p.reference;
        self.over_torque = 0;
        let who = p.meta.operator.clone();
        self.outbox.push(ServerToUi::RunStarted {
            run_id: id.clone(),
            experiment: p.meta.experiment_json.clone(),
            run_mode,
            start,
        });
        self.journal.begin(&id);
        self.flow.push(Flow::RunStart(Box::new(p.meta)));
        self.log(
            &who,
            "run_start",
            &format!("{id} at seq {seq} ({})", run_mode.name()),
        );
        self.changed = true;
        Some(info)
    }

    /// Steps the controller (if any) and makes its telemetry row ([`Row::from_control`]); counts samples with the unsaturated torque over 10x the
    /// limit. `None` without a controller. In a controller-on-device run the values are the
    /// device's (`m.device`, [`on_device`]).
    fn step_controller(
        &mut self,
        m: &Meas,
        meas: &Measurement,
        t_run: Option<f64>,
        row: &mut Row,
    ) -> Option<sea_core::controller::Output> {
        let ctl = self.ctl.as_mut()?;
        let r = self.reference.eval(t_run.unwrap_or(0.0));
        let out = self.device.step(m, ctl, meas, &r);
        let lim = ctl.config().torque_limit_nm;
        let mode = ctl.config().mode;
        self.last_r = r[0];
        *row = Row::from_control(row.t, mode, meas, &out, out.u, r[0]);
        self.over_torque = if out.u_unsat.abs() > 10.0 * lim {
            self.over_torque + 1
        } else {
            0
        };
        Some(out)
    }

    fn record(&mut self, m: &Meas, mut row: Row) {
        self.note_drive();
        row.seq = m.seq as f64;
        row.t_gateway_us = m.t_us as f64;
        row.q1_counts = m.q1 as f64;
        row.q2_counts = m.q2 as f64;
        let rec = Record {
            sample: LoopSample { seq: m.seq, row },
        };
        // The run stops rather than record what a kill could lose or the disk cannot take.
        let stop = self.run.is_some().then(|| self.journal.must_stop());
        if let Some(why) = stop.flatten() {
            self.end_run(why);
            self.hold_last_reference();
        }
        if let Some(r) = self.run.as_mut() {
            self.journal.push(r.samples, &rec);
            r.samples += 1;
        }
        self.flow.push(Flow::Record(rec));
    }

    fn hold_last_reference(&mut self) {
        self.reference = Reference::Constant { value: self.last_r };
    }

    fn end_run(&mut self, reason: &str) {
        self.pending = None;
        self.device.asked_at = None;
        if std::mem::take(&mut self.device.running) {
            // The device's controller ran this run; the server's copy never stepped, so it
            // must not take over (torque zero until the next run).
            self.ctl = None;
        }
        if let Some(r) = self.run.take() {
            self.note_drive();
            let end = Flow::RunEnd {
                id: r.id.clone(),
                reason: reason.into(),
                samples: r.samples,
            };
            self.gw_run_msg = Some(RunInfo {
                run_id: None,
                seq0: r.seq0,
                disturbances: Vec::new(),
                device: None,
            });
            self.log(
                "server",
                "run_end",
                &format!(
                    "{} {reason} after {} samples ({:?} mode)",
                    r.id, r.samples, r.mode
                ),
            );
            // after its audit line, so that a recording holds the line
            self.flow.push(end);
            self.changed = true;
        }
    }

    fn enter_fault(&mut self, code: &str, message: &str, run_reason: &str) {
        // the state first, so that the run's recording ends with the fault
        self.drive = DriveState::Fault;
        self.fault = Some(Fault {
            code: code.into(),
            message: message.into(),
        });
        self.end_run(run_reason);
        self.ctl = None;
        self.log("server", "fault", &format!("{code}: {message}"));
        self.changed = true;
    }

    /// Ends the round-trip statistics period (called with each periodic status).
    pub fn roll_rtt(&mut self) {
        if let Some(g) = self.gw.as_mut() {
            g.rtt.roll();
        }
    }

    /// The deadman: while the drive is ready or enabled and nobody holds control (the operator
    /// disconnected, idled out or released), unless the run (running or about to start) is
    /// unattended, it counts `deadman_grace`; then the run is stopped and the drive disabled.
    fn deadman(&mut self, now: Instant) {
        let unattended = self.run.as_ref().map(|r| r.unattended).unwrap_or(false)
            || self.pending.as_ref().is_some_and(|p| p.unattended);
        let armed = matches!(self.drive, DriveState::Ready | DriveState::Enabled);
        if !armed || unattended || self.lock.holder().is_some() {
            if self.deadman_since.take().is_some() {
                self.changed = true;
            }
            return;
        }
        let since = *self.deadman_since.get_or_insert_with(|| {
            self.changed = true;
            now
        });
        if now.duration_since(since) >= self.cfg.deadman_grace {
            self.deadman_since = None;
            self.end_run("operator_lost");
            self.drive = DriveState::Disabled;
            self.ctl = None;
            let msg = format!(
                "nobody in control for {} s: run stopped, drive disabled",
                self.cfg.deadman_grace.as_secs_f64()
            );
            self.log("server", "deadman", &msg);
            self.changed = true;
        }
    }

    /// Periodic checks: stale measurements, idle operator, the deadman.
    pub fn supervise(&mut self, now: Instant) {
        if let Some(g) = &self.gw {
            let age = now.duration_since(g.last_meas);
            if matches!(self.drive, DriveState::Ready | DriveState::Enabled) && age > self.cfg.stale
            {
                let msg = format!("no measurement for {} ms", age.as_millis());
                self.enter_fault("stale_measurement", &msg, "fault");
            }
        }
        let (logged, at) = self.refusals_logged;
        if self.viewer_refusals > logged
            && at.is_none_or(|t| now.duration_since(t) >= REFUSAL_SUMMARY)
        {
            let detail = format!(
                "{} viewer commands refused ({} since start)",
                self.viewer_refusals - logged,
                self.viewer_refusals
            );
            self.log("server", "viewer_refusals", &detail);
            self.refusals_logged = (self.viewer_refusals, Some(now));
        }
        if let Some(who) = self.lock.expire(now, self.cfg.operator_idle) {
            self.log(
                &format!("{}#{}", who.name, who.id),
                "release",
                "idle timeout",
            );
            self.changed = true;
        }
        self.deadman(now);
    }

    /// The server is stopping: end the run (its files are completed) and disable.
    pub fn shutdown(&mut self) {
        self.end_run("server_stopped");
        if self.drive != DriveState::Fault {
            self.drive = DriveState::Disabled;
        }
        self.ctl = None;
        self.changed = true;
    }
}
