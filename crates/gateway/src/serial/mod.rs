//! The byte-stream link to a device (`docs/device-protocol.md`): a serial port (USB CDC, UART,
//! or the pseudo-terminal of the emulated device), a reader thread that reassembles frames and
//! hands owned events over a bounded channel, and the hello handshake with its version check.
//!
//! A flooding device cannot make the gateway unresponsive: the channel is bounded and what does
//! not fit is counted and dropped ([`LinkStats::rx_dropped`]); a garbled byte stream costs one
//! dropped frame per delimiter ([`LinkStats::rx_errors`], by reason in [`LinkStats::dropped`]).
//! Each event carries the instant the reader took it off the port, so that whoever reads the
//! queue late still knows when the device's sample arrived.
//!
//! Modules: [`spec`] (where the device is), `event` (what the reader hands on), `reader` (the
//! thread and its counters), `handshake` (hello and settling in `idle`).

use anyhow::Context;
use sea_device_protocol::{BlackBoxChunk, Encoder, HostToDevice};
use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use reader::reader_loop;

mod event;
mod handshake;
mod reader;
pub mod spec;

pub use event::{DeviceEvent, DeviceInfo};
pub use reader::LinkStats;
/// The device's messages, which [`DeviceEvent::Msg`] carries.
pub use sea_device_protocol::DeviceToHost;
pub use spec::{
    parse_timeout_ms, LinkKind, SerialSpec, COMPACT_BELOW_BAUD, DEFAULT_BAUD, MAX_MEAS_TIMEOUT_MS,
};

/// Events the reader thread queues before it drops (and counts) the newest.
pub const EVENT_QUEUE: usize = 8192;
/// How long the handshake waits for the device's hello.
pub const HELLO_TIMEOUT: Duration = Duration::from_secs(2);

/// A byte stream both ways: what [`DeviceLink`] runs over.
pub trait Port: Read + Write + Send {
    /// A second handle to the same stream, for the reader thread.
    fn try_clone_port(&self) -> std::io::Result<Box<dyn Port>>;
}

impl Port for serialport::TTYPort {
    fn try_clone_port(&self) -> std::io::Result<Box<dyn Port>> {
        Ok(Box::new(self.try_clone_native()?))
    }
}

/// An open link to one device.
pub struct DeviceLink {
    port: Box<dyn Port>,
    enc: Box<Encoder>,
    events: mpsc::Receiver<(Instant, DeviceEvent)>,
    stop: Arc<AtomicBool>,
    lost: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    stats: Arc<LinkStats>,
    /// Black-box chunks that came during the handshake and settling (a latched device sends
    /// its black box after its hello), for the rig to take.
    early: Vec<BlackBoxChunk>,
}

/// Opens `spec` as a raw serial port (8N1, no flow control), short read timeout.
pub fn open_port(spec: &SerialSpec) -> anyhow::Result<serialport::TTYPort> {
    let p = serialport::new(&spec.path, spec.baud)
        .timeout(Duration::from_millis(20))
        .open_native()
        .with_context(|| format!("cannot open {}", spec.path))?;
    Ok(p)
}

impl DeviceLink {
    /// Opens the serial port of `spec` and starts the reader.
    pub fn open(spec: &SerialSpec, stats: Arc<LinkStats>) -> anyhow::Result<Self> {
        Self::over(Box::new(open_port(spec)?), stats)
    }

    /// A link over any byte stream.
    pub fn over(port: Box<dyn Port>, stats: Arc<LinkStats>) -> anyhow::Result<Self> {
        let rx = port.try_clone_port().context("clone port")?;
        let (tx, events) = mpsc::sync_channel(EVENT_QUEUE);
        let stop = Arc::new(AtomicBool::new(false));
        let lost = Arc::new(AtomicBool::new(false));
        let reader = {
            let (stop, lost, stats) = (stop.clone(), lost.clone(), stats.clone());
            std::thread::Builder::new()
                .name("sea-gw-serial".into())
                .spawn(move || reader_loop(rx, tx, stop, lost, stats))?
        };
        Ok(Self {
            port,
            enc: Box::new(Encoder::new()),
            events,
            stop,
            lost,
            reader: Some(reader),
            stats,
            early: Vec::new(),
        })
    }

    /// The black-box chunks received while connecting, oldest first.
    pub fn take_early_blackbox(&mut self) -> Vec<BlackBoxChunk> {
        std::mem::take(&mut self.early)
    }

    /// Sends one frame. An error means the link is gone.
    pub fn send(&mut self, m: &HostToDevice<'_>) -> std::io::Result<()> {
        let f = self
            .enc
            .encode(m)
            .map_err(|e| std::io::Error::new(ErrorKind::InvalidInput, format!("{e:?}")))?;
        let r = self.port.write_all(f).and_then(|_| self.port.flush());
        if r.is_err() {
            self.lost.store(true, Relaxed);
        } else {
            self.stats.tx_frames.fetch_add(1, Relaxed);
        }
        r
    }

    /// Writes raw bytes (tools and tests: resynchronisation, line noise).
    pub fn send_raw(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.port.write_all(bytes).and_then(|_| self.port.flush())
    }

    /// Link counters.
    pub fn stats(&self) -> &Arc<LinkStats> {
        &self.stats
    }

    /// The next event, waiting at most `timeout`.
    pub fn recv(&self, timeout: Duration) -> Option<DeviceEvent> {
        self.recv_stamped(timeout).map(|(_, e)| e)
    }

    /// The next event and when the reader took it off the port, waiting at most `timeout`
    /// (zero: only what is queued).
    pub fn recv_stamped(&self, timeout: Duration) -> Option<(Instant, DeviceEvent)> {
        let lost = || (Instant::now(), DeviceEvent::Lost("reader stopped".into()));
        if timeout.is_zero() {
            return match self.events.try_recv() {
                Ok(e) => Some(e),
                Err(mpsc::TryRecvError::Empty) => None,
                Err(mpsc::TryRecvError::Disconnected) => Some(lost()),
            };
        }
        match self.events.recv_timeout(timeout) {
            Ok(e) => Some(e),
            Err(mpsc::RecvTimeoutError::Timeout) => None,
            Err(mpsc::RecvTimeoutError::Disconnected) => Some(lost()),
        }
    }

    /// True once the port failed.
    pub fn is_lost(&self) -> bool {
        self.lost.load(Relaxed)
    }
}

impl Drop for DeviceLink {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
    }
}
