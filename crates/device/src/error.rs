//! Errors as numbers: a firmware reports them as codes on the wire or in a register, and never
//! formats a string. Every code is stable (the host protocol carries them); [`code`](Fault::code)
//! gives it.

use sea_core::error::Rule;
use sea_core::CoreError;

/// A board call failed; the code is the board's own (e.g. a bus error number).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardError(pub u16);

/// Why the device stopped driving the actuator. Latched until [`crate::Device::clear_fault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Fault {
    /// No valid host frame within the heartbeat timeout.
    Watchdog = 1,
    /// |q1| or |q2| beyond the device's position limit.
    PositionLimit = 2,
    /// |dq1| or |dq2| (from the count difference) beyond the device's velocity limit.
    VelocityLimit = 3,
    /// The controller produced a non-finite torque.
    NonFiniteTorque = 4,
    /// Reading the encoders failed.
    EncoderRead = 5,
    /// Writing the torque failed.
    TorqueWrite = 6,
}

impl Fault {
    /// The fault's stable code (1..=6).
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// A refused request: the device's settings or a setting of the controller or reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DeviceError {
    /// A device setting is invalid: which one ([`DeviceError::code`] gives its number).
    Setting(Setting),
    /// The core's validation refused the controller, model or reference (the same validation as
    /// everywhere else in sea-lab); `what` names the field.
    Core {
        /// The core's error kind as a code ([`core_code`]).
        code: u8,
        /// The offending field, as the core names it.
        what: &'static str,
    },
    /// The request needs another state (e.g. a host torque while not in host mode, or a start
    /// while latched in a fault).
    WrongState,
    /// A host torque for a sample other than the current one.
    StaleSample,
    /// A host torque that is not finite.
    NotFinite,
    /// The board failed while starting or stopping.
    Board(BoardError),
}

/// Which device setting is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Setting {
    /// `ts_s` must be finite, positive and a whole number of µs up to 1 s.
    SampleTime = 1,
    /// `torque_limit_nm` must be finite and positive.
    TorqueLimit = 2,
    /// `position_limit_rad` must be finite and positive.
    PositionLimit = 3,
    /// `velocity_limit_rad_s` must be finite and positive.
    VelocityLimit = 4,
    /// Counts per revolution must be positive.
    CountsPerRev = 5,
    /// The heartbeat timeout must be at least one sample and at most 10 s (0 = off, only on-device).
    Heartbeat = 6,
    /// The controller's sample time differs from the device's.
    ControllerSampleTime = 7,
    /// The controller wants measured velocities, which a rig does not have.
    MeasuredVelocity = 8,
}

impl DeviceError {
    /// A stable number for the error: `0x1nn` device settings, `0x2nn` core validation, `0x3nn`
    /// state and host-frame errors, `0x4nn` board failures (low byte: the board's code, clipped).
    pub fn code(&self) -> u16 {
        match self {
            DeviceError::Setting(s) => 0x100 | *s as u16,
            DeviceError::Core { code, .. } => 0x200 | *code as u16,
            DeviceError::WrongState => 0x301,
            DeviceError::StaleSample => 0x302,
            DeviceError::NotFinite => 0x303,
            DeviceError::Board(b) => 0x400 | b.0.min(0xff),
        }
    }
}

/// The core error's kind as a number (1..=6), without formatting it.
pub fn core_code(e: &CoreError) -> u8 {
    match e {
        CoreError::NotFinite { .. }
        | CoreError::Invalid {
            rule: Rule::Finite, ..
        } => 1,
        CoreError::OutOfRange { .. } | CoreError::Invalid { .. } => 2,
        CoreError::Uncontrollable { .. } => 3,
        CoreError::NotConjugate => 4,
        CoreError::PoleCount { .. } => 5,
        CoreError::Numerical(_) => 6,
    }
}

impl From<CoreError> for DeviceError {
    fn from(e: CoreError) -> Self {
        let what = match &e {
            CoreError::NotFinite { what, .. } | CoreError::OutOfRange { what, .. } => what,
            // The field's own name: a device names one setting, not a path.
            CoreError::Invalid { field, .. } => field.leaf(),
            CoreError::Uncontrollable { .. } => "poles",
            CoreError::NotConjugate => "poles",
            CoreError::PoleCount { .. } => "poles",
            CoreError::Numerical(what) => what,
        };
        DeviceError::Core {
            code: core_code(&e),
            what,
        }
    }
}
