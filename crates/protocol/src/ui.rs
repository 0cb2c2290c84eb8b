//! Browser <-> server messages (`/ws/ui`).

use crate::error::{ErrorCode, ErrorMsg, ProtoError};
use crate::limits::{finite, in_range, text, Validate};
use sea_core::controller::GainDesign;
use sea_core::gains::Pole;
use sea_core::observer::ObserverKind;
use sea_core::telemetry::Row;
use sea_core::{Experiment, Law, Mode};
use serde::{Deserialize, Serialize};

pub use crate::status::{
    ClientRef, ControlStatus, DriveState, Fault, GatewayStatus, Limits, Role, RunStatus, Status,
};

/// Largest `id` a command may carry (2^53, exact in JavaScript).
pub const MAX_ID: u64 = 1 << 53;

/// First frame from a browser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UiHello {
    /// Protocol version ([`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION)).
    pub protocol: u32,
    /// Operator or viewer token.
    #[serde(default)]
    pub token: Option<String>,
    /// Display name, 1..64 characters.
    #[serde(default)]
    pub name: Option<String>,
}

/// Optional changes to an experiment's controller and duration for one run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    /// PRC or DFC.
    #[serde(default)]
    pub law: Option<Law>,
    /// Position or force.
    #[serde(default)]
    pub mode: Option<Mode>,
    /// Paper or digital observer.
    #[serde(default)]
    pub observer: Option<ObserverKind>,
    /// Gain design.
    #[serde(default)]
    pub gain_design: Option<GainDesign>,
    /// Four closed-loop poles, rad/s.
    #[serde(default)]
    pub poles: Option<Vec<Pole>>,
    /// DOb bandwidth, rad/s.
    #[serde(default)]
    pub dob_bandwidth_rad_s: Option<f64>,
    /// Torque limit, N m.
    #[serde(default)]
    pub torque_limit_nm: Option<f64>,
    /// Run length, s.
    #[serde(default)]
    pub duration_s: Option<f64>,
}

impl Overrides {
    /// Writes the overrides into `e` (validate `e` afterwards).
    pub fn apply(&self, e: &mut Experiment) {
        let c = &mut e.controller;
        if let Some(v) = self.law {
            c.law = v;
        }
        if let Some(v) = self.mode {
            c.mode = v;
        }
        if let Some(v) = self.observer {
            c.observer = v;
        }
        if let Some(v) = self.gain_design {
            c.gain_design = v;
        }
        if let Some(v) = &self.poles {
            c.poles = v.clone();
        }
        if let Some(v) = self.dob_bandwidth_rad_s {
            c.dob_bandwidth_rad_s = v;
        }
        if let Some(v) = self.torque_limit_nm {
            c.torque_limit_nm = v;
        }
        if let Some(v) = self.duration_s {
            e.duration_s = v;
        }
    }
}

impl Validate for Overrides {
    fn validate(&self) -> Result<(), ProtoError> {
        if let Some(p) = &self.poles {
            if p.len() != 4 {
                return Err(ProtoError::new(
                    ErrorCode::OutOfRange,
                    format!("overrides.poles: need 4 poles, got {}", p.len()),
                ));
            }
            for q in p {
                finite("overrides.poles[].re", q.re)?;
                finite("overrides.poles[].im", q.im)?;
            }
        }
        if let Some(g) = self.dob_bandwidth_rad_s {
            in_range("overrides.dob_bandwidth_rad_s", g, 0.0, 1e5, true)?;
        }
        if let Some(t) = self.torque_limit_nm {
            in_range("overrides.torque_limit_nm", t, 0.0, 10.0, true)?;
        }
        if let Some(d) = self.duration_s {
            in_range("overrides.duration_s", d, 0.0, 3600.0, true)?;
        }
        Ok(())
    }
}

