//! The emulated device's firmware: the device protocol's state machine around the device crate's
//! [`Device`] (the rig's firmware logic: limits, watchdog, both run modes, telemetry ring) on the
//! truth-plant board [`SimBoard`]. Host-clocked: one `Tick`, one sample.

use crate::emulated::EmuStats;
use sea_core::experiment::{external_torque, Disturbance, Side};
use sea_core::Experiment;
use sea_device::sim::SimBoard;
use sea_device::{Board, BoardError, Counts, Device, DeviceConfig, Fault, Record, State};
use sea_device_protocol::settings::RunSettings;
use sea_device_protocol::{
    caps, Batch, Command, CompactSample, Decoder, DeviceHello, DeviceState, DeviceToHost, Encoder,
    FaultCode, HostToDevice, Meas, RunMode, TelemetryEncoding, TelemetrySample, TELEMETRY_BATCH,
    VERSION,
};
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

/// Records the device keeps for the host (the ring is drained after every tick).
const RING: usize = 256;

/// Options of the emulated device.
#[derive(Debug, Clone)]
pub struct EmuConfig {
    /// Device id in the hello.
    pub device_id: String,
    /// Heartbeat watchdog (wall clock: no valid host frame for this long -> fault). 500 ms by
    /// default, so that a stall of a loaded test machine does not trip it (a real board: 10 ms).
    /// Zero turns it off, which the device crate allows for controller-on-device runs only.
    pub watchdog: Duration,
    /// Protocol version it claims (tests: another version must be refused).
    pub protocol: u8,
    /// The simulated world goes back to the experiment's initial state (at rest) whenever the
    /// device is disabled, as if someone re-homed the rig: each run after a `disable` then
    /// starts where the offline simulation starts (tests of several runs on one device).
    pub home_when_disabled: bool,
    /// `Some(ppm)`: the device ticks on its own timer, `ppm` parts per million faster (negative:
    /// slower) than its nominal `Ts` by the host's clock, and says so (no `HOST_CLOCKED` in its
    /// hello); the host's `Tick`s are ignored. `None`: host-clocked (one `Tick`, one sample).
    pub free_clock_ppm: Option<f64>,
}

impl Default for EmuConfig {
    fn default() -> Self {
        Self {
            device_id: "sea-emu".into(),
            watchdog: Duration::from_millis(500),
            protocol: VERSION,
            home_when_disabled: false,
            free_clock_ppm: None,
        }
    }
}

/// The truth-plant board with a wall clock, so that the device's watchdog trips when the host
/// goes silent (the plant itself advances only with the host's ticks).
struct EmuBoard {
    sim: SimBoard,
    t0: Instant,
}

impl Board for EmuBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        self.sim.read_encoders()
    }
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        self.sim.write_torque(torque_nm)
    }
    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        self.sim.set_power(on)
    }
    fn now_us(&mut self) -> u64 {
        self.t0.elapsed().as_micros() as u64
    }
}

fn fault_code(f: Fault) -> FaultCode {
    match f {
        Fault::Watchdog => FaultCode::Watchdog,
        Fault::PositionLimit => FaultCode::PositionLimit,
        Fault::VelocityLimit => FaultCode::VelocityLimit,
        Fault::NonFiniteTorque => FaultCode::NotFinite,
        _ => FaultCode::Board,
    }
}

pub(crate) struct Firmware {
    cfg: EmuConfig,
    dev: Device<EmuBoard, RING>,
    /// The experiment's disturbances, played on the link from the run's first sample.
    disturbances: Vec<Disturbance>,
    ts_s: f64,
    limit_nm: f64,
    counts_per_rev: [u32; 2],
    /// The plant, for [`EmuConfig::home_when_disabled`].
    plant: sea_core::plant::PlantConfig,
    /// Protocol state (the device crate has no `armed`: its power goes on at `Enable`).
    state: DeviceState,
    mode: Option<RunMode>,
    settings: Option<(RunSettings, u64)>,
    /// How the run's telemetry is sent (the host's settings).
    encoding: TelemetryEncoding,
    /// Samples of the running controller-on-device run, and its length.
    run: Option<(u64, u64)>,
    /// Host tick at which run time is 0 (disturbances).
    origin: Option<u64>,
    prev_tick: Option<u64>,
    /// The host's tick and the device's record number of the last sample.
    last: Option<(u64, u32)>,
    dec: Box<Decoder>,
    enc: Box<Encoder>,
    batch: Batch<TelemetrySample, TELEMETRY_BATCH>,
    pending: Vec<u8>,
    fault_sent: bool,
    last_frame: Instant,
    /// Free-running clock: its start and the next tick's number.
    clock: (Instant, u64),
}

