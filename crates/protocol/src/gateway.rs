//! Gateway <-> server messages (`/ws/gateway`).

use crate::error::{ErrorCode, ErrorMsg, ProtoError};
use crate::limits::{in_range, text, Validate};
use serde::{Deserialize, Serialize};

/// Largest encoder value accepted, counts.
pub const MAX_COUNTS: i64 = 1 << 31;
/// Largest `seq` accepted (2^53: 142 000 years at 2 kHz).
pub const MAX_SEQ: u64 = 1 << 53;
/// Largest encoder resolution accepted, counts/rev.
pub const MAX_COUNTS_PER_REV: u32 = 1 << 24;

/// Simulated or real actuator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigKind {
    /// A simulated rig (plays the run's disturbances on its truth plant).
    Sim,
    /// Real hardware.
    Hardware,
}

/// Who steps a run's controller (`docs/device-protocol.md`), chosen per run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunMode {
    /// The server's loop steps the controller every sample; the rig only measures and applies
    /// torque. Every rig offers it.
    HostInTheLoop,
    /// The rig's device steps the controller itself; the server sends the settings and records
    /// what the device computed. Only a rig whose hello says `controller_on_device`.
    OnDevice,
}

impl RunMode {
    /// The wire name (`host_in_the_loop`, `on_device`).
    pub fn name(self) -> &'static str {
        match self {
            RunMode::HostInTheLoop => "host_in_the_loop",
            RunMode::OnDevice => "on_device",
        }
    }
}

/// Rig identity and parameters, sent in the gateway's hello.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigInfo {
    /// Rig identity, 1..64 characters.
    pub name: String,
    /// Simulated or hardware.
    pub kind: RigKind,
    /// Motor encoder resolution, counts/rev.
    pub motor_counts_per_rev: u32,
    /// Link encoder resolution, counts/rev.
    pub link_counts_per_rev: u32,
    /// Sample time the gateway paces, s.
    pub ts_s: f64,
    /// The gateway clamps every command to this, N m.
    pub torque_limit_nm: f64,
    /// The gateway zeroes torque after this long without a valid command, s.
    pub watchdog_s: f64,
    /// The rig's firmware version, 1..=[`MAX_FIRMWARE`] characters: a serial device's
    /// `major.minor.patch` from its device hello, a simulated rig's gateway name and version
    /// (`sea-gateway 0.1.0`). Absent from a gateway that predates it (shown as not reported).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub firmware: Option<String>,
}

/// Longest [`RigInfo::firmware`], characters.
pub const MAX_FIRMWARE: usize = 64;

impl Validate for RigInfo {
    fn validate(&self) -> Result<(), ProtoError> {
        text("rig.name", &self.name, 64)?;
        for (what, c) in [
            ("rig.motor_counts_per_rev", self.motor_counts_per_rev),
            ("rig.link_counts_per_rev", self.link_counts_per_rev),
        ] {
            if c == 0 || c > MAX_COUNTS_PER_REV {
                return Err(ProtoError::new(
                    ErrorCode::OutOfRange,
                    format!("{what}: must be 1..={MAX_COUNTS_PER_REV}, got {c}"),
                ));
            }
        }
        in_range("rig.ts_s", self.ts_s, 1e-4, 1e-2, false)?;
        in_range("rig.torque_limit_nm", self.torque_limit_nm, 0.0, 10.0, true)?;
        in_range("rig.watchdog_s", self.watchdog_s, 0.0, 1.0, true)?;
        if let Some(f) = &self.firmware {
            text("rig.firmware", f, MAX_FIRMWARE)?;
        }
        Ok(())
    }
}

/// First frame from the gateway.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayHello {
    /// Protocol version ([`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION)).
    pub protocol: u32,
    /// Gateway token, if the server requires one.
    #[serde(default)]
    pub token: Option<String>,
    /// The rig.
    pub rig: RigInfo,
    /// The rig steps each run's controller itself (a device in controller-on-device mode,
    /// `docs/device-protocol.md`): the server then sends the run's settings in [`RunInfo`] and
    /// records the device's values from [`Meas::device`] instead of stepping the controller.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub controller_on_device: bool,
    /// The mode of a run whose `start_run` names none. Absent: `on_device` if the rig offers it,
    /// else `host_in_the_loop`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default_mode: Option<RunMode>,
}

