//! Direct transport: the pacing thread owns a blocking WebSocket (tungstenite, the protocol core
//! of tokio-tungstenite) and reads its command with a socket timeout, so a sample costs no thread
//! handoff. A connector thread makes (and remakes) connections and hands them over.

use crate::client::{authority, Ctl, GatewayConfig, Link, Stats, StopKind};
use sea_protocol::gateway::{
    GatewayHello, GatewayToServer, Meas, RigFault, RigInfo, ServerToGateway,
};
use sea_protocol::{parse, MAX_TRANSPORT_FRAME, PROTOCOL_VERSION};
use std::collections::VecDeque;
use std::io::ErrorKind;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicU8, Ordering::Relaxed};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::{self, protocol::WebSocketConfig, Message, WebSocket};

/// A send that blocks longer than this (the server stopped reading) counts as a lost connection.
///
/// A send can only block once the kernel's send buffer (tens of KiB, hundreds of measurements) is
/// full, i.e. long after the missing commands made the pacing thread zero the torque (one sample)
/// and the watchdog disable the rig (10 ms): blocking here never holds a torque.
pub const WRITE_TIMEOUT: Duration = Duration::from_millis(50);
/// Connect and handshake timeout.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(2);

type Ws = WebSocket<TcpStream>;

/// The pacing thread's end.
pub(crate) struct DirectLink {
    ws: Option<Ws>,
    conn_rx: mpsc::Receiver<Ws>,
    lost_tx: mpsc::Sender<()>,
    pending: VecDeque<Ctl>,
    stats: Arc<Stats>,
    read_timeout: Option<Duration>,
}

/// Starts the connector thread.
pub(crate) fn start(
    cfg: GatewayConfig,
    info: RigInfo,
    stats: Arc<Stats>,
    stop: Arc<AtomicU8>,
) -> anyhow::Result<(DirectLink, JoinHandle<()>)> {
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
        read_timeout: None,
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

fn connect(cfg: &GatewayConfig, info: &RigInfo) -> anyhow::Result<Ws> {
    let addr = authority(&cfg.url)?
        .to_socket_addrs()?
        .next()
        .ok_or_else(|| anyhow::anyhow!("cannot resolve {}", cfg.url))?;
    let stream = TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT)?;
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(CONNECT_TIMEOUT))?;
    stream.set_write_timeout(Some(CONNECT_TIMEOUT))?;
    let wcfg = WebSocketConfig::default()
        .max_message_size(Some(MAX_TRANSPORT_FRAME))
        .max_frame_size(Some(MAX_TRANSPORT_FRAME));
    let (mut ws, _) = tungstenite::client::client_with_config(cfg.url.as_str(), stream, Some(wcfg))
        .map_err(|e| anyhow::anyhow!("handshake: {e}"))?;
    let hello = GatewayToServer::Hello(GatewayHello {
        protocol: PROTOCOL_VERSION,
        token: cfg.token.clone(),
        rig: info.clone(),
        controller_on_device: cfg.controller_on_device,
    });
    ws.send(Message::Text(serde_json::to_string(&hello)?.into()))?;
    loop {
        match ws.read()? {
            Message::Text(t) => match parse::<ServerToGateway>(t.as_str(), MAX_TRANSPORT_FRAME) {
                Ok(ServerToGateway::Welcome(_)) => break,
                Ok(ServerToGateway::Error(e)) => {
                    anyhow::bail!("server refused: {:?}: {}", e.code, e.message)
                }
                Ok(other) => anyhow::bail!("expected welcome, got {other:?}"),
                Err(e) => anyhow::bail!("bad welcome: {e}"),
            },
            Message::Close(_) => anyhow::bail!("closed during handshake"),
            _ => {}
        }
    }
    ws.get_ref().set_write_timeout(Some(WRITE_TIMEOUT))?;
    Ok(ws)
}

impl DirectLink {
    fn lost(&mut self) {
        self.ws = None;
        self.read_timeout = None;
        self.stats.connected.store(false, Relaxed);
        let _ = self.lost_tx.send(());
    }
}

impl DirectLink {
    fn send_msg(&mut self, msg: &GatewayToServer) -> bool {
        let Some(ws) = self.ws.as_mut() else {
            return false;
        };
        let text = serde_json::to_string(msg).expect("gateway messages serialise");
        match ws.send(Message::Text(text.into())) {
            Ok(()) => true,
            Err(_) => {
                self.lost();
                self.pending.push_back(Ctl::Disconnected);
                false
            }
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
        let deadline = Instant::now() + timeout;
        loop {
            let t = deadline
                .saturating_duration_since(Instant::now())
                .max(Duration::from_micros(1));
            let ws = self.ws.as_mut()?;
            if self.read_timeout != Some(t) {
                if ws.get_ref().set_read_timeout(Some(t)).is_err() {
                    self.lost();
                    return Some(Ctl::Disconnected);
                }
                self.read_timeout = Some(t);
            }
            match ws.read() {
                Ok(Message::Text(t)) => {
                    match parse::<ServerToGateway>(t.as_str(), MAX_TRANSPORT_FRAME) {
                        Ok(ServerToGateway::Cmd(c)) => return Some(Ctl::Cmd(c)),
                        Ok(ServerToGateway::Run(r)) => return Some(Ctl::Run(r)),
                        Ok(ServerToGateway::Error(e)) => {
                            self.stats.server_errors.fetch_add(1, Relaxed);
                            eprintln!("sea-gateway: server error {:?}: {}", e.code, e.message);
                        }
                        Ok(ServerToGateway::Welcome(_)) => {}
                        Err(e) => eprintln!("sea-gateway: bad frame from server: {e}"),
                    }
                }
                Ok(Message::Close(_)) => {
                    self.lost();
                    return Some(Ctl::Disconnected);
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) =>
                {
                    return None;
                }
                Err(_) => {
                    self.lost();
                    return Some(Ctl::Disconnected);
                }
            }
            if Instant::now() >= deadline {
                return None;
            }
        }
    }

    fn stop(&mut self, kind: StopKind) {
        if let Some(mut ws) = self.ws.take() {
            if kind == StopKind::Graceful {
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
