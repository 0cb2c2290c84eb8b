//! The messages of the device protocol (`docs/device-protocol.md`), as serde types encoded with
//! postcard. Every type here is fixed-size or borrows from the frame: nothing allocates, on the
//! device or on the host.

use crate::batch::Batch;
use serde::{Deserialize, Serialize};

/// How a run is executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum RunMode {
    /// The device steps `sea_core::Controller` itself every tick and streams every sample as
    /// [`DeviceToHost::Telemetry`]. The default for serial links.
    #[default]
    ControllerOnDevice,
    /// The host steps the controller: the device answers each [`HostToDevice::Tick`] with a
    /// [`DeviceToHost::Meas`] and applies the [`HostToDevice::Torque`] of that sample.
    HostInTheLoop,
}

/// A run command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Command {
    /// Power stage on, torque zero, settings locked (from `idle` with valid settings).
    Arm,
    /// Start the run at the next tick (from `armed`).
    Enable,
    /// Power stage off, torque zero; the run (if any) ends (`armed` -> `idle`, `running` -> `idle`).
    Disable,
    /// End the run now, torque zero, power stage stays on (`running` -> `armed`).
    Stop,
    /// Leave `fault` (to `idle`); settings are forgotten.
    Reset,
}

/// The device's state machine (like CiA 402).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum DeviceState {
    /// Power stage off, no run.
    #[default]
    Idle,
    /// Settings accepted, power stage on, torque zero.
    Armed,
    /// A run is executing.
    Running,
    /// A fault switched the power stage off; only [`Command::Reset`] leaves it.
    Fault,
}

/// Why the device faulted or refused something. Codes, not strings: the firmware has no
/// formatting machinery.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FaultCode {
    /// No valid host frame for longer than the watchdog.
    Watchdog,
    /// The controller's torque exceeded the device's limit for too long.
    TorqueLimit,
    /// A position limit was crossed.
    PositionLimit,
    /// A velocity limit was crossed.
    VelocityLimit,
    /// A non-finite value appeared in the controller.
    NotFinite,
    /// The settings were refused (detail: which check, see the device's docs).
    BadSettings,
    /// A command is not allowed in the current state.
    BadState,
    /// The board reported an error (encoder, amplifier).
    Board,
    /// The telemetry ring buffer overflowed (samples were lost).
    TelemetryOverflow,
    /// The firmware panicked; the power stage is off.
    Panic,
}

/// Capability bits in [`DeviceHello::capabilities`].
pub mod caps {
    /// Runs the controller on the device ([`super::RunMode::ControllerOnDevice`]).
    pub const CONTROLLER_ON_DEVICE: u32 = 1 << 0;
    /// Host-in-the-loop ([`super::RunMode::HostInTheLoop`]).
    pub const HOST_IN_THE_LOOP: u32 = 1 << 1;
    /// The device is simulated (its board is the core's truth plant).
    pub const EMULATED: u32 = 1 << 2;
    /// The device's tick is driven by the host's `Tick` frames (lockstep), not by a timer.
    pub const HOST_CLOCKED: u32 = 1 << 3;
    /// The device can stream [`super::TelemetryEncoding::Compact`] telemetry.
    pub const COMPACT_TELEMETRY: u32 = 1 << 4;
}

/// How a controller-on-device run's telemetry is encoded (chosen by the host in [`Settings`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum TelemetryEncoding {
    /// [`TelemetrySample`]: every value as the f64 the device computed (84 B per sample on the
    /// wire): exact.
    #[default]
    Full,
    /// [`CompactSample`]: the counts exact, every other value rounded to f32 (about 48 B per
    /// sample), for links that cannot carry the full samples at the sample rate (a 1 Mbaud UART
    /// at 2 kHz). Only for devices with [`caps::COMPACT_TELEMETRY`].
    Compact,
}

/// The device introduces itself (reply to [`HostToDevice::Hello`], and unprompted after reset).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DeviceHello<'a> {
    /// Protocol version the device speaks ([`crate::VERSION`]).
    pub protocol: u8,
    /// Device identity (serial number or board name), at most 32 bytes of UTF-8.
    pub device_id: &'a str,
    /// Firmware version `[major, minor, patch]`.
    pub firmware: [u16; 3],
    /// See [`caps`].
    pub capabilities: u32,
    /// Sample time of the device's tick, ns (500 000 at 2 kHz).
    pub ts_ns: u32,
    /// Motor encoder resolution, counts/rev.
    pub motor_counts_per_rev: u32,
    /// Link encoder resolution, counts/rev.
    pub link_counts_per_rev: u32,
    /// The device clamps every torque to this, N m.
    pub torque_limit_nm: f64,
    /// The device's heartbeat watchdog, ms.
    pub watchdog_ms: u32,
}

