//! The status the server reports to browsers (`status` message, `GET /api/status`).

use crate::gateway::{RigInfo, RunMode};
use sea_core::ControllerConfig;
use serde::{Deserialize, Serialize};

/// Drive state (like CiA 402).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DriveState {
    /// Power stage off, torque zero.
    #[default]
    Disabled,
    /// Power stage on, torque zero.
    Ready,
    /// Loop closed.
    Enabled,
    /// Something went wrong: torque zero until `reset`.
    Fault,
}

/// Role of a browser connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Sees telemetry only.
    Viewer,
    /// May hold control.
    Operator,
}

/// Why the drive faulted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// `gateway_lost`, `stale_measurement`, `link_limit`, `velocity_limit`, `torque_limit`, `not_finite`.
    pub code: String,
    /// Human-readable detail.
    pub message: String,
}

/// A connected client, as shown to others.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClientRef {
    /// Client id.
    pub id: u64,
    /// Display name.
    pub name: String,
}

/// Gateway part of the status.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayStatus {
    /// A gateway is connected.
    pub connected: bool,
    /// Its hello.
    #[serde(default)]
    pub rig: Option<RigInfo>,
    /// Session id.
    #[serde(default)]
    pub session: Option<String>,
    /// Last measurement's seq.
    #[serde(default)]
    pub seq: u64,
    /// Measurements received this session.
    #[serde(default)]
    pub samples: u64,
    /// Measurements rejected or not answered by the server.
    #[serde(default)]
    pub server_missed: u64,
    /// The gateway's own missed-command count.
    #[serde(default)]
    pub gateway_missed: u64,
    /// The gateway's late ticks.
    #[serde(default)]
    pub late_ticks: u64,
    /// Samples the gateway skipped (gaps in seq).
    #[serde(default)]
    pub seq_gaps: u64,
    /// The gateway's link counters (a serial rig's: frames dropped by reason, measurement
    /// timeouts, skipped samples), as it last reported them; null for a rig without a link.
    #[serde(default)]
    pub link: Option<crate::gateway::LinkCounters>,
    /// Round trip reported by the gateway over the last status period (~500 ms):
    /// `[p50, p99, max]` in microseconds; null before any.
    #[serde(default)]
    pub rtt_us: Option<[u64; 3]>,
    /// The gateway's address as the server sees it (`ip:port`), to check before `arm`.
    #[serde(default)]
    pub peer: Option<String>,
    /// It presented the gateway token (false only when the server takes any gateway).
    #[serde(default)]
    pub authenticated: bool,
    /// When it connected, ms since the Unix epoch.
    #[serde(default)]
    pub connected_unix_ms: Option<u64>,
    /// The run modes the rig offers (`start_run`'s `run_mode`); empty without a gateway.
    #[serde(default)]
    pub run_modes: Vec<RunMode>,
    /// The mode of a run whose `start_run` names none.
    #[serde(default)]
    pub default_run_mode: Option<RunMode>,
}

/// Control lock part of the status.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlStatus {
    /// Who holds control.
    pub holder: Option<ClientRef>,
    /// Pending requests.
    #[serde(default)]
    pub requests: Vec<ClientRef>,
}

/// The running run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunStatus {
    /// Run id.
    pub id: String,
    /// Experiment name.
    pub experiment: String,
    /// Run time, s.
    pub t_s: f64,
    /// Run length, s.
    pub duration_s: f64,
    /// Samples recorded so far.
    pub samples: u64,
    /// Started as unattended: it goes on without an operator in control.
    #[serde(default)]
    pub unattended: bool,
    /// Who steps the controller.
    pub run_mode: RunMode,
}

/// Software limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Torque, N m.
    pub torque_nm: f64,
    /// Link angle, rad.
    pub link_rad: f64,
    /// Velocity (motor and link), rad/s.
    pub velocity_rad_s: f64,
}

/// Full server status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Status {
    /// Drive state.
    pub drive: DriveState,
    /// Fault reason while in `fault`.
    pub fault: Option<Fault>,
    /// Gateway.
    pub gateway: GatewayStatus,
    /// Control lock.
    pub control: ControlStatus,
    /// Running run.
    pub run: Option<RunStatus>,
    /// Controller settings in use.
    pub settings: ControllerConfig,
    /// Software limits.
    pub limits: Limits,
    /// UI connections.
    pub viewers: usize,
    /// Control commands refused to viewers since the server started (each one is answered to
    /// that viewer only; the audit log gets a periodic count, not a line each).
    #[serde(default)]
    pub viewer_refusals: u64,
    /// The deadman is counting: nobody holds control while the drive is ready/enabled (and the
    /// run, if any, is not unattended); at 0 s the run is stopped and the drive disabled.
    #[serde(default)]
    pub deadman_s: Option<f64>,
}
