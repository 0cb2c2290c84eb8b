//! The reader thread: takes bytes off the port, reassembles frames, counts what it drops (by
//! reason) and queues each message with the instant it arrived.

use super::DeviceEvent;
use super::Port;
use sea_device_protocol::{DecodeStats, Decoder, DeviceToHost, FrameError};
use sea_protocol::gateway::FramesDropped;
use std::io::ErrorKind;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Link counters (cumulative over reconnections when shared).
#[derive(Debug, Default)]
pub struct LinkStats {
    /// Bytes received.
    pub rx_bytes: AtomicU64,
    /// Frames received and decoded.
    pub rx_frames: AtomicU64,
    /// Frames dropped by the decoder (noise, CRC, oversized, other version, malformed).
    pub rx_errors: AtomicU64,
    /// The decoder's drops by reason: `[cobs, too_short, crc, oversized, version, malformed]`.
    pub rx_errors_by_reason: [AtomicU64; 6],
    /// Events dropped because the queue was full (a flooding device).
    pub rx_dropped: AtomicU64,
    /// Frames sent.
    pub tx_frames: AtomicU64,
    /// Successful handshakes.
    pub connects: AtomicU64,
}

impl LinkStats {
    /// Frames dropped so far, by reason.
    pub fn dropped(&self) -> FramesDropped {
        let r = |i: usize| self.rx_errors_by_reason[i].load(Relaxed);
        FramesDropped {
            cobs: r(0),
            too_short: r(1),
            crc: r(2),
            oversized: r(3),
            version: r(4),
            malformed: r(5),
            queue_full: self.rx_dropped.load(Relaxed),
        }
    }

    /// Adds what the decoder dropped between `was` and `now` (one decoder per connection).
    fn add_errors(&self, was: &DecodeStats, now: &DecodeStats) {
        let by = |s: &DecodeStats| {
            [
                s.cobs,
                s.too_short,
                s.crc,
                s.oversized,
                s.version,
                s.malformed,
            ]
        };
        for ((c, a), b) in self.rx_errors_by_reason.iter().zip(by(was)).zip(by(now)) {
            c.fetch_add(b - a, Relaxed);
        }
        self.rx_errors
            .fetch_add(now.errors() - was.errors(), Relaxed);
    }
}

/// The reader thread's body: until `stop`, or until the port fails (then `lost` and a last
/// [`DeviceEvent::Lost`]).
pub(super) fn reader_loop(
    mut port: Box<dyn Port>,
    tx: mpsc::SyncSender<(Instant, DeviceEvent)>,
    stop: Arc<AtomicBool>,
    lost: Arc<AtomicBool>,
    stats: Arc<LinkStats>,
) {
    let mut dec = Box::new(Decoder::new());
    let mut buf = [0u8; 4096];
    let mut was = DecodeStats::default();
    // A pseudo-terminal whose other end closed reads 0 (or EIO) at once, forever; a single
    // empty read can also be spurious on a loaded machine. Lost: only empty reads for this long.
    const EOF_FOR: Duration = Duration::from_millis(200);
    let mut eof_since: Option<Instant> = None;
    while !stop.load(Relaxed) {
        let n = match port.read(&mut buf) {
            Ok(0) => {
                let since = *eof_since.get_or_insert_with(Instant::now);
                if since.elapsed() > EOF_FOR {
                    lost.store(true, Relaxed);
                    let _ = tx.send((Instant::now(), DeviceEvent::Lost("end of stream".into())));
                    return;
                }
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            Ok(n) => {
                eof_since = None;
                n
            }
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => continue,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => {
                lost.store(true, Relaxed);
                let _ = tx.send((Instant::now(), DeviceEvent::Lost(e.to_string())));
                return;
            }
        };
        stats.rx_bytes.fetch_add(n as u64, Relaxed);
        let at = Instant::now();
        for &b in &buf[..n] {
            let ev = match dec.push_msg::<DeviceToHost>(b) {
                None => continue,
                Some(Ok(m)) => Some(DeviceEvent::from(m)),
                Some(Err(FrameError::Version(v))) => Some(DeviceEvent::OtherVersion(v)),
                Some(Err(_)) => None,
            };
            // Counters before the event, so whoever sees the event sees them.
            let s = dec.stats();
            stats.rx_frames.store(s.frames, Relaxed);
            if s.errors() != was.errors() {
                stats.add_errors(&was, s);
                was = *s;
            }
            if let Some(ev) = ev {
                if tx.try_send((at, ev)).is_err() {
                    stats.rx_dropped.fetch_add(1, Relaxed);
                }
            }
        }
    }
}