impl Firmware {
    pub(crate) fn new(e: &Experiment, cfg: EmuConfig) -> anyhow::Result<Self> {
        let mut p = e.plant.clone();
        if p.motor_counts_per_rev == 0 {
            p.motor_counts_per_rev = 8192;
        }
        if p.link_counts_per_rev == 0 {
            p.link_counts_per_rev = 4096;
        }
        if e.disturbances.iter().any(|d| d.side == Side::Motor) {
            anyhow::bail!("the emulated device plays link-side disturbances only");
        }
        // Disturbances are played relative to the run (see `advance`), not from the board's
        // creation: the board itself gets none.
        let sim = SimBoard::new(&p, &[], e.controller.ts_s)?;
        let dcfg = DeviceConfig {
            ts_s: e.controller.ts_s,
            motor_counts_per_rev: p.motor_counts_per_rev,
            link_counts_per_rev: p.link_counts_per_rev,
            torque_limit_nm: e.controller.torque_limit_nm,
            position_limit_rad: e.divergence_bound_rad,
            velocity_limit_rad_s: 1000.0,
            heartbeat_timeout_s: cfg.watchdog.as_secs_f64(),
        };
        let board = EmuBoard {
            sim,
            t0: Instant::now(),
        };
        let dev = Device::new(board, dcfg).map_err(|e| anyhow::anyhow!("device: {e:?}"))?;
        Ok(Self {
            disturbances: e.disturbances.clone(),
            ts_s: e.controller.ts_s,
            limit_nm: e.controller.torque_limit_nm,
            counts_per_rev: [p.motor_counts_per_rev, p.link_counts_per_rev],
            plant: p,
            cfg,
            dev,
            state: DeviceState::Idle,
            mode: None,
            settings: None,
            encoding: TelemetryEncoding::Full,
            run: None,
            origin: None,
            prev_tick: None,
            last: None,
            dec: Box::new(Decoder::new()),
            enc: Box::new(Encoder::new()),
            batch: Batch::new(),
            pending: Vec::new(),
            fault_sent: false,
            last_frame: Instant::now(),
            clock: (Instant::now(), 0),
        })
    }

    fn send(&mut self, m: &DeviceToHost<'_>, out: &mut Vec<u8>) {
        if let Ok(f) = self.enc.encode(m) {
            out.extend_from_slice(f);
        }
    }

    fn hello(&mut self, out: &mut Vec<u8>) {
        let id = self.cfg.device_id.clone();
        let h = DeviceToHost::Hello(DeviceHello {
            protocol: self.cfg.protocol,
            device_id: &id,
            firmware: emulated_firmware_version(),
            capabilities: caps::CONTROLLER_ON_DEVICE
                | caps::HOST_IN_THE_LOOP
                | caps::EMULATED
                | caps::COMPACT_TELEMETRY
                | if self.cfg.free_clock_ppm.is_some() {
                    0
                } else {
                    caps::HOST_CLOCKED
                },
            ts_ns: (self.ts_s * 1e9).round() as u32,
            motor_counts_per_rev: self.counts_per_rev[0],
            link_counts_per_rev: self.counts_per_rev[1],
            torque_limit_nm: self.limit_nm,
            watchdog_ms: self.cfg.watchdog.as_millis() as u32,
        });
        if self.cfg.protocol == VERSION {
            self.send(&h, out);
        } else {
            // A device of another version frames its hello with its own version byte.
            let mut body = [0u8; 256];
            if let Ok(b) = postcard::to_slice(&h, &mut body) {
                let (mut s, mut o) = ([0u8; 300], [0u8; 320]);
                if let Ok(n) = sea_device_protocol::frame_into(self.cfg.protocol, b, &mut s, &mut o)
                {
                    out.extend_from_slice(&o[..n]);
                }
            }
        }
    }

    fn publish(&self, stats: &EmuStats) {
        stats.state.store(self.state as u8, Relaxed);
        let (u, on) = self.dev.board().sim.output();
        stats.powered.store(on, Relaxed);
        stats
            .torque_bits
            .store(if on { u } else { 0.0 }.to_bits(), Relaxed);
    }

