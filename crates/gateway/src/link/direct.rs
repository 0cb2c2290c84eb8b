//! Direct transport: the pacing thread owns a WebSocket (tungstenite, the protocol core of
//! tokio-tungstenite) on a non-blocking socket and polls it for its command until the sample's
//! deadline, so a sample costs no thread handoff. A connector thread makes (and remakes)
//! connections and hands them over.
//!
//! Why polling and not a socket timeout: the kernel rounds `SO_RCVTIMEO` up to its tick (4 ms at
//! `HZ=250`), so a sub-millisecond read timeout against a silent server stretched each sample to
//! ~8 ms and a torque was held ~16 ms instead of one sample. A short wait (under [`LONG_WAIT`],
//! i.e. every real-time one) spins (re-reading) for the first [`SPIN_READ`] — where a command
//! normally arrives, so its latency is that of a blocking read — and then sleeps in steps of at
//! most [`POLL_STEP`] (high-resolution sleeps), ending within about one step of the deadline. A
//! long wait (lockstep's 1 s) is a blocking read with a timeout, where the rounding does not
//! matter and a command wakes the thread at once.

use super::session::{authority, hello, welcomed, ws_config, Ctl, Link, StopKind};
use crate::config::GatewayConfig;
use crate::error::LinkError;
use crate::stats::Stats;
use sea_protocol::gateway::{GatewayToServer, Meas, RigFault, RigInfo, ServerToGateway};
use sea_protocol::{parse, MAX_TRANSPORT_FRAME};
use std::collections::VecDeque;
use std::io::ErrorKind;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicU8, Ordering::Relaxed};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

/// Frames that cannot be written for longer than this (the server stopped reading) count as a
/// lost connection.
///
/// Writing can only stall once the kernel's send buffer (tens of KiB, hundreds of measurements)
/// is full, i.e. long after the missing commands made the pacing thread zero the torque (one
/// sample) and the watchdog disable the rig (10 ms). The socket never blocks: a stalled frame
/// waits in tungstenite's buffer and is flushed on the next calls.
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(50);
/// How long the command wait re-reads the socket without sleeping.
pub const SPIN_READ: Duration = Duration::from_micros(200);
/// Longest sleep between two reads after [`SPIN_READ`].
pub const POLL_STEP: Duration = Duration::from_micros(50);
/// Waits at least this long block in the kernel instead of polling.
pub const LONG_WAIT: Duration = Duration::from_millis(5);
/// Connect and handshake timeout.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

type Ws = WebSocket<TcpStream>;

/// The pacing thread's end.
pub(super) struct DirectLink {
    ws: Option<Ws>,
    conn_rx: mpsc::Receiver<Ws>,
    lost_tx: mpsc::Sender<()>,
    pending: VecDeque<Ctl>,
    stats: Arc<Stats>,
    write_stall: Option<Instant>,
    /// The socket's mode: `None` non-blocking, `Some(t)` blocking with read timeout `t`.
    blocking: Option<Duration>,
}

/// Starts the connector thread.
pub(super) fn start(
    cfg: GatewayConfig,
    info: RigInfo,
    stats: Arc<Stats>,
    stop: Arc<AtomicU8>,
) -> std::io::Result<(DirectLink, JoinHandle<()>)> {
    let (conn_tx, conn_rx) = mpsc::channel();
    let (lost_tx, lost_rx) = mpsc::channel();
    let st = stats.clone();
    let connector = std::thread::Builder::new()
        .name("sea-gw-connect".into())
        .spawn(move || connector_loop(cfg, info, conn_tx, lost_rx, st, stop))?;
    let link = DirectLink {
        ws: None,
        conn_rx,
        lost_tx,
        pending: VecDeque::new(),
        stats,
        write_stall: None,
        blocking: None,
    };
    Ok((link, connector))
}

fn stopped(stop: &AtomicU8) -> bool {
    stop.load(Relaxed) != 0
}

/// Sleeps up to `d`, returning early (true) if told to stop.
fn nap(stop: &AtomicU8, d: Duration) -> bool {
    let end = Instant::now() + d;
    while Instant::now() < end {
        if stopped(stop) {
            return true;
        }
        std::thread::sleep(
            Duration::from_millis(20).min(end.saturating_duration_since(Instant::now())),
        );
    }
    stopped(stop)
}