impl GatewayHello {
    /// The run modes this rig offers (host-in-the-loop always; on-device if it says so).
    pub fn run_modes(&self) -> Vec<RunMode> {
        let mut m = vec![RunMode::HostInTheLoop];
        if self.controller_on_device {
            m.push(RunMode::OnDevice);
        }
        m
    }

    /// The mode of a run that names none.
    pub fn default_run_mode(&self) -> RunMode {
        match self.default_mode {
            Some(m) => m,
            None if self.controller_on_device => RunMode::OnDevice,
            None => RunMode::HostInTheLoop,
        }
    }
}

/// What a device that runs the controller computed for one sample (controller-on-device).
/// The values travel as the integers of their f64 bits: JSON number parsing may be off by one
/// ulp (serde_json without `float_roundtrip`, and turning that on workspace-wide would change
/// how every experiment file parses), and the record must equal the device's bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceOut {
    /// Sample of the device's run (0 = its first).
    pub k: u64,
    /// Torque the device applied after this sample, N m.
    #[serde(with = "f64_bits")]
    pub u: f64,
    /// Feed-forward torque, N m.
    #[serde(with = "f64_bits")]
    pub u_ref: f64,
    /// Motor velocity estimate, rad/s.
    #[serde(with = "f64_bits")]
    pub dq1_est: f64,
    /// Link velocity estimate, rad/s.
    #[serde(with = "f64_bits")]
    pub dq2_est: f64,
    /// Matched disturbance estimate, N m (`d_matched` on the wire, the device's name).
    #[serde(with = "f64_bits", rename = "d_matched")]
    pub tau_m_hat: f64,
    /// Mismatched disturbance estimate, N m (`d_mismatched` on the wire).
    #[serde(with = "f64_bits", rename = "d_mismatched")]
    pub tau_mis_hat: f64,
    /// State reference q1_ref, rad.
    #[serde(with = "f64_bits")]
    pub q1_ref: f64,
    /// State reference q2_ref, rad.
    #[serde(with = "f64_bits")]
    pub q2_ref: f64,
    /// Flat output reference y.
    #[serde(with = "f64_bits")]
    pub flat: f64,
}

/// An f64 as the integer of its bits (exact through JSON).
mod f64_bits {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(v.to_bits())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        u64::deserialize(d).map(f64::from_bits)
    }
}

/// The settings a controller-on-device rig runs (in [`RunInfo::device`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceRun {
    /// `{"nominal", "controller", "reference"}` of the run, the core's JSON.
    pub settings: serde_json::Value,
    /// Run length, samples.
    pub samples: u64,
}

/// One sample from the gateway.
///
/// Three types carry one sample, one per wire, and they stay three: this one is the
/// gateway -> server JSON of protocol v1 (counts, the gateway's clock, its counters, the device's
/// output and link counters); `sea_device_protocol::Meas` is the device -> gateway postcard frame
/// (counts and the applied torque as f64 bits, nothing else: it fits a UART); and
/// `sea_core::Measurement` is the controller's input, in radians. One type for the two wire ones
/// would change one of the two formats (field set, order, encoding of the torque), which running
/// gateways, servers and firmware rely on; the gateway's serial rig builds this one from the
/// device's, and the server converts the counts with `sea_core::plant::counts_to_rad`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meas {
    /// Sample number, +1 per tick.
    pub seq: u64,
    /// Gateway monotonic clock at the read, microseconds since the gateway started.
    pub t_us: u64,
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
    /// Torque applied over the previous sample, N m.
    pub applied_nm: f64,
    /// Cumulative samples whose command did not arrive in time.
    pub missed: u64,
    /// Cumulative ticks the pacing thread woke up late.
    pub late: u64,
    /// Round trip of the previous sample as the gateway measured it (measurement sent -> its
    /// command back), microseconds; absent if that sample had no command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rtt_us: Option<u64>,
    /// Controller-on-device: what the device computed for this sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<DeviceOut>,
    /// The rig's link counters (a serial rig's), cumulative: sent with the first measurement of
    /// a connection and whenever one of them changed; absent otherwise (the server keeps the
    /// last ones it got).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<LinkCounters>,
}

