//! `--rig serial:PATH`: a device behind a byte stream, as a [`Rig`] (host-in-the-loop: the
//! server's loop steps the controller; the device sends its encoder counts each sample and
//! applies the `Torque` of that sample; controller-on-device: it streams its telemetry). A
//! host-clocked device (the emulated one) samples when the gateway's tick sends `Tick`; any other
//! device ticks on its own timer, and the gateway takes its samples as they come
//! ([`Overrun::RigClock`]: the device's clock paces the gateway's loop).
//!
//! Behind a free-running device the rig never acts on stale data: each read takes everything
//! the device has sent and keeps the newest measurement, counting the samples it skipped
//! ([`Rig::take_skipped`]: the pacing loop's sequence jumps with the device's numbers, so the
//! server sees the gap and faults a run it cannot keep up with). A controller-on-device run's
//! telemetry is the record: every sample is forwarded, without waiting for the server's command
//! of each ([`Rig::backlog`]), and a sample older than the measurement timeout faults the run.
//!
//! Errors: a lost port, a measurement that does not come within `meas_timeout` (host-clocked:
//! of the `Tick`; free-running: no new sample number for `Ts + meas_timeout` after the newest
//! one arrived, by the reader's arrival stamps, however late the pacing thread looks), or a
//! fault the device reports make the call fail, so the gateway faults (zero torque, power stage
//! off, `fault` to the server). Reconnection: unless `--no-reconnect`, a thread reopens the path
//! every [`RECONNECT_EVERY`] until the device says hello again (a device with different encoders
//! or sample time is refused) and brings it to `idle` ([`DeviceLink::settle`]).
//!
//! Commands follow the device's state machine (docs/device-protocol.md): `Reset` only to leave
//! `fault`; `Disable` once per power-off, repeated at most every [`DISABLE_RESEND`] while the
//! device has not confirmed it (a dropped frame must not leave the power stage on); during a
//! controller-on-device run no `Torque`, only `Heartbeat`s when nothing else was sent for
//! [`SerialRig::heartbeat_every`].

use crate::rig::{Counts, Overrun, Rig, RigError};
use crate::serial::{DeviceInfo, DeviceLink, LinkStats, SerialSpec};
use sea_device_protocol::{caps, Command, DeviceState, HostToDevice, Meas, TelemetrySample};
use sea_protocol::gateway::RunMode as RunModeChoice;
use sea_protocol::gateway::{DeviceOut, LinkCounters, RigInfo, RigKind, RunInfo};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

mod blackbox;
mod device;
mod read;
mod reconnect;

use reconnect::connect;

/// How often a lost device is looked for again.
pub const RECONNECT_EVERY: Duration = Duration::from_millis(200);
/// While the device has not confirmed a `Disable` (its `State` idle, or a fault), it is sent
/// again at most this often: a frame lost on the line must not leave the power stage on, and a
/// faulted or mute device must not get one per sample.
pub const DISABLE_RESEND: Duration = Duration::from_millis(200);

/// Options of a serial rig.
#[derive(Debug, Clone)]
pub struct SerialRigConfig {
    /// Where the device is.
    pub spec: SerialSpec,
    /// Reopen the port after it was lost.
    pub reconnect: bool,
    /// How long the rig may go without a fresh measurement from the device (host-clocked: after
    /// its `Tick`; free-running: after the newest sample's arrival, plus one `Ts`): a property
    /// of the link, from the spec (`timeout_ms=`, else [`crate::serial::LinkKind`]'s default);
    /// the emulated device's arm uses 1 s unless `timeout_ms=` is given.
    pub meas_timeout: Duration,
    /// Rig name (default: the device id).
    pub name: Option<String>,
    /// A run that names no mode runs its controller on the device (controller-on-device, the
    /// default for serial) rather than in the server's loop (host-in-the-loop). Either way a
    /// run may choose the other mode (`start_run`'s `run_mode`) if the device offers it.
    pub controller_on_device: bool,
}

impl SerialRigConfig {
    /// Defaults for `spec`: reconnect, the link's measurement timeout.
    pub fn new(spec: SerialSpec) -> Self {
        Self {
            meas_timeout: spec.meas_timeout(),
            spec,
            reconnect: true,
            name: None,
            controller_on_device: true,
        }
    }
}

/// What the serial rig has seen (shared with whoever runs the gateway).
#[derive(Debug, Default)]
pub struct SerialHealth {
    /// A device is connected.
    pub connected: AtomicBool,
    /// The device was lost and reconnection is off: the gateway should exit with an error.
    pub gone: AtomicBool,
    /// Times the link was lost.
    pub lost: AtomicU64,
    /// Ticks whose measurement did not arrive in time.
    pub meas_timeouts: AtomicU64,
    /// Device samples skipped: the rig was behind a free-running device and took the newest.
    pub skipped: AtomicU64,
    /// Faults the device reported (watchdog, limits).
    pub device_faults: AtomicU64,
    /// Whole fault black boxes received from the device.
    pub blackboxes: AtomicU64,
    /// The last reason the link was lost or refused.
    pub last_error: Mutex<String>,
}