    fn set_state(&mut self, s: DeviceState, out: &mut Vec<u8>, stats: &EmuStats) {
        self.state = s;
        let tick = self.dev.stats().ticks;
        self.send(&DeviceToHost::State { state: s, tick }, out);
        self.publish(stats);
    }

    fn refuse(&mut self, code: FaultCode, detail: u32, out: &mut Vec<u8>) {
        self.send(&DeviceToHost::Refused { code, detail }, out);
    }

    /// Bytes from the host.
    pub(crate) fn feed(&mut self, bytes: &[u8], out: &mut Vec<u8>, stats: &EmuStats) {
        for &b in bytes {
            let msg = match self.dec.push_msg::<HostToDevice>(b) {
                None | Some(Err(_)) => continue,
                // Settings borrow the decoder's buffer: copy what they carry.
                Some(Ok(HostToDevice::Settings(s))) => {
                    self.encoding = s.telemetry;
                    Owned::Settings(s.mode, s.samples, s.json.to_vec())
                }
                Some(Ok(m)) => Owned::Other(owned_copy(m)),
            };
            stats.rx_frames.fetch_add(1, Relaxed);
            self.dev.heartbeat();
            self.last_frame = Instant::now();
            match msg {
                Owned::Settings(mode, samples, json) => self.on_settings(mode, samples, &json, out),
                Owned::Other(m) => self.on_msg(m, out, stats),
            }
        }
        stats.rx_errors.store(self.dec.stats().errors(), Relaxed);
    }

    fn on_settings(&mut self, mode: RunMode, samples: u64, json: &[u8], out: &mut Vec<u8>) {
        if self.state != DeviceState::Idle {
            return self.refuse(FaultCode::BadState, 0, out);
        }
        match mode {
            RunMode::HostInTheLoop => self.settings = None,
            RunMode::ControllerOnDevice => match RunSettings::from_json(json) {
                Ok(s) if samples > 0 => self.settings = Some((s, samples)),
                Ok(_) => return self.refuse(FaultCode::BadSettings, 1, out),
                Err(_) => return self.refuse(FaultCode::BadSettings, 0, out),
            },
        }
        self.mode = Some(mode);
        let tick = self.dev.stats().ticks;
        let state = self.state;
        self.send(&DeviceToHost::State { state, tick }, out);
    }

    fn on_msg(&mut self, m: HostToDevice<'static>, out: &mut Vec<u8>, stats: &EmuStats) {
        match m {
            HostToDevice::Hello { .. } => self.hello(out),
            HostToDevice::Settings(_) => {}
            HostToDevice::Command(c) => self.on_command(c, out, stats),
            HostToDevice::Heartbeat { host_us } => {
                let rx_errors = self.dec.stats().errors() as u32;
                self.send(&DeviceToHost::Heartbeat { host_us, rx_errors }, out);
            }
            HostToDevice::Tick { seq } if self.cfg.free_clock_ppm.is_none() => {
                self.tick(seq, out, stats)
            }
            HostToDevice::Tick { .. } => {}
            HostToDevice::Torque {
                seq,
                torque_nm,
                enable,
            } => {
                if let Some((tick, rec)) = self.last {
                    if tick == seq && self.dev.state() == State::Host {
                        let u = if enable { torque_nm } else { 0.0 };
                        let _ = self.dev.host_torque(rec, u);
                        self.publish(stats);
                    }
                }
            }
            HostToDevice::SimRun { seq0 } => {
                if self.run.is_none() {
                    self.origin = seq0;
                }
            }
        }
    }

    fn on_command(&mut self, c: Command, out: &mut Vec<u8>, stats: &EmuStats) {
        use DeviceState::*;
        match (c, self.state) {
            (Command::Arm, Idle) if self.mode.is_some() => self.set_state(Armed, out, stats),
            (Command::Enable, Armed) => {
                let started = match (self.mode, &self.settings) {
                    (Some(RunMode::ControllerOnDevice), Some((s, n))) => {
                        let n = *n;
                        let r = self
                            .dev
                            .start_on_device(&s.controller, &s.nominal, &s.reference);
                        if r.is_ok() {
                            self.run = Some((0, n));
                            self.origin = None;
                        }
                        r
                    }
                    _ => self.dev.start_host(),
                };
                match started {
                    Ok(()) => self.set_state(Running, out, stats),
                    Err(e) => self.refuse(FaultCode::BadSettings, e_code(&e), out),
                }
            }
            (Command::Disable, Armed | Running | Idle) => {
                self.end_run(None, out);
                let _ = self.dev.stop();
                if self.cfg.home_when_disabled {
                    if let Ok(sim) = SimBoard::new(&self.plant, &[], self.ts_s) {
                        self.dev.board_mut().sim = sim;
                    }
                }
                self.set_state(Idle, out, stats);
            }
            (Command::Stop, Running) => {
                self.end_run(None, out);
                let _ = self.dev.stop();
                self.set_state(Armed, out, stats);
            }
            (Command::Reset, _) => {
                self.end_run(None, out);
                let _ = self.dev.stop();
                self.dev.clear_fault();
                self.mode = None;
                self.settings = None;
                self.fault_sent = false;
                self.set_state(Idle, out, stats);
            }
            _ => self.refuse(FaultCode::BadState, c as u32, out),
        }
    }