/// What the link between the gateway and its device dropped, missed and skipped (cumulative
/// since the gateway started, over reconnections).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkCounters {
    /// Frames from the device dropped, by reason.
    pub dropped: FramesDropped,
    /// Ticks on which no fresh measurement came within the link's measurement timeout
    /// (`timeout_ms`, docs/device-protocol.md), each one a rig fault.
    pub meas_timeouts: u64,
    /// The link's measurement timeout, ms.
    pub timeout_ms: u64,
    /// Device samples the gateway never forwarded: it was behind a free-running device and
    /// took the newest measurement instead.
    pub skipped: u64,
    /// Times the device was lost (port failed, unplugged).
    pub lost: u64,
    /// Faults the device reported.
    pub device_faults: u64,
}

/// Frames from the device the gateway dropped, by reason (the device protocol's decoder, and
/// its own event queue).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FramesDropped {
    /// Invalid COBS (line noise, lost bytes).
    pub cobs: u64,
    /// Shorter than version and CRC.
    pub too_short: u64,
    /// CRC mismatch.
    pub crc: u64,
    /// Longer than the largest frame.
    pub oversized: u64,
    /// Another protocol version.
    pub version: u64,
    /// A body that did not decode.
    pub malformed: u64,
    /// The gateway's event queue was full (a flooding device).
    pub queue_full: u64,
}

impl FramesDropped {
    /// Every dropped frame.
    pub fn total(&self) -> u64 {
        self.cobs
            + self.too_short
            + self.crc
            + self.oversized
            + self.version
            + self.malformed
            + self.queue_full
    }
}

impl std::fmt::Display for LinkCounters {
    /// One line for logs: `dropped N (crc N cobs N ...) timeouts N (timeout T ms) skipped N
    /// lost N device faults N`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let d = &self.dropped;
        write!(
            f,
            "dropped {} (cobs {} short {} crc {} oversized {} version {} malformed {} queue full {}) \
             meas timeouts {} (timeout {} ms) skipped {} lost {} device faults {}",
            d.total(),
            d.cobs,
            d.too_short,
            d.crc,
            d.oversized,
            d.version,
            d.malformed,
            d.queue_full,
            self.meas_timeouts,
            self.timeout_ms,
            self.skipped,
            self.lost,
            self.device_faults
        )
    }
}

/// The rig failed (a read, write or power-stage switch returned an error). The gateway has
/// already written zero torque and switched the power stage off; it stays off until a command
/// with `enable: false` arrives. Sent once per fault, instead of that sample's measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFault {
    /// The tick at which the rig failed.
    pub seq: u64,
    /// What failed, 1..=200 characters.
    pub message: String,
}

/// Longest [`RigFault::message`], characters.
pub const MAX_FAULT_MESSAGE: usize = 200;

/// One sample of a device's fault black box (docs/device-protocol.md), values as f64 bits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlackBoxRow {
    /// The device's tick counter at the sample (the last row's is the fault's).
    pub tick: u64,
    /// The device's status bits.
    pub flags: u8,
    /// The device's fault code if latched, else 0.
    pub fault: u8,
    /// Motor encoder, counts.
    pub q1: i64,
    /// Link encoder, counts.
    pub q2: i64,
    /// Torque on the board after the sample, N m.
    #[serde(with = "f64_bits")]
    pub u: f64,
    /// Feed-forward torque, N m (0 host-in-the-loop).
    #[serde(with = "f64_bits")]
    pub u_ref: f64,
    /// Matched disturbance estimate, N m (0 host-in-the-loop).
    #[serde(with = "f64_bits")]
    pub d_matched: f64,
    /// Mismatched disturbance estimate, N m (0 host-in-the-loop).
    #[serde(with = "f64_bits")]
    pub d_mismatched: f64,
}

/// Rows in one [`BlackBox`] message at most (a message stays below
/// [`crate::MAX_GATEWAY_FRAME`]).
pub const BLACKBOX_ROWS: usize = 16;
/// Rows of a whole black box at most.
pub const MAX_BLACKBOX_ROWS: u32 = 4096;