/// A device behind a serial port, host-in-the-loop.
pub struct SerialRig {
    cfg: SerialRigConfig,
    link: Option<DeviceLink>,
    dev: DeviceInfo,
    info: RigInfo,
    stats: Arc<LinkStats>,
    health: Arc<SerialHealth>,
    seq: u64,
    /// The device's own number of the last sample read (a free-running device numbers its
    /// samples itself; host-clocked: the gateway's `seq`).
    dev_seq: u64,
    /// A sample has been read on this connection (`dev_seq` means something).
    dev_seq_known: bool,
    /// When the newest sample the device sent arrived (the reader's stamp).
    fresh_at: Instant,
    /// The `fresh_at` of the silence last counted as a timeout (a free-running device's
    /// silence is one trip, however many ticks fail during it).
    tripped: Option<Instant>,
    /// The newest measurement not yet read (free-running).
    newest: Option<Meas>,
    /// Device samples skipped by the last read, for [`Rig::take_skipped`].
    skipped: u64,
    /// The device ticks on its own timer (its hello lacks `HOST_CLOCKED`).
    free: bool,
    last: Counts,
    /// A controller-on-device run is going on the device.
    cod: bool,
    /// Telemetry samples not yet forwarded, with their arrival.
    samples: VecDeque<(Instant, TelemetrySample)>,
    out: Option<DeviceOut>,
    enabled: bool,
    /// The device's state as it last reported it (`State`, `Fault`, `RunEnd`).
    state: DeviceState,
    /// The last `Disable` sent since the last power-on command, and whether the device has
    /// confirmed it since (reported idle or fault); `None`: the power stage may be on.
    off: Option<(Instant, bool)>,
    /// When the last frame went to the device (heartbeats fill the gaps).
    last_tx: Instant,
    /// When the rig was opened (the heartbeat's clock).
    opened: Instant,
    reconnector: Option<mpsc::Receiver<(DeviceLink, DeviceInfo)>>,
    stop: Arc<AtomicBool>,
    /// The device's black box being received.
    bb_in: blackbox::Incoming,
    /// Its parts for the server, not yet taken.
    bb_out: VecDeque<sea_protocol::gateway::BlackBox>,
}

impl SerialRig {
    /// Opens the device and shakes hands (errors: no device, no hello, another version).
    pub fn open(cfg: SerialRigConfig) -> anyhow::Result<Self> {
        let stats = Arc::new(LinkStats::default());
        let (link, dev) = connect(&cfg.spec, &stats)?;
        let info = RigInfo {
            name: cfg.name.clone().unwrap_or_else(|| dev.device_id.clone()),
            kind: if dev.has(caps::EMULATED) {
                RigKind::Sim
            } else {
                RigKind::Hardware
            },
            motor_counts_per_rev: dev.motor_counts_per_rev,
            link_counts_per_rev: dev.link_counts_per_rev,
            ts_s: dev.ts_s,
            torque_limit_nm: dev.torque_limit_nm,
            watchdog_s: dev.watchdog_s,
            firmware: Some(dev.firmware_version()),
        };
        use sea_protocol::Validate;
        info.validate()
            .map_err(|e| anyhow::anyhow!("device hello: {}", e.message))?;
        if !dev.has(caps::HOST_IN_THE_LOOP) {
            anyhow::bail!("the device does not offer host-in-the-loop runs");
        }
        let health = Arc::new(SerialHealth::default());
        health.connected.store(true, Relaxed);
        let free = !dev.has(caps::HOST_CLOCKED);
        let now = Instant::now();
        let mut rig = Self {
            cfg,
            link: Some(link),
            dev_seq: 0,
            dev_seq_known: false,
            fresh_at: now,
            tripped: None,
            newest: None,
            skipped: 0,
            free,
            dev,
            info,
            stats,
            health,
            seq: 0,
            last: Counts::default(),
            cod: false,
            samples: VecDeque::new(),
            out: None,
            enabled: false,
            state: DeviceState::Idle,
            off: Some((now, true)),
            last_tx: now,
            opened: now,
            reconnector: None,
            stop: Arc::new(AtomicBool::new(false)),
            bb_in: Default::default(),
            bb_out: VecDeque::new(),
        };
        rig.take_early_blackbox();
        rig.host_settings()?;
        Ok(rig)
    }

    /// How often a heartbeat goes to the device when nothing else does: a quarter of its
    /// watchdog, within 1..=100 ms (100 ms for a device without one).
    pub fn heartbeat_every(&self) -> Duration {
        let w = Duration::from_secs_f64(self.dev.watchdog_s);
        if w.is_zero() {
            return Duration::from_millis(100);
        }
        (w / 4).clamp(Duration::from_millis(1), Duration::from_millis(100))
    }

