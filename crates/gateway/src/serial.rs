//! The byte-stream link to a device (`docs/device-protocol.md`): a serial port (USB CDC, UART,
//! or the pseudo-terminal of the emulated device), a reader thread that reassembles frames and
//! hands owned events over a bounded channel, and the hello handshake with its version check.
//!
//! A flooding device cannot make the gateway unresponsive: the channel is bounded and what does
//! not fit is counted and dropped ([`LinkStats::rx_dropped`]); a garbled byte stream costs one
//! dropped frame per delimiter ([`LinkStats::rx_errors`], by reason in [`LinkStats::dropped`]).
//! Each event carries the instant the reader took it off the port, so that whoever reads the
//! queue late still knows when the device's sample arrived.

use anyhow::{bail, Context};
use sea_device_protocol::{
    caps, Batch, BlackBoxChunk, Command, DecodeStats, Decoder, DeviceState, DeviceToHost, Encoder,
    FaultCode, FrameError, HostToDevice, Meas, TelemetryEncoding, TelemetrySample, TELEMETRY_BATCH,
    VERSION,
};
use sea_protocol::gateway::FramesDropped;
use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Default baud rate (ignored by USB CDC and pseudo-terminals).
pub const DEFAULT_BAUD: u32 = 1_000_000;
/// Events the reader thread queues before it drops (and counts) the newest.
pub const EVENT_QUEUE: usize = 8192;
/// How long the handshake waits for the device's hello.
pub const HELLO_TIMEOUT: Duration = Duration::from_secs(2);

/// What carries the bytes, which sets the default measurement timeout
/// ([`LinkKind::default_meas_timeout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// USB CDC (no `baud=` given): 1 ms bus frames, round trips of 1-2 ms.
    UsbCdc,
    /// A UART (a `baud=` given), usually behind a USB-UART adapter with its own latency timer
    /// (FTDI: 16 ms by default).
    Uart,
    /// A pseudo-terminal (`/dev/pts/N`, or a link to one): a software device on this machine,
    /// whose latency is the machine's scheduler's (a bare echo measured p99 7 ms under load).
    Pty,
}

impl LinkKind {
    /// How long a tick waits for a fresh measurement by default on this kind of link: well
    /// above its round trip, so that a trip means a stalled stream, not a slow one.
    pub fn default_meas_timeout(self) -> Duration {
        match self {
            LinkKind::UsbCdc => Duration::from_millis(20),
            LinkKind::Uart => Duration::from_millis(50),
            LinkKind::Pty => Duration::from_millis(250),
        }
    }
}

/// Longest measurement timeout `timeout_ms=` accepts, ms.
pub const MAX_MEAS_TIMEOUT_MS: u64 = 60_000;

/// `serial:/dev/ttyACM0[,baud=N][,telemetry=full|compact][,timeout_ms=N]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialSpec {
    /// Device path (a stable one such as `/dev/serial/by-id/...` survives replugging).
    pub path: String,
    /// Baud rate (UART only).
    pub baud: u32,
    /// Telemetry of controller-on-device runs (if the device offers compact telemetry):
    /// `telemetry=`, else compact when a `baud` under [`COMPACT_BELOW_BAUD`] is given (a UART
    /// that cannot carry the full samples at 2 kHz), else full.
    pub telemetry: TelemetryEncoding,
    /// What carries the bytes (a `baud=` makes it a UART, a pseudo-terminal path a pty).
    pub kind: LinkKind,
    /// `timeout_ms=`: how long a tick waits for a fresh measurement (default: the link kind's,
    /// [`LinkKind::default_meas_timeout`]).
    pub meas_timeout: Option<Duration>,
}

/// A UART slower than this (given with `baud=`) gets compact telemetry unless `telemetry=full`:
/// full samples at 2 kHz need 168 kB/s, 1.68 Mbaud at 10 bits per byte.
pub const COMPACT_BELOW_BAUD: u32 = 2_000_000;

