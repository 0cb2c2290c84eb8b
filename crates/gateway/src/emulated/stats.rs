//! What the emulated device exposes to tests: its counters and two test knobs.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicU8, Ordering::Relaxed};

/// What the emulated device exposes to tests (cumulative).
#[derive(Debug, Default)]
pub struct EmuStats {
    /// Torque the board applies now (f64 bits; zero while the power stage is off).
    pub torque_bits: AtomicU64,
    /// Power stage on.
    pub powered: AtomicBool,
    /// Device state (`DeviceState as u8`).
    pub state: AtomicU8,
    /// Ticks run.
    pub ticks: AtomicU64,
    /// Faults entered.
    pub faults: AtomicU64,
    /// Watchdog trips.
    pub watchdog_trips: AtomicU64,
    /// Frames dropped by the device's decoder.
    pub rx_errors: AtomicU64,
    /// Valid frames received.
    pub rx_frames: AtomicU64,
    /// Telemetry samples sent.
    pub telemetry: AtomicU64,
    /// Runs completed.
    pub runs: AtomicU64,
    /// Times the cable was plugged in (1 after spawn).
    pub plugs: AtomicU64,
    /// Writes dropped because the host stopped reading (the queue to the pty was full).
    pub tx_dropped: AtomicU64,
    /// Test knob: the device computes but answers nothing.
    pub mute: AtomicBool,
    /// Test knob: extra telemetry frames written per loop (a flooding device).
    pub flood: AtomicU32,
}

impl EmuStats {
    /// Torque applied now, N m.
    pub fn torque_nm(&self) -> f64 {
        f64::from_bits(self.torque_bits.load(Relaxed))
    }
}
