//! One rig's loop, as a value ([`Rig`]; the server's pool holds one per rig): the
//! gateway session, the controller, the run and its crash journal, the control lock, the
//! connected clients as members (who, with which role), and the drive state machine (like CiA
//! 402: disabled -> ready -> enabled, and fault from anywhere, left only by an explicit reset),
//! whose transitions are one pure function ([`machine::transition`]). The gateway handler calls
//! [`Rig::on_meas`] once per sample, UI handlers call [`Rig::command`], the supervisor calls
//! [`Rig::supervise`]. What leaves goes into queues the caller drains: [`Flow`] (to the telemetry
//! task and the recorder), events and [`ToClient`] messages (to the WebSocket side). It must
//! never block, wait, use a socket or an async type, or touch the disk but through the crash
//! journal's memory writes (the human log is a `try_send`): it sees time only as the `Instant`s
//! it is given (and wall-clock stamps for its log lines).

use crate::config::Config;
pub use crate::flow::Flow;
use crate::flow::RunMeta;
use crate::operator_lock::{Acquire, ControlLock};
use machine::{Effects, Event, Phase, RunPhase, Step};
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

mod commands;
mod gateway;
pub mod limits;
pub mod machine;
pub mod on_device;
mod run;
pub mod session;

pub use gateway::GatewayIdentity;
use gateway::GatewaySession;
pub use limits::{check_limits, LimitInput, MAX_SEQ_GAP, OVER_TORQUE_SAMPLES};
use run::ActiveRun;
pub use run::PendingRun;
#[cfg(test)]
mod session_tests;
#[cfg(test)]
mod tests;

/// A connected UI client as the rig sees it: who, with which role and token. How to reach it
/// is the WebSocket side's ([`crate::clients::Links`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// Id and name.
    pub who: ClientRef,
    /// Role.
    pub role: Role,
    /// The signed token it authenticated with: `(jti, exp)` (see [`crate::tokens`]).
    pub token: Option<(String, u64)>,
    /// The user its token names (the class service's `Caller` name: a signed token's name,
    /// `operator` or `admin` for the static tokens; `None` for a viewer without one).
    pub user: Option<String>,
}

/// A message for one client, delivered by the WebSocket side ([`crate::clients::Links`]) while
/// the rig is still locked.
#[derive(Debug, Clone, PartialEq)]
pub enum ToClient {
    /// Queue the message for the client.
    Send(u64, ServerToUi),
    /// Queue the message, then close the connection with the reason.
    Kick(u64, ServerToUi, String),
}

/// Reply to one measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasReply {
    /// Send this `run` message first, if any.
    pub run: Option<RunInfo>,
    /// The command.
    pub cmd: Cmd,
}

/// The loop's state.
pub struct Rig {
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
    clients: HashMap<u64, Member>,
    /// Messages for single clients, taken with [`Rig::take_to_clients`].
    to_clients: Vec<ToClient>,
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
    /// Who may take the lock ([`session::Gate`]).
    gate: session::Gate,
}

/// How often refused viewer commands are summed up in the audit log (at most).
pub const REFUSAL_SUMMARY: std::time::Duration = std::time::Duration::from_secs(10);

/// The `run` message to send with this sample: the later of what was pending when the sample
/// came in and what the sample caused (a run that started and ended on the same sample: ended).
fn latest(before: Option<RunInfo>, after: Option<RunInfo>) -> Option<RunInfo> {
    after.or(before)
}

fn err(code: ErrorCode, msg: impl Into<String>) -> ProtoError {
    ProtoError::new(code, msg)
}

impl Rig {
    /// A rig in `disabled`, no gateway, with its own human log ([`Config::log_stderr`]).
    pub fn new(cfg: Arc<Config>) -> anyhow::Result<Self> {
        let log = crate::logging::Log::start(crate::logging::target_of(&cfg));
        Self::with_logger(cfg, log)
    }

