//! The audit log (`<runs>/audit.log`, one JSON `LogEntry` per line) within a size budget: when
//! the current file would pass half the budget it becomes `audit.log.1` (replacing the previous
//! one) and a new file is started, so the two together never take more than the budget. A line is
//! cut to [`MAX_LINE`] bytes. Written by the recorder thread only.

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

#[cfg(test)]
mod tests {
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
