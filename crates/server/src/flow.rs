//! What leaves the loop, as plain data: [`Flow`] (samples, run start and end, audit lines,
//! drive changes, in loop order) and [`RunMeta`] (everything about a run but its samples). A
//! leaf: it imports nothing from the rest of the server, so the drive (which produces these),
//! the telemetry task, the recorder, the crash journal and the MCAP writer (which consume them)
//! all depend on it and not on each other. It must never hold a channel, a lock or a file.

use sea_core::ControllerConfig;
use sea_protocol::gateway::{RigInfo, RunMode};
use sea_protocol::ui::{DriveState, LoopSample, Overrides};
use serde::{Deserialize, Serialize};

/// What leaves the loop, in loop order.
// Samples are nearly every message and travel by value: boxing them would allocate per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Flow {
    /// One loop sample (its row holds the gateway's clock and raw counts too).
    Sample(LoopSample),
    /// A run starts with the next sample.
    RunStart(Box<RunMeta>),
    /// The run ended after the previous sample.
    RunEnd {
        /// Run id.
        id: String,
        /// Why (`completed`, `stopped`, `fault`, ...).
        reason: String,
        /// Samples the loop counted in the run.
        samples: u64,
    },
    /// An audit-log line.
    Audit(String),
    /// The drive state changed (noted with the next sample, at a run's end and at every drain).
    Drive {
        /// The new state.
        state: DriveState,
        /// The fault code, in `Fault`.
        fault: Option<String>,
    },
}

/// Everything about one run except its samples (`<id>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMeta {
    /// Run id (file stem).
    pub id: String,
    /// Experiment name.
    pub experiment: String,
    /// Experiment description.
    pub description: String,
    /// Who started it (`name#id`).
    pub operator: String,
    /// The rig it ran on.
    pub rig: Option<RigInfo>,
    /// Who stepped the controller (absent in runs recorded before modes were per run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_mode: Option<RunMode>,
    /// Controller settings used.
    pub settings: ControllerConfig,
    /// The full experiment (overrides applied), `sea-experiment` JSON.
    pub experiment_json: serde_json::Value,
    /// The overrides the operator gave.
    pub overrides: Option<Overrides>,
    /// Sample time, s.
    pub ts_s: f64,
    /// First sample's seq.
    pub seq0: Option<u64>,
    /// Start, ms since the Unix epoch.
    pub started_unix_ms: u64,
    /// End, ms since the Unix epoch (None while running, or if the server died).
    pub ended_unix_ms: Option<u64>,
    /// `completed`, `stopped`, `fault`, `disabled`, `gateway_lost`.
    pub end_reason: Option<String>,
    /// Samples in the CSV.
    pub samples: u64,
    /// CSV columns.
    pub columns: Vec<String>,
}