impl SerialSpec {
    /// Parses `serial:PATH[,baud=N][,telemetry=..][,timeout_ms=N]` (the `serial:` prefix is
    /// optional).
    pub fn parse(s: &str) -> anyhow::Result<Self> {
        let s = s.strip_prefix("serial:").unwrap_or(s);
        let mut parts = s.split(',');
        let path = parts.next().unwrap_or_default().to_string();
        if path.is_empty() {
            bail!("serial rig needs a device path: serial:/dev/ttyACM0[,baud=N]");
        }
        let mut baud = DEFAULT_BAUD;
        let (mut baud_given, mut telemetry, mut meas_timeout) = (false, None, None);
        for p in parts {
            match p.split_once('=') {
                Some(("baud", v)) => {
                    baud = v.parse().with_context(|| format!("baud={v:?}"))?;
                    if baud == 0 {
                        bail!("baud must be positive");
                    }
                    baud_given = true;
                }
                Some(("telemetry", "full")) => telemetry = Some(TelemetryEncoding::Full),
                Some(("telemetry", "compact")) => telemetry = Some(TelemetryEncoding::Compact),
                Some(("timeout_ms", v)) => meas_timeout = Some(parse_timeout_ms(v)?),
                _ => bail!(
                    "unknown serial option {p:?} \
                     (known: baud=N, telemetry=full|compact, timeout_ms=N)"
                ),
            }
        }
        let telemetry = telemetry.unwrap_or(if baud_given && baud < COMPACT_BELOW_BAUD {
            TelemetryEncoding::Compact
        } else {
            TelemetryEncoding::Full
        });
        let kind = if baud_given {
            LinkKind::Uart
        } else if is_pty(&path) {
            LinkKind::Pty
        } else {
            LinkKind::UsbCdc
        };
        Ok(Self {
            path,
            baud,
            telemetry,
            kind,
            meas_timeout,
        })
    }

    /// The measurement timeout of this link: `timeout_ms=`, else the link kind's default.
    pub fn meas_timeout(&self) -> Duration {
        self.meas_timeout
            .unwrap_or_else(|| self.kind.default_meas_timeout())
    }
}

/// `timeout_ms=`'s value: 1..=[`MAX_MEAS_TIMEOUT_MS`].
pub fn parse_timeout_ms(v: &str) -> anyhow::Result<Duration> {
    let ms: u64 = v.parse().with_context(|| format!("timeout_ms={v:?}"))?;
    if !(1..=MAX_MEAS_TIMEOUT_MS).contains(&ms) {
        bail!("timeout_ms must be 1..={MAX_MEAS_TIMEOUT_MS}, got {ms}");
    }
    Ok(Duration::from_millis(ms))
}

/// A pseudo-terminal's slave (`/dev/pts/N`), directly or through a link.
fn is_pty(path: &str) -> bool {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.into());
    real.starts_with("/dev/pts")
}

/// What the device said in its hello.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// Device identity.
    pub device_id: String,
    /// Firmware version.
    pub firmware: [u16; 3],
    /// Capability bits ([`caps`]).
    pub capabilities: u32,
    /// Sample time, s.
    pub ts_s: f64,
    /// Motor encoder resolution, counts/rev.
    pub motor_counts_per_rev: u32,
    /// Link encoder resolution, counts/rev.
    pub link_counts_per_rev: u32,
    /// The device's torque limit, N m.
    pub torque_limit_nm: f64,
    /// The device's heartbeat watchdog, s.
    pub watchdog_s: f64,
}

impl DeviceInfo {
    /// True if the device has capability `bit`.
    pub fn has(&self, bit: u32) -> bool {
        self.capabilities & bit != 0
    }

    /// The firmware version as shown to operators (`RigInfo::firmware`): `major.minor.patch`.
    pub fn firmware_version(&self) -> String {
        let [a, b, c] = self.firmware;
        format!("{a}.{b}.{c}")
    }
}

/// What the reader thread hands on (owned copies of [`DeviceToHost`]). Not boxed: telemetry is
/// the common event, and a fixed-size queue entry keeps the reader free of allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum DeviceEvent {
    /// The device's hello (with the protocol version it speaks).
    Hello(u8, DeviceInfo),
    /// A valid frame of another protocol version arrived.
    OtherVersion(u8),
    /// State changed or a command was accepted.
    State(DeviceState, u64),
    /// A command was refused.
    Refused(FaultCode, u32),
    /// Host-in-the-loop measurement.
    Meas(Meas),
    /// Controller-on-device samples.
    Telemetry(Batch<TelemetrySample, TELEMETRY_BATCH>),
    /// The device's run ended.
    RunEnd {
        /// Samples produced.
        samples: u64,
        /// Samples lost on the device.
        dropped: u64,
        /// The fault, if it ended with one.
        fault: Option<FaultCode>,
    },
    /// The device faulted.
    Fault(FaultCode, u64),
    /// Heartbeat reply.
    Heartbeat(u64, u32),
    /// One chunk of the device's fault black box.
    BlackBox(BlackBoxChunk),
    /// The port failed or vanished (unplugged); no more events follow.
    Lost(String),
}

