//! The device side of the device protocol (`docs/device-protocol.md`): bytes from the host in,
//! frames to the host out, around one [`Device`]. One implementation for every firmware: the
//! gateway's emulated device runs it on the truth plant behind a pseudo-terminal, the QEMU
//! firmware on its UART, a real board's firmware on its USB CDC or UART.
//!
//! ```text
//! link RX bytes --receive()--> decoder -> Hello / Settings / Command / Heartbeat / Tick / Torque
//!                                              |            (the state machine: machine.rs)
//! timer (1/Ts) --timer_tick()--> world advances, Device::tick --> Meas | Telemetry batch --> Sink
//! ```
//!
//! Driven by the board's tick ([`Firmware::timer_tick`], a free-running device) or by the host's
//! `Tick` frames (a host-clocked device, [`FirmwareConfig::host_clocked`]). Frames leave through
//! a [`Sink`] the caller provides (a byte ring the UART drains, or a buffer written to a pty).
//!
//! What it must never do: allocate outside a run's start (the settings' JSON is parsed and the
//! controller built when they arrive and at `Enable`; every other frame, every tick and every
//! reply is fixed-size), block, or format a string.

mod blackbox;
mod machine;

pub use blackbox::BLACKBOX_RECORDS;
pub use machine::{next_state, on_command, Step};

use blackbox::BlackBox;

use crate::board::Board;
use crate::device::{Device, State};
use crate::error::{DeviceError, Fault};
use crate::telemetry::Record;
use sea_device_protocol::settings::RunSettings;
use sea_device_protocol::{
    caps, Batch, BlackBoxRecord, Command, CompactSample, Decoder, DeviceHello, DeviceState,
    DeviceToHost, Encoder, FaultCode, HostToDevice, Meas, RunMode, TelemetryEncoding,
    TelemetrySample, TELEMETRY_BATCH, VERSION,
};

/// Where the firmware's frames go. A frame is whole or not at all: a sink without room for it
/// returns `false` and the firmware counts it ([`Counters::tx_dropped`]); it never waits.
pub trait Sink {
    /// Queues one encoded frame (delimiter included); `false` if it does not fit.
    fn put(&mut self, frame: &[u8]) -> bool;
    /// Bytes that fit now (the black box leaves [`BLACKBOX_RESERVE`] of them to the replies).
    fn room(&self) -> usize {
        usize::MAX
    }
}

/// Bytes of a sink a black-box chunk leaves free, so that the replies to the host's frames
/// (states, refusals, heartbeats) are never dropped for the black box.
pub const BLACKBOX_RESERVE: usize = 512;

impl<const M: usize> Sink for heapless::Deque<u8, M> {
    fn put(&mut self, frame: &[u8]) -> bool {
        if M - self.len() < frame.len() {
            return false;
        }
        for &b in frame {
            // Cannot fail: room was checked.
            let _ = self.push_back(b);
        }
        true
    }
    fn room(&self) -> usize {
        M - self.len()
    }
}

impl Sink for alloc::vec::Vec<u8> {
    fn put(&mut self, frame: &[u8]) -> bool {
        self.extend_from_slice(frame);
        true
    }
}

/// Who the firmware says it is, and how it is clocked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FirmwareConfig {
    /// `device_id` of the hello: the board's name and build (at most 32 bytes).
    pub device_id: heapless::String<32>,
    /// `firmware` of the hello: `[major, minor, patch]`.
    pub firmware: [u16; 3],
    /// Protocol version it claims (tests: [`VERSION`] unless a test wants another one refused).
    pub protocol: u8,
    /// Ticks on the host's `Tick` frames (capability `HOST_CLOCKED`) instead of its own timer.
    pub host_clocked: bool,
    /// Its board is simulated (capability `EMULATED`: `SimRun` is honoured).
    pub emulated: bool,
    /// The world goes back to rest at every `Disable` ([`Board::home`]).
    pub home_when_disabled: bool,
}

