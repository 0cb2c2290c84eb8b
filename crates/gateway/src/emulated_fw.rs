//! The emulated device's firmware logic: the device protocol's state machine, the watchdog, the
//! torque limit, and both run modes, over a truth-plant board. Host-clocked: one `Tick`, one
//! sample.

use crate::emulated::EmuStats;
use sea_core::experiment::{external_torque, Disturbance};
use sea_core::plant::{counts_to_rad, ExternalTorque, TruthPlant};
use sea_core::reference::Reference;
use sea_core::{Controller, Experiment, Measurement};
use sea_device_protocol::settings::RunSettings;
use sea_device_protocol::{
    caps, Batch, Command, Decoder, DeviceHello, DeviceState, DeviceToHost, Encoder, FaultCode,
    HostToDevice, Meas, RunMode, TelemetrySample, TELEMETRY_BATCH, VERSION,
};
use std::f64::consts::PI;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

/// Options of the emulated device.
#[derive(Debug, Clone)]
pub struct EmuConfig {
    /// Device id in the hello.
    pub device_id: String,
    /// Heartbeat watchdog.
    pub watchdog: Duration,
    /// Protocol version it claims (tests: another version must be refused).
    pub protocol: u8,
}

impl Default for EmuConfig {
    fn default() -> Self {
        Self {
            device_id: "sea-emu".into(),
            watchdog: Duration::from_millis(50),
            protocol: VERSION,
        }
    }
}

struct CodRun {
    ctl: Controller,
    reference: Reference,
    samples: u64,
    k: u64,
}

pub(crate) struct Firmware {
    cfg: EmuConfig,
    plant: TruthPlant,
    disturbances: Vec<Disturbance>,
    ts_s: f64,
    limit_nm: f64,
    mcpr: u32,
    lcpr: u32,
    state: DeviceState,
    mode: Option<RunMode>,
    settings: Option<(RunSettings, u64)>,
    run: Option<CodRun>,
    torque_nm: f64,
    host_torque_seq: Option<u64>,
    prev_tick: Option<u64>,
    cur_tick: u64,
    dist_seq0: Option<u64>,
    last_host: Instant,
    dec: Box<Decoder>,
    enc: Box<Encoder>,
    batch: Batch<TelemetrySample, TELEMETRY_BATCH>,
    dropped: u64,
    pending: Vec<u8>,
}