fn connector_loop(
    cfg: GatewayConfig,
    info: RigInfo,
    conn_tx: mpsc::Sender<Ws>,
    lost_rx: mpsc::Receiver<()>,
    stats: Arc<Stats>,
    stop: Arc<AtomicU8>,
) {
    let mut backoff = Duration::from_millis(100);
    loop {
        if stopped(&stop) {
            return;
        }
        match connect(&cfg, &info) {
            Ok(ws) => {
                backoff = Duration::from_millis(100);
                stats.connections.fetch_add(1, Relaxed);
                if conn_tx.send(ws).is_err() {
                    return;
                }
                loop {
                    if stopped(&stop) {
                        return;
                    }
                    match lost_rx.recv_timeout(Duration::from_millis(20)) {
                        Ok(()) => break,
                        Err(mpsc::RecvTimeoutError::Timeout) => {}
                        Err(mpsc::RecvTimeoutError::Disconnected) => return,
                    }
                }
                eprintln!("sea-gateway: connection to {} lost", cfg.url);
            }
            Err(e) => eprintln!("sea-gateway: connect to {} failed: {e:#}", cfg.url),
        }
        if !cfg.reconnect {
            while !nap(&stop, Duration::from_secs(1)) {}
            return;
        }
        if nap(&stop, backoff) {
            return;
        }
        backoff = (backoff * 2).min(cfg.max_backoff);
    }
}

fn connect(cfg: &GatewayConfig, info: &RigInfo) -> Result<Ws, LinkError> {
    let addr = authority(&cfg.url)
        .map_err(|e| LinkError::Url(e.to_string()))?
        .to_socket_addrs()?
        .next()
        .ok_or_else(|| LinkError::Url(format!("cannot resolve {}", cfg.url)))?;
    let stream = TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT)?;
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(CONNECT_TIMEOUT))?;
    stream.set_write_timeout(Some(CONNECT_TIMEOUT))?;
    let (mut ws, _) =
        tungstenite::client::client_with_config(cfg.url.as_str(), stream, Some(ws_config()))
            .map_err(|e| LinkError::Handshake(e.to_string()))?;
    ws.send(hello(cfg, info)?)?;
    while !welcomed(&ws.read()?)? {}
    ws.get_ref().set_nonblocking(true)?;
    Ok(ws)
}

impl DirectLink {
    fn lost(&mut self) {
        self.ws = None;
        self.write_stall = None;
        self.blocking = None;
        self.stats.connected.store(false, Relaxed);
        let _ = self.lost_tx.send(());
    }
}

impl DirectLink {
    /// Puts the socket in `mode` (see [`DirectLink::blocking`]); false if that failed.
    fn set_mode(&mut self, mode: Option<Duration>) -> bool {
        if self.blocking == mode {
            return true;
        }
        let Some(ws) = self.ws.as_ref() else {
            return false;
        };
        let s = ws.get_ref();
        let ok = match mode {
            None => s.set_nonblocking(true).is_ok(),
            Some(t) => {
                s.set_nonblocking(false).is_ok()
                    && s.set_read_timeout(Some(t)).is_ok()
                    && s.set_write_timeout(Some(WRITE_TIMEOUT)).is_ok()
            }
        };
        self.blocking = mode;
        ok
    }

    fn send_msg(&mut self, msg: &GatewayToServer) -> bool {
        if !self.set_mode(None) {
            self.lost();
            self.pending.push_back(Ctl::Disconnected);
            return false;
        }
        let Some(ws) = self.ws.as_mut() else {
            return false;
        };
        let text = serde_json::to_string(msg).expect("gateway messages serialise");
        match ws.send(Message::Text(text.into())) {
            Ok(()) => {
                self.write_stall = None;
                true
            }
            // Queued in tungstenite's buffer; flushed by later calls.
            Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => self.stalled(),
            Err(_) => {
                self.lost();
                self.pending.push_back(Ctl::Disconnected);
                false
            }
        }
    }

