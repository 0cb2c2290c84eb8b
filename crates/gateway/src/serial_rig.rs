//! `--rig serial:PATH`: a device behind a byte stream, as a [`Rig`] (host-in-the-loop: the
//! server's loop steps the controller; the device sends its encoder counts each sample and
//! applies the `Torque` of that sample; controller-on-device: it streams its telemetry). A
//! host-clocked device (the emulated one) samples when the gateway's tick sends `Tick`; any other
//! device ticks on its own timer, and the gateway takes its samples as they come
//! ([`Overrun::RigClock`]: the device's clock paces the gateway's loop).
//!
//! Errors: a lost port, a measurement that does not come within `meas_timeout`, or a fault the
//! device reports make the call fail, so the gateway faults (zero torque, power stage off,
//! `fault` to the server). Reconnection: unless `--no-reconnect`, a thread reopens the path every
//! [`RECONNECT_EVERY`] until the device says hello again (a device with different encoders or
//! sample time is refused); the device comes back reset and disabled.

use crate::rig::{Counts, Overrun, Rig};
use crate::serial::{DeviceEvent, DeviceInfo, DeviceLink, LinkStats, SerialSpec, HELLO_TIMEOUT};
use sea_device_protocol::{
    caps, Command, DeviceState, HostToDevice, RunMode, Settings, TelemetryEncoding, TelemetrySample,
};
use sea_protocol::gateway::RunMode as RunModeChoice;
use sea_protocol::gateway::{DeviceOut, DeviceRun, RigInfo, RigKind, RunInfo};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// How often a lost device is looked for again.
pub const RECONNECT_EVERY: Duration = Duration::from_millis(200);

/// Options of a serial rig.
#[derive(Debug, Clone)]
pub struct SerialRigConfig {
    /// Where the device is.
    pub spec: SerialSpec,
    /// Reopen the port after it was lost.
    pub reconnect: bool,
    /// How long a tick waits for the device's measurement. A timer-driven device answers within
    /// its link's latency; the emulated (host-clocked) device is waited for up to 1 s, so that a
    /// stall of the machine does not change the simulated run.
    pub meas_timeout: Duration,
    /// Rig name (default: the device id).
    pub name: Option<String>,
    /// A run that names no mode runs its controller on the device (controller-on-device, the
    /// default for serial) rather than in the server's loop (host-in-the-loop). Either way a
    /// run may choose the other mode (`start_run`'s `run_mode`) if the device offers it.
    pub controller_on_device: bool,
}