/// Messages a browser sends. Every command may carry a client-chosen `id`, echoed in the reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum UiToServer {
    /// Handshake (first frame).
    Hello(UiHello),
    /// Take control (or queue a request).
    Acquire {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// Give control up.
    Release {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// Give control to another operator.
    Handover {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
        /// Client id of the new holder.
        to: u64,
    },
    /// `disabled` -> `ready`.
    Arm {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
        /// The gateway session the operator checked (`status.gateway.session`); if given and
        /// another gateway is connected now, `arm` is refused.
        #[serde(default)]
        session: Option<String>,
    },
    /// `ready` -> `enabled`.
    Enable {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// -> `disabled`.
    Disable {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// Any operator: end the run, -> `disabled`.
    Stop {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// `fault` -> `disabled`.
    Reset {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// Start a recorded run.
    StartRun {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
        /// A built-in name (string) or an experiment object.
        experiment: serde_json::Value,
        /// Optional changes.
        #[serde(default)]
        overrides: Option<Overrides>,
        /// The run may go on without an operator connected (else the deadman stops it and
        /// disables the drive a grace period after control is lost).
        #[serde(default)]
        unattended: bool,
        /// Who steps the controller in this run (`status.gateway.run_modes` lists what the rig
        /// offers); absent: the rig's default (`status.gateway.default_run_mode`).
        #[serde(default)]
        run_mode: Option<crate::gateway::RunMode>,
    },
    /// End the run; the drive holds.
    StopRun {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
    /// Liveness.
    Ping {
        /// Client-chosen id.
        #[serde(default)]
        id: Option<u64>,
    },
}

impl UiToServer {
    /// The message's type name as on the wire.
    pub fn name(&self) -> &'static str {
        match self {
            UiToServer::Hello(_) => "hello",
            UiToServer::Acquire { .. } => "acquire",
            UiToServer::Release { .. } => "release",
            UiToServer::Handover { .. } => "handover",
            UiToServer::Arm { .. } => "arm",
            UiToServer::Enable { .. } => "enable",
            UiToServer::Disable { .. } => "disable",
            UiToServer::Stop { .. } => "stop",
            UiToServer::Reset { .. } => "reset",
            UiToServer::StartRun { .. } => "start_run",
            UiToServer::StopRun { .. } => "stop_run",
            UiToServer::Ping { .. } => "ping",
        }
    }

    /// The command's `id`, if any.
    pub fn id(&self) -> Option<u64> {
        match self {
            UiToServer::Hello(_) => None,
            UiToServer::Acquire { id }
            | UiToServer::Release { id }
            | UiToServer::Handover { id, .. }
            | UiToServer::Arm { id, .. }
            | UiToServer::Enable { id }
            | UiToServer::Disable { id }
            | UiToServer::Stop { id }
            | UiToServer::Reset { id }
            | UiToServer::StartRun { id, .. }
            | UiToServer::StopRun { id }
            | UiToServer::Ping { id } => *id,
        }
    }
}

impl Validate for UiToServer {
    fn validate(&self) -> Result<(), ProtoError> {
        if let Some(id) = self.id() {
            if id > MAX_ID {
                return Err(ProtoError::new(
                    ErrorCode::OutOfRange,
                    "id: must be <= 2^53",
                ));
            }
        }
        match self {
            UiToServer::Hello(h) => {
                crate::check_version(h.protocol)?;
                if let Some(n) = &h.name {
                    text("name", n, 64)?;
                }
                if let Some(t) = &h.token {
                    if t.len() > crate::MAX_TOKEN {
                        return Err(ProtoError::new(
                            ErrorCode::OutOfRange,
                            "token: at most 1024 characters",
                        ));
                    }
                }
                Ok(())
            }
            UiToServer::Arm {
                session: Some(s), ..
            } => text("session", s, 32),
            UiToServer::StartRun {
                experiment,
                overrides,
                ..
            } => {
                match experiment {
                    serde_json::Value::String(s) => text("experiment", s, 64)?,
                    serde_json::Value::Object(_) => {}
                    _ => {
                        return Err(ProtoError::new(
                            ErrorCode::Malformed,
                            "experiment: must be a name or an object",
                        ))
                    }
                }
                if let Some(o) = overrides {
                    o.validate()?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// The state a host-in-the-loop run's controller started from (`run_started.start`): the run's
/// controller continues from the one that held the link (its torque, observer and velocity
/// filters: no jump at the start), so a twin of the run starts its plant at the first sample's
/// measured positions with the controller's velocity estimates and imports `controller`
/// (`sea_core::Controller::import_state`). JSON numbers are exact here: serde_json writes the
/// shortest decimal that reads back to the same f64, and a browser's `JSON.parse` reads it back
/// correctly rounded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunStart {
    /// `seq` of the run's first sample.
    pub seq: u64,
    /// Motor angle measured at the first sample, rad.
    pub q1_rad: f64,
    /// Link angle measured at the first sample, rad.
    pub q2_rad: f64,
    /// The controller's motor velocity estimate before the first sample, rad/s.
    pub dq1_rad_s: f64,
    /// The controller's link velocity estimate before the first sample, rad/s.
    pub dq2_rad_s: f64,
    /// The torque the drive applied before the run, N m (the last torque the controller holds).
    pub held_torque_nm: f64,
    /// `sea_core::Controller::state` before the first sample (`state_len` values: velocity
    /// filters, observer, force-mode integrator, last torque).
    pub controller: Vec<f64>,
}

/// Server's reply to a browser's hello.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UiWelcome {
    /// Protocol version.
    pub protocol: u32,
    /// This connection's id.
    pub client_id: u64,
    /// Granted role.
    pub role: Role,
    /// Display name.
    pub name: String,
    /// Built-in experiment names.
    pub experiments: Vec<String>,
    /// Samples per telemetry batch.
    pub batch_len: usize,
    /// Telemetry columns (besides `seq`).
    pub columns: Vec<String>,
    /// Current status.
    pub status: Status,
}

/// The columns of a telemetry [`Batch`] besides `seq`: the columns of
/// `sea_core::telemetry::COLUMNS` a rig has (clock, measured, controller), in that order. The
/// true columns exist only in simulation and the raw rig columns only in recordings, so batches
/// leave them out (a test checks this list against the core's).
pub const COLUMNS: [&str; 15] = [
    "t",
    "r",
    "q1_meas",
    "q2_meas",
    "dq1_est",
    "dq2_est",
    "q1_ref",
    "q2_ref",
    "u",
    "u_ref",
    "tau_m_hat",
    "tau_mis_hat",
    "spring_force_meas",
    "y",
    "error",
];

/// One loop sample as the server records and streams it (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopSample {
    /// Gateway sample number.
    pub seq: u64,
    /// The telemetry row (true columns absent).
    pub row: Row,
}

/// A batch of consecutive samples, columnar; the fields are [`COLUMNS`] (see
/// `sea_core::telemetry::COLUMNS` for units and meaning).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)] // each field is the telemetry column of the same name
pub struct Batch {
    /// Run id, or `None` outside a run.
    pub run: Option<String>,
    /// Number of samples.
    pub n: usize,
    /// Sample numbers.
    pub seq: Vec<u64>,
    pub t: Vec<f64>,
    pub r: Vec<f64>,
    pub q1_meas: Vec<f64>,
    pub q2_meas: Vec<f64>,
    pub dq1_est: Vec<f64>,
    pub dq2_est: Vec<f64>,
    pub q1_ref: Vec<f64>,
    pub q2_ref: Vec<f64>,
    pub u: Vec<f64>,
    pub u_ref: Vec<f64>,
    pub tau_m_hat: Vec<f64>,
    pub tau_mis_hat: Vec<f64>,
    pub spring_force_meas: Vec<f64>,
    pub y: Vec<f64>,
    pub error: Vec<f64>,
}

impl Batch {
    /// A batch from samples.
    pub fn from_samples(run: Option<String>, samples: &[LoopSample]) -> Self {
        let col = |f: fn(&Row) -> f64| samples.iter().map(|s| f(&s.row)).collect::<Vec<f64>>();
        Batch {
            run,
            n: samples.len(),
            seq: samples.iter().map(|s| s.seq).collect(),
            t: col(|r| r.t),
            r: col(|r| r.r),
            q1_meas: col(|r| r.q1_meas),
            q2_meas: col(|r| r.q2_meas),
            dq1_est: col(|r| r.dq1_est),
            dq2_est: col(|r| r.dq2_est),
            q1_ref: col(|r| r.q1_ref),
            q2_ref: col(|r| r.q2_ref),
            u: col(|r| r.u),
            u_ref: col(|r| r.u_ref),
            tau_m_hat: col(|r| r.tau_m_hat),
            tau_mis_hat: col(|r| r.tau_mis_hat),
            spring_force_meas: col(|r| r.spring_force_meas),
            y: col(|r| r.y),
            error: col(|r| r.error),
        }
    }
}

/// One audit-log entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogEntry {
    /// Wall-clock time, ms since the Unix epoch.
    pub t_unix_ms: u64,
    /// Who: `name#id`, `server` or `gateway`.
    pub who: String,
    /// Command or event.
    pub cmd: String,
    /// What happened (`accepted`, `refused: ...`, transition).
    pub detail: String,
}

/// Messages the server sends to browsers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerToUi {
    /// Handshake accepted.
    Welcome(UiWelcome),
    /// Status snapshot.
    Status(Status),
    /// Telemetry batch.
    Telemetry(Batch),
    /// Dropped for not keeping up; the connection closes.
    Lagged {
        /// Batches skipped.
        skipped: u64,
    },
    /// Command accepted.
    Ack {
        /// The command's id.
        #[serde(default)]
        id: Option<u64>,
        /// The command's type.
        cmd: String,
        /// Detail (run id for `start_run`).
        #[serde(default)]
        message: String,
    },
    /// Someone asks the holder for control.
    ControlRequest {
        /// Who asks.
        from: ClientRef,
    },
    /// Audit log entry.
    Log(LogEntry),
    /// A run started (its first sample is the next telemetry batch with this `run`).
    RunStarted {
        /// Run id.
        run_id: String,
        /// The experiment as run (overrides applied), `sea-experiment` JSON: what the page
        /// simulates as the prediction.
        experiment: serde_json::Value,
        /// Who steps the controller in this run.
        run_mode: crate::gateway::RunMode,
        /// Where the run's controller started (host-in-the-loop runs): what a twin needs to
        /// start from the same state. Absent for on-device runs and from older servers.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        start: Option<RunStart>,
    },
    /// A run ended.
    RunEnded {
        /// Run id.
        run_id: String,
        /// `completed`, `stopped`, `fault`, `disabled`, `gateway_lost`.
        reason: String,
        /// Samples recorded.
        samples: u64,
    },
    /// Error reply.
    Error(ErrorMsg),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{parse, MAX_UI_FRAME};

    fn code(text: &str) -> Option<ErrorCode> {
        parse::<UiToServer>(text, MAX_UI_FRAME)
            .err()
            .map(|e| e.code)
    }

    #[test]
    fn commands_parse_and_bad_ones_are_refused() {
        let ok = [
            r#"{"type":"hello","protocol":1,"token":"3f9a","name":"alice"}"#,
            r#"{"type":"hello","protocol":1}"#,
            r#"{"type":"acquire","id":1}"#,
            r#"{"type":"release"}"#,
            r#"{"type":"handover","to":14}"#,
            r#"{"type":"arm"}"#,
            r#"{"type":"enable","id":2}"#,
            r#"{"type":"start_run","id":3,"experiment":"fig4","overrides":{"law":"dfc","dob_bandwidth_rad_s":500,"poles":[-100,-100,{"re":-90,"im":10},{"re":-90,"im":-10}]}}"#,
            r#"{"type":"start_run","experiment":{"name":"x"}}"#,
            r#"{"type":"stop_run"}"#,
            r#"{"type":"stop"}"#,
            r#"{"type":"reset"}"#,
            r#"{"type":"ping","id":9}"#,
        ];
        for t in ok {
            assert_eq!(code(t), None, "{t}");
        }
        let bad: &[(&str, ErrorCode)] = &[
            (r#"{"type":"hello","protocol":0}"#, ErrorCode::Version),
            (
                r#"{"type":"hello","protocol":1,"name":""}"#,
                ErrorCode::OutOfRange,
            ),
            (
                r#"{"type":"enable","id":1,"extra":true}"#,
                ErrorCode::Malformed,
            ),
            (r#"{"type":"enable","id":-1}"#, ErrorCode::Malformed),
            (
                r#"{"type":"enable","id":9007199254740993}"#,
                ErrorCode::OutOfRange,
            ),
            (
                r#"{"type":"start_run","experiment":3}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"start_run","experiment":"fig4","overrides":{"dob_bandwidth_rad_s":-1}}"#,
                ErrorCode::OutOfRange,
            ),
            (
                r#"{"type":"start_run","experiment":"fig4","overrides":{"dob_bandwidth_rad_s":1e999}}"#,
                ErrorCode::Malformed,
            ),
            (
                r#"{"type":"start_run","experiment":"fig4","overrides":{"poles":[-1]}}"#,
                ErrorCode::OutOfRange,
            ),
            (
                r#"{"type":"start_run","experiment":"fig4","overrides":{"bogus":1}}"#,
                ErrorCode::Malformed,
            ),
            (r#"[1,2]"#, ErrorCode::Malformed),
        ];
        for (t, want) in bad {
            assert_eq!(code(t), Some(*want), "{t}");
        }
    }

    #[test]
    fn server_messages_round_trip() {
        let b = Batch::from_samples(
            Some("r1".into()),
            &[LoopSample {
                seq: 5,
                row: Row::from_values(&[1.0; sea_core::telemetry::N]),
            }],
        );
        // every column of the batch is named as its column of the one telemetry list
        let json = serde_json::to_value(&b).unwrap();
        for c in COLUMNS {
            assert_eq!(json[c], serde_json::json!([1.0]), "{c}");
        }
        use sea_core::telemetry::{Source, COLUMNS as ALL};
        let rig: Vec<&str> = ALL
            .iter()
            .filter(|c| {
                matches!(
                    c.source,
                    Source::Clock | Source::Measured | Source::Controller
                )
            })
            .map(|c| c.name)
            .filter(|n| *n != "seq")
            .collect();
        assert_eq!(rig, COLUMNS);
        let text = serde_json::to_string(&ServerToUi::Telemetry(b.clone())).unwrap();
        assert!(text.starts_with(r#"{"type":"telemetry""#), "{text}");
        let back: ServerToUi = serde_json::from_str(&text).unwrap();
        assert_eq!(back, ServerToUi::Telemetry(b));
        let e = ServerToUi::Error(ErrorMsg {
            id: Some(7),
            seq: None,
            code: ErrorCode::Forbidden,
            message: "no".into(),
        });
        let text = serde_json::to_string(&e).unwrap();
        assert_eq!(
            text,
            r#"{"type":"error","id":7,"code":"forbidden","message":"no"}"#
        );
    }
}
