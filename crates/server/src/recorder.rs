//! Run recording, off the loop's hot path: a plain thread receives every sample of a run through
//! a channel and writes `<runs>/<id>.csv`, with the run's settings in `<runs>/<id>.json`. The list
//! of runs is read back from the directory, so runs survive a restart. The loop also journals
//! every run sample into a memory-mapped ring ([`crate::recorder_ring`]) from which a crash's
//! repair completes the CSV; the recorder tells the loop how far it got ([`Progress`]) and stops a
//! run its disk budget cannot hold.

use crate::drive::Record;
use crate::recorder_ring::{tag_of, Progress, StopWhy};
use crate::state::Frame;
use sea_core::ControllerConfig;
use sea_protocol::gateway::{RigInfo, RunMode};
use sea_protocol::ui::{Overrides, ServerToUi};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tokio::sync::broadcast;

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

/// What the recorder thread is told.
// Samples are nearly every message and travel by value: boxing them would allocate per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum RecMsg {
    /// A run starts.
    Start(Box<RunMeta>),
    /// One sample of the running run.
    Record(Record),
    /// The run ended.
    End {
        /// Run id.
        id: String,
        /// Why.
        reason: String,
        /// Samples the loop counted.
        samples: u64,
    },
    /// A line for the audit log.
    Audit(String),
    /// The drive state changed (`{"state": .., "fault": ..}`), for the run's MCAP file.
    Drive(serde_json::Value),
}

/// The CSV is flushed whenever the recorder has drained its queue (every batch the telemetry
/// task forwards, i.e. every [`crate::state::FLOW_POLL`]), and at least every this many rows.
pub const FLUSH_EVERY: u64 = 100;

/// CSV header columns: the one telemetry list, `sea_core::telemetry::COLUMNS` (true columns
/// are empty cells in a recording).
pub fn csv_columns() -> Vec<String> {
    sea_core::telemetry::NAMES
        .iter()
        .map(|s| s.to_string())
        .collect()
}

struct Current {
    meta: RunMeta,
    csv: BufWriter<File>,
    rows: u64,
    /// The run's tag in the journal.
    tag: u64,
    /// CSV bytes written.
    bytes: u64,
    /// Bytes it may reach before older runs are pruned again to make room ([`Budget`]).
    allowance: u64,
    /// Rows are no longer written (budget spent or a write failed; the loop was asked to stop).
    stopped: bool,
    /// The same run as MCAP (`None` if its file could not be written).
    mcap: Option<crate::mcap_sink::McapSink>,
}

/// Where runs are recorded and how much disk they may take.
#[derive(Debug, Clone)]
pub struct Budget {
    /// The runs directory.
    pub dir: PathBuf,
    /// All runs together take at most this (the oldest finished runs are pruned first; a run
    /// that alone would exceed it is stopped).
    pub bytes: u64,
    /// Free space a run leaves on the disk.
    pub reserve: u64,
    /// The audit log's budget (current and previous file, [`crate::audit_log`]).
    pub audit_bytes: u64,
}

/// Bytes kept free in the budget for the run's JSON to grow when it ends (end time, reason,
/// sample count: ~60 bytes).
pub const META_GROWTH: u64 = 1024;

/// Rows between two checks of the disk's free space (1 s of a 2 kHz run).
pub const FREE_CHECK_ROWS: u64 = 2000;

/// Bytes free for this process on the file system of `dir` (`None` if it cannot be asked).
pub fn free_bytes(dir: &Path) -> Option<u64> {
    let st = nix::sys::statvfs::statvfs(dir).ok()?;
    Some((st.blocks_available() as u64).saturating_mul(st.fragment_size() as u64))
}