/// The settings of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Settings<'a> {
    /// Who steps the controller.
    pub mode: RunMode,
    /// Run length, samples (the device stops by itself after it).
    pub samples: u64,
    /// JSON of the core's own config types (`{"nominal", "controller", "reference"}`, see the
    /// `settings` feature), at most [`crate::MAX_SETTINGS_JSON`] bytes. The device validates it
    /// with the core's validation. Empty in host-in-the-loop mode.
    pub json: &'a [u8],
    /// How the run's telemetry is encoded (controller-on-device).
    pub telemetry: TelemetryEncoding,
}

/// Frames from the host (the gateway) to the device.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum HostToDevice<'a> {
    /// Asks for the device's hello; carries the host's protocol version.
    Hello {
        /// Protocol version the host speaks.
        protocol: u8,
    },
    /// The settings of the next run (only in `idle`).
    #[serde(borrow)]
    Settings(Settings<'a>),
    /// A run command.
    Command(Command),
    /// Keeps the device's watchdog fed; answered with [`DeviceToHost::Heartbeat`].
    Heartbeat {
        /// Host clock, us (echoed back, for the round trip).
        host_us: u64,
    },
    /// Host-clocked devices: sample now (`seq` = the host's sample number).
    Tick {
        /// Sample number.
        seq: u64,
    },
    /// Host-in-the-loop: the torque for sample `seq`, applied until the next sample.
    Torque {
        /// The `seq` of the measurement it answers.
        seq: u64,
        /// Motor torque, N m (clamped by the device; non-finite means zero).
        torque_nm: f64,
        /// Power stage on.
        enable: bool,
    },
    /// Emulated devices only (hardware ignores it): the host's run starts (`seq0` = its first
    /// sample) or ends (`None`); the simulated world plays its disturbances from `seq0`, as the
    /// gateway's simulated rig does.
    SimRun {
        /// First sample of the run.
        seq0: Option<u64>,
    },
}

/// One host-in-the-loop measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Meas {
    /// Sample number.
    pub seq: u64,
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
    /// Torque applied over the previous sample (f64 bits, so the type stays `Eq`).
    pub applied_bits: u64,
}

/// One controller-on-device sample: the device's own record of it (`sea_device::Record`), with
/// positions as raw counts (exact integers; the host converts them with the device's
/// `rad_per_count`, the expression the core's quantiser uses, so the angles are bit-identical).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TelemetrySample {
    /// Sample number within the run (0 = the run's first sample).
    pub k: u64,
    /// Status bits (`sea_device::telemetry::flags`: power, mode, clipped, host missed, fault).
    pub flags: u8,
    /// Fault code if latched (`sea_device::Fault::code`), else 0.
    pub fault: u8,
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
    /// Torque on the board after this sample's write, N m.
    pub u: f64,
    /// Feed-forward torque, N m.
    pub u_ref: f64,
    /// The controller's motor velocity estimate, rad/s.
    pub dq1_est: f64,
    /// The controller's link velocity estimate, rad/s.
    pub dq2_est: f64,
    /// Matched disturbance estimate, N m (the core's `tau_m_hat`; `d_matched` in a
    /// self-describing encoding, the format's name).
    #[serde(rename = "d_matched")]
    pub tau_m_hat: f64,
    /// Mismatched disturbance estimate, N m (`d_mismatched` in a self-describing encoding).
    #[serde(rename = "d_mismatched")]
    pub tau_mis_hat: f64,
    /// The controller's state reference q1_ref, rad.
    pub q1_ref: f64,
    /// The controller's state reference q2_ref, rad.
    pub q2_ref: f64,
    /// The flat output reference y, the core's `Output::flat[0]`.
    pub flat: f64,
}

/// A [`TelemetrySample`] with the values rounded to f32 ([`TelemetryEncoding::Compact`]): the
/// sample number, flags and encoder counts are exact, every other value is the nearest f32
/// (relative error at most 2^-24, about 6e-8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct CompactSample {
    /// Sample number within the run.
    pub k: u64,
    /// Status bits.
    pub flags: u8,
    /// Fault code if latched, else 0.
    pub fault: u8,
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
    /// `u`, `u_ref`, `dq1_est`, `dq2_est`, `tau_m_hat`, `tau_mis_hat`, `q1_ref`, `q2_ref`,
    /// `flat`, as f32.
    pub v: [f32; 9],
}

