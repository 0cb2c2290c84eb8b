//! A device's fault black box (docs/device-protocol.md, "Fault black box"): the gateway sends
//! it in parts ([`BlackBox`], validated by `sea-protocol`) after its rig faulted. The parts of
//! one gateway connection are put together here ([`Assembler`], bounded by the protocol's
//! [`sea_protocol::gateway::MAX_BLACKBOX_ROWS`]) and the whole is written as
//! `<run id>.blackbox.csv` next to the recording of the run the fault ended ([`attach`]);
//! `GET /api/runs` names the file of each run that has one ([`runs_json`]) and
//! `GET /api/runs/<id>.blackbox.csv` serves it.

use crate::flow::RunMeta;
use crate::pool::RigSlot;
use sea_protocol::gateway::{BlackBox, BlackBoxRow};
use std::path::Path;

/// The file name's ending after the run id and a dot.
pub const SUFFIX: &str = "blackbox.csv";

/// A black box belongs to the newest run if that run did not complete and ended at most this
/// long before the black box was complete (or has not ended yet): the device sends it right
/// after the fault, and again when a restarted gateway says hello to the latched device.
pub const ATTACH_WITHIN_MS: u64 = 10 * 60 * 1000;

/// The CSV's header.
pub const COLUMNS: &str = "tick,flags,fault,q1_counts,q2_counts,u,u_ref,d_matched,d_mismatched";

/// A whole black box.
#[derive(Debug, Clone, PartialEq)]
pub struct Complete {
    /// The device's fault code's name.
    pub fault: String,
    /// The device's tick at the fault.
    pub fault_tick: u64,
    /// Oldest first.
    pub rows: Vec<BlackBoxRow>,
}

/// Puts the parts of one black box together (one per gateway connection). Parts must come in
/// order from 0; a part that does not continue the current black box drops it (a new index 0
/// starts another).
#[derive(Debug, Default)]
pub struct Assembler {
    cur: Option<(BlackBox, u32)>,
}

impl Assembler {
    /// Adds a validated part; the whole black box once its last part came.
    pub fn add(&mut self, part: BlackBox) -> Option<Complete> {
        if part.index == 0 {
            self.cur = None;
        }
        let next = part.index + 1;
        match self.cur.take() {
            None if part.index == 0 => self.cur = Some((part, next)),
            Some((mut b, want))
                if want == part.index
                    && (b.fault.as_str(), b.fault_tick, b.records, b.parts)
                        == (
                            part.fault.as_str(),
                            part.fault_tick,
                            part.records,
                            part.parts,
                        ) =>
            {
                b.rows.extend(part.rows);
                self.cur = Some((b, next));
            }
            _ => return None,
        }
        match &self.cur {
            Some((b, n)) if *n == b.parts => {
                let (b, _) = self.cur.take()?;
                Some(Complete {
                    fault: b.fault,
                    fault_tick: b.fault_tick,
                    rows: b.rows,
                })
            }
            _ => None,
        }
    }
}

/// The black box as CSV ([`COLUMNS`]; the values are the device's, printed exactly: Rust's
/// shortest round-trip form).
pub fn csv(b: &Complete) -> String {
    let mut s = String::with_capacity(64 + 80 * b.rows.len());
    s.push_str(COLUMNS);
    s.push('\n');
    for r in &b.rows {
        s.push_str(&format!(
            "{},{},{},{},{},{:?},{:?},{:?},{:?}\n",
            r.tick, r.flags, r.fault, r.q1, r.q2, r.u, r.u_ref, r.d_matched, r.d_mismatched
        ));
    }
    s
}

/// Writes `b` next to the run it belongs to (see [`ATTACH_WITHIN_MS`]), never over a black box
/// that run already has; `now_ms`: Unix ms. The run's id, or `None` if no run takes it.
pub fn attach(dir: &Path, b: &Complete, now_ms: u64) -> std::io::Result<Option<String>> {
    let Some(run) = crate::run_files::list(dir).into_iter().next() else {
        return Ok(None);
    };
    let open_or_recent = run
        .ended_unix_ms
        .is_none_or(|e| now_ms.saturating_sub(e) <= ATTACH_WITHIN_MS);
    if run.end_reason.as_deref() == Some("completed") || !open_or_recent {
        return Ok(None);
    }
    let path = dir.join(format!("{}.{SUFFIX}", run.id));
    if path.exists() {
        return Ok(None);
    }
    let tmp = dir.join(format!("{}.{SUFFIX}.tmp", run.id));
    std::fs::write(&tmp, csv(b))?;
    std::fs::rename(tmp, path)?;
    Ok(Some(run.id))
}

/// Attaches `whole` on a blocking thread ([`attach`]) and logs what became of it.
pub fn spawn_attach(slot: &RigSlot, whole: Complete) {
    let dir = slot.cfg().runs_dir.clone();
    let log = slot.log();
    tokio::task::spawn_blocking(move || {
        let what = format!(
            "black box of {} samples ({} at device tick {})",
            whole.rows.len(),
            whole.fault,
            whole.fault_tick
        );
        match attach(&dir, &whole, crate::clock::unix_ms()) {
            Ok(Some(id)) => log.line(format!("{what} written for run {id}")),
            Ok(None) => log.line(format!("{what}: no run to attach it to")),
            Err(e) => log.line(format!("{what}: cannot write it: {e}")),
        }
    });
}

