//! The device: one [`Device::tick`] per sample, called from the control timer's interrupt.

use crate::board::{Board, Counts};
use crate::error::{BoardError, DeviceError, Fault, Setting};
use crate::telemetry::{flags, Record, TelemetryRing};
use core::f64::consts::PI;
use sea_core::controller::{ControllerConfig, Measurement};
use sea_core::model::Params;
use sea_core::reference::Reference;
use sea_core::velocity::VelocitySource;
use sea_core::Controller;

/// The device's own limits and timing, enforced whatever the controller or the host asks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceConfig {
    /// Sample time, s: a whole number of µs (the control timer's period).
    pub ts_s: f64,
    /// Motor encoder counts per revolution (x4 quadrature edges).
    pub motor_counts_per_rev: u32,
    /// Link encoder counts per revolution.
    pub link_counts_per_rev: u32,
    /// Largest |torque| the device ever writes, N m.
    pub torque_limit_nm: f64,
    /// Largest |q1| and |q2| (from the counters' zero), rad; beyond it the device faults.
    pub position_limit_rad: f64,
    /// Largest |dq1| and |dq2| (count difference over one sample), rad/s; beyond it it faults.
    pub velocity_limit_rad_s: f64,
    /// No valid host frame for this long -> power off, torque zero, fault. 0 turns the watchdog
    /// off, which only a controller-on-device run allows (a standalone run of a stored
    /// experiment); host-in-the-loop mode needs it.
    pub heartbeat_timeout_s: f64,
}

impl Default for DeviceConfig {
    /// The paper's rig: 2 kHz, 8192/4096 counts, 0.2 N m, one revolution, 100 rad/s, 10 ms.
    fn default() -> Self {
        Self {
            ts_s: 5e-4,
            motor_counts_per_rev: 8192,
            link_counts_per_rev: 4096,
            torque_limit_nm: 0.2,
            position_limit_rad: 2.0 * PI,
            velocity_limit_rad_s: 100.0,
            heartbeat_timeout_s: 0.01,
        }
    }
}

impl DeviceConfig {
    /// Checks every setting (finite, positive, in range); the error says which.
    pub fn validate(&self) -> Result<(), DeviceError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let bad = |s| Err(DeviceError::Setting(s));
        if !positive(self.ts_s) || self.ts_s > 1.0 {
            return bad(Setting::SampleTime);
        }
        let us = sea_core::math::round(self.ts_s * 1e6);
        if (us * 1e-6 - self.ts_s).abs() > 1e-12 {
            return bad(Setting::SampleTime);
        }
        if !positive(self.torque_limit_nm) {
            return bad(Setting::TorqueLimit);
        }
        if !positive(self.position_limit_rad) {
            return bad(Setting::PositionLimit);
        }
        if !positive(self.velocity_limit_rad_s) {
            return bad(Setting::VelocityLimit);
        }
        if self.motor_counts_per_rev == 0 || self.link_counts_per_rev == 0 {
            return bad(Setting::CountsPerRev);
        }
        let h = self.heartbeat_timeout_s;
        if !(h.is_finite() && (h == 0.0 || (h >= self.ts_s && h <= 10.0))) {
            return bad(Setting::Heartbeat);
        }
        Ok(())
    }

    fn ts_us(&self) -> u64 {
        sea_core::math::round(self.ts_s * 1e6) as u64
    }
    fn heartbeat_us(&self) -> u64 {
        sea_core::math::round(self.heartbeat_timeout_s * 1e6) as u64
    }
}

/// Radians per count, the core's one conversion: `counts as f64 * rad_per_count(cpr)` has the
/// very bits of the core's quantised angle (`sea_core::plant::quantise`).
pub use sea_core::plant::rad_per_count;

/// What the device is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Power off, torque zero; encoders are still read and recorded.
    Idle,
    /// Stepping `sea_core::Controller` on the device.
    OnDevice,
    /// Applying the host's torque for each sample.
    Host,
    /// Latched: power off, torque zero, until [`Device::clear_fault`].
    Fault(Fault),
}

/// Counters for the host (since the device was made).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Ticks run.
    pub ticks: u64,
    /// Host-mode samples whose torque never came.
    pub host_missed: u64,
    /// Torques clipped by the device's limit.
    pub clipped: u64,
}