    /// [`Rig::new`] writing its human log lines to `logger` (the pool's rigs share the server's).
    pub fn with_logger(cfg: Arc<Config>, logger: crate::logging::Log) -> anyhow::Result<Self> {
        let hold_proto = Controller::new(&cfg.hold, &cfg.nominal)?;
        Ok(Self {
            logger,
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
            to_clients: Vec::new(),
            flow: Vec::with_capacity(1024),
            outbox: Vec::new(),
            changed: false,
            viewer_refusals: 0,
            deadman_since: None,
            refusals_logged: (0, None),
            device: on_device::DeviceMode::default(),
            journal: Default::default(),
            flow_drive: None,
            gate: session::Gate::Open,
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
    pub fn rig_info(&self) -> Option<&RigInfo> {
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

    /// Takes the messages for single clients (see [`ToClient`]).
    pub fn take_to_clients(&mut self) -> Vec<ToClient> {
        std::mem::take(&mut self.to_clients)
    }

    /// Records an audit-log entry (broadcast as `log`, appended to the audit log).
    pub fn log(&mut self, who: &str, cmd: &str, detail: &str) {
        let e = LogEntry {
            t_unix_ms: crate::clock::unix_ms(),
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
            self.enter_fault("device_start", msg, Event::Fault("fault"));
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
            self.enter_fault(code, &msg, Event::Fault("fault"));
            cmd.torque_nm = 0.0;
            cmd.enable = false;
            return Ok(MeasReply {
                run: latest(run_msg, self.gw_run_msg.take()),
                cmd,
            });
        }
        self.record(m, row);
        if self
            .run
            .as_ref()
            .is_some_and(|r| r.samples >= r.duration_samples)
        {
            let _ = self.fire(Event::RunDone("completed"));
        }
        let run = latest(run_msg, self.gw_run_msg.take());
        Ok(MeasReply { run, cmd })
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

    /// The machine's phase now.
    fn phase(&self) -> Phase {
        let run = match (&self.run, &self.pending) {
            (Some(_), _) => RunPhase::Running,
            (None, Some(_)) => RunPhase::Pending,
            (None, None) => RunPhase::Idle,
        };
        Phase {
            drive: self.drive,
            run,
        }
    }

    /// Feeds `ev` to [`machine::transition`] and carries out its effects: `Ok(true)` if it went
    /// somewhere, `Ok(false)` if it stayed. For the events whose effects need data
    /// (`start_hold`, `begin_run`) the caller asks [`machine::transition`] itself.
    fn fire(&mut self, ev: Event) -> Result<bool, ProtoError> {
        match machine::transition(self.phase(), ev) {
            Step::Stay => Ok(false),
            Step::Refuse(e) => Err(e),
            Step::Go(next, fx) => {
                self.apply(ev, next, fx);
                Ok(true)
            }
        }
    }

    /// The one place the drive state changes ([`machine::Effects`] says in which order).
    fn apply(&mut self, ev: Event, next: Phase, fx: Effects) {
        if next.drive == DriveState::Fault {
            // the state first, so that the run's recording ends with the fault
            self.drive = next.drive;
        }
        if let Some(why) = fx.end_run {
            self.end_run(why);
        }
        if fx.hold_last {
            self.hold_last_reference();
        }
        self.drive = next.drive;
        if fx.drop_controller {
            self.ctl = None;
        }
        if fx.clear_fault {
            self.fault = None;
        }
        // A run's own events change the status through `end_run` and the run's start.
        if !matches!(
            ev,
            Event::StartRun | Event::FirstSample | Event::StopRun | Event::RunDone(_)
        ) {
            self.changed = true;
        }
    }

    /// Enters fault (if `ev` does: [`Event::Fault`] from any other state, [`Event::LinkLost`]
    /// while armed) with `code` and `message`, logged.
    fn enter_fault(&mut self, code: &str, message: &str, ev: Event) {
        let Step::Go(next, fx) = machine::transition(self.phase(), ev) else {
            return;
        };
        self.fault = Some(Fault {
            code: code.into(),
            message: message.into(),
        });
        self.apply(ev, next, fx);
        self.log("server", "fault", &format!("{code}: {message}"));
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
            let _ = self.fire(Event::Deadman);
            let msg = format!(
                "nobody in control for {} s: run stopped, drive disabled",
                self.cfg.deadman_grace.as_secs_f64()
            );
            self.log("server", "deadman", &msg);
        }
    }

    /// Periodic checks: stale measurements, idle operator, the deadman.
    pub fn supervise(&mut self, now: Instant) {
        if let Some(g) = &self.gw {
            let age = now.duration_since(g.last_meas);
            let armed = matches!(self.drive, DriveState::Ready | DriveState::Enabled);
            if armed && age > self.cfg.stale {
                let msg = format!("no measurement for {} ms", age.as_millis());
                self.enter_fault("stale_measurement", &msg, Event::LinkLost("fault"));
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
        let _ = self.fire(Event::Shutdown);
    }
}