/// Part `index` of `parts` of the device's fault black box, sent after the rig's fault: the
/// device's last samples before it, oldest first. The server writes the whole of it next to
/// the run's recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlackBox {
    /// The device's fault (its code's name, e.g. `Watchdog`), 1..=32 characters.
    pub fault: String,
    /// The device's tick at the fault.
    pub fault_tick: u64,
    /// Rows in the whole black box.
    pub records: u32,
    /// This part's number, from 0.
    pub index: u32,
    /// Parts in the whole black box.
    pub parts: u32,
    /// At most [`BLACKBOX_ROWS`] rows.
    pub rows: Vec<BlackBoxRow>,
}

impl BlackBox {
    fn validate(&self) -> Result<(), ProtoError> {
        let bad = |m: String| Err(ProtoError::new(ErrorCode::OutOfRange, m));
        text("black_box.fault", &self.fault, 32)?;
        if self.records > MAX_BLACKBOX_ROWS {
            return bad(format!(
                "black_box.records: at most {MAX_BLACKBOX_ROWS}, got {}",
                self.records
            ));
        }
        let parts = (self.records as usize).div_ceil(BLACKBOX_ROWS).max(1) as u32;
        if self.parts != parts || self.index >= parts {
            return bad(format!(
                "black_box: part {} of {} for {} records (expected {parts} parts)",
                self.index, self.parts, self.records
            ));
        }
        let want = (self.records as usize)
            .saturating_sub(self.index as usize * BLACKBOX_ROWS)
            .min(BLACKBOX_ROWS);
        if self.rows.len() != want {
            return bad(format!(
                "black_box.rows: part {} has {want} rows, got {}",
                self.index,
                self.rows.len()
            ));
        }
        for r in &self.rows {
            if r.q1.abs() > MAX_COUNTS || r.q2.abs() > MAX_COUNTS {
                return bad("black_box.rows: |counts| must be <= 2^31".into());
            }
            for (what, v) in [
                ("black_box.rows.u", r.u),
                ("black_box.rows.u_ref", r.u_ref),
                ("black_box.rows.d_matched", r.d_matched),
                ("black_box.rows.d_mismatched", r.d_mismatched),
            ] {
                crate::limits::finite(what, v)?;
            }
        }
        Ok(())
    }
}

/// Messages the gateway sends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum GatewayToServer {
    /// Handshake (first frame).
    Hello(GatewayHello),
    /// A measurement (every sample).
    Meas(Meas),
    /// The rig failed (see [`RigFault`]).
    Fault(RigFault),
    /// A part of the device's fault black box (see [`BlackBox`]).
    BlackBox(BlackBox),
}

impl Validate for GatewayToServer {
    fn validate(&self) -> Result<(), ProtoError> {
        match self {
            GatewayToServer::Hello(h) => {
                crate::check_version(h.protocol)?;
                if let Some(t) = &h.token {
                    if t.len() > crate::MAX_TOKEN {
                        return Err(ProtoError::new(
                            ErrorCode::OutOfRange,
                            "token: at most 1024 characters",
                        ));
                    }
                }
                if h.default_mode == Some(RunMode::OnDevice) && !h.controller_on_device {
                    return Err(ProtoError::new(
                        ErrorCode::OutOfRange,
                        "default_mode: on_device needs controller_on_device",
                    ));
                }
                h.rig.validate()
            }
            GatewayToServer::Meas(m) => {
                // A seq near 2^64 would leave no room after it (every later one "stale").
                if m.seq > MAX_SEQ {
                    return Err(ProtoError::new(
                        ErrorCode::OutOfRange,
                        format!("seq: must be <= 2^53, got {}", m.seq),
                    ));
                }
                for (what, c) in [("q1", m.q1), ("q2", m.q2)] {
                    if c.abs() > MAX_COUNTS {
                        return Err(ProtoError::new(
                            ErrorCode::OutOfRange,
                            format!("{what}: |counts| must be <= 2^31, got {c}"),
                        ));
                    }
                }
                in_range("applied_nm", m.applied_nm, -10.0, 10.0, false)?;
                if let Some(d) = &m.device {
                    for (what, v) in [
                        ("device.u", d.u),
                        ("device.u_ref", d.u_ref),
                        ("device.dq1_est", d.dq1_est),
                        ("device.dq2_est", d.dq2_est),
                        ("device.d_matched", d.tau_m_hat),
                        ("device.d_mismatched", d.tau_mis_hat),
                        ("device.q1_ref", d.q1_ref),
                        ("device.q2_ref", d.q2_ref),
                        ("device.flat", d.flat),
                    ] {
                        crate::limits::finite(what, v)?;
                    }
                }
                Ok(())
            }
            GatewayToServer::Fault(f) => text("fault.message", &f.message, MAX_FAULT_MESSAGE),
            GatewayToServer::BlackBox(b) => b.validate(),
        }
    }
}