/// Starts the recorder thread; `events` gets a `run_ended` message once a run's files are
/// complete; `progress` tells the loop how far it got.
pub fn spawn(
    budget: Budget,
    progress: Arc<Progress>,
    events: broadcast::Sender<Frame>,
    log: crate::logging::Log,
    audit: impl Fn(&str, &str) + Send + 'static,
) -> std::sync::mpsc::Sender<RecMsg> {
    let Budget {
        dir,
        bytes: budget,
        reserve,
        audit_bytes,
    } = budget;
    let mut audit_log = crate::audit_log::AuditLog::new(dir.clone(), audit_bytes);
    // Before anything is listed or recorded: repair what a crash left.
    for r in crate::retention::repair(&dir) {
        audit(
            "repair",
            &format!(
                "{}: cut by a crash; {} samples kept ({} from the crash journal; {} bytes of a torn row cut)",
                r.id, r.samples, r.from_journal, r.cut
            ),
        );
    }
    let (tx, rx) = std::sync::mpsc::channel::<RecMsg>();
    std::thread::Builder::new()
        .name("sea-recorder".into())
        .spawn(move || {
            if let Err(e) = std::fs::create_dir_all(&dir) {
                log.line(format!("cannot create runs dir {}: {e}", dir.display()));
            }
            let prune = |room: u64, keep: Option<&str>| {
                for (id, bytes) in crate::retention::prune(&dir, budget, room, keep) {
                    audit(
                        "prune",
                        &format!(
                            "{id} ({} MiB) deleted: the runs directory keeps under {} MiB",
                            bytes >> 20,
                            budget >> 20
                        ),
                    );
                }
            };
            prune(0, None);
            let mut cur: Option<Current> = None;
            let mut dirty = false;
            // Run rows received since the start (written, or dropped on purpose); published to
            // the loop once they are flushed.
            let mut handled = 0u64;
            let mut line = Vec::with_capacity(512);
            let stop = |c: &mut Current, why: StopWhy, detail: String| {
                c.stopped = true;
                progress.ask_stop(c.tag, why);
                audit("recording_stopped", &format!("{}: {detail}", c.meta.id));
            };
            loop {
                let m = if dirty {
                    match rx.try_recv() {
                        Ok(m) => m,
                        Err(std::sync::mpsc::TryRecvError::Empty) => {
                            // Queue drained: what arrived is on disk before waiting again.
                            if let Some(c) = cur.as_mut() {
                                if let Err(e) = c.csv.flush() {
                                    if !c.stopped {
                                        stop(c, StopWhy::WriteFailed, format!("CSV: {e}"));
                                    }
                                }
                            }
                            progress.handled(handled);
                            dirty = false;
                            continue;
                        }
                        Err(std::sync::mpsc::TryRecvError::Disconnected) => break,
                    }
                } else {
                    match rx.recv() {
                        Ok(m) => m,
                        Err(_) => break,
                    }
                };
                match m {
                    RecMsg::Start(meta) => {
                        if let Some(c) = cur.take() {
                            finish(&dir, c, "interrupted", &events, &log);
                        }
                        // Room for the next step of the run only, never for its requested length:
                        // a long run stopped early prunes nothing it did not need.
                        let step = crate::retention::reserve_step(budget);
                        prune(crate::retention::expected_bytes(&meta).min(step), None);
                        match File::create(dir.join(format!("{}.csv", meta.id))) {
                            Ok(f) => {
                                let mut csv = BufWriter::with_capacity(1 << 16, f);
                                let _ = writeln!(csv, "{}", csv_columns().join(","));
                                let _ = write_meta(&dir, &meta);
                                // What this run may take: the budget less every run's files
                                // (this one's JSON included), and the disk's free space less
                                // the reserve.
                                let others = crate::retention::used_bytes(&dir);
                                let free = free_bytes(&dir).map_or(u64::MAX, |f| f.saturating_sub(reserve));
                                let mcap = crate::mcap_sink::McapSink::start(&dir, &meta)
                                    .map_err(|e| log.line(format!("run {} MCAP: {e}", meta.id)))
                                    .ok();
                                cur = Some(Current {
                                    tag: tag_of(&meta.id),
                                    meta: *meta,
                                    csv,
                                    rows: 0,
                                    bytes: 0,
                                    allowance: budget
                                        .saturating_sub(others + META_GROWTH)
                                        .min(step)
                                        .min(free),
                                    stopped: false,
                                    mcap,
                                });
                            }
                            Err(e) => log.line(format!("cannot record run {}: {e}", meta.id)),
                        }
                    }
                    RecMsg::Record(r) => {
                        handled += 1;
                        dirty = true;
                        let Some(c) = cur.as_mut().filter(|c| !c.stopped) else {
                            continue;
                        };
                        line.clear();
                        let _ = write_row(&mut line, &r);
                        if c.rows % FREE_CHECK_ROWS == 0 && c.rows > 0 {
                            if let Some(f) = free_bytes(&dir) {
                                c.allowance = c.allowance.min(c.bytes + f.saturating_sub(reserve));
                            }
                        }
                        // The row's CSV line, and its share of the MCAP file (about: zstd
                        // chunks are written whole).
                        let cost = line.len() as u64
                            + if c.mcap.is_some() { crate::retention::MCAP_ROW_BYTES } else { 0 };
                        if c.bytes + cost > c.allowance {
                            // What it wrote so far is on disk; older runs make room for one more
                            // step (the run's reserve), as far as the budget and the disk allow.
                            let _ = c.csv.flush();
                            let step = crate::retention::reserve_step(budget);
                            prune(step + META_GROWTH, Some(&c.meta.id));
                            let used = crate::retention::used_bytes(&dir);
                            let left = budget.saturating_sub(used + META_GROWTH).min(step);
                            let free = free_bytes(&dir).map_or(u64::MAX, |f| f.saturating_sub(reserve));
                            c.allowance = c.bytes + left.min(free);
                        }
                        if c.bytes + cost > c.allowance {
                            let detail = format!(
                                "stopped after {} samples: its files ({} KiB of CSV and MCAP) would exceed the runs directory's budget ({} MiB) or the disk's free space less {} MiB",
                                c.rows,
                                c.bytes >> 10,
                                budget >> 20,
                                reserve >> 20
                            );
                            stop(c, StopWhy::DiskBudget, detail);
                            continue;
                        }
                        if let Err(e) = c.csv.write_all(&line) {
                            stop(c, StopWhy::WriteFailed, format!("CSV: {e}"));
                            continue;
                        }
                        if let Some(m) = c.mcap.as_mut() {
                            if let Err(e) = m.sample(&r) {
                                log.line(format!("run {} MCAP stopped: {e}", c.meta.id));
                                c.mcap = None;
                            }
                        }
                        c.bytes += cost;
                        c.rows += 1;
                        if c.rows % FLUSH_EVERY == 0 && c.csv.flush().is_ok() {
                            progress.handled(handled);
                        }
                    }
                    RecMsg::End {
                        id,
                        reason,
                        samples,
                    } => {
                        if let Some(c) = cur.take() {
                            if c.meta.id == id {
                                if c.rows != samples && !c.stopped {
                                    log.line(format!(
                                        "run {id}: loop counted {samples} samples, recorder {}",
                                        c.rows
                                    ));
                                }
                                finish(&dir, c, &reason, &events, &log);
                                progress.handled(handled);
                            } else {
                                cur = Some(c);
                            }
                        }
                    }
                    RecMsg::Drive(msg) => {
                        if let Some(m) = cur.as_mut().and_then(|c| c.mcap.as_mut()) {
                            let _ = m.drive(&msg);
                        }
                    }
                    RecMsg::Audit(line) => {
                        if let Some(m) = cur.as_mut().and_then(|c| c.mcap.as_mut()) {
                            let _ = m.audit(&line);
                        }
                        if let Err(e) = audit_log.append(&line) {
                            log.line(format!("audit log: {e}"));
                        }
                    }
                }
            }
            if let Some(c) = cur.take() {
                finish(&dir, c, "server_stopped", &events, &log);
            }
        })
        .expect("spawn recorder thread");
    tx
}

