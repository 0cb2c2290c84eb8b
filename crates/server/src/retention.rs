//! What happens to recorded runs over time: a run cut by a crash is repaired from its CSV when
//! the server starts, and the oldest finished runs are deleted to keep the runs directory under
//! its disk budget. Both run on the recorder thread.

use crate::flow::RunMeta;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader};
use std::path::Path;

/// Bytes a CSV row takes, about (measured: 303 in the one telemetry layout, a fig4 run of
/// `fig4_matches_offline_simulation`), for the room a new run needs.
pub const ROW_BYTES: u64 = 310;

/// Bytes a sample takes in the run's MCAP file, about (measured: 151 in the same run), added to
/// [`ROW_BYTES`] for the room a new run needs.
pub const MCAP_ROW_BYTES: u64 = 200;

/// The files of a run: samples (CSV and MCAP), settings and a device's fault black box.
const RUN_FILES: [&str; 4] = ["csv", "mcap", "json", crate::blackbox::SUFFIX];

/// What [`repair`] did to one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Repaired {
    /// Run id.
    pub id: String,
    /// Complete rows found in the CSV (now its `samples`).
    pub samples: u64,
    /// Bytes of a torn last line cut off.
    pub cut: u64,
    /// Samples appended from the crash journal ([`crate::recorder_ring`]).
    pub from_journal: u64,
}

/// Complete data rows of a CSV (lines after the header that end in a newline), and the length of
/// the file up to the last one.
fn complete_rows(path: &Path) -> std::io::Result<(u64, u64)> {
    let mut r = BufReader::with_capacity(1 << 16, File::open(path)?);
    let (mut lines, mut good_len, mut buf) = (0u64, 0u64, Vec::new());
    loop {
        buf.clear();
        let n = r.read_until(b'\n', &mut buf)?;
        if n == 0 || buf.last() != Some(&b'\n') {
            break;
        }
        lines += 1;
        good_len += n as u64;
    }
    Ok((lines.saturating_sub(1), good_len))
}

/// Every run in `dir` whose JSON has no end (the server died while recording it): its sample
/// count is taken from the CSV's complete rows, a torn last row is cut, `end_reason` becomes
/// `server_crashed` and `ended_unix_ms` the CSV's last write. Call before anything records.
pub fn repair(dir: &Path) -> Vec<Repaired> {
    let mut out = Vec::new();
    let journal = crate::recorder_ring::read(&dir.join(crate::recorder_ring::FILE));
    for mut meta in crate::run_files::list(dir) {
        if meta.ended_unix_ms.is_some() || !crate::run_files::valid_id(&meta.id) {
            continue;
        }
        let csv = dir.join(format!("{}.csv", meta.id));
        let (samples, cut) = match complete_rows(&csv) {
            Ok((rows, good)) => {
                let len = std::fs::metadata(&csv).map_or(good, |m| m.len());
                if len > good {
                    if let Ok(f) = OpenOptions::new().write(true).open(&csv) {
                        let _ = f.set_len(good);
                    }
                }
                (rows, len - good.min(len))
            }
            Err(_) => (0, 0),
        };
        // The samples the loop journaled and the recorder had not flushed.
        let from_journal =
            crate::recorder_ring::recover(&journal, &meta.id, &csv, samples).unwrap_or(0);
        let samples = samples + from_journal;
        let ended = std::fs::metadata(&csv)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(meta.started_unix_ms, |d| d.as_millis() as u64);
        meta.samples = samples;
        meta.end_reason = Some("server_crashed".into());
        meta.ended_unix_ms = Some(ended.max(meta.started_unix_ms));
        if crate::run_files::write_meta(dir, &meta).is_ok() {
            out.push(Repaired {
                id: meta.id.clone(),
                samples,
                cut,
                from_journal,
            });
        }
    }
    out
}

/// Bytes of run `id`'s files.
fn run_bytes(dir: &Path, id: &str) -> u64 {
    RUN_FILES
        .iter()
        .filter_map(|e| std::fs::metadata(dir.join(format!("{id}.{e}"))).ok())
        .map(|m| m.len())
        .sum()
}

/// Bytes of every run in `dir` (CSV, MCAP and JSON).
pub fn used_bytes(dir: &Path) -> u64 {
    crate::run_files::list(dir)
        .iter()
        .map(|m| run_bytes(dir, &m.id))
        .sum()
}