impl SerialRigConfig {
    /// Defaults for `spec`: reconnect, 5 ms measurement timeout.
    pub fn new(spec: SerialSpec) -> Self {
        Self {
            spec,
            reconnect: true,
            meas_timeout: Duration::from_millis(5),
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
    /// Faults the device reported (watchdog, limits).
    pub device_faults: AtomicU64,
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
    /// The device ticks on its own timer (its hello lacks `HOST_CLOCKED`).
    free: bool,
    last: Counts,
    /// A controller-on-device run is going on the device.
    cod: bool,
    samples: VecDeque<TelemetrySample>,
    out: Option<DeviceOut>,
    enabled: bool,
    state: DeviceState,
    reconnector: Option<mpsc::Receiver<(DeviceLink, DeviceInfo)>>,
    stop: Arc<AtomicBool>,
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
        let mut rig = Self {
            cfg,
            link: Some(link),
            dev_seq: 0,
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
            reconnector: None,
            stop: Arc::new(AtomicBool::new(false)),
        };
        rig.prepare()?;
        Ok(rig)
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

    fn send(&mut self, m: &HostToDevice<'_>) -> anyhow::Result<()> {
        let Some(l) = self.link.as_mut() else {
            anyhow::bail!("device on {} not connected", self.cfg.spec.path);
        };
        if let Err(e) = l.send(m) {
            self.lose("write failed");
            anyhow::bail!("write to {}: {e}", self.cfg.spec.path);
        }
        Ok(())
    }

    /// After a (re)connection or a fault: forget the device's state, host-in-the-loop
    /// settings, power stage off.
    fn prepare(&mut self) -> anyhow::Result<()> {
        self.send(&HostToDevice::Command(Command::Reset))?;
        self.send(&HostToDevice::Settings(Settings {
            mode: RunMode::HostInTheLoop,
            samples: 0,
            json: &[],
            telemetry: TelemetryEncoding::Full,
        }))?;
        self.state = DeviceState::Idle;
        Ok(())
    }

    /// Hands the run to the device: its settings, then arm and enable; the device's first
    /// sample (k = 0) comes with the next tick.
    fn start_on_device(&mut self, d: &DeviceRun) -> anyhow::Result<()> {
        let json = serde_json::to_vec(&d.settings)?;
        self.send(&HostToDevice::Command(Command::Disable))?;
        self.send(&HostToDevice::Settings(Settings {
            mode: RunMode::ControllerOnDevice,
            samples: d.samples,
            json: &json,
            telemetry: self.telemetry(),
        }))?;
        self.send(&HostToDevice::Command(Command::Arm))?;
        self.send(&HostToDevice::Command(Command::Enable))?;
        self.cod = true;
        self.samples.clear();
        self.state = DeviceState::Running;
        Ok(())
    }

    /// The telemetry encoding of this device's controller-on-device runs: what the port's spec
    /// asks for (`telemetry=`, or by baud), if the device offers it.
    pub fn telemetry(&self) -> TelemetryEncoding {
        match self.cfg.spec.telemetry {
            TelemetryEncoding::Compact if self.dev.has(caps::COMPACT_TELEMETRY) => {
                TelemetryEncoding::Compact
            }
            _ => TelemetryEncoding::Full,
        }
    }

    /// The device's run ended: back to host-in-the-loop (holding with the server's loop).
    fn back_to_host(&mut self) -> anyhow::Result<()> {
        self.cod = false;
        self.prepare()?;
        if self.enabled {
            self.power_on()?;
        }
        Ok(())
    }

    fn power_on(&mut self) -> anyhow::Result<()> {
        if self.state == DeviceState::Fault {
            self.prepare()?;
        }
        self.send(&HostToDevice::Command(Command::Arm))?;
        self.send(&HostToDevice::Command(Command::Enable))?;
        self.state = DeviceState::Running;
        Ok(())
    }

    fn lose(&mut self, why: &str) {
        if self.link.take().is_some() {
            self.health.lost.fetch_add(1, Relaxed);
            eprintln!("sea-gateway: device on {} lost: {why}", self.cfg.spec.path);
        }
        set_error(&self.health, why.to_string());
        self.health.connected.store(false, Relaxed);
        if !self.cfg.reconnect {
            self.health.gone.store(true, Relaxed);
        } else if self.reconnector.is_none() {
            self.reconnector = Some(spawn_reconnector(
                self.cfg.spec.clone(),
                self.dev.clone(),
                self.stats.clone(),
                self.health.clone(),
                self.stop.clone(),
            ));
        }
    }

    /// Takes a link the reconnector found, if any.
    fn take_reconnected(&mut self) {
        let Some(rx) = &self.reconnector else {
            return;
        };
        match rx.try_recv() {
            Ok((link, dev)) => {
                eprintln!(
                    "sea-gateway: device {} back on {}",
                    dev.device_id, self.cfg.spec.path
                );
                self.reconnector = None;
                self.link = Some(link);
                self.health.connected.store(true, Relaxed);
                // The server saw the rig fault; it enables again after an operator's reset.
                self.enabled = false;
                if self.prepare().is_err() {
                    self.lose("write failed after reconnection");
                }
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => self.reconnector = None,
        }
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

/// Looks for the device every [`RECONNECT_EVERY`] on its own thread (a handshake may take up to
/// [`HELLO_TIMEOUT`]; the pacing thread must not wait for it). A device with other encoders or
/// another sample time is refused.
fn spawn_reconnector(
    spec: SerialSpec,
    was: DeviceInfo,
    stats: Arc<LinkStats>,
    health: Arc<SerialHealth>,
    stop: Arc<AtomicBool>,
) -> mpsc::Receiver<(DeviceLink, DeviceInfo)> {
    let (tx, rx) = mpsc::channel();
    let h = health.clone();
    let spawned = std::thread::Builder::new()
        .name("sea-gw-reconnect".into())
        .spawn(move || {
            while !stop.load(Relaxed) {
                std::thread::sleep(RECONNECT_EVERY);
                let err = match connect(&spec, &stats) {
                    Ok((link, dev)) => {
                        if dev.motor_counts_per_rev == was.motor_counts_per_rev
                            && dev.link_counts_per_rev == was.link_counts_per_rev
                            && dev.ts_s == was.ts_s
                        {
                            let _ = tx.send((link, dev));
                            return;
                        }
                        format!("another device answered on {}: {dev:?}", spec.path)
                    }
                    Err(e) => format!("{e:#}"),
                };
                set_error(&health, err);
            }
        });
    if let Err(e) = spawned {
        set_error(&h, e.to_string());
    }
    rx
}

fn connect(spec: &SerialSpec, stats: &Arc<LinkStats>) -> anyhow::Result<(DeviceLink, DeviceInfo)> {
    let mut link = DeviceLink::open(spec, stats.clone())?;
    let dev = link.handshake(HELLO_TIMEOUT)?;
    Ok((link, dev))
}

impl Rig for SerialRig {
    fn info(&self) -> RigInfo {
        self.info.clone()
    }

    fn read_counts(&mut self, seq: u64) -> anyhow::Result<Counts> {
        self.seq = seq;
        if self.link.as_ref().is_some_and(|l| l.is_lost()) {
            self.lose("port failed");
        }
        if self.link.is_none() {
            self.take_reconnected();
        }
        if !self.free {
            self.send(&HostToDevice::Tick { seq })?;
        }
        self.out = None;
        let end = Instant::now() + self.cfg.meas_timeout;
        loop {
            if let Some(s) = self.samples.pop_front() {
                self.last = Counts { q1: s.q1, q2: s.q2 };
                self.out = Some(DeviceOut {
                    k: s.k,
                    u: s.u,
                    u_ref: s.u_ref,
                    dq1_est: s.dq1_est,
                    dq2_est: s.dq2_est,
                    d_matched: s.d_matched,
                    d_mismatched: s.d_mismatched,
                    q1_ref: s.q1_ref,
                    q2_ref: s.q2_ref,
                    flat: s.flat,
                });
                return Ok(self.last);
            }
            let Some(link) = self.link.as_ref() else {
                anyhow::bail!("device on {} lost", self.cfg.spec.path);
            };
            let left = end.saturating_duration_since(Instant::now());
            match link.recv(left) {
                // A free-running device's samples come as its clock ticks: the next one is this
                // tick's, whatever its number.
                Some(DeviceEvent::Meas(m)) if self.free || m.seq == seq => {
                    self.dev_seq = m.seq;
                    self.last = Counts { q1: m.q1, q2: m.q2 };
                    return Ok(self.last);
                }
                Some(DeviceEvent::Telemetry(b)) if self.cod => {
                    self.samples.extend(b.as_slice().iter().copied());
                }
                Some(DeviceEvent::RunEnd { .. }) if self.cod => self.back_to_host()?,
                Some(DeviceEvent::Fault(code, _)) => {
                    self.health.device_faults.fetch_add(1, Relaxed);
                    self.state = DeviceState::Fault;
                    anyhow::bail!("the device faulted: {code:?}");
                }
                Some(DeviceEvent::State(s, _)) => self.state = s,
                Some(DeviceEvent::Lost(why)) => {
                    self.lose(&why);
                    anyhow::bail!("device on {} lost: {why}", self.cfg.spec.path);
                }
                Some(_) => {}
                None => {
                    self.health.meas_timeouts.fetch_add(1, Relaxed);
                    anyhow::bail!(
                        "no measurement from the device within {} ms",
                        self.cfg.meas_timeout.as_millis()
                    );
                }
            }
        }
    }

    fn write_torque(&mut self, torque_nm: f64) -> anyhow::Result<()> {
        // The device matches a torque to its sample by the sample's number.
        let seq = if self.free { self.dev_seq } else { self.seq };
        let enable = self.enabled;
        self.send(&HostToDevice::Torque {
            seq,
            torque_nm,
            enable,
        })
    }

    fn enable(&mut self) -> anyhow::Result<()> {
        self.enabled = true;
        self.power_on()
    }

    fn disable(&mut self) -> anyhow::Result<()> {
        self.enabled = false;
        if self.state != DeviceState::Fault {
            self.state = DeviceState::Idle;
        }
        self.send(&HostToDevice::Command(Command::Disable))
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