/// A rig's firmware logic on board `B`, with a telemetry ring of `N` records.
///
/// Life cycle: [`Device::new`] (power off) -> [`Device::start_on_device`] or
/// [`Device::start_host`] (builds everything that allocates, then power on) -> [`Device::tick`]
/// once per sample (never allocates, never blocks, never formats) -> [`Device::stop`]. Any limit,
/// watchdog or board failure latches a [`Fault`]: torque zero, power off, until
/// [`Device::clear_fault`].
#[derive(Debug)]
pub struct Device<B: Board, const N: usize> {
    board: B,
    cfg: DeviceConfig,
    rad_per_count: [f64; 2],
    ts_us: u64,
    heartbeat_us: u64,
    state: State,
    controller: Option<Controller>,
    reference: Option<Reference>,
    raw: Option<Counts>,
    pos: [i64; 2],
    q_prev: [f64; 2],
    /// Sample number of the next tick (the run's sample counter).
    k: u64,
    last_host_us: u64,
    /// Sample whose host torque was applied last.
    host_seq: Option<u64>,
    u: f64,
    ring: TelemetryRing<N>,
    stats: Stats,
}

impl<B: Board, const N: usize> Device<B, N> {
    /// A device on `board`, idle: power off and torque zero are written first.
    pub fn new(mut board: B, cfg: DeviceConfig) -> Result<Self, DeviceError> {
        cfg.validate()?;
        board.write_torque(0.0).map_err(DeviceError::Board)?;
        board.set_power(false).map_err(DeviceError::Board)?;
        Ok(Self {
            board,
            cfg,
            rad_per_count: [
                rad_per_count(cfg.motor_counts_per_rev),
                rad_per_count(cfg.link_counts_per_rev),
            ],
            ts_us: cfg.ts_us(),
            heartbeat_us: cfg.heartbeat_us(),
            state: State::Idle,
            controller: None,
            reference: None,
            raw: None,
            pos: [0; 2],
            q_prev: [0.0; 2],
            k: 0,
            last_host_us: 0,
            host_seq: None,
            u: 0.0,
            ring: TelemetryRing::new(),
            stats: Stats::default(),
        })
    }

    /// Starts controller-on-device mode: `controller` (with nominal model `nominal`) tracks
    /// `reference` from sample 0. Everything is validated by the core's own checks and built
    /// here (this is where allocation happens); the controller starts at rest at the measured
    /// positions; then the power stage goes on. On error nothing runs and the power stays off.
    pub fn start_on_device(
        &mut self,
        controller: &ControllerConfig,
        nominal: &Params,
        reference: &Reference,
    ) -> Result<(), DeviceError> {
        if self.state != State::Idle {
            return Err(DeviceError::WrongState);
        }
        if controller.ts_s != self.cfg.ts_s {
            return Err(DeviceError::Setting(Setting::ControllerSampleTime));
        }
        if controller.velocity == VelocitySource::Measured {
            return Err(DeviceError::Setting(Setting::MeasuredVelocity));
        }
        reference.validate()?;
        let mut c = Controller::new(controller, nominal)?;
        let q = self.sense().map_err(DeviceError::Board)?;
        c.reset(&Measurement {
            q1: q[0],
            q2: q[1],
            dq1: 0.0,
            dq2: 0.0,
        });
        self.controller = Some(c);
        self.reference = Some(reference.clone());
        self.power_on(State::OnDevice, q)
    }

    /// Starts host-in-the-loop mode: each sample the device sends its record and applies the
    /// torque the host returns for that sample ([`Device::host_torque`]). Needs the heartbeat.
    pub fn start_host(&mut self) -> Result<(), DeviceError> {
        if self.state != State::Idle {
            return Err(DeviceError::WrongState);
        }
        if self.heartbeat_us == 0 {
            return Err(DeviceError::Setting(Setting::Heartbeat));
        }
        let q = self.sense().map_err(DeviceError::Board)?;
        self.power_on(State::Host, q)
    }

    fn power_on(&mut self, state: State, q: [f64; 2]) -> Result<(), DeviceError> {
        self.q_prev = q;
        self.k = 0;
        self.host_seq = None;
        self.u = 0.0;
        self.last_host_us = self.board.now_us();
        let on = self
            .board
            .write_torque(0.0)
            .and_then(|_| self.board.set_power(true));
        if let Err(e) = on {
            // The board's own failure is the one to report.
            let _ = self.safe_off();
            return Err(DeviceError::Board(e));
        }
        self.state = state;
        Ok(())
    }

