//! The audit log (`<runs>/audit.log`, one JSON `LogEntry` per line) within a size budget: when
//! the current file would pass half the budget it becomes `audit.log.1` (replacing the previous
//! one) and a new file is started, so the two together never take more than the budget. A line is
//! cut to [`MAX_LINE`] bytes. One log for the whole server (every rig, with its id first, and the server's
//! own lines), written by its own thread ([`spawn`]): what the rigs' loops and the request handlers
//! send never waits on the disk.

use std::io::Write;
use std::path::PathBuf;

/// The current file's name in the runs directory.
pub const FILE: &str = "audit.log";
/// The previous file's name.
pub const PREVIOUS: &str = "audit.log.1";
/// Longest line written, bytes (a longer one is cut at a character boundary).
pub const MAX_LINE: usize = 4096;

/// The appending end of the audit log.
#[derive(Debug)]
pub struct AuditLog {
    dir: PathBuf,
    budget: u64,
    size: Option<u64>,
    /// Times the file was rotated.
    pub rotations: u64,
}

impl AuditLog {
    /// The log in `dir`, `budget` bytes for the current and the previous file together.
    pub fn new(dir: PathBuf, budget: u64) -> Self {
        Self {
            dir,
            budget,
            size: None,
            rotations: 0,
        }
    }

    /// Appends `line` (and a newline), rotating first if the file would pass half the budget.
    pub fn append(&mut self, line: &str) -> std::io::Result<()> {
        let mut end = line.len().min(MAX_LINE);
        while !line.is_char_boundary(end) {
            end -= 1;
        }
        let line = &line[..end];
        let path = self.dir.join(FILE);
        let size = match self.size {
            Some(s) => s,
            None => std::fs::metadata(&path).map_or(0, |m| m.len()),
        };
        let len = line.len() as u64 + 1;
        let size = if size > 0 && size + len > self.budget / 2 {
            std::fs::rename(&path, self.dir.join(PREVIOUS))?;
            self.rotations += 1;
            0
        } else {
            size
        };
        self.size = None;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)?;
        writeln!(f, "{line}")?;
        self.size = Some(size + len);
        Ok(())
    }
}

/// The sending end of the audit log's thread ([`spawn`]); cheap to clone, never blocks.
#[derive(Debug, Clone)]
pub struct Sink(std::sync::mpsc::Sender<String>);

impl Sink {
    /// Queues one line (a JSON object) for the log.
    pub fn line(&self, line: String) {
        let _ = self.0.send(line);
    }

    /// Queues `line` (a JSON object) with the rig it concerns as its first field, `"rig": id`.
    pub fn rig_line(&self, rig: Option<&str>, line: &str) {
        match (rig, line.strip_prefix('{')) {
            (Some(id), Some(rest)) => {
                let id = serde_json::to_string(id).unwrap_or_default();
                let sep = if rest.trim_start().starts_with('}') {
                    ""
                } else {
                    ","
                };
                self.line(format!("{{\"rig\":{id}{sep}{rest}"));
            }
            _ => self.line(line.to_string()),
        }
    }
}

/// Starts the thread that appends to the audit log in `dir` within `budget` bytes; it ends when
/// the last [`Sink`] is dropped. Write errors go to `log`.
pub fn spawn(dir: PathBuf, budget: u64, log: crate::logging::Log) -> Sink {
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let mut audit = AuditLog::new(dir, budget);
    let writer_log = log.clone();
    let spawned = std::thread::Builder::new()
        .name("sea-audit".into())
        .spawn(move || {
            while let Ok(line) = rx.recv() {
                if let Err(e) = audit.append(&line) {
                    writer_log.line(format!("audit log: {e}"));
                }
            }
        });
    if let Err(e) = spawned {
        log.line(format!("no audit log thread: {e}"));
    }
    Sink(tx)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_rig_line_names_its_rig_first() {
        let (tx, rx) = std::sync::mpsc::channel();
        let sink = super::Sink(tx);
        sink.rig_line(Some("sim-1"), r#"{"who":"a","cmd":"b"}"#);
        sink.rig_line(None, r#"{"who":"a"}"#);
        sink.rig_line(Some("x"), "{}");
        let v: serde_json::Value = serde_json::from_str(&rx.recv().unwrap()).unwrap();
        assert_eq!(
            (v["rig"].as_str(), v["cmd"].as_str()),
            (Some("sim-1"), Some("b"))
        );
        assert_eq!(rx.recv().unwrap(), r#"{"who":"a"}"#);
        assert_eq!(rx.recv().unwrap(), r#"{"rig":"x"}"#);
    }

    use super::*;

    #[test]
    fn the_log_keeps_within_its_budget() {
        let d = std::env::temp_dir().join(format!("sea-audit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let mut log = AuditLog::new(d.clone(), 64 << 10);
        let long = "é".repeat(5000);
        for i in 0..2000 {
            log.append(&format!("{{\"n\":{i}}}")).unwrap();
            if i % 100 == 0 {
                log.append(&long).unwrap();
            }
        }
        let size = |f: &str| std::fs::metadata(d.join(f)).map_or(0, |m| m.len());
        assert!(log.rotations >= 1, "rotated");
        assert!(size(FILE) + size(PREVIOUS) <= 64 << 10, "within the budget");
        let last = std::fs::read_to_string(d.join(FILE)).unwrap();
        assert!(
            last.ends_with("{\"n\":1999}\n"),
            "the newest lines are kept"
        );
        assert!(last
            .lines()
            .chain(std::fs::read_to_string(d.join(PREVIOUS)).unwrap().lines())
            .all(|l| l.len() <= MAX_LINE));
        let _ = std::fs::remove_dir_all(d);
    }
}