    fn end_run(&mut self, fault: Option<FaultCode>, out: &mut Vec<u8>) {
        if let Some((samples, _)) = self.run.take() {
            self.flush(out);
            let dropped = self.dev.telemetry().dropped() as u64;
            self.send(
                &DeviceToHost::RunEnd {
                    samples,
                    dropped,
                    fault,
                },
                out,
            );
        }
    }

    /// The world advances one sample per host tick, with the experiment's link disturbances
    /// from the run's first sample (as the offline simulation and the gateway's `SimRig`).
    fn advance(&mut self, tick: u64) {
        let link = match self.origin {
            Some(o) if tick >= o => {
                external_torque(&self.disturbances, (tick - o) as f64 * self.ts_s).link_nm
            }
            _ => 0.0,
        };
        let sim = &mut self.dev.board_mut().sim;
        if link != 0.0 {
            let _ = sim.push_link(link, 1);
        }
        sim.advance();
    }

    /// One sample: the world advances over the previous one, then the device ticks (reads the
    /// encoders, checks its limits and watchdog, steps the controller or settles the host's
    /// torque) and its record goes to the host.
    fn tick(&mut self, seq: u64, out: &mut Vec<u8>, stats: &EmuStats) {
        if let Some(prev) = self.prev_tick {
            if seq <= prev {
                return;
            }
            for t in prev..seq {
                self.advance(t);
            }
        }
        self.prev_tick = Some(seq);
        let r = self.dev.tick();
        stats.ticks.fetch_add(1, Relaxed);
        let counts = self.dev.board_mut().sim.read_encoders().unwrap_or_default();
        while let Some(rec) = self.dev.telemetry().pop() {
            self.last = Some((seq, rec.seq));
            self.record(seq, &rec, counts, out, stats);
        }
        if let Err(f) = r {
            self.on_fault(f, out, stats);
        }
        self.publish(stats);
    }

    fn record(&mut self, seq: u64, rec: &Record, c: Counts, out: &mut Vec<u8>, stats: &EmuStats) {
        match (self.run.as_mut(), self.dev.state()) {
            (Some((k, n)), State::OnDevice) => {
                if *k == 0 {
                    self.origin = Some(seq);
                }
                let s = TelemetrySample {
                    k: *k,
                    flags: rec.flags,
                    fault: rec.fault,
                    q1: c.motor as i64,
                    q2: c.link as i64,
                    u: rec.u,
                    u_ref: rec.u_ref,
                    dq1_est: rec.dq1_est,
                    dq2_est: rec.dq2_est,
                    d_matched: rec.tau_m_hat,
                    d_mismatched: rec.tau_mis_hat,
                    q1_ref: rec.q1_ref,
                    q2_ref: rec.q2_ref,
                    flat: rec.flat,
                };
                *k += 1;
                let done = *k >= *n;
                if self.batch.push(s).is_err() {
                    self.flush(out);
                    let _ = self.batch.push(s);
                }
                stats.telemetry.fetch_add(1, Relaxed);
                if self.batch.is_full() {
                    self.flush(out);
                }
                if done {
                    self.end_run(None, out);
                    let _ = self.dev.stop();
                    stats.runs.fetch_add(1, Relaxed);
                    self.set_state(DeviceState::Armed, out, stats);
                }
            }
            _ => self.send(
                &DeviceToHost::Meas(Meas {
                    seq,
                    q1: c.motor as i64,
                    q2: c.link as i64,
                    applied_bits: rec.u.to_bits(),
                }),
                out,
            ),
        }
    }