/// Deletes the oldest finished runs (never `keep`, the one being recorded) until the runs take at
/// most `budget - room` bytes. Returns the runs deleted with their sizes, oldest first.
pub fn prune(dir: &Path, budget: u64, room: u64, keep: Option<&str>) -> Vec<(String, u64)> {
    let mut runs: Vec<RunMeta> = crate::run_files::list(dir);
    runs.reverse(); // oldest first
    let sizes: Vec<u64> = runs.iter().map(|m| run_bytes(dir, &m.id)).collect();
    let mut used: u64 = sizes.iter().sum();
    let target = budget.saturating_sub(room);
    let mut gone = Vec::new();
    for (m, size) in runs.iter().zip(sizes) {
        if used <= target {
            break;
        }
        if Some(m.id.as_str()) == keep || m.ended_unix_ms.is_none() {
            continue;
        }
        for e in RUN_FILES {
            let _ = std::fs::remove_file(dir.join(format!("{}.{e}", m.id)));
        }
        used = used.saturating_sub(size);
        gone.push((m.id.clone(), size));
    }
    gone
}

/// Most bytes a recording run reserves ahead of what it has written: older runs are pruned one
/// step at a time as the run grows (never for its requested length), so a long run stopped early
/// deletes only what its files needed; the reserve goes with the run's end.
pub const RESERVE_STEP: u64 = 8 << 20;

/// The reserve step under `budget`: [`RESERVE_STEP`], or a sixteenth of a small budget.
pub fn reserve_step(budget: u64) -> u64 {
    RESERVE_STEP.min(budget / 16).max(64 << 10)
}

