//! The emulated device's firmware: the device crate's protocol firmware
//! ([`sea_device::Firmware`], the same code as the QEMU firmware's) on the truth plant
//! ([`SimWorld`]) with a wall clock. This file only wires it to the emulated device's pty loop
//! (`emulated/mod.rs`): bytes in, frames out, the free-running clock, and the counters tests
//! read.

use super::stats::EmuStats;
use crate::error::EmuError;
use sea_core::Experiment;
use sea_device::sim::SimWorld;
use sea_device::{Board, BoardError, Counts, Device, DeviceConfig, FirmwareConfig};
use sea_device_protocol::VERSION;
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

/// The truth plant with a wall clock, so that the device's watchdog trips when the host goes
/// silent (the plant itself advances only with the device's samples).
struct EmuBoard {
    world: SimWorld,
    t0: Instant,
}

impl Board for EmuBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        self.world.read_encoders()
    }
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        self.world.write_torque(torque_nm)
    }
    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        self.world.set_power(on)
    }
    fn now_us(&mut self) -> u64 {
        self.t0.elapsed().as_micros() as u64
    }
    fn advance_world(&mut self, run_sample: Option<u64>) {
        self.world.advance_world(run_sample)
    }
    fn home(&mut self) {
        self.world.home()
    }
}

pub(super) struct Firmware {
    fw: Box<sea_device::Firmware<EmuBoard, RING>>,
    ts_s: f64,
    free_clock_ppm: Option<f64>,
    /// What a host-clocked device's own watchdog check sent while nobody read (kept for the
    /// next reader, as a UART's queue would).
    pending: Vec<u8>,
    /// Free-running clock: its start and the next tick's number.
    clock: (Instant, u64),
}

impl Firmware {
    pub(super) fn new(e: &Experiment, cfg: EmuConfig) -> Result<Self, EmuError> {
        let mut p = e.plant.clone();
        if p.motor_counts_per_rev == 0 {
            p.motor_counts_per_rev = 8192;
        }
        if p.link_counts_per_rev == 0 {
            p.link_counts_per_rev = 4096;
        }
        if e.disturbances
            .iter()
            .any(|d| d.side == sea_core::experiment::Side::Motor)
        {
            return Err(EmuError::Config(
                "the emulated device plays link-side disturbances only".into(),
            ));
        }
        let world = SimWorld::new(&p, &e.disturbances, e.controller.ts_s)
            .map_err(|e| EmuError::Config(e.to_string()))?;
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
            world,
            t0: Instant::now(),
        };
        let dev =
            Device::new(board, dcfg).map_err(|e| EmuError::Config(format!("device: {e:?}")))?;
        let mut fc = FirmwareConfig::new(&cfg.device_id, emulated_firmware_version());
        fc.protocol = cfg.protocol;
        fc.host_clocked = cfg.free_clock_ppm.is_none();
        fc.emulated = true;
        fc.home_when_disabled = cfg.home_when_disabled;
        Ok(Self {
            fw: Box::new(sea_device::Firmware::new(dev, fc)),
            ts_s: e.controller.ts_s,
            free_clock_ppm: cfg.free_clock_ppm,
            pending: Vec::new(),
            clock: (Instant::now(), 0),
        })
    }

    fn publish(&self, stats: &EmuStats) {
        let c = self.fw.counters();
        stats.state.store(self.fw.state() as u8, Relaxed);
        let (u, on) = self.fw.device().board().world.sim().output();
        stats.powered.store(on, Relaxed);
        stats
            .torque_bits
            .store(if on { u } else { 0.0 }.to_bits(), Relaxed);
        stats.ticks.store(self.fw.device().stats().ticks, Relaxed);
        stats.faults.store(c.faults, Relaxed);
        stats.watchdog_trips.store(c.watchdog_trips, Relaxed);
        stats.rx_errors.store(c.rx_errors, Relaxed);
        stats.rx_frames.store(c.rx_frames, Relaxed);
        stats.telemetry.store(c.telemetry, Relaxed);
        stats.runs.store(c.runs, Relaxed);
    }

    /// Bytes from the host.
    pub(super) fn feed(&mut self, bytes: &[u8], out: &mut Vec<u8>, stats: &EmuStats) {
        self.fw.receive(bytes, out);
        self.publish(stats);
    }

    /// Between reads, a host-clocked device checks its watchdog on its own clock (and, once
    /// tripped, samples by itself as a timer-driven device would).
    pub(super) fn idle(&mut self, stats: &EmuStats) {
        if self.free_clock_ppm.is_none() {
            self.fw.timer_tick(&mut self.pending);
            self.publish(stats);
        }
    }

    /// A free-running device: every tick its own timer has reached since the last call (its
    /// clock runs `free_clock_ppm` off the host's). Ticks late by a stall of this thread run
    /// back to back: the simulated world does not lose them.
    pub(super) fn free_run(&mut self, out: &mut Vec<u8>, stats: &EmuStats) {
        let Some(ppm) = self.free_clock_ppm else {
            return;
        };
        let (t0, next) = self.clock;
        let due = (t0.elapsed().as_secs_f64() * (1.0 + ppm * 1e-6) / self.ts_s) as u64;
        for _ in next..due {
            self.fw.timer_tick(out);
        }
        self.clock.1 = due.max(next);
        self.publish(stats);
    }

    /// Whatever is queued for the host.
    pub(super) fn drain(&mut self, out: &mut Vec<u8>) {
        // A partial batch leaves with the read: host-clocked ticks come one by one.
        self.fw.flush(out);
        out.append(&mut self.pending);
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
