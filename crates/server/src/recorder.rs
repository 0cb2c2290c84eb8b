//! Run recording, off the loop's hot path: one plain thread per rig receives every sample of a
//! run through a channel and writes `<dir>/<id>.csv` (the rig's directory, `<runs>/<rig-id>/`),
//! with the run's settings in `<dir>/<id>.json`. The list
//! of runs is read back from the directory, so runs survive a restart. The loop also journals
//! every run sample into a memory-mapped ring ([`crate::recorder_ring`]) from which a crash's
//! repair completes the CSV; the recorder tells the loop how far it got ([`Progress`]) and stops a
//! run its disk budget cannot hold.

use crate::flow::{Flow, RunMeta};
use crate::recorder_ring::{tag_of, Progress, StopWhy};
use crate::run_files::{csv_columns, write_meta, write_row};
use sea_protocol::ui::ServerToUi;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The CSV is flushed whenever the recorder has drained its queue (every batch the telemetry
/// task forwards, i.e. every [`crate::state::FLOW_POLL`]), and at least every this many rows.
pub const FLUSH_EVERY: u64 = 100;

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

/// Starts the recorder thread; `ended` is called with a `run_ended` message once a run's files
/// are complete; `progress` tells the loop how far it got. It takes the loop's [`Flow`] as the
/// telemetry task forwards it (run samples only).
pub fn spawn(
    budget: Budget,
    progress: Arc<Progress>,
    ended: impl Fn(&ServerToUi) + Send + 'static,
    log: crate::logging::Log,
    audit: impl Fn(&str, &str) + Send + 'static,
) -> std::sync::mpsc::Sender<Flow> {
    let Budget {
        dir,
        bytes: budget,
        reserve,
    } = budget;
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
    let (tx, rx) = std::sync::mpsc::channel::<Flow>();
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
                    Flow::RunStart(meta) => {
                        if let Some(c) = cur.take() {
                            finish(&dir, c, "interrupted", &ended, &log);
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
                    Flow::Sample(r) => {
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
                    Flow::RunEnd {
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
                                finish(&dir, c, &reason, &ended, &log);
                                progress.handled(handled);
                            } else {
                                cur = Some(c);
                            }
                        }
                    }
                    Flow::Drive { state, fault } => {
                        if let Some(m) = cur.as_mut().and_then(|c| c.mcap.as_mut()) {
                            let _ = m.drive(&serde_json::json!({"state": state, "fault": fault}));
                        }
                    }
                    // The audit log itself is the server's ([`crate::audit_log::spawn`]).
                    Flow::Audit(line) => {
                        if let Some(m) = cur.as_mut().and_then(|c| c.mcap.as_mut()) {
                            let _ = m.audit(&line);
                        }
                    }
                }
            }
            if let Some(c) = cur.take() {
                finish(&dir, c, "server_stopped", &ended, &log);
            }
        })
        .expect("spawn recorder thread");
    tx
}

fn finish(
    dir: &Path,
    mut c: Current,
    reason: &str,
    ended: &impl Fn(&ServerToUi),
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
    c.meta.ended_unix_ms = Some(crate::clock::unix_ms());
    if let Err(e) = write_meta(dir, &c.meta) {
        log.line(format!("cannot write {}.json: {e}", c.meta.id));
    }
    let msg = ServerToUi::RunEnded {
        run_id: c.meta.id.clone(),
        reason: reason.to_string(),
        samples: c.rows,
    };
    ended(&msg);
}