    /// Power off, torque zero, idle (a latched fault stays latched).
    pub fn stop(&mut self) -> Result<(), DeviceError> {
        let r = self.safe_off();
        if !matches!(self.state, State::Fault(_)) {
            self.state = State::Idle;
        }
        r.map_err(DeviceError::Board)
    }

    /// Unlatches a fault: the device goes idle (power stays off).
    pub fn clear_fault(&mut self) {
        if matches!(self.state, State::Fault(_)) {
            self.state = State::Idle;
        }
    }

    /// A valid frame came from the host (any kind): feeds the watchdog.
    pub fn heartbeat(&mut self) {
        self.last_host_us = self.board.now_us();
    }

    /// The host's torque for sample `seq` (the last record's `seq`): limited to the device's
    /// torque limit and written at once; returns the torque written. Feeds the watchdog.
    /// Refused: not in host mode, not finite, or not for the current sample.
    pub fn host_torque(&mut self, seq: u32, torque_nm: f64) -> Result<f64, DeviceError> {
        if self.state != State::Host {
            return Err(DeviceError::WrongState);
        }
        if !torque_nm.is_finite() {
            return Err(DeviceError::NotFinite);
        }
        let current = match self.k.checked_sub(1) {
            Some(c) if c as u32 == seq => c,
            _ => return Err(DeviceError::StaleSample),
        };
        if self.host_seq == Some(current) {
            return Err(DeviceError::StaleSample);
        }
        self.heartbeat();
        let u = self.limit(torque_nm);
        if let Err(e) = self.board.write_torque(u) {
            self.fault(Fault::TorqueWrite);
            return Err(DeviceError::Board(e));
        }
        self.u = u;
        self.host_seq = Some(current);
        Ok(u)
    }

    /// One sample: read the encoders, check limits and the watchdog, compute (on-device) or
    /// settle (host mode) the torque, write it, record. Never allocates, blocks or formats.
    /// Returns the fault if the device is latched after this tick.
    pub fn tick(&mut self) -> Result<(), Fault> {
        self.stats.ticks += 1;
        let now = self.board.now_us();
        let q = match self.sense() {
            Ok(q) => q,
            Err(_) => {
                self.fault(Fault::EncoderRead);
                [self.q_prev[0], self.q_prev[1]]
            }
        };
        let ts = self.cfg.ts_s;
        let dq = [(q[0] - self.q_prev[0]) / ts, (q[1] - self.q_prev[1]) / ts];
        self.q_prev = q;
        let mut rec = Record {
            seq: self.k as u32,
            q1: q[0],
            q2: q[1],
            dq1: dq[0],
            dq2: dq[1],
            ..Record::default()
        };
        if matches!(self.state, State::OnDevice | State::Host) {
            if let Some(f) = self.check_limits(q, dq, now) {
                self.fault(f);
            }
        }
        match self.state {
            State::OnDevice => self.step_controller(q, &mut rec),
            State::Host => {
                rec.flags |= flags::HOST;
                let served = self.k == 0 || self.host_seq == Some(self.k - 1);
                if !served {
                    // The previous sample's torque never came: it held the one before for that
                    // sample; now zero until the host catches up.
                    rec.flags |= flags::HOST_MISSED;
                    self.stats.host_missed += 1;
                    self.write(0.0);
                }
            }
            State::Idle | State::Fault(_) => {}
        }
        rec.u = self.u;
        match self.state {
            State::Fault(f) => {
                rec.flags |= flags::FAULT;
                rec.fault = f.code();
            }
            State::Idle => {}
            State::OnDevice | State::Host => rec.flags |= flags::POWER,
        }
        self.ring.push(rec);
        self.k += 1;
        match self.state {
            State::Fault(f) => Err(f),
            _ => Ok(()),
        }
    }

    fn check_limits(&self, q: [f64; 2], dq: [f64; 2], now: u64) -> Option<Fault> {
        let (pl, vl) = (self.cfg.position_limit_rad, self.cfg.velocity_limit_rad_s);
        if !(q[0].abs() <= pl && q[1].abs() <= pl) {
            return Some(Fault::PositionLimit);
        }
        if !(dq[0].abs() <= vl && dq[1].abs() <= vl) {
            return Some(Fault::VelocityLimit);
        }
        if self.heartbeat_us > 0 && now.saturating_sub(self.last_host_us) > self.heartbeat_us {
            return Some(Fault::Watchdog);
        }
        None
    }

