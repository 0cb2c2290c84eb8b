//! The server's human log (stderr by default), off every lock and off the loop: a line is put in
//! a bounded queue with `try_send` and written by its own thread. A blocked stderr (a paused
//! terminal, a full pipe) fills the queue and further lines are dropped and counted; a closed
//! stderr makes writes fail, which are counted too. Nothing here blocks, and nothing panics.
//!
//! Why not `tracing-appender`'s non-blocking writer, which has the same bounded, lossy queue: its
//! worker discards a failed write without counting it (tracing-appender 0.2 `worker.rs`: "TODO:
//! Expose a metric for IO Errors"), and the drills (`tests/hardening.rs`) assert the written and
//! failed counts; its `WorkerGuard` waits for the writer when dropped, which a stuck stderr turns
//! into a stall at shutdown; and a `tracing` subscriber is one per process while each server (the
//! tests and loop-bench run several in one process) has its own target (`Config::log_target`).

use std::fmt;
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::{self, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};

/// Lines queued at most; more are dropped while the writer is blocked.
pub const LOG_QUEUE: usize = 4096;

/// Where log lines are written (stderr unless a test or an embedder gives another writer).
#[derive(Clone)]
pub struct LogTarget(Arc<Mutex<Option<Box<dyn Write + Send>>>>);

impl LogTarget {
    /// Writes to `w`.
    pub fn new(w: impl Write + Send + 'static) -> Self {
        Self(Arc::new(Mutex::new(Some(Box::new(w)))))
    }

    /// Writes to the process's stderr.
    pub fn stderr() -> Self {
        Self::new(std::io::stderr())
    }

    fn take(&self) -> Option<Box<dyn Write + Send>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

impl fmt::Debug for LogTarget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("LogTarget")
    }
}

#[derive(Debug, Default)]
struct Counters {
    written: AtomicU64,
    dropped: AtomicU64,
    failed: AtomicU64,
}

/// Where the server's human log goes under `cfg`: `cfg.log_target` (tests), else stderr, or
/// nowhere without `cfg.log_stderr`.
pub fn target_of(cfg: &crate::Config) -> Option<LogTarget> {
    cfg.log_stderr
        .then(|| cfg.log_target.clone().unwrap_or_else(LogTarget::stderr))
}

/// The sending end of the log; cheap to clone.
#[derive(Debug, Clone)]
pub struct Log {
    tx: Option<SyncSender<String>>,
    n: Arc<Counters>,
}

impl Log {
    /// Starts the writer thread for `target` (`None`: a log that only counts).
    pub fn start(target: Option<LogTarget>) -> Self {
        let n = Arc::new(Counters::default());
        let tx = target.and_then(|t| t.take()).and_then(|mut w| {
            let (tx, rx) = mpsc::sync_channel::<String>(LOG_QUEUE);
            let counters = n.clone();
            std::thread::Builder::new()
                .name("sea-log".into())
                .spawn(move || {
                    while let Ok(line) = rx.recv() {
                        let ok = writeln!(w, "sea-server: {line}").and_then(|()| w.flush());
                        let c = if ok.is_ok() {
                            &counters.written
                        } else {
                            &counters.failed
                        };
                        c.fetch_add(1, Relaxed);
                    }
                })
                .ok()
                .map(|_| tx)
        });
        Self { tx, n }
    }

    /// A log that writes nothing.
    pub fn off() -> Self {
        Self::start(None)
    }

    /// Queues one line; never blocks (a full queue drops it).
    pub fn line(&self, line: impl Into<String>) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(line.into()) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.n.dropped.fetch_add(1, Relaxed);
            }
        }
    }

    /// `(written, dropped, failed)` lines so far.
    pub fn counts(&self) -> (u64, u64, u64) {
        (
            self.n.written.load(Relaxed),
            self.n.dropped.load(Relaxed),
            self.n.failed.load(Relaxed),
        )
    }
}

/// A writer whose first write blocks until the sender it was made with is dropped (a paused
/// terminal, a pipe nobody reads): for tests and drills.
pub struct StuckWriter(pub mpsc::Receiver<()>);

impl Write for StuckWriter {
    fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
        let _ = self.0.recv();
        Err(std::io::Error::other("released"))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// A writer whose every write fails with a broken pipe (a closed stderr): for tests and drills.
pub struct ClosedWriter;

impl Write for ClosedWriter {
    fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
        Err(std::io::Error::from(std::io::ErrorKind::BrokenPipe))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Err(std::io::Error::from(std::io::ErrorKind::BrokenPipe))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_stuck_or_closed_writer_never_blocks_or_panics() {
        let (_release, rx) = mpsc::channel();
        let log = Log::start(Some(LogTarget::new(StuckWriter(rx))));
        let n = (LOG_QUEUE + 1000) as u64;
        for i in 0..n {
            log.line(format!("line {i}"));
        }
        // The writer took at most one line; the queue holds LOG_QUEUE; the rest were dropped.
        let (_, dropped, _) = log.counts();
        assert!(dropped >= n - LOG_QUEUE as u64 - 1, "dropped {dropped}");

        let log = Log::start(Some(LogTarget::new(ClosedWriter)));
        for i in 0..100 {
            log.line(format!("line {i}"));
        }
        let t0 = Instant::now();
        while log.counts().2 + log.counts().1 < 100 {
            assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", log.counts());
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(log.counts().0, 0);
    }
}
