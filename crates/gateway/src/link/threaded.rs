//! Threaded transport: a tokio-tungstenite IO thread owns the socket; the pacing thread talks
//! to it through channels ([`crate::Transport::Threaded`]).

use super::session::{authority, closed, hello, welcomed, ws_config, Ctl, Link, StopKind};
use crate::config::GatewayConfig;
use crate::error::LinkError;
use crate::stats::Stats;
use futures_util::{SinkExt, StreamExt};
use sea_protocol::gateway::{GatewayToServer, Meas, RigFault, RigInfo, ServerToGateway};
use sea_protocol::{parse, MAX_TRANSPORT_FRAME};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use tokio::sync::{mpsc as tmpsc, watch};
use tokio_tungstenite::tungstenite::Message;

type Ws = tokio_tungstenite::WebSocketStream<tokio::net::TcpStream>;

/// The pacing thread's end: channels to and from the IO thread.
pub(super) struct ThreadedLink {
    meas_tx: tmpsc::UnboundedSender<GatewayToServer>,
    ctl_rx: mpsc::Receiver<Ctl>,
}

impl Link for ThreadedLink {
    fn send(&mut self, m: &Meas) -> bool {
        self.meas_tx.send(GatewayToServer::Meas(*m)).is_ok()
    }
    fn send_fault(&mut self, f: &RigFault) -> bool {
        self.meas_tx.send(GatewayToServer::Fault(f.clone())).is_ok()
    }
    fn send_blackbox(&mut self, b: sea_protocol::gateway::BlackBox) -> bool {
        self.meas_tx.send(GatewayToServer::BlackBox(b)).is_ok()
    }
    fn recv(&mut self, timeout: Duration) -> Option<Ctl> {
        match self.ctl_rx.recv_timeout(timeout) {
            Ok(c) => Some(c),
            Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => None,
        }
    }
    fn stop(&mut self, _kind: StopKind) {}
}

/// Starts the IO thread (its own current-thread tokio runtime).
pub(super) fn start(
    cfg: GatewayConfig,
    info: RigInfo,
    stats: Arc<Stats>,
    stop_rx: watch::Receiver<StopKind>,
) -> std::io::Result<(ThreadedLink, JoinHandle<()>)> {
    let (ctl_tx, ctl_rx) = mpsc::channel();
    let (meas_tx, meas_rx) = tmpsc::unbounded_channel();
    let io = std::thread::Builder::new()
        .name("sea-gw-io".into())
        .spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("tokio runtime");
            rt.block_on(io_loop(cfg, info, meas_rx, ctl_tx, stats, stop_rx));
        })?;
    Ok((ThreadedLink { meas_tx, ctl_rx }, io))
}

async fn connect(cfg: &GatewayConfig, info: &RigInfo) -> Result<Ws, LinkError> {
    let addr = authority(&cfg.url).map_err(|e| LinkError::Url(e.to_string()))?;
    let stream = tokio::net::TcpStream::connect(addr).await?;
    stream.set_nodelay(true)?;
    let (mut ws, _) =
        tokio_tungstenite::client_async_with_config(cfg.url.as_str(), stream, Some(ws_config()))
            .await?;
    ws.send(hello(cfg, info)?).await?;
    loop {
        match ws.next().await {
            Some(Ok(m)) => {
                if welcomed(&m)? {
                    return Ok(ws);
                }
            }
            None => return Err(closed()),
            Some(Err(e)) => return Err(e.into()),
        }
    }
}

async fn io_loop(
    cfg: GatewayConfig,
    info: RigInfo,
    mut meas_rx: tmpsc::UnboundedReceiver<GatewayToServer>,
    ctl_tx: mpsc::Sender<Ctl>,
    stats: Arc<Stats>,
    mut stop: watch::Receiver<StopKind>,
) {
    let mut backoff = Duration::from_millis(100);
    loop {
        if *stop.borrow() != StopKind::Running {
            return;
        }
        let attempt = tokio::select! {
            r = tokio::time::timeout(Duration::from_secs(3), connect(&cfg, &info)) => r.map_err(|_| LinkError::Timeout).and_then(|r| r),
            _ = stop.changed() => return,
        };
        match attempt {
            Ok(mut ws) => {
                backoff = Duration::from_millis(100);
                while meas_rx.try_recv().is_ok() {}
                stats.connected.store(true, Relaxed);
                stats.connections.fetch_add(1, Relaxed);
                let _ = ctl_tx.send(Ctl::Connected);
                let ended = session(&mut ws, &mut meas_rx, &ctl_tx, &stats, &mut stop).await;
                stats.connected.store(false, Relaxed);
                let _ = ctl_tx.send(Ctl::Disconnected);
                match ended {
                    Some(StopKind::Kill) => return, // dropping `ws` closes the socket without a close frame
                    Some(_) => {
                        let _ =
                            tokio::time::timeout(Duration::from_millis(500), ws.close(None)).await;
                        return;
                    }
                    None => eprintln!("sea-gateway: connection to {} lost", cfg.url),
                }
            }
            Err(e) => eprintln!("sea-gateway: connect to {} failed: {e:#}", cfg.url),
        }
        if !cfg.reconnect {
            // Stay alive (pacing with zero torque) until told to stop.
            let _ = stop.changed().await;
            return;
        }
        tokio::select! {
            _ = tokio::time::sleep(backoff) => {}
            _ = stop.changed() => return,
        }
        backoff = (backoff * 2).min(cfg.max_backoff);
    }
}

/// One connected session; returns `Some(kind)` if told to stop, `None` if the connection ended.
async fn session(
    ws: &mut Ws,
    meas_rx: &mut tmpsc::UnboundedReceiver<GatewayToServer>,
    ctl_tx: &mpsc::Sender<Ctl>,
    stats: &Stats,
    stop: &mut watch::Receiver<StopKind>,
) -> Option<StopKind> {
    loop {
        tokio::select! {
            m = meas_rx.recv() => {
                let m = m?;
                let text = serde_json::to_string(&m).expect("gateway messages serialise");
                if ws.send(Message::Text(text.into())).await.is_err() {
                    return None;
                }
            }
            msg = ws.next() => match msg {
                Some(Ok(Message::Text(t))) => match parse::<ServerToGateway>(t.as_str(), MAX_TRANSPORT_FRAME) {
                    Ok(ServerToGateway::Cmd(c)) => { let _ = ctl_tx.send(Ctl::Cmd(c)); }
                    Ok(ServerToGateway::Run(r)) => { let _ = ctl_tx.send(Ctl::Run(r)); }
                    Ok(ServerToGateway::Error(e)) => {
                        stats.server_errors.fetch_add(1, Relaxed);
                        eprintln!("sea-gateway: server error {:?}: {}", e.code, e.message);
                    }
                    Ok(ServerToGateway::Welcome(_)) => {}
                    Err(e) => eprintln!("sea-gateway: bad frame from server: {e}"),
                },
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                Some(Ok(_)) => {}
            },
            _ = stop.changed() => return Some(*stop.borrow()),
        }
    }
}