impl From<&TelemetrySample> for CompactSample {
    fn from(s: &TelemetrySample) -> Self {
        Self {
            k: s.k,
            flags: s.flags,
            fault: s.fault,
            q1: s.q1,
            q2: s.q2,
            v: [
                s.u as f32,
                s.u_ref as f32,
                s.dq1_est as f32,
                s.dq2_est as f32,
                s.tau_m_hat as f32,
                s.tau_mis_hat as f32,
                s.q1_ref as f32,
                s.q2_ref as f32,
                s.flat as f32,
            ],
        }
    }
}

impl From<&CompactSample> for TelemetrySample {
    fn from(c: &CompactSample) -> Self {
        let v = c.v.map(f64::from);
        Self {
            k: c.k,
            flags: c.flags,
            fault: c.fault,
            q1: c.q1,
            q2: c.q2,
            u: v[0],
            u_ref: v[1],
            dq1_est: v[2],
            dq2_est: v[3],
            tau_m_hat: v[4],
            tau_mis_hat: v[5],
            q1_ref: v[6],
            q2_ref: v[7],
            flat: v[8],
        }
    }
}

/// Most samples in one telemetry frame (a frame stays below 1 KiB).
pub const TELEMETRY_BATCH: usize = 8;

/// Frames from the device to the host.
// No boxing: the firmware does not allocate, and a ~1 KiB value on the stack is what a telemetry
// frame needs anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum DeviceToHost<'a> {
    /// Identity and parameters.
    #[serde(borrow)]
    Hello(DeviceHello<'a>),
    /// State changed, or a command was accepted.
    State {
        /// New state.
        state: DeviceState,
        /// The device's tick counter.
        tick: u64,
    },
    /// A command or the settings were refused; the state did not change.
    Refused {
        /// Why.
        code: FaultCode,
        /// Which check (device-specific number, e.g. the index of the settings field).
        detail: u32,
    },
    /// Host-in-the-loop measurement.
    Meas(Meas),
    /// Controller-on-device: consecutive samples, oldest first.
    Telemetry(Batch<TelemetrySample, TELEMETRY_BATCH>),
    /// The run ended on the device.
    RunEnd {
        /// Samples the device produced in the run.
        samples: u64,
        /// Samples lost in the device's ring buffer (must be 0).
        dropped: u64,
        /// Why it ended: `None` completed or stopped, else the fault.
        fault: Option<FaultCode>,
    },
    /// A fault: power stage off, torque zero, state `fault`.
    Fault {
        /// What.
        code: FaultCode,
        /// Device tick at the fault.
        tick: u64,
    },
    /// Reply to the host's heartbeat.
    Heartbeat {
        /// The host's clock from the heartbeat.
        host_us: u64,
        /// Frames the device dropped as invalid so far.
        rx_errors: u32,
    },
    /// Controller-on-device with [`TelemetryEncoding::Compact`]: consecutive samples, oldest
    /// first.
    TelemetryCompact(Batch<CompactSample, TELEMETRY_BATCH>),
    /// One chunk of the fault black box: the records the device kept before its fault, sent
    /// after the [`DeviceToHost::Fault`] (and again after a hello while it is latched).
    BlackBox(BlackBoxChunk),
}

/// Most records in one [`BlackBoxChunk`] (a chunk stays below 2 KiB on the wire).
pub const BLACKBOX_BATCH: usize = 32;

/// One sample as the device's fault black box keeps it: what it measured and drove, and (in
/// controller-on-device mode) its controller's feed-forward and disturbance estimates. 48 bytes
/// in the device's memory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct BlackBoxRecord {
    /// The device's tick counter at this sample (the [`DeviceToHost::Fault`]'s `tick` is the
    /// last record's).
    pub tick: u64,
    /// Status bits (as [`TelemetrySample::flags`]).
    pub flags: u8,
    /// Fault code if latched, else 0.
    pub fault: u8,
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
    /// Torque on the board after this sample, N m.
    pub u: f64,
    /// Feed-forward torque, N m (0 in host-in-the-loop mode).
    pub u_ref: f32,
    /// Matched disturbance estimate, N m (0 in host-in-the-loop mode).
    pub d_matched: f32,
    /// Mismatched disturbance estimate, N m (0 in host-in-the-loop mode).
    pub d_mismatched: f32,
}

/// A chunk of the fault black box: `chunks` frames numbered `index` = 0, 1, ... carry
/// `records` records, oldest first, [`BLACKBOX_BATCH`] per chunk (the last one the rest).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BlackBoxChunk {
    /// The fault.
    pub code: FaultCode,
    /// The device's tick at the fault.
    pub fault_tick: u64,
    /// Records in the whole black box.
    pub records: u16,
    /// This chunk's number.
    pub index: u16,
    /// Chunks in the whole black box (at least 1).
    pub chunks: u16,
    /// This chunk's records, oldest first.
    pub batch: Batch<BlackBoxRecord, BLACKBOX_BATCH>,
}