/// One CSV row of `r` (the one telemetry layout, `sea_core::telemetry`; also used by the crash
/// repair).
pub fn write_row(w: &mut impl Write, r: &Record) -> std::io::Result<()> {
    let mut line = String::with_capacity(512);
    sea_core::telemetry::write_csv_row(&r.sample.row.values(), &mut line)
        .map_err(std::io::Error::other)?;
    w.write_all(line.as_bytes())
}

/// Writes `<dir>/<id>.json` atomically (temporary file, then rename).
pub fn write_meta(dir: &Path, meta: &RunMeta) -> std::io::Result<()> {
    let tmp = dir.join(format!("{}.json.tmp", meta.id));
    std::fs::write(
        &tmp,
        serde_json::to_vec_pretty(meta).map_err(std::io::Error::other)?,
    )?;
    std::fs::rename(tmp, dir.join(format!("{}.json", meta.id)))
}

fn finish(
    dir: &Path,
    mut c: Current,
    reason: &str,
    events: &broadcast::Sender<Frame>,
    log: &crate::logging::Log,
) {
    let _ = c.csv.flush();
    if let Some(m) = c.mcap.take() {
        if let Err(e) = m.finish(reason, c.rows) {
            log.line(format!("run {} MCAP: {e}", c.meta.id));
        }
    }
    c.meta.samples = c.rows;
    c.meta.end_reason = Some(reason.to_string());
    c.meta.ended_unix_ms = Some(crate::state::unix_ms());
    if let Err(e) = write_meta(dir, &c.meta) {
        log.line(format!("cannot write {}.json: {e}", c.meta.id));
    }
    let msg = ServerToUi::RunEnded {
        run_id: c.meta.id.clone(),
        reason: reason.to_string(),
        samples: c.rows,
    };
    if let Ok(t) = serde_json::to_string(&msg) {
        let _ = events.send(Frame::from(t));
    }
}

/// All runs in `dir`, newest first.
pub fn list(dir: &Path) -> Vec<RunMeta> {
    let mut out: Vec<RunMeta> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .filter_map(|e| std::fs::read(e.path()).ok())
        .filter_map(|b| serde_json::from_slice(&b).ok())
        .collect();
    out.sort_by(|a: &RunMeta, b| {
        b.started_unix_ms
            .cmp(&a.started_unix_ms)
            .then(b.id.cmp(&a.id))
    });
    out
}

/// True if `id` is a safe file stem (no path tricks).
pub fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 128
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// A fresh run id `YYYYMMDD-HHMMSS-<name>[-n]` not yet used in `dir`.
pub fn new_id(dir: &Path, name: &str) -> String {
    let name: String = name
        .chars()
        .take(32)
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let base = format!("{}-{name}", civil_stamp(crate::state::unix_ms() / 1000));
    let mut id = base.clone();
    let mut n = 1;
    while dir.join(format!("{id}.json")).exists() || dir.join(format!("{id}.csv")).exists() {
        n += 1;
        id = format!("{base}-{n}");
    }
    id
}

/// `YYYYMMDD-HHMMSS` (UTC) of a Unix time (days-from-civil inverse, H. Hinnant).
fn civil_stamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_and_ids() {
        assert_eq!(civil_stamp(0), "19700101-000000");
        assert_eq!(civil_stamp(1_796_000_000), "20261130-005320");
        assert!(valid_id("20261213-070102-fig4"));
        assert!(!valid_id("../etc"));
        assert!(!valid_id("a.b"));
    }
}