fn owned(m: DeviceToHost<'_>) -> DeviceEvent {
    match m {
        DeviceToHost::Hello(h) => DeviceEvent::Hello(
            h.protocol,
            DeviceInfo {
                device_id: h.device_id.chars().take(64).collect(),
                firmware: h.firmware,
                capabilities: h.capabilities,
                ts_s: h.ts_ns as f64 * 1e-9,
                motor_counts_per_rev: h.motor_counts_per_rev,
                link_counts_per_rev: h.link_counts_per_rev,
                torque_limit_nm: h.torque_limit_nm,
                watchdog_s: h.watchdog_ms as f64 * 1e-3,
            },
        ),
        DeviceToHost::State { state, tick } => DeviceEvent::State(state, tick),
        DeviceToHost::Refused { code, detail } => DeviceEvent::Refused(code, detail),
        DeviceToHost::Meas(m) => DeviceEvent::Meas(m),
        DeviceToHost::Telemetry(b) => DeviceEvent::Telemetry(b),
        // Compact samples become full ones (their values are the f32 the device sent).
        DeviceToHost::TelemetryCompact(c) => {
            let mut b = Batch::new();
            for s in c.as_slice() {
                let _ = b.push(TelemetrySample::from(s));
            }
            DeviceEvent::Telemetry(b)
        }
        DeviceToHost::RunEnd {
            samples,
            dropped,
            fault,
        } => DeviceEvent::RunEnd {
            samples,
            dropped,
            fault,
        },
        DeviceToHost::Fault { code, tick } => DeviceEvent::Fault(code, tick),
        DeviceToHost::Heartbeat { host_us, rx_errors } => {
            DeviceEvent::Heartbeat(host_us, rx_errors)
        }
        DeviceToHost::BlackBox(c) => DeviceEvent::BlackBox(c),
    }
}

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

    /// Sends hello and waits for the device's; refuses another protocol version.
    pub fn handshake(&mut self, timeout: Duration) -> anyhow::Result<DeviceInfo> {
        // A leading delimiter ends whatever partial frame the device holds.
        self.port.write_all(&[0]).context("write")?;
        self.send(&HostToDevice::Hello { protocol: VERSION })
            .context("send hello")?;
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!("no hello from the device within {} ms", timeout.as_millis());
            }
            match self.recv(left) {
                Some(DeviceEvent::Hello(v, info)) => {
                    if v != VERSION {
                        bail!(
                            "the device speaks device protocol v{v}, this gateway v{VERSION}: \
                             update the firmware or the gateway"
                        );
                    }
                    check_info(&info)?;
                    self.stats.connects.fetch_add(1, Relaxed);
                    return Ok(info);
                }
                Some(DeviceEvent::OtherVersion(v)) => bail!(
                    "the device speaks device protocol v{v}, this gateway v{VERSION}: \
                     update the firmware or the gateway"
                ),
                Some(DeviceEvent::Lost(why)) => bail!("device lost during handshake: {why}"),
                Some(DeviceEvent::BlackBox(c)) => self.early.push(c),
                Some(_) | None => {}
            }
        }
    }
}