    fn on_fault(&mut self, f: Fault, out: &mut Vec<u8>, stats: &EmuStats) {
        if self.fault_sent {
            return;
        }
        self.fault_sent = true;
        let code = fault_code(f);
        self.end_run(Some(code), out);
        stats.faults.fetch_add(1, Relaxed);
        if f == Fault::Watchdog {
            stats.watchdog_trips.fetch_add(1, Relaxed);
        }
        self.state = DeviceState::Fault;
        let tick = self.dev.stats().ticks;
        self.send(&DeviceToHost::Fault { code, tick }, out);
        self.publish(stats);
    }

    fn flush(&mut self, out: &mut Vec<u8>) {
        if self.batch.is_empty() {
            return;
        }
        let b = self.batch;
        self.batch.clear();
        if self.encoding == TelemetryEncoding::Compact {
            let mut c = Batch::<CompactSample, TELEMETRY_BATCH>::new();
            for s in b.as_slice() {
                let _ = c.push(CompactSample::from(s));
            }
            self.send(&DeviceToHost::TelemetryCompact(c), out);
        } else {
            self.send(&DeviceToHost::Telemetry(b), out);
        }
    }

    /// Between reads: a device whose host went silent keeps its timer running. After a
    /// watchdog period without ticks, it ticks by itself (the world advances with the device's
    /// own torque) so that its watchdog trips, as on hardware.
    pub(crate) fn idle(&mut self, stats: &EmuStats) {
        if self.cfg.free_clock_ppm.is_some() {
            // Its own timer ticks anyway (`free_run`), which trips the watchdog.
            return;
        }
        let powered = matches!(self.dev.state(), State::OnDevice | State::Host);
        if powered && !self.cfg.watchdog.is_zero() && self.silent_for() > self.cfg.watchdog {
            let next = self.prev_tick.map_or(0, |p| p + 1);
            let mut sink = Vec::new();
            self.tick(next, &mut sink, stats);
            // Whoever reads after a replug sees the fault.
            self.pending.extend_from_slice(&sink);
        }
    }

    /// A free-running device: every tick its own timer has reached since the last call (its
    /// clock runs `free_clock_ppm` off the host's). Ticks late by a stall of this thread run
    /// back to back: the simulated world does not lose them.
    pub(crate) fn free_run(&mut self, out: &mut Vec<u8>, stats: &EmuStats) {
        let Some(ppm) = self.cfg.free_clock_ppm else {
            return;
        };
        let (t0, next) = self.clock;
        let due = (t0.elapsed().as_secs_f64() * (1.0 + ppm * 1e-6) / self.ts_s) as u64;
        for seq in next..due {
            self.tick(seq, out, stats);
        }
        self.clock.1 = due.max(next);
    }

    fn silent_for(&self) -> Duration {
        self.last_frame.elapsed()
    }

    /// Whatever is queued for the host.
    pub(crate) fn drain(&mut self, out: &mut Vec<u8>) {
        // A partial batch leaves with the read: host-clocked ticks come one by one.
        self.flush(out);
        out.append(&mut self.pending);
    }
}

/// The device crate's stable error number, as the `detail` of a refusal.
fn e_code(e: &sea_device::DeviceError) -> u32 {
    e.code() as u32
}

enum Owned {
    Settings(RunMode, u64, Vec<u8>),
    Other(HostToDevice<'static>),
}

fn owned_copy(m: HostToDevice<'_>) -> HostToDevice<'static> {
    match m {
        HostToDevice::Hello { protocol } => HostToDevice::Hello { protocol },
        HostToDevice::Settings(_) => HostToDevice::Heartbeat { host_us: 0 },
        HostToDevice::Command(c) => HostToDevice::Command(c),
        HostToDevice::Heartbeat { host_us } => HostToDevice::Heartbeat { host_us },
        HostToDevice::Tick { seq } => HostToDevice::Tick { seq },
        HostToDevice::Torque {
            seq,
            torque_nm,
            enable,
        } => HostToDevice::Torque {
            seq,
            torque_nm,
            enable,
        },
        HostToDevice::SimRun { seq0 } => HostToDevice::SimRun { seq0 },
    }
}
/// The emulated device's firmware version: the version of the gateway crate it is part of.
pub fn emulated_firmware_version() -> [u16; 3] {
    [
        env!("CARGO_PKG_VERSION_MAJOR"),
        env!("CARGO_PKG_VERSION_MINOR"),
        env!("CARGO_PKG_VERSION_PATCH"),
    ]
    .map(|v| v.parse().unwrap_or(0))
}