    /// The rig's link counters (what [`Rig::link_counters`] reports).
    pub fn counters(&self) -> LinkCounters {
        let h = &self.health;
        LinkCounters {
            dropped: self.stats.dropped(),
            meas_timeouts: h.meas_timeouts.load(Relaxed),
            timeout_ms: self.cfg.meas_timeout.as_millis() as u64,
            skipped: h.skipped.load(Relaxed),
            lost: h.lost.load(Relaxed),
            device_faults: h.device_faults.load(Relaxed),
        }
    }

    /// Health counters.
    pub fn health(&self) -> &Arc<SerialHealth> {
        &self.health
    }

    /// Link counters.
    pub fn link_stats(&self) -> &Arc<LinkStats> {
        &self.stats
    }

    /// What the device said in its hello.
    pub fn device(&self) -> &DeviceInfo {
        &self.dev
    }
}

impl Drop for SerialRig {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
    }
}

fn set_error(health: &SerialHealth, msg: String) {
    *health.last_error.lock().unwrap_or_else(|p| p.into_inner()) = msg;
}

impl Rig for SerialRig {
    fn info(&self) -> RigInfo {
        self.info.clone()
    }

    fn read_counts(&mut self, seq: u64) -> Result<Counts, RigError> {
        self.seq = seq;
        self.skipped = 0;
        if self.link.as_ref().is_some_and(|l| l.is_lost()) {
            self.lose("port failed");
        }
        if self.link.is_none() {
            self.take_reconnected();
        }
        if !self.free {
            self.send(&HostToDevice::Tick { seq })?;
        } else {
            self.heartbeat_if_due()?;
        }
        self.out = None;
        let c = self.read_sample();
        // The pacing loop's sequence follows the device's numbers.
        self.seq += self.skipped;
        c
    }

    fn write_torque(&mut self, torque_nm: f64) -> Result<(), RigError> {
        if self.cod {
            // The device closes the loop: host -> device carries heartbeats and commands only.
            return Ok(());
        }
        // The device matches a torque to its sample by the sample's number.
        let seq = if self.free { self.dev_seq } else { self.seq };
        let enable = self.enabled;
        self.send(&HostToDevice::Torque {
            seq,
            torque_nm,
            enable,
        })
    }

    fn enable(&mut self) -> Result<(), RigError> {
        self.enabled = true;
        self.power_on()
    }

    fn disable(&mut self) -> Result<(), RigError> {
        self.enabled = false;
        if self.state == DeviceState::Fault {
            // A fault switched the power stage off (and the device refuses `Disable` there).
            return Ok(());
        }
        match self.off {
            Some((_, true)) => Ok(()),
            Some((sent, false)) if sent.elapsed() < DISABLE_RESEND => Ok(()),
            _ => self.send(&HostToDevice::Command(Command::Disable)),
        }
    }

    fn take_skipped(&mut self) -> u64 {
        std::mem::take(&mut self.skipped)
    }

    fn backlog(&self) -> usize {
        self.samples.len()
    }

    fn link_counters(&self) -> Option<LinkCounters> {
        Some(self.counters())
    }

    fn controller_on_device(&self) -> bool {
        self.dev.has(caps::CONTROLLER_ON_DEVICE)
    }

    fn default_mode(&self) -> RunModeChoice {
        if self.cfg.controller_on_device && self.controller_on_device() {
            RunModeChoice::OnDevice
        } else {
            RunModeChoice::HostInTheLoop
        }
    }

    fn device_out(&mut self) -> Option<DeviceOut> {
        self.out.take()
    }

    fn take_blackbox(&mut self) -> Option<sea_protocol::gateway::BlackBox> {
        self.bb_out.pop_front()
    }

    fn run(&mut self, info: &RunInfo) {
        match (&info.run_id, &info.device) {
            (Some(_), Some(d)) if self.controller_on_device() => {
                if let Err(e) = self.start_on_device(d) {
                    set_error(&self.health, format!("{e:#}"));
                }
                return;
            }
            (None, _) if self.cod => {
                let _ = self.send(&HostToDevice::Command(Command::Stop));
                let _ = self.back_to_host();
                return;
            }
            _ => {}
        }
        if self.dev.has(caps::EMULATED) {
            // In the device's numbering (a free-running device's differs from the gateway's).
            let offset = self.dev_seq.wrapping_sub(self.seq);
            let seq0 = info.run_id.as_ref().map(|_| info.seq0.wrapping_add(offset));
            let _ = self.send(&HostToDevice::SimRun { seq0 });
        }
    }

    fn overrun(&self) -> Overrun {
        if self.free {
            Overrun::RigClock
        } else {
            Overrun::CatchUp
        }
    }
}