fn to_counts(q: f64, cpr: u32) -> i64 {
    (q * cpr as f64 / (2.0 * PI)).round() as i64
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
        Ok(Self {
            plant: TruthPlant::new(&p)?,
            disturbances: e.disturbances.clone(),
            ts_s: e.controller.ts_s,
            limit_nm: e.controller.torque_limit_nm,
            mcpr: p.motor_counts_per_rev,
            lcpr: p.link_counts_per_rev,
            cfg,
            state: DeviceState::Idle,
            mode: None,
            settings: None,
            run: None,
            torque_nm: 0.0,
            host_torque_seq: None,
            prev_tick: None,
            cur_tick: 0,
            dist_seq0: None,
            last_host: Instant::now(),
            dec: Box::new(Decoder::new()),
            enc: Box::new(Encoder::new()),
            batch: Batch::new(),
            dropped: 0,
            pending: Vec::new(),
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
            firmware: [0, 1, 0],
            capabilities: caps::CONTROLLER_ON_DEVICE
                | caps::HOST_IN_THE_LOOP
                | caps::EMULATED
                | caps::HOST_CLOCKED,
            ts_ns: (self.ts_s * 1e9).round() as u32,
            motor_counts_per_rev: self.mcpr,
            link_counts_per_rev: self.lcpr,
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

    fn set_state(&mut self, s: DeviceState, out: &mut Vec<u8>, stats: &EmuStats) {
        self.state = s;
        stats.state.store(s as u8, Relaxed);
        let powered = matches!(s, DeviceState::Armed | DeviceState::Running);
        stats.powered.store(powered, Relaxed);
        if !powered || s == DeviceState::Armed {
            self.torque_nm = 0.0;
        }
        stats.torque_bits.store(self.torque_nm.to_bits(), Relaxed);
        let tick = self.cur_tick;
        self.send(&DeviceToHost::State { state: s, tick }, out);
    }

    fn fault(&mut self, code: FaultCode, out: &mut Vec<u8>, stats: &EmuStats) {
        if let Some(r) = self.run.take() {
            self.flush(out, stats);
            let dropped = self.dropped;
            self.send(
                &DeviceToHost::RunEnd {
                    samples: r.k,
                    dropped,
                    fault: Some(code),
                },
                out,
            );
        }
        stats.faults.fetch_add(1, Relaxed);
        if code == FaultCode::Watchdog {
            stats.watchdog_trips.fetch_add(1, Relaxed);
        }
        self.set_state(DeviceState::Fault, out, stats);
        let tick = self.cur_tick;
        self.send(&DeviceToHost::Fault { code, tick }, out);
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
                    Owned::Settings(s.mode, s.samples, s.json.to_vec())
                }
                Some(Ok(m)) => Owned::Other(owned_copy(m)),
            };
            stats.rx_frames.fetch_add(1, Relaxed);
            self.last_host = Instant::now();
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
            RunMode::HostInTheLoop => {
                self.mode = Some(mode);
                self.settings = None;
            }
            RunMode::ControllerOnDevice => match RunSettings::from_json(json) {
                Ok(s) if s.controller.ts_s == self.ts_s && samples > 0 => {
                    if Controller::new(&s.controller, &s.nominal).is_err() {
                        return self.refuse(FaultCode::BadSettings, 2, out);
                    }
                    self.mode = Some(mode);
                    self.settings = Some((s, samples));
                }
                Ok(_) => return self.refuse(FaultCode::BadSettings, 1, out),
                Err(_) => return self.refuse(FaultCode::BadSettings, 0, out),
            },
        }
        let tick = self.cur_tick;
        self.send(
            &DeviceToHost::State {
                state: self.state,
                tick,
            },
            out,
        );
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
            HostToDevice::Tick { seq } => self.tick(seq, out, stats),
            HostToDevice::Torque {
                seq,
                torque_nm,
                enable,
            } => {
                if self.state == DeviceState::Running
                    && self.mode == Some(RunMode::HostInTheLoop)
                    && seq == self.cur_tick
                {
                    self.torque_nm = if enable && torque_nm.is_finite() {
                        torque_nm.clamp(-self.limit_nm, self.limit_nm)
                    } else {
                        0.0
                    };
                    self.host_torque_seq = Some(seq);
                    stats.torque_bits.store(self.torque_nm.to_bits(), Relaxed);
                }
            }
            HostToDevice::SimRun { seq0 } => self.dist_seq0 = seq0,
        }
    }

    fn on_command(&mut self, c: Command, out: &mut Vec<u8>, stats: &EmuStats) {
        use DeviceState::*;
        match (c, self.state) {
            (Command::Arm, Idle) if self.mode.is_some() => self.set_state(Armed, out, stats),
            (Command::Enable, Armed) => {
                if self.mode == Some(RunMode::ControllerOnDevice) {
                    let Some((s, samples)) = self.settings.clone() else {
                        return self.refuse(FaultCode::BadSettings, 3, out);
                    };
                    let Ok(ctl) = Controller::new(&s.controller, &s.nominal) else {
                        return self.refuse(FaultCode::BadSettings, 2, out);
                    };
                    self.run = Some(CodRun {
                        ctl,
                        reference: s.reference,
                        samples,
                        k: 0,
                    });
                    self.dropped = 0;
                }
                self.set_state(Running, out, stats);
            }
            (Command::Disable, Armed | Running | Idle) => {
                self.end_run(out, stats);
                self.set_state(Idle, out, stats);
            }
            (Command::Stop, Running) => {
                self.end_run(out, stats);
                self.set_state(Armed, out, stats);
            }
            (Command::Reset, _) => {
                self.end_run(out, stats);
                self.mode = None;
                self.settings = None;
                self.set_state(Idle, out, stats);
            }
            _ => self.refuse(FaultCode::BadState, c as u32, out),
        }
    }

    fn end_run(&mut self, out: &mut Vec<u8>, stats: &EmuStats) {
        if let Some(r) = self.run.take() {
            self.flush(out, stats);
            let dropped = self.dropped;
            self.send(
                &DeviceToHost::RunEnd {
                    samples: r.k,
                    dropped,
                    fault: None,
                },
                out,
            );
        }
    }

    fn external(&self, tick: u64) -> ExternalTorque {
        let seq0 = match (&self.run, self.dist_seq0) {
            (Some(r), _) => Some(self.cur_tick - r.k),
            (None, s) => s,
        };
        match seq0 {
            Some(s0) if tick >= s0 => {
                external_torque(&self.disturbances, (tick - s0) as f64 * self.ts_s)
            }
            _ => ExternalTorque::default(),
        }
    }

    /// One sample: advance the board over the previous sample, read the encoders, then either
    /// step the controller (controller-on-device) or report the counts (host-in-the-loop).
    fn tick(&mut self, seq: u64, out: &mut Vec<u8>, stats: &EmuStats) {
        if let Some(prev) = self.prev_tick {
            if seq <= prev {
                return;
            }
            let powered = matches!(self.state, DeviceState::Armed | DeviceState::Running);
            let u = if powered { self.torque_nm } else { 0.0 };
            let ext = self.external(prev);
            for _ in prev..seq {
                self.plant.advance(u, &ext, self.ts_s);
            }
            // Host-in-the-loop: a sample without its torque holds it once, then zero.
            if self.mode == Some(RunMode::HostInTheLoop)
                && self.host_torque_seq.is_none_or(|s| s + 1 < seq)
            {
                self.torque_nm = 0.0;
            }
        }
        self.prev_tick = Some(seq);
        self.cur_tick = seq;
        stats.ticks.fetch_add(1, Relaxed);
        let s = self.plant.sense();
        let (q1, q2) = (to_counts(s.q1, self.mcpr), to_counts(s.q2, self.lcpr));
        let applied = self.torque_nm;
        if self.state == DeviceState::Running && self.run.is_some() {
            self.step_controller(q1, q2, out, stats);
        } else {
            self.send(
                &DeviceToHost::Meas(Meas {
                    seq,
                    q1,
                    q2,
                    applied_bits: applied.to_bits(),
                }),
                out,
            );
        }
        stats.torque_bits.store(self.torque_nm.to_bits(), Relaxed);
    }

    fn step_controller(&mut self, q1c: i64, q2c: i64, out: &mut Vec<u8>, stats: &EmuStats) {
        let (mcpr, lcpr, ts, lim) = (self.mcpr, self.lcpr, self.ts_s, self.limit_nm);
        let Some(r) = self.run.as_mut() else {
            return;
        };
        let m = Measurement {
            q1: counts_to_rad(q1c, mcpr),
            q2: counts_to_rad(q2c, lcpr),
            dq1: 0.0,
            dq2: 0.0,
        };
        if r.k == 0 {
            r.ctl.reset(&m);
        }
        let rv = r.reference.eval(r.k as f64 * ts);
        let o = r.ctl.step(&m, &rv);
        let sample = TelemetrySample {
            k: r.k,
            q1: q1c,
            q2: q2c,
            r: rv[0],
            dq1: o.x[1],
            dq2: o.x[3],
            q1_ref: o.x_ref[0],
            q2_ref: o.x_ref[2],
            u: o.u,
            u_ref: o.u_ref,
            d_matched: o.estimate.matched[0],
            d_mismatched: o.estimate.mismatched[0],
            spring_force: o.spring_force,
            flat: o.flat[0],
        };
        r.k += 1;
        let (done, fault) = (r.k >= r.samples, o.fault);
        self.torque_nm = if fault { 0.0 } else { o.u.clamp(-lim, lim) };
        if self.batch.push(sample).is_err() {
            self.dropped += 1;
        }
        stats.telemetry.fetch_add(1, Relaxed);
        if self.batch.is_full() {
            self.flush(out, stats);
        }
        if fault {
            self.fault(FaultCode::NotFinite, out, stats);
        } else if done {
            self.end_run(out, stats);
            stats.runs.fetch_add(1, Relaxed);
            self.set_state(DeviceState::Armed, out, stats);
        }
    }

    fn flush(&mut self, out: &mut Vec<u8>, _stats: &EmuStats) {
        if self.batch.is_empty() {
            return;
        }
        let b = self.batch;
        self.batch.clear();
        self.send(&DeviceToHost::Telemetry(b), out);
    }

    /// Between reads: the watchdog, and telemetry that waited long enough.
    pub(crate) fn idle(&mut self, stats: &EmuStats) {
        if matches!(self.state, DeviceState::Armed | DeviceState::Running)
            && self.last_host.elapsed() > self.cfg.watchdog
        {
            let mut sink = Vec::new();
            self.fault(FaultCode::Watchdog, &mut sink, stats);
            self.pending.extend_from_slice(&sink);
        }
    }

    /// Whatever is queued for the host.
    pub(crate) fn drain(&mut self, out: &mut Vec<u8>, stats: &EmuStats) {
        // A partial batch leaves with the next read: host-clocked ticks come in bursts.
        self.flush(out, stats);
        out.append(&mut self.pending);
    }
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