impl DeviceLink {
    /// Brings the device to `idle` by the state machine's own arrows: `Disable` (from idle,
    /// armed or running), and `Reset` only if the device refuses that because it is in `fault`.
    /// Waits for the device's `State` answers, at most `timeout` in all. A latched device's
    /// black box is received whole before the `Reset` (which clears it on the device).
    pub fn settle(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let end = Instant::now() + timeout;
        self.send(&HostToDevice::Command(Command::Disable))
            .context("send disable")?;
        let mut reset = false;
        // The device refused `Disable` (it is in `fault`) while its black box was coming.
        let mut reset_due = false;
        let blackbox_coming =
            |e: &[BlackBoxChunk]| e.last().is_some_and(|c| c.index + 1 < c.chunks);
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!(
                    "the device did not answer disable{} within {} ms",
                    if reset { " and reset" } else { "" },
                    timeout.as_millis()
                );
            }
            match self.recv(left) {
                Some(DeviceEvent::State(DeviceState::Idle, _)) => return Ok(()),
                Some(DeviceEvent::Refused(FaultCode::BadState, _)) if !reset => {
                    // Only `fault` refuses `Disable`: leave it the one way the diagram shows.
                    reset_due = true;
                }
                Some(DeviceEvent::BlackBox(c)) => self.early.push(c),
                Some(DeviceEvent::Lost(why)) => bail!("device lost while settling: {why}"),
                Some(_) | None => {}
            }
            if reset_due && !reset && !blackbox_coming(&self.early) {
                self.send(&HostToDevice::Command(Command::Reset))
                    .context("send reset")?;
                reset = true;
            }
        }
    }
}

fn check_info(i: &DeviceInfo) -> anyhow::Result<()> {
    let ok = i.ts_s.is_finite()
        && (1e-4..=1e-2).contains(&i.ts_s)
        && i.torque_limit_nm.is_finite()
        && (0.0..=10.0).contains(&i.torque_limit_nm)
        && (0.0..=1.0).contains(&i.watchdog_s)
        && (1..=1 << 24).contains(&i.motor_counts_per_rev)
        && (1..=1 << 24).contains(&i.link_counts_per_rev)
        && !i.device_id.is_empty();
    if !ok {
        bail!("the device's hello is out of range: {i:?}");
    }
    if !i.has(caps::HOST_IN_THE_LOOP) && !i.has(caps::CONTROLLER_ON_DEVICE) {
        bail!("the device offers no run mode");
    }
    Ok(())
}

impl Drop for DeviceLink {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
    }
}

fn reader_loop(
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
                Some(Ok(m)) => Some(owned(m)),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        assert_eq!(
            SerialSpec::parse("serial:/dev/ttyACM0").unwrap(),
            SerialSpec {
                path: "/dev/ttyACM0".into(),
                baud: DEFAULT_BAUD,
                telemetry: TelemetryEncoding::Full,
                kind: LinkKind::UsbCdc,
                meas_timeout: None,
            }
        );
        // The measurement timeout: a property of the link, by kind unless given.
        let timeout = |s: &str| SerialSpec::parse(s).unwrap().meas_timeout();
        assert_eq!(timeout("serial:/dev/ttyACM0"), Duration::from_millis(20));
        assert_eq!(timeout("serial:/x,baud=115200"), Duration::from_millis(50));
        assert_eq!(timeout("serial:/x,timeout_ms=7"), Duration::from_millis(7));
        assert_eq!(
            SerialSpec::parse("serial:/dev/pts/3").unwrap().kind,
            LinkKind::Pty
        );
        assert_eq!(timeout("serial:/dev/pts/3"), Duration::from_millis(250));
        let t = |s: &str| SerialSpec::parse(s).unwrap().telemetry;
        assert_eq!(t("serial:/x,baud=1000000"), TelemetryEncoding::Compact);
        assert_eq!(
            t("serial:/x,baud=1000000,telemetry=full"),
            TelemetryEncoding::Full
        );
        assert_eq!(t("serial:/x,baud=3000000"), TelemetryEncoding::Full);
        assert_eq!(t("serial:/x,telemetry=compact"), TelemetryEncoding::Compact);
        assert_eq!(
            SerialSpec::parse("serial:/dev/ttyUSB1,baud=115200")
                .unwrap()
                .baud,
            115_200
        );
        for bad in [
            "serial:",
            "serial:/dev/x,baud=0",
            "serial:/dev/x,parity=odd",
            "serial:/x,baud=q",
            "serial:/x,telemetry=tiny",
            "serial:/x,timeout_ms=0",
            "serial:/x,timeout_ms=60001",
            "serial:/x,timeout_ms=-1",
        ] {
            assert!(SerialSpec::parse(bad).is_err(), "{bad}");
        }
    }
}