/// The runs as `GET /api/runs` gives them: each run's metadata, with `"blackbox": "<id>.blackbox.csv"`
/// if it has one.
pub fn runs_json(dir: &Path, runs: Vec<RunMeta>) -> Vec<serde_json::Value> {
    runs.into_iter()
        .filter_map(|m| {
            let file = format!("{}.{SUFFIX}", m.id);
            let has = dir.join(&file).is_file();
            let mut v = serde_json::to_value(m).ok()?;
            if has {
                v["blackbox"] = serde_json::Value::String(file);
            }
            Some(v)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(index: u32, parts: u32, records: u32, ticks: std::ops::Range<u64>) -> BlackBox {
        BlackBox {
            fault: "Watchdog".into(),
            fault_tick: 40,
            records,
            index,
            parts,
            rows: ticks
                .map(|tick| BlackBoxRow {
                    tick,
                    flags: 1,
                    fault: 0,
                    q1: -3,
                    q2: 4,
                    u: 0.1,
                    u_ref: 0.0,
                    d_matched: -1e-300,
                    d_mismatched: 2.5,
                })
                .collect(),
        }
    }

    #[test]
    fn parts_in_order_make_the_whole_and_others_are_dropped() {
        let mut a = Assembler::default();
        assert_eq!(a.add(part(0, 3, 40, 1..17)), None);
        assert_eq!(a.add(part(2, 3, 40, 33..41)), None, "a gap drops it");
        assert_eq!(a.add(part(1, 3, 40, 17..33)), None);
        assert_eq!(a.add(part(0, 3, 40, 1..17)), None);
        assert_eq!(a.add(part(1, 3, 40, 17..33)), None);
        let done = a.add(part(2, 3, 40, 33..41)).unwrap();
        assert_eq!(done.rows.len(), 40);
        assert_eq!(done.rows.last().unwrap().tick, 40);
        let text = csv(&done);
        assert_eq!(text.lines().next(), Some(COLUMNS));
        assert_eq!(text.lines().nth(1), Some("1,1,0,-3,4,0.1,0.0,-1e-300,2.5"));
        assert_eq!(
            a.add(part(1, 3, 40, 17..33)),
            None,
            "nothing after the whole"
        );
    }

    #[test]
    fn it_goes_next_to_the_newest_run_that_did_not_complete_and_is_listed() {
        let dir = std::env::temp_dir().join(format!("sea-blackbox-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let whole = {
            let mut a = Assembler::default();
            a.add(part(0, 3, 40, 1..17));
            a.add(part(1, 3, 40, 17..33));
            a.add(part(2, 3, 40, 33..41)).unwrap()
        };
        assert_eq!(attach(&dir, &whole, 1_000).unwrap(), None, "no run");
        let meta = |id: &str, started: u64, ended: Option<u64>, reason: Option<&str>| {
            let mut m: RunMeta = serde_json::from_value(serde_json::json!({
                "id": id, "experiment": "fig4", "description": "", "operator": "o#1",
                "rig": null, "settings": sea_core::controller::ControllerConfig::default(),
                "experiment_json": {}, "overrides": null, "ts_s": 5e-4, "seq0": 0,
                "started_unix_ms": started, "ended_unix_ms": ended, "end_reason": reason,
                "samples": 10, "columns": ["seq"]
            }))
            .unwrap();
            m.id = id.into();
            crate::run_files::write_meta(&dir, &m).unwrap();
        };
        meta("r1", 10, Some(20), Some("fault"));
        meta("r2", 30, Some(40), Some("completed"));
        assert_eq!(
            attach(&dir, &whole, 50).unwrap(),
            None,
            "the newest run completed"
        );
        meta("r3", 60, Some(70), Some("fault"));
        let late = 70 + ATTACH_WITHIN_MS + 1;
        assert_eq!(
            attach(&dir, &whole, late).unwrap(),
            None,
            "too long after the run"
        );
        assert_eq!(attach(&dir, &whole, 80).unwrap().as_deref(), Some("r3"));
        assert_eq!(
            attach(&dir, &whole, 90).unwrap(),
            None,
            "never over a black box"
        );
        let text = std::fs::read_to_string(dir.join("r3.blackbox.csv")).unwrap();
        assert_eq!(text, csv(&whole));
        let runs = runs_json(&dir, crate::run_files::list(&dir));
        let files: Vec<_> = runs
            .iter()
            .map(|r| (r["id"].clone(), r["blackbox"].clone()))
            .collect();
        assert_eq!(
            files,
            [
                (
                    serde_json::json!("r3"),
                    serde_json::json!("r3.blackbox.csv")
                ),
                (serde_json::json!("r2"), serde_json::Value::Null),
                (serde_json::json!("r1"), serde_json::Value::Null),
            ]
        );
        // Pruning counts and deletes it with the run's other files.
        let with = crate::retention::used_bytes(&dir);
        assert!(with >= text.len() as u64);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