/// Bytes a run of `meta` will record at most (from its experiment's duration): the first
/// reserve is no more than this.
pub fn expected_bytes(meta: &RunMeta) -> u64 {
    let d = meta
        .experiment_json
        .get("duration_s")
        .and_then(|v| v.as_f64())
        .unwrap_or(0.0);
    if meta.ts_s > 0.0 && d.is_finite() && d > 0.0 {
        (d / meta.ts_s) as u64 * (ROW_BYTES + MCAP_ROW_BYTES)
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(id: &str, started: u64, ended: Option<u64>) -> RunMeta {
        RunMeta {
            id: id.into(),
            experiment: "fig4".into(),
            description: String::new(),
            operator: "op#1".into(),
            rig: None,
            run_mode: None,
            settings: sea_core::ControllerConfig::default(),
            experiment_json: serde_json::json!({"duration_s": 1.0}),
            overrides: None,
            ts_s: 5e-4,
            seq0: Some(0),
            started_unix_ms: started,
            ended_unix_ms: ended,
            end_reason: ended.map(|_| "completed".into()),
            samples: 0,
            columns: Vec::new(),
        }
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("sea-retention-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_crashed_run_is_repaired_from_its_csv() {
        let d = tmp("repair");
        crate::run_files::write_meta(&d, &meta("r1", 1000, None)).unwrap();
        std::fs::write(d.join("r1.csv"), "seq,t\n0,1\n1,2\n2,3\n3,").unwrap();
        crate::run_files::write_meta(&d, &meta("r0", 500, Some(900))).unwrap();
        let r = repair(&d);
        assert_eq!(
            r,
            vec![Repaired {
                id: "r1".into(),
                samples: 3,
                cut: 2,
                from_journal: 0,
            }]
        );
        let m = &crate::run_files::list(&d)[0];
        assert_eq!(
            (m.samples, m.end_reason.as_deref()),
            (3, Some("server_crashed"))
        );
        assert!(m.ended_unix_ms.is_some());
        assert_eq!(
            std::fs::read_to_string(d.join("r1.csv")).unwrap(),
            "seq,t\n0,1\n1,2\n2,3\n"
        );
        assert!(repair(&d).is_empty(), "repaired once");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn a_crashed_run_is_completed_from_the_crash_journal() {
        use crate::recorder_ring::{tag_of, Ring, FILE};
        let d = tmp("journal");
        crate::run_files::write_meta(&d, &meta("r2", 1000, None)).unwrap();
        // The recorder flushed 2 rows (and half a third); the loop journaled 5.
        let row = |i: u64| {
            let mut v = Vec::new();
            crate::run_files::write_row(&mut v, &rec(i)).unwrap();
            String::from_utf8(v).unwrap()
        };
        let half = &row(2)[..7];
        std::fs::write(d.join("r2.csv"), format!("seq\n{}{}{half}", row(0), row(1))).unwrap();
        let mut ring = Ring::create(&d.join(FILE), 16).unwrap();
        for i in 0..5 {
            ring.push(i, tag_of("r2"), i, &rec(i));
        }
        drop(ring);
        let r = repair(&d);
        assert_eq!(
            (r[0].samples, r[0].from_journal, r[0].cut),
            (5, 3, half.len() as u64)
        );
        let csv = std::fs::read_to_string(d.join("r2.csv")).unwrap();
        let want: String = (0..5).map(row).collect();
        assert_eq!(
            csv,
            format!("seq\n{want}"),
            "identical to what the recorder writes"
        );
        let _ = std::fs::remove_dir_all(d);
    }

    fn rec(i: u64) -> sea_protocol::ui::LoopSample {
        use sea_core::telemetry::{Row, N};
        let mut row = Row::from_values(&[i as f64 / 3.0; N]);
        row.seq = (40 + i) as f64;
        row.t_gateway_us = (i * 500) as f64;
        row.q1_counts = i as f64;
        row.q2_counts = -(i as f64);
        sea_protocol::ui::LoopSample { seq: 40 + i, row }
    }

    /// Three finished runs of 400 kB under a 2 MiB budget; a run asking for 3600 s records 1000
    /// samples (0.5 s) and is stopped: nothing is pruned. A run that outgrows the room left prunes
    /// the oldest runs as it goes, and is not stopped.
    #[test]
    fn a_long_run_stopped_early_prunes_nothing() {
        use crate::flow::Flow;
        use crate::recorder::{spawn, Budget};
        let d = tmp("reserve");
        for (i, id) in ["a", "b", "c"].iter().enumerate() {
            crate::run_files::write_meta(&d, &meta(id, 1000 * (i as u64 + 1), Some(1))).unwrap();
            std::fs::write(d.join(format!("{id}.csv")), vec![b'x'; 400_000]).unwrap();
        }
        let (events, ended) = std::sync::mpsc::channel::<String>();
        let pruned = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
        let p = pruned.clone();
        let tx = spawn(
            Budget {
                dir: d.clone(),
                bytes: 2 << 20,
                reserve: 0,
            },
            std::sync::Arc::default(),
            move |m: &sea_protocol::ui::ServerToUi| {
                let _ = events.send(serde_json::to_string(m).unwrap());
            },
            crate::logging::Log::off(),
            move |cmd: &str, detail: &str| {
                if cmd == "prune" {
                    p.lock().unwrap().push(detail.to_string());
                }
            },
        );
        let run = |id: &str, rows: u64, started: u64| {
            let mut m = meta(id, started, None);
            m.experiment_json = serde_json::json!({"duration_s": 3600.0});
            tx.send(Flow::RunStart(Box::new(m))).unwrap();
            for i in 0..rows {
                tx.send(Flow::Sample(rec(i))).unwrap();
            }
            tx.send(Flow::RunEnd {
                id: id.into(),
                reason: "stopped".into(),
                samples: rows,
            })
            .unwrap();
            let t0 = std::time::Instant::now();
            loop {
                match ended.try_recv() {
                    Ok(f) if f.contains("run_ended") => break,
                    _ => {
                        assert!(t0.elapsed().as_secs() < 60, "run {id} never ended");
                        std::thread::sleep(std::time::Duration::from_millis(5));
                    }
                }
            }
            crate::run_files::list(&d)
                .into_iter()
                .find(|m| m.id == id)
                .unwrap()
        };
        let m = run("long", 1000, 5000);
        assert_eq!(m.samples, 1000);
        assert!(pruned.lock().unwrap().is_empty(), "{:?}", pruned.lock());
        let ids = |d: &Path| -> Vec<String> {
            crate::run_files::list(d)
                .into_iter()
                .map(|m| m.id)
                .collect()
        };
        assert_eq!(ids(&d), ["long", "c", "b", "a"]);
        // 3000 samples (~1.5 MB with the MCAP estimate) need more than the 0.25 MiB left.
        let m = run("big", 3000, 6000);
        assert_eq!(m.samples, 3000, "pruned as it grew, not stopped");
        let left = ids(&d);
        assert!(
            !left.contains(&"a".to_string()),
            "the oldest went first: {left:?}"
        );
        assert!(left.contains(&"long".to_string()), "{left:?}");
        assert!(used_bytes(&d) <= 2 << 20);
        drop(tx);
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn the_oldest_finished_runs_go_first() {
        let d = tmp("prune");
        for (i, id) in ["a", "b", "c"].iter().enumerate() {
            crate::run_files::write_meta(&d, &meta(id, 1000 * (i as u64 + 1), Some(1))).unwrap();
            std::fs::write(d.join(format!("{id}.csv")), vec![b'x'; 10_000]).unwrap();
        }
        crate::run_files::write_meta(&d, &meta("live", 5000, None)).unwrap();
        std::fs::write(d.join("live.csv"), vec![b'x'; 10_000]).unwrap();
        let used = used_bytes(&d);
        assert!(used > 40_000);
        // Room for 15 kB more under a 40 kB budget: a and b go, c and the live run stay.
        let gone = prune(&d, 40_000, 15_000, Some("live"));
        let ids: Vec<&str> = gone.iter().map(|(i, _)| i.as_str()).collect();
        assert_eq!(ids, ["a", "b"]);
        let left: Vec<String> = crate::run_files::list(&d)
            .into_iter()
            .map(|m| m.id)
            .collect();
        assert_eq!(left, ["live", "c"]);
        assert_eq!(
            expected_bytes(&meta("x", 0, None)),
            2000 * (ROW_BYTES + MCAP_ROW_BYTES)
        );
        let _ = std::fs::remove_dir_all(d);
    }
}