impl FirmwareConfig {
    /// A firmware called `device_id` (cut to 32 bytes), version `firmware`, on its own timer.
    pub fn new(device_id: &str, firmware: [u16; 3]) -> Self {
        let mut id = heapless::String::new();
        for c in device_id.chars() {
            if id.push(c).is_err() {
                break;
            }
        }
        Self {
            device_id: id,
            firmware,
            protocol: VERSION,
            host_clocked: false,
            emulated: false,
            home_when_disabled: false,
        }
    }

    fn capabilities(&self) -> u32 {
        let mut c = caps::CONTROLLER_ON_DEVICE | caps::HOST_IN_THE_LOOP | caps::COMPACT_TELEMETRY;
        if self.emulated {
            c |= caps::EMULATED;
        }
        if self.host_clocked {
            c |= caps::HOST_CLOCKED;
        }
        c
    }
}

/// What the firmware has done (cumulative).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Valid frames received.
    pub rx_frames: u64,
    /// Frames dropped by the decoder (noise, bad CRC, truncated, another version, malformed).
    pub rx_errors: u64,
    /// Telemetry samples produced.
    pub telemetry: u64,
    /// Runs that ran to their length.
    pub runs: u64,
    /// Faults entered.
    pub faults: u64,
    /// Of which watchdog trips.
    pub watchdog_trips: u64,
    /// Frames the sink had no room for.
    pub tx_dropped: u64,
    /// Board µs of the last valid host frame.
    pub last_frame_us: u64,
    /// Board µs and tick of the last fault (watchdog time = `fault_us - last_frame_us`).
    pub fault_at: Option<(u64, u64)>,
}

/// The run the settings describe.
#[derive(Debug, Clone)]
enum Run {
    Host,
    OnDevice(RunSettings, u64),
}

/// The device side of the protocol on board `B`, with a telemetry ring of `N` records.
pub struct Firmware<B: Board, const N: usize> {
    dec: Decoder,
    core: Core<B, N>,
}

/// Everything but the decoder (a received message borrows the decoder's buffer while the rest
/// handles it).
struct Core<B: Board, const N: usize> {
    cfg: FirmwareConfig,
    dev: Device<B, N>,
    enc: Encoder,
    state: DeviceState,
    settings: Option<Run>,
    encoding: TelemetryEncoding,
    /// Samples of the running controller-on-device run, and its length.
    run: Option<(u64, u64)>,
    /// Sample number (host's or own) at which the run's time is 0 (disturbances).
    origin: Option<u64>,
    prev_seq: Option<u64>,
    /// The next own sample number (free-running).
    next_seq: u64,
    /// The sample number and the device's record number of the last sample.
    last: Option<(u64, u32)>,
    batch: Batch<TelemetrySample, TELEMETRY_BATCH>,
    fault_sent: bool,
    counters: Counters,
    /// The last records before a fault.
    blackbox: BlackBox,
}

impl<B: Board, const N: usize> Firmware<B, N> {
    /// The firmware around `dev` (idle, power off).
    pub fn new(dev: Device<B, N>, cfg: FirmwareConfig) -> Self {
        Self {
            dec: Decoder::new(),
            core: Core {
                cfg,
                dev,
                enc: Encoder::new(),
                state: DeviceState::Idle,
                settings: None,
                encoding: TelemetryEncoding::Full,
                run: None,
                origin: None,
                prev_seq: None,
                next_seq: 0,
                last: None,
                batch: Batch::new(),
                fault_sent: false,
                counters: Counters::default(),
                blackbox: BlackBox::new(),
            },
        }
    }

    /// Bytes from the host: every frame they complete is handled at once (its replies go to
    /// `out`). Invalid frames are counted and dropped; the next one after a delimiter decodes.
    pub fn receive(&mut self, bytes: &[u8], out: &mut impl Sink) {
        for &b in bytes {
            let r = self.dec.push_msg::<HostToDevice>(b);
            let c = &mut self.core;
            if let Some(Ok(m)) = r {
                c.counters.rx_frames += 1;
                c.dev.heartbeat();
                c.counters.last_frame_us = c.dev.board_mut().now_us();
                c.on_msg(m, out);
                c.send_blackbox(out);
            }
            self.core.counters.rx_errors = self.dec.stats().errors();
        }
    }