    fn step_controller(&mut self, q: [f64; 2], rec: &mut Record) {
        rec.flags |= flags::ON_DEVICE;
        let (Some(c), Some(r)) = (self.controller.as_mut(), self.reference.as_ref()) else {
            self.fault(Fault::NonFiniteTorque);
            return;
        };
        let t = self.k as f64 * self.cfg.ts_s;
        let m = Measurement {
            q1: q[0],
            q2: q[1],
            dq1: 0.0,
            dq2: 0.0,
        };
        let out = c.step(&m, &r.eval(t));
        rec.u_ref = out.u_ref;
        rec.dq1_est = out.x[1];
        rec.dq2_est = out.x[3];
        rec.tau_m_hat = out.estimate.matched[0];
        rec.tau_mis_hat = out.estimate.mismatched[0];
        rec.q1_ref = out.x_ref[0];
        rec.q2_ref = out.x_ref[2];
        rec.flat = out.flat[0];
        if out.fault || !out.u.is_finite() {
            self.fault(Fault::NonFiniteTorque);
            return;
        }
        let u = self.limit(out.u);
        if u != out.u {
            rec.flags |= flags::CLIPPED;
        }
        self.write(u);
    }

    fn limit(&mut self, u: f64) -> f64 {
        let lim = self.cfg.torque_limit_nm;
        let v = u.clamp(-lim, lim);
        if v != u {
            self.stats.clipped += 1;
        }
        v
    }

    fn write(&mut self, u: f64) {
        if self.board.write_torque(u).is_err() {
            self.fault(Fault::TorqueWrite);
        } else {
            self.u = u;
        }
    }

    /// Reads the counters and extends them to 64-bit positions; returns the angles, rad.
    fn sense(&mut self) -> Result<[f64; 2], BoardError> {
        let c = self.board.read_encoders()?;
        match self.raw {
            None => self.pos = [c.motor as i64, c.link as i64],
            Some(p) => {
                self.pos[0] += c.motor.wrapping_sub(p.motor) as i64;
                self.pos[1] += c.link.wrapping_sub(p.link) as i64;
            }
        }
        self.raw = Some(c);
        Ok([
            self.pos[0] as f64 * self.rad_per_count[0],
            self.pos[1] as f64 * self.rad_per_count[1],
        ])
    }

    fn safe_off(&mut self) -> Result<(), BoardError> {
        self.u = 0.0;
        let t = self.board.write_torque(0.0);
        let p = self.board.set_power(false);
        t.and(p)
    }

    fn fault(&mut self, f: Fault) {
        if !matches!(self.state, State::Fault(_)) {
            self.state = State::Fault(f);
        }
        // Best effort: a board that cannot switch off has nothing better to try.
        let _ = self.safe_off();
    }

    /// What the device is doing.
    pub fn state(&self) -> State {
        self.state
    }
    /// The settings.
    pub fn config(&self) -> &DeviceConfig {
        &self.cfg
    }
    /// Sample time in µs (the control timer's period).
    pub fn ts_us(&self) -> u64 {
        self.ts_us
    }
    /// The torque on the board now, N m.
    pub fn torque_nm(&self) -> f64 {
        self.u
    }
    /// The encoder positions of the last tick, counts (the board's counters extended to 64
    /// bits), motor and link.
    pub fn counts(&self) -> [i64; 2] {
        self.pos
    }
    /// Counters since the device was made.
    pub fn stats(&self) -> Stats {
        self.stats
    }
    /// The running controller (on-device mode), e.g. for its gain.
    pub fn controller(&self) -> Option<&Controller> {
        self.controller.as_ref()
    }
    /// The telemetry ring, for the host link to drain.
    pub fn telemetry(&mut self) -> &mut TelemetryRing<N> {
        &mut self.ring
    }
    /// The board.
    pub fn board(&self) -> &B {
        &self.board
    }
    /// The board, mutably (e.g. to advance a simulated one between ticks).
    pub fn board_mut(&mut self) -> &mut B {
        &mut self.board
    }
}
