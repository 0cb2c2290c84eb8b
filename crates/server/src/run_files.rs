//! The runs directory's files: the CSV layout of a sample (the one telemetry layout,
//! `sea_core::telemetry`), each run's `<id>.json` ([`RunMeta`]) written atomically, the list of
//! runs read back from the directory, run ids. Shared by the recorder, the crash repair and the
//! REST API; it must never keep a file open or run a thread.

use crate::flow::RunMeta;
use sea_protocol::ui::LoopSample;
use std::io::Write;
use std::path::Path;

/// CSV header columns: the one telemetry list, `sea_core::telemetry::COLUMNS` (true columns
/// are empty cells in a recording).
pub fn csv_columns() -> Vec<String> {
    sea_core::telemetry::NAMES
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// One CSV row of `r` (the one telemetry layout, `sea_core::telemetry`; also used by the crash
/// repair).
pub fn write_row(w: &mut impl Write, r: &LoopSample) -> std::io::Result<()> {
    let mut line = String::with_capacity(512);
    sea_core::telemetry::write_csv_row(&r.row.values(), &mut line)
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
    let base = format!("{}-{name}", civil_stamp(crate::clock::unix_ms() / 1000));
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