    /// One period of the board's timer. A free-running device takes its next sample; a
    /// host-clocked one only checks whether its host went silent (then it samples by itself, so
    /// that its watchdog trips as a timer-driven device's would).
    pub fn timer_tick(&mut self, out: &mut impl Sink) {
        let c = &mut self.core;
        c.send_blackbox(out);
        if !c.cfg.host_clocked {
            let seq = c.next_seq;
            return c.sample(seq, out);
        }
        let powered = matches!(c.dev.state(), State::OnDevice | State::Host);
        let watchdog_us = (c.dev.config().heartbeat_timeout_s * 1e6) as u64;
        let silent = c
            .dev
            .board_mut()
            .now_us()
            .saturating_sub(c.counters.last_frame_us);
        if powered && watchdog_us > 0 && silent > watchdog_us {
            let next = c.prev_seq.map_or(0, |p| p + 1);
            c.sample(next, out);
        }
    }

    /// Sends the partial telemetry batch (a host-clocked device after the host's ticks of one
    /// read; every device sends a full batch at once, and the rest at a run's end).
    pub fn flush(&mut self, out: &mut impl Sink) {
        self.core.flush(out);
    }

    /// The protocol state.
    pub fn state(&self) -> DeviceState {
        self.core.state
    }
    /// Counters.
    pub fn counters(&self) -> Counters {
        self.core.counters
    }
    /// The device.
    pub fn device(&self) -> &Device<B, N> {
        &self.core.dev
    }
    /// The device, mutably (e.g. its board).
    pub fn device_mut(&mut self) -> &mut Device<B, N> {
        &mut self.core.dev
    }
    /// The configuration.
    pub fn config(&self) -> &FirmwareConfig {
        &self.core.cfg
    }
    /// Records in the fault black box (at most [`BLACKBOX_RECORDS`]).
    pub fn blackbox_len(&self) -> usize {
        self.core.blackbox.len()
    }
    /// The black box still has chunks to send (they leave as the sink has room, at the next
    /// [`Firmware::timer_tick`] or received frame).
    pub fn blackbox_pending(&self) -> bool {
        self.core.blackbox.pending().is_some()
    }
}

impl<B: Board, const N: usize> Core<B, N> {
    fn send(&mut self, m: &DeviceToHost<'_>, out: &mut impl Sink) {
        if let Ok(f) = self.enc.encode(m) {
            if !out.put(f) {
                self.counters.tx_dropped += 1;
            }
        }
    }

    /// Sends the black box's chunks while the sink has room for them.
    fn send_blackbox(&mut self, out: &mut impl Sink) {
        while let Some(c) = self.blackbox.pending() {
            match self.enc.encode(&DeviceToHost::BlackBox(c)) {
                Ok(f) if out.room() < f.len().saturating_add(BLACKBOX_RESERVE) => return,
                Ok(f) if !out.put(f) => return,
                // Sent, or cannot be encoded (not for a chunk of this size): the next one.
                _ => self.blackbox.advance(),
            }
        }
    }