/// Server's reply to the gateway's hello.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Welcome {
    /// Protocol version.
    pub protocol: u32,
    /// Session identifier of this gateway connection.
    pub session: String,
    /// Server name and version.
    pub server: String,
}

/// Torque command, the reply to every measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cmd {
    /// The `seq` of the measurement it answers.
    pub seq: u64,
    /// Motor torque to apply until the next sample, N m.
    pub torque_nm: f64,
    /// Power stage on.
    pub enable: bool,
}

/// A run starts (`run_id` set) or ends (`run_id` null).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    /// The run that starts, or `None` when it ended.
    pub run_id: Option<String>,
    /// Sample at which run time is 0.
    pub seq0: u64,
    /// The experiment's external torques (a sim rig plays them).
    #[serde(default)]
    pub disturbances: Vec<sea_core::experiment::Disturbance>,
    /// For a controller-on-device rig: the run's settings. The run then starts at the first
    /// measurement whose `device.k` is 0 (`seq0` here is the request's sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<DeviceRun>,
}

/// Messages the server sends to the gateway.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerToGateway {
    /// Handshake accepted.
    Welcome(Welcome),
    /// Torque command.
    Cmd(Cmd),
    /// Run start/end.
    Run(RunInfo),
    /// Error reply.
    Error(ErrorMsg),
}

