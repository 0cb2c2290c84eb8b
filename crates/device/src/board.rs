//! The hardware below the device: two encoder counters, a torque output, a power stage and a
//! monotonic clock. Implement [`Board`] once per board (docs/device.md shows how); everything
//! above it is shared.

use crate::error::BoardError;

/// Raw readings of the two quadrature counters.
///
/// These are the hardware counters as they are, 32 bits wide and free to wrap: the device
/// extends them to 64-bit positions by their wrapping difference from the previous read, so a
/// board with 16-bit timers only has to extend its counters to 32 bits between two reads (or chain
/// two timers). Counts are edges (x4 quadrature), positive along q.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Motor-side encoder counter.
    pub motor: i32,
    /// Link-side encoder counter.
    pub link: i32,
}

/// One actuator's I/O, as the device sees it. Every call is short and non-blocking: it runs in
/// the control interrupt.
pub trait Board {
    /// Latches and reads both encoder counters (as close to simultaneously as the board allows).
    fn read_encoders(&mut self) -> Result<Counts, BoardError>;
    /// Sets the motor torque command, N m (already limited and finite; the board scales it to its
    /// amplifier's current command). Holds until the next call.
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError>;
    /// Switches the power stage (amplifier enable) on or off. Off must also zero the output.
    fn set_power(&mut self, on: bool) -> Result<(), BoardError>;
    /// A monotonic clock, µs since an arbitrary origin, that never goes backwards (e.g. a 32-bit
    /// timer at 1 MHz extended by its overflow interrupt). The watchdog runs on it.
    fn now_us(&mut self) -> u64;
    /// A simulated board's world moves on by one sample (the protocol firmware calls it before
    /// each tick but the first); `run_sample`: which sample of the run (for disturbances played
    /// from the run's start), `None` outside a run. Hardware: nothing (the default).
    fn advance_world(&mut self, run_sample: Option<u64>) {
        let _ = run_sample;
    }
    /// A simulated board's world goes back to its initial state, at rest (the emulated device's
    /// `home_when_disabled`). Hardware: nothing (the default).
    fn home(&mut self) {}
}