    fn hello(&mut self, out: &mut impl Sink) {
        let d = *self.dev.config();
        // A copy (32 bytes on the stack): the hello borrows it while `send` borrows `self`.
        let id = self.cfg.device_id.clone();
        let h = DeviceToHost::Hello(DeviceHello {
            protocol: self.cfg.protocol,
            device_id: id.as_str(),
            firmware: self.cfg.firmware,
            capabilities: self.cfg.capabilities(),
            ts_ns: sea_core::math::round(d.ts_s * 1e9) as u32,
            motor_counts_per_rev: d.motor_counts_per_rev,
            link_counts_per_rev: d.link_counts_per_rev,
            torque_limit_nm: d.torque_limit_nm,
            watchdog_ms: sea_core::math::round(d.heartbeat_timeout_s * 1e3) as u32,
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
                    if !out.put(&o[..n]) {
                        self.counters.tx_dropped += 1;
                    }
                }
            }
        }
        if self.state == DeviceState::Fault {
            // A host that (re)connects learns at once that the device is latched.
            let tick = self.dev.stats().ticks;
            self.send(
                &DeviceToHost::State {
                    state: self.state,
                    tick,
                },
                out,
            );
            // And what led to it (a restarted host may have missed it).
            self.blackbox.resend();
            self.send_blackbox(out);
        }
    }

    fn set_state(&mut self, s: DeviceState, out: &mut impl Sink) {
        self.state = s;
        let tick = self.dev.stats().ticks;
        self.send(&DeviceToHost::State { state: s, tick }, out);
    }

    fn refuse(&mut self, code: FaultCode, detail: u32, out: &mut impl Sink) {
        self.send(&DeviceToHost::Refused { code, detail }, out);
    }

    fn on_msg(&mut self, m: HostToDevice<'_>, out: &mut impl Sink) {
        match m {
            HostToDevice::Hello { .. } => {
                if self.cfg.host_clocked {
                    // A new session numbers its ticks afresh (a restarted gateway from 0): the
                    // next `Tick` is a sample whatever its number.
                    self.prev_seq = None;
                }
                self.hello(out)
            }
            HostToDevice::Settings(s) => {
                self.encoding = s.telemetry;
                self.on_settings(s.mode, s.samples, s.json, out)
            }
            HostToDevice::Command(c) => self.on_command(c, out),
            HostToDevice::Heartbeat { host_us } => {
                let rx_errors = self.counters.rx_errors as u32;
                self.send(&DeviceToHost::Heartbeat { host_us, rx_errors }, out);
            }
            HostToDevice::Tick { seq } if self.cfg.host_clocked => self.sample(seq, out),
            HostToDevice::Tick { .. } => {}
            HostToDevice::Torque {
                seq,
                torque_nm,
                enable,
            } => {
                if let Some((s, rec)) = self.last {
                    if s == seq && self.dev.state() == State::Host {
                        let u = if enable { torque_nm } else { 0.0 };
                        let _ = self.dev.host_torque(rec, u);
                    }
                }
            }
            HostToDevice::SimRun { seq0 } => {
                if self.cfg.emulated && self.run.is_none() {
                    self.origin = seq0;
                }
            }
        }
    }

    fn on_settings(&mut self, mode: RunMode, samples: u64, json: &[u8], out: &mut impl Sink) {
        if self.state != DeviceState::Idle {
            return self.refuse(FaultCode::BadState, 0, out);
        }
        self.settings = Some(match mode {
            RunMode::HostInTheLoop => Run::Host,
            RunMode::ControllerOnDevice => match RunSettings::from_json(json) {
                Ok(s) if samples > 0 => Run::OnDevice(s, samples),
                Ok(_) => return self.refuse(FaultCode::BadSettings, 1, out),
                Err(_) => return self.refuse(FaultCode::BadSettings, 0, out),
            },
        });
        let tick = self.dev.stats().ticks;
        let state = self.state;
        self.send(&DeviceToHost::State { state, tick }, out);
    }

    fn on_command(&mut self, c: Command, out: &mut impl Sink) {
        let step = on_command(self.state, self.settings.is_some(), c);
        match step {
            Step::Refuse => return self.refuse(FaultCode::BadState, c as u32, out),
            Step::Arm => {}
            Step::Start => {
                if let Err(e) = self.start() {
                    return self.refuse(FaultCode::BadSettings, e.code() as u32, out);
                }
            }
            Step::Disable => {
                self.end_run(None, out);
                let _ = self.dev.stop();
                if self.cfg.home_when_disabled {
                    self.dev.board_mut().home();
                }
            }
            Step::Stop => {
                self.end_run(None, out);
                let _ = self.dev.stop();
            }
            Step::Reset => {
                self.end_run(None, out);
                let _ = self.dev.stop();
                self.dev.clear_fault();
                self.settings = None;
                self.fault_sent = false;
                self.blackbox.clear();
            }
        }
        self.set_state(next_state(self.state, step), out);
    }

    fn start(&mut self) -> Result<(), DeviceError> {
        match &self.settings {
            Some(Run::OnDevice(s, n)) => {
                let n = *n;
                self.dev
                    .start_on_device(&s.controller, &s.nominal, &s.reference)?;
                self.run = Some((0, n));
                self.origin = None;
                Ok(())
            }
            _ => self.dev.start_host(),
        }
    }

    fn end_run(&mut self, fault: Option<FaultCode>, out: &mut impl Sink) {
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

    /// One sample numbered `seq` (the host's `Tick`, or the device's own count): the world
    /// advances over the samples since the previous one (a simulated board; hardware moves by
    /// itself), then the device ticks (encoders, limits, watchdog, controller or host torque)
    /// and its record goes to the host.
    fn sample(&mut self, seq: u64, out: &mut impl Sink) {
        if let Some(prev) = self.prev_seq {
            if seq <= prev {
                return;
            }
            for t in prev..seq {
                let run_sample = self.origin.and_then(|o| t.checked_sub(o));
                self.dev.board_mut().advance_world(run_sample);
            }
        }
        self.prev_seq = Some(seq);
        self.next_seq = seq + 1;
        let r = self.dev.tick();
        while let Some(rec) = self.dev.telemetry().pop() {
            self.last = Some((seq, rec.seq));
            self.record(seq, &rec, out);
        }
        if let Err(f) = r {
            self.on_fault(f, out);
        }
    }

    fn record(&mut self, seq: u64, rec: &Record, out: &mut impl Sink) {
        let [q1, q2] = self.dev.counts();
        self.blackbox.push(BlackBoxRecord {
            tick: self.dev.stats().ticks,
            flags: rec.flags,
            fault: rec.fault,
            q1,
            q2,
            u: rec.u,
            u_ref: rec.u_ref as f32,
            d_matched: rec.tau_m_hat as f32,
            d_mismatched: rec.tau_mis_hat as f32,
        });
        match (self.run.as_mut(), self.dev.state()) {
            (Some((k, n)), State::OnDevice) => {
                if *k == 0 {
                    self.origin = Some(seq);
                }
                let s = TelemetrySample {
                    k: *k,
                    flags: rec.flags,
                    fault: rec.fault,
                    q1,
                    q2,
                    u: rec.u,
                    u_ref: rec.u_ref,
                    dq1_est: rec.dq1_est,
                    dq2_est: rec.dq2_est,
                    tau_m_hat: rec.tau_m_hat,
                    tau_mis_hat: rec.tau_mis_hat,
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
                self.counters.telemetry += 1;
                if self.batch.is_full() {
                    self.flush(out);
                }
                if done {
                    self.end_run(None, out);
                    let _ = self.dev.stop();
                    self.counters.runs += 1;
                    self.set_state(DeviceState::Armed, out);
                }
            }
            _ => self.send(
                &DeviceToHost::Meas(Meas {
                    seq,
                    q1,
                    q2,
                    applied_bits: rec.u.to_bits(),
                }),
                out,
            ),
        }
    }

    fn on_fault(&mut self, f: Fault, out: &mut impl Sink) {
        if self.fault_sent {
            return;
        }
        self.fault_sent = true;
        let code = fault_code(f);
        self.end_run(Some(code), out);
        self.counters.faults += 1;
        if f == Fault::Watchdog {
            self.counters.watchdog_trips += 1;
        }
        let tick = self.dev.stats().ticks;
        self.counters.fault_at = Some((self.dev.board_mut().now_us(), tick));
        self.state = DeviceState::Fault;
        self.send(&DeviceToHost::Fault { code, tick }, out);
        self.blackbox.freeze(code, tick);
        self.send_blackbox(out);
    }

    fn flush(&mut self, out: &mut impl Sink) {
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
}

/// The wire's code of a device fault.
pub fn fault_code(f: Fault) -> FaultCode {
    match f {
        Fault::Watchdog => FaultCode::Watchdog,
        Fault::PositionLimit => FaultCode::PositionLimit,
        Fault::VelocityLimit => FaultCode::VelocityLimit,
        Fault::NonFiniteTorque => FaultCode::NotFinite,
        Fault::EncoderRead | Fault::TorqueWrite => FaultCode::Board,
    }
}

#[cfg(test)]
mod tests;
