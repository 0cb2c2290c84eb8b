//! `sea run SCENARIO --out run.mcap`: the run as an MCAP file (sea-telemetry's topics: the
//! experiment on `/sea/run` at the start, one `/sea/sample` per sample at its run time, the
//! metrics on `/sea/run` at the end).

use anyhow::{Context, Result};
use sea_core::{metrics::Metrics, Experiment, Row};
use sea_telemetry::{McapLog, CHUNK_BYTES, TOPIC_RUN};
use serde_json::json;

/// Run time `t` (s) as MCAP log time (ns).
fn ns(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

/// Writes the run to `path` as MCAP.
pub fn write(path: &str, e: &Experiment, m: &Metrics, rows: &[Row]) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {path}"))?;
    let mut log = McapLog::new(std::io::BufWriter::new(f), CHUNK_BYTES)?;
    let exp: serde_json::Value = serde_json::from_str(&sea_experiment::to_json(e))?;
    log.json(
        TOPIC_RUN,
        0,
        &json!({"event": "start", "id": e.name, "experiment": exp}),
    )?;
    for s in rows {
        log.sample(ns(s.t), s)?;
    }
    let end = rows.last().map_or(0, |s| ns(s.t));
    log.json(
        TOPIC_RUN,
        end,
        &json!({"event": "end", "id": e.name, "reason": "completed", "samples": rows.len(), "metrics": m}),
    )?;
    use std::io::Write;
    log.finish()?
        .flush()
        .with_context(|| format!("cannot write {path}"))?;
    Ok(())
}