    /// Writing would block: still connected unless it has for [`WRITE_TIMEOUT`].
    fn stalled(&mut self) -> bool {
        let since = *self.write_stall.get_or_insert_with(Instant::now);
        if since.elapsed() > WRITE_TIMEOUT {
            self.lost();
            self.pending.push_back(Ctl::Disconnected);
            return false;
        }
        true
    }

    /// One non-blocking read: `Ok(Some)` an event, `Ok(None)` nothing yet, `Err(())` lost.
    fn poll_once(&mut self) -> Result<Option<Ctl>, ()> {
        let Some(ws) = self.ws.as_mut() else {
            return Err(());
        };
        if self.write_stall.is_some() {
            match ws.flush() {
                Ok(()) => self.write_stall = None,
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
                {
                    if !self.stalled() {
                        return Err(());
                    }
                }
                Err(_) => return Err(()),
            }
        }
        let Some(ws) = self.ws.as_mut() else {
            return Err(());
        };
        match ws.read() {
            Ok(Message::Text(t)) => {
                match parse::<ServerToGateway>(t.as_str(), MAX_TRANSPORT_FRAME) {
                    Ok(ServerToGateway::Cmd(c)) => Ok(Some(Ctl::Cmd(c))),
                    Ok(ServerToGateway::Run(r)) => Ok(Some(Ctl::Run(r))),
                    Ok(ServerToGateway::Error(_)) => {
                        self.stats.server_errors.fetch_add(1, Relaxed);
                        Ok(None)
                    }
                    Ok(ServerToGateway::Welcome(_)) => Ok(None),
                    Err(_) => {
                        self.stats.bad_frames.fetch_add(1, Relaxed);
                        Ok(None)
                    }
                }
            }
            Ok(Message::Close(_)) => Err(()),
            Ok(_) => Ok(None),
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
            {
                Ok(None)
            }
            Err(_) => Err(()),
        }
    }
}

impl Link for DirectLink {
    fn send(&mut self, m: &Meas) -> bool {
        self.send_msg(&GatewayToServer::Meas(*m))
    }

    fn send_fault(&mut self, f: &RigFault) -> bool {
        self.send_msg(&GatewayToServer::Fault(f.clone()))
    }

    fn send_blackbox(&mut self, b: sea_protocol::gateway::BlackBox) -> bool {
        self.send_msg(&GatewayToServer::BlackBox(b))
    }

    fn recv(&mut self, timeout: Duration) -> Option<Ctl> {
        if let Some(e) = self.pending.pop_front() {
            return Some(e);
        }
        if self.ws.is_none() {
            let ws = self.conn_rx.try_recv().ok()?;
            self.ws = Some(ws);
            self.stats.connected.store(true, Relaxed);
            return Some(Ctl::Connected);
        }
        let start = Instant::now();
        let deadline = start + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let long = left >= LONG_WAIT;
            if !self.set_mode(long.then_some(left)) {
                self.lost();
                return Some(Ctl::Disconnected);
            }
            match self.poll_once() {
                Ok(Some(c)) => return Some(c),
                Ok(None) => {}
                Err(()) => {
                    if self.ws.is_some() {
                        self.lost();
                    }
                    self.pending.clear();
                    return Some(Ctl::Disconnected);
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            if long {
                continue;
            }
            if now.duration_since(start) < SPIN_READ {
                std::hint::spin_loop();
            } else {
                std::thread::sleep(POLL_STEP.min(deadline - now));
            }
        }
    }

    fn stop(&mut self, kind: StopKind) {
        if let Some(mut ws) = self.ws.take() {
            if kind == StopKind::Graceful {
                let _ = ws.get_ref().set_nonblocking(false);
                let _ = ws
                    .get_ref()
                    .set_read_timeout(Some(Duration::from_millis(100)));
                if ws.close(None).is_ok() {
                    let end = Instant::now() + Duration::from_millis(500);
                    while Instant::now() < end && ws.read().is_ok() {}
                }
            }
            // Kill: dropping the socket closes it without a close frame, as a dying process would.
        }
        self.stats.connected.store(false, Relaxed);
    }
}
