//! Every recorded run also as MCAP, `<runs>/<id>.mcap`, beside its CSV: the same rows on
//! `/sea/sample` (sea-telemetry's JSON, log time = the run's start on the wall clock + run time),
//! the run's settings and end on `/sea/run`, drive state changes on `/sea/drive`, the audit lines
//! during the run on `/sea/log`. Written by the recorder thread, never by the loop. zstd chunks
//! of [`sea_telemetry::CHUNK_BYTES`] go to the file as each fills, so a crash loses at most the
//! open chunk; the summary is written at the run's end.

use crate::flow::RunMeta;
use sea_protocol::ui::LoopSample;
use sea_telemetry::{McapLog, CHUNK_BYTES, TOPIC_DRIVE, TOPIC_LOG, TOPIC_RUN};
use serde_json::{json, Value};
use std::fs::File;
use std::path::Path;

/// The MCAP file of the run being recorded.
pub struct McapSink {
    log: McapLog<File>,
    t0_ns: u64,
    last_ns: u64,
}

impl McapSink {
    /// Starts `<dir>/<id>.mcap` with the run's settings.
    pub fn start(dir: &Path, meta: &RunMeta) -> Result<Self, String> {
        let path = dir.join(format!("{}.mcap", meta.id));
        let f = File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let log = McapLog::new(f, CHUNK_BYTES).map_err(|e| e.to_string())?;
        let t0_ns = meta.started_unix_ms.saturating_mul(1_000_000);
        let mut s = Self {
            log,
            t0_ns,
            last_ns: t0_ns,
        };
        let msg = json!({
            "event": "start",
            "id": meta.id,
            "experiment": meta.experiment_json,
            "operator": meta.operator,
            "rig": meta.rig,
            "ts_s": meta.ts_s,
            "seq0": meta.seq0,
        });
        s.log
            .json(TOPIC_RUN, t0_ns, &msg)
            .map_err(|e| e.to_string())?;
        // A run starts only with the drive enabled; later changes come from the loop.
        s.drive(&json!({"state": "enabled", "fault": null}))?;
        Ok(s)
    }

    /// One sample.
    pub fn sample(&mut self, r: &LoopSample) -> Result<(), String> {
        let t = r.row.t;
        let ns = self.t0_ns + (t.max(0.0) * 1e9).round() as u64;
        self.last_ns = self.last_ns.max(ns);
        self.log.sample(ns, &r.row).map_err(|e| e.to_string())
    }

    /// A drive state change.
    pub fn drive(&mut self, msg: &Value) -> Result<(), String> {
        self.log
            .json(TOPIC_DRIVE, self.last_ns, msg)
            .map_err(|e| e.to_string())
    }

    /// An audit-log line (a JSON `LogEntry`; other text is kept as `detail`).
    pub fn audit(&mut self, line: &str) -> Result<(), String> {
        let msg = serde_json::from_str::<Value>(line).unwrap_or_else(|_| json!({"detail": line}));
        let ns = msg["t_unix_ms"]
            .as_u64()
            .map_or(self.last_ns, |ms| ms.saturating_mul(1_000_000));
        self.log
            .json(TOPIC_LOG, ns, &msg)
            .map_err(|e| e.to_string())
    }

    /// Ends the file with the run's end (`reason`, samples recorded) and its summary.
    pub fn finish(mut self, reason: &str, samples: u64) -> Result<(), String> {
        let msg = json!({"event": "end", "reason": reason, "samples": samples});
        self.log
            .json(TOPIC_RUN, self.last_ns, &msg)
            .map_err(|e| e.to_string())?;
        self.log.finish().map(|_| ()).map_err(|e| e.to_string())
    }
}
