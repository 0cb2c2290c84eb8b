//! Threaded transport: a tokio-tungstenite IO thread owns the socket; the pacing thread talks
//! to it through channels ([`crate::pacing_loop::Transport::Threaded`]).

use crate::pacing_loop::{authority, Ctl, GatewayConfig, Stats, StopKind};
use futures_util::{SinkExt, StreamExt};
use sea_protocol::gateway::{GatewayHello, GatewayToServer, RigInfo, ServerToGateway};
use sea_protocol::{parse, MAX_TRANSPORT_FRAME, PROTOCOL_VERSION};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc as tmpsc, watch};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::Message;

type Ws = tokio_tungstenite::WebSocketStream<tokio::net::TcpStream>;

async fn connect(cfg: &GatewayConfig, info: &RigInfo) -> anyhow::Result<Ws> {
    let stream = tokio::net::TcpStream::connect(authority(&cfg.url)?).await?;
    stream.set_nodelay(true)?;
    let wcfg = WebSocketConfig::default()
        .max_message_size(Some(MAX_TRANSPORT_FRAME))
        .max_frame_size(Some(MAX_TRANSPORT_FRAME));
    let (mut ws, _) =
        tokio_tungstenite::client_async_with_config(cfg.url.as_str(), stream, Some(wcfg)).await?;
    let hello = GatewayToServer::Hello(GatewayHello {
        protocol: PROTOCOL_VERSION,
        token: cfg.token.clone(),
        rig: info.clone(),
        controller_on_device: cfg.controller_on_device,
        default_mode: cfg.default_mode,
    });
    ws.send(Message::Text(serde_json::to_string(&hello)?.into()))
        .await?;
    loop {
        match ws.next().await {
            Some(Ok(Message::Text(t))) => {
                match parse::<ServerToGateway>(t.as_str(), MAX_TRANSPORT_FRAME) {
                    Ok(ServerToGateway::Welcome(_)) => return Ok(ws),
                    Ok(ServerToGateway::Error(e)) => {
                        anyhow::bail!("server refused: {:?}: {}", e.code, e.message)
                    }
                    Ok(other) => anyhow::bail!("expected welcome, got {other:?}"),
                    Err(e) => anyhow::bail!("bad welcome: {e}"),
                }
            }
            Some(Ok(Message::Close(_))) | None => anyhow::bail!("closed during handshake"),
            Some(Ok(_)) => {}
            Some(Err(e)) => return Err(e.into()),
        }
    }
}

pub(crate) async fn io_loop(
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
            r = tokio::time::timeout(Duration::from_secs(3), connect(&cfg, &info)) => r.map_err(anyhow::Error::from).and_then(|r| r),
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