impl Validate for ServerToGateway {
    fn validate(&self) -> Result<(), ProtoError> {
        match self {
            ServerToGateway::Cmd(c) => {
                crate::limits::finite("torque_nm", c.torque_nm)?;
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{parse, MAX_GATEWAY_FRAME};

    const HELLO: &str = r#"{"type":"hello","protocol":1,"token":null,
 "rig":{"name":"sim-fig4","kind":"sim","motor_counts_per_rev":2048,"link_counts_per_rev":1024,
        "ts_s":0.0005,"torque_limit_nm":0.2,"watchdog_s":0.01}}"#;

    /// [`HELLO`] with `firmware` in its rig (a JSON string's content, escapes allowed).
    fn with_firmware(f: &str) -> String {
        HELLO.replace(
            "\"watchdog_s\":0.01",
            &format!("\"watchdog_s\":0.01,\"firmware\":\"{f}\""),
        )
    }

    /// The firmware version travels in the rig's hello (optional: a hello without it parses,
    /// and the rig's info serialises without it).
    #[test]
    fn firmware_is_optional_in_the_hello() {
        let old: GatewayToServer = parse(HELLO, MAX_GATEWAY_FRAME).unwrap();
        let GatewayToServer::Hello(old) = old else {
            panic!("hello")
        };
        assert_eq!(old.rig.firmware, None);
        assert!(!serde_json::to_string(&old.rig)
            .unwrap()
            .contains("firmware"));
        let new: GatewayToServer = parse(&with_firmware("1.2.3"), MAX_GATEWAY_FRAME).unwrap();
        let GatewayToServer::Hello(new) = new else {
            panic!("hello")
        };
        assert_eq!(new.rig.firmware.as_deref(), Some("1.2.3"));
        let back: RigInfo =
            serde_json::from_str(&serde_json::to_string(&new.rig).unwrap()).unwrap();
        assert_eq!(back, new.rig);
    }

    fn code(text: &str) -> Option<ErrorCode> {
        parse::<GatewayToServer>(text, MAX_GATEWAY_FRAME)
            .err()
            .map(|e| e.code)
    }

    /// The examples of docs/protocol.md parse; one table of bad frames, one check.
    #[test]
    fn examples_and_bad_frames() {
        assert_eq!(code(HELLO), None);
        let meas = r#"{"type":"meas","seq":1234,"t_us":617000,"q1":105,"q2":52,"applied_nm":0.0132,"missed":3,"late":1}"#;
        assert_eq!(code(meas), None);
        assert_eq!(
            code(&meas.replace("\"late\":1", "\"late\":1,\"rtt_us\":41")),
            None
        );
        // The link counters ride on a measurement (docs/protocol.md's example).
        let link = r#"{"dropped":{"cobs":0,"too_short":0,"crc":2,"oversized":0,"version":0,"malformed":0,"queue_full":0},"meas_timeouts":1,"timeout_ms":20,"skipped":3,"lost":0,"device_faults":0}"#;
        let with_link = meas.replace("\"late\":1", &format!("\"late\":1,\"link\":{link}"));
        assert_eq!(code(&with_link), None);
        let Ok(GatewayToServer::Meas(m)) = parse(&with_link, MAX_GATEWAY_FRAME) else {
            panic!("meas with link")
        };
        let l = m.link.expect("link counters");
        assert_eq!((l.dropped.crc, l.dropped.total(), l.skipped), (2, 2, 3));
        assert!(l.to_string().contains("crc 2"), "{l}");
        let fault = r#"{"type":"fault","seq":7,"message":"serial read timed out"}"#;
        assert_eq!(code(fault), None);
        assert_eq!(
            code(&fault.replace("serial read timed out", "")),
            Some(ErrorCode::OutOfRange)
        );
        let cmd: ServerToGateway = parse(
            r#"{"type":"cmd","seq":1234,"torque_nm":0.0131,"enable":true}"#,
            4096,
        )
        .unwrap();
        assert!(matches!(
            cmd,
            ServerToGateway::Cmd(Cmd {
                seq: 1234,
                enable: true,
                ..
            })
        ));
        let cases: &[(&str, ErrorCode)] = &[
            ("not json", ErrorCode::Malformed),
            (r#"{"type":"nope"}"#, ErrorCode::Malformed),
            (
                r#"{"type":"meas","seq":1,"t_us":0,"q1":0,"q2":0,"applied_nm":0,"missed":0,"late":0,"x":1}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"meas","seq":1,"t_us":0,"q1":0,"q2":0,"applied_nm":1e999,"missed":0,"late":0}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"meas","seq":1,"t_us":0,"q1":0,"q2":0,"applied_nm":NaN,"missed":0,"late":0}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"meas","seq":1,"t_us":0,"q1":99999999999,"q2":0,"applied_nm":0,"missed":0,"late":0}"#,
                ErrorCode::OutOfRange,
            ),
            (
                r#"{"type":"meas","seq":-1,"t_us":0,"q1":0,"q2":0,"applied_nm":0,"missed":0,"late":0}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"meas","seq":18446744073709551615,"t_us":0,"q1":0,"q2":0,"applied_nm":0,"missed":0,"late":0}"#,
                ErrorCode::OutOfRange,
            ),
            (
                &HELLO.replace("\"protocol\":1", "\"protocol\":2"),
                ErrorCode::Version,
            ),
            (&HELLO.replace("0.0005", "5"), ErrorCode::OutOfRange),
            (&HELLO.replace("2048", "0"), ErrorCode::OutOfRange),
            (&HELLO.replace("sim-fig4", ""), ErrorCode::OutOfRange),
            (&with_firmware(""), ErrorCode::OutOfRange),
            (
                &with_firmware(&"9".repeat(MAX_FIRMWARE + 1)),
                ErrorCode::OutOfRange,
            ),
            (&with_firmware("1.2.3\\u202e"), ErrorCode::OutOfRange),
            (&with_firmware("1.2.3\\n"), ErrorCode::OutOfRange),
        ];
        for (text, want) in cases {
            assert_eq!(code(text), Some(*want), "{text}");
        }
        let big = format!(
            "{{\"type\":\"meas\",\"pad\":\"{}\"}}",
            "x".repeat(MAX_GATEWAY_FRAME)
        );
        assert_eq!(code(&big), Some(ErrorCode::TooLarge));
    }
}
