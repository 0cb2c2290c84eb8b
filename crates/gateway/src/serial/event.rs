//! What the reader thread hands on: the device's messages themselves ([`DeviceToHost`], owned),
//! its hello checked into SI units ([`DeviceInfo`]), and the two things that are not messages
//! (a frame of another protocol version, a lost port).

use anyhow::bail;
use sea_device_protocol::{caps, Batch, DeviceHello, DeviceToHost, TelemetrySample};

/// What the device said in its hello.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// Device identity.
    pub device_id: String,
    /// Firmware version.
    pub firmware: [u16; 3],
    /// Capability bits ([`caps`]).
    pub capabilities: u32,
    /// Sample time, s.
    pub ts_s: f64,
    /// Motor encoder resolution, counts/rev.
    pub motor_counts_per_rev: u32,
    /// Link encoder resolution, counts/rev.
    pub link_counts_per_rev: u32,
    /// The device's torque limit, N m.
    pub torque_limit_nm: f64,
    /// The device's heartbeat watchdog, s.
    pub watchdog_s: f64,
}

impl DeviceInfo {
    /// True if the device has capability `bit`.
    pub fn has(&self, bit: u32) -> bool {
        self.capabilities & bit != 0
    }

    /// The firmware version as shown to operators (`RigInfo::firmware`): `major.minor.patch`.
    pub fn firmware_version(&self) -> String {
        let [a, b, c] = self.firmware;
        format!("{a}.{b}.{c}")
    }
}

impl From<&DeviceHello<'_>> for DeviceInfo {
    fn from(h: &DeviceHello<'_>) -> Self {
        Self {
            device_id: h.device_id.chars().take(64).collect(),
            firmware: h.firmware,
            capabilities: h.capabilities,
            ts_s: h.ts_ns as f64 * 1e-9,
            motor_counts_per_rev: h.motor_counts_per_rev,
            link_counts_per_rev: h.link_counts_per_rev,
            torque_limit_nm: h.torque_limit_nm,
            watchdog_s: h.watchdog_ms as f64 * 1e-3,
        }
    }
}

/// The hello's values are within what a rig can be, and it offers a run mode.
pub(super) fn check_info(i: &DeviceInfo) -> anyhow::Result<()> {
    let ok = i.ts_s.is_finite()
        && (1e-4..=1e-2).contains(&i.ts_s)
        && i.torque_limit_nm.is_finite()
        && (0.0..=10.0).contains(&i.torque_limit_nm)
        && (0.0..=1.0).contains(&i.watchdog_s)
        && (1..=1 << 24).contains(&i.motor_counts_per_rev)
        && (1..=1 << 24).contains(&i.link_counts_per_rev)
        && !i.device_id.is_empty();
    if !ok {
        bail!("the device's hello is out of range: {i:?}");
    }
    if !i.has(caps::HOST_IN_THE_LOOP) && !i.has(caps::CONTROLLER_ON_DEVICE) {
        bail!("the device offers no run mode");
    }
    Ok(())
}

/// What the reader thread hands on. Not boxed: telemetry is the common event, and a fixed-size
/// queue entry keeps the reader free of allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum DeviceEvent {
    /// The device's hello (with the protocol version it speaks): the one message that borrows
    /// from its frame, so it comes owned, in SI units.
    Hello(u8, DeviceInfo),
    /// Any other message, as the device sent it, except that compact telemetry comes widened
    /// to [`DeviceToHost::Telemetry`] (its values are the f32 the device sent). Never a
    /// [`DeviceToHost::Hello`] or a [`DeviceToHost::TelemetryCompact`].
    Msg(DeviceToHost<'static>),
    /// A valid frame of another protocol version arrived.
    OtherVersion(u8),
    /// The port failed or vanished (unplugged); no more events follow.
    Lost(String),
}

impl From<DeviceToHost<'_>> for DeviceEvent {
    fn from(m: DeviceToHost<'_>) -> Self {
        use DeviceToHost as M;
        // Every arm but the first two is the message itself: rebuilt only to drop the frame's
        // lifetime, which no message but the hello uses.
        DeviceEvent::Msg(match m {
            M::Hello(h) => return DeviceEvent::Hello(h.protocol, DeviceInfo::from(&h)),
            M::TelemetryCompact(c) => {
                let mut b = Batch::new();
                for s in c.as_slice() {
                    let _ = b.push(TelemetrySample::from(s));
                }
                M::Telemetry(b)
            }
            M::State { state, tick } => M::State { state, tick },
            M::Refused { code, detail } => M::Refused { code, detail },
            M::Meas(m) => M::Meas(m),
            M::Telemetry(b) => M::Telemetry(b),
            M::RunEnd {
                samples,
                dropped,
                fault,
            } => M::RunEnd {
                samples,
                dropped,
                fault,
            },
            M::Fault { code, tick } => M::Fault { code, tick },
            M::Heartbeat { host_us, rx_errors } => M::Heartbeat { host_us, rx_errors },
            M::BlackBox(c) => M::BlackBox(c),
        })
    }
}
