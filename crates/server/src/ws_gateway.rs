//! `/ws/gateway`: the loop. One task per connection reads a measurement, steps the controller
//! under its rig's lock, and writes the command back at once; everything else happens elsewhere.
//! The hello's `rig.name` picks the rig in the pool ([`crate::pool::Pool::for_gateway`]): its
//! own token if it has one ([`crate::Config::rig_tokens`]), else the pool's gateway token.

use crate::config::token_eq;
use crate::drive::GatewayIdentity;
use crate::listen::Ticket;
use crate::pool::RigSlot;
use crate::state::AppState;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::ConnectInfo;
use axum::extract::State;
use axum::response::Response;
use sea_protocol::gateway::{GatewayToServer, ServerToGateway, Welcome};
use sea_protocol::{
    parse, ErrorCode, ErrorMsg, ProtoError, RateLimiter, MAX_GATEWAY_FRAME, MAX_TRANSPORT_FRAME,
    PROTOCOL_VERSION,
};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

/// Upgrade handler.
pub async fn handler(
    ws: WebSocketUpgrade,
    peer: Option<axum::Extension<ConnectInfo<SocketAddr>>>,
    ticket: Option<axum::Extension<Ticket>>,
    State(state): State<Arc<AppState>>,
) -> Response {
    let peer = peer.map(|axum::Extension(ConnectInfo(a))| a);
    let ticket = ticket.map_or_else(Ticket::default, |axum::Extension(t)| t);
    ws.max_message_size(MAX_TRANSPORT_FRAME)
        .max_frame_size(MAX_TRANSPORT_FRAME)
        .on_upgrade(move |s| run(s, state, peer, ticket))
}

async fn send(ws: &mut WebSocket, msg: &ServerToGateway) -> bool {
    match serde_json::to_string(msg) {
        Ok(t) => ws.send(Message::Text(t.into())).await.is_ok(),
        Err(_) => false,
    }
}

/// Sends the error `e`, then a close frame with `code` and the error as its reason.
async fn refuse(ws: &mut WebSocket, e: &ProtoError, code: u16) {
    let t = std::time::Duration::from_secs(2);
    let _ = tokio::time::timeout(t, send(ws, &error(e, None))).await;
    let f = close_frame(code, &format!("{:?}: {}", e.code, e.message));
    let _ = tokio::time::timeout(t, ws.send(Message::Close(Some(f)))).await;
}

fn error(e: &ProtoError, seq: Option<u64>) -> ServerToGateway {
    ServerToGateway::Error(ErrorMsg::from_error(e, None, seq))
}

async fn run(mut ws: WebSocket, state: Arc<AppState>, peer: Option<SocketAddr>, ticket: Ticket) {
    // Until it has authenticated, the socket may be evicted for a newcomer (crate::listen).
    let first = tokio::select! {
        r = tokio::time::timeout(state.cfg.gateway_hello_timeout, ws.recv()) => r,
        _ = ticket.evicted() => return,
    };
    let hello = match first {
        Ok(Some(Ok(Message::Text(t)))) => parse::<GatewayToServer>(t.as_str(), MAX_GATEWAY_FRAME),
        Ok(Some(Ok(_))) => Err(ProtoError::new(
            ErrorCode::HelloRequired,
            "first frame must be a text hello",
        )),
        _ => return,
    };
    let hello = match hello {
        Ok(GatewayToServer::Hello(h)) => h,
        Ok(_) => {
            let e = ProtoError::new(ErrorCode::HelloRequired, "first message must be hello");
            return refuse(&mut ws, &e, POLICY).await;
        }
        Err(e) => return refuse(&mut ws, &e, POLICY).await,
    };
    let rig_id = hello.rig.name.clone();
    let want = state.cfg.gateway_token_for(&rig_id);
    let identity = GatewayIdentity {
        peer: peer.map(|p| p.to_string()),
        authenticated: want.is_some(),
    };
    let presented = hello.token.is_some();
    let authed = state.authenticate(peer.map(|p| p.ip()), "gateway", presented, || match want {
        Some(want) if !hello.token.as_deref().is_some_and(|t| token_eq(t, want)) => Err(
            ProtoError::new(ErrorCode::Unauthorized, "wrong or missing gateway token"),
        ),
        _ => Ok(()),
    });
    if let Err(e) = authed {
        return refuse(&mut ws, &e, close_code_for(&e)).await;
    }
    ticket.trust();
    let slot = match state.pool.for_gateway(&hello.rig).await {
        Ok(s) => s,
        Err(e) => return refuse(&mut ws, &e, close_code_for(&e)).await,
    };
    let session = match slot.with_rig(|c| c.gateway_connect(&hello, identity, Instant::now())) {
        Ok(s) => s,
        Err(e) => return refuse(&mut ws, &e, TRY_AGAIN).await,
    };
    // Whatever ends this task (close, error, even a panic), the session ends with it.
    let guard = OnDrop(Some(|| slot.with_rig(|c| c.gateway_lost(&session))));
    let (s, info) = (slot.clone(), hello.rig.clone());
    let _ = tokio::task::spawn_blocking(move || s.set_identity(&info)).await;
    let welcome = ServerToGateway::Welcome(Welcome {
        protocol: PROTOCOL_VERSION,
        session: session.clone(),
        server: format!("sea-server {}", env!("CARGO_PKG_VERSION")),
    });
    if send(&mut ws, &welcome).await {
        serve_loop(&mut ws, &slot, state.cfg.gateway_silence).await;
    }
    drop(guard);
}

async fn serve_loop(ws: &mut WebSocket, state: &RigSlot, silence: std::time::Duration) {
    let mut rate = RateLimiter::gateway(Instant::now());
    let mut blackbox = crate::blackbox::Assembler::default();
    loop {
        // A gateway that holds the slot without measuring is dropped (a rogue, or a stuck one).
        let msg = match tokio::time::timeout(silence, ws.recv()).await {
            Ok(Some(m)) => m,
            Ok(None) => return,
            Err(_) => {
                let e = ProtoError::new(
                    ErrorCode::Busy,
                    format!("no measurement for {} ms: dropped", silence.as_millis()),
                );
                return refuse(ws, &e, TRY_AGAIN).await;
            }
        };
        let text = match msg {
            Ok(Message::Text(t)) => t,
            Ok(Message::Binary(_)) => {
                state.with_rig(|c| c.meas_rejected());
                let e = ProtoError::new(
                    ErrorCode::Malformed,
                    "binary frames are not used in protocol 1",
                );
                if !send(ws, &error(&e, None)).await {
                    return;
                }
                continue;
            }
            Err(e) => {
                if let Some(f) = too_big(&e) {
                    let _ = ws.send(Message::Close(Some(f))).await;
                }
                return;
            }
            Ok(Message::Close(_)) => return,
            Ok(_) => continue,
        };
        let now = Instant::now();
        if !rate.allow(now) {
            state.with_rig(|c| c.meas_rejected());
            if rate.refused() > 10_000 {
                let e = ProtoError::new(ErrorCode::RateLimited, "10000 measurements refused");
                return refuse(ws, &e, POLICY).await;
            }
            let e = ProtoError::new(ErrorCode::RateLimited, "more than 4000 measurements/s");
            if !send(ws, &error(&e, None)).await {
                return;
            }
            continue;
        }
        let reply = match parse::<GatewayToServer>(text.as_str(), MAX_GATEWAY_FRAME) {
            Ok(GatewayToServer::Meas(m)) => state
                .with_rig(|c| c.on_meas(&m, now))
                .map_err(|e| (e, Some(m.seq))),
            Ok(GatewayToServer::Fault(f)) => {
                state.with_rig(|c| c.rig_fault(&f));
                continue;
            }
            Ok(GatewayToServer::BlackBox(b)) => {
                if let Some(whole) = blackbox.add(b) {
                    crate::blackbox::spawn_attach(state, whole);
                }
                continue;
            }
            Ok(GatewayToServer::Hello(_)) => Err((
                ProtoError::new(ErrorCode::HelloRequired, "hello only once"),
                None,
            )),
            Err(e) => {
                state.with_rig(|c| c.meas_rejected());
                Err((e, None))
            }
        };
        let ok = match reply {
            Ok(r) => {
                if let Some(run) = r.run {
                    if !send(ws, &ServerToGateway::Run(run)).await {
                        return;
                    }
                }
                send(ws, &ServerToGateway::Cmd(r.cmd)).await
            }
            Err((e, seq)) => send(ws, &error(&e, seq)).await,
        };
        if !ok {
            return;
        }
    }
}

/// Close code: policy violation (refused hello, token expired or revoked, rate limit).
pub const POLICY: u16 = 1008;
/// Close code: message too big.
pub const TOO_BIG: u16 = 1009;
/// Close code: try again later (lagged behind, evicted, dropped for silence).
pub const TRY_AGAIN: u16 = 1013;

/// The close code after refusing with `e`: [`TRY_AGAIN`] for `busy` and `rate_limited` (the
/// same request may succeed later), [`POLICY`] for the rest.
pub fn close_code_for(e: &ProtoError) -> u16 {
    match e.code {
        ErrorCode::Busy | ErrorCode::RateLimited => TRY_AGAIN,
        _ => POLICY,
    }
}

/// A close frame with `code` and `reason` (cut to the 123 bytes a close frame may carry).
pub fn close_frame(code: u16, reason: &str) -> axum::extract::ws::CloseFrame {
    let mut end = reason.len().min(123);
    while !reason.is_char_boundary(end) {
        end -= 1;
    }
    axum::extract::ws::CloseFrame {
        code,
        reason: reason[..end].to_string().into(),
    }
}

/// The close frame for a read error that was a frame over the transport limit (1009, "message
/// too big"), so the peer learns why it was cut; `None` for other errors.
pub(crate) fn too_big(e: &axum::Error) -> Option<axum::extract::ws::CloseFrame> {
    too_big_for(e, MAX_TRANSPORT_FRAME)
}

/// [`too_big`] for a socket whose frames are limited to `limit` bytes.
pub(crate) fn too_big_for(e: &axum::Error, limit: usize) -> Option<axum::extract::ws::CloseFrame> {
    use tungstenite::error::{CapacityError, Error};
    let inner = std::error::Error::source(e)?.downcast_ref::<Error>()?;
    matches!(inner, Error::Capacity(CapacityError::MessageTooLong { .. }))
        .then(|| close_frame(TOO_BIG, &format!("frames are limited to {limit} bytes")))
}

/// Runs its closure when dropped (also while unwinding).
pub(crate) struct OnDrop<F: FnOnce()>(pub(crate) Option<F>);

impl<F: FnOnce()> Drop for OnDrop<F> {
    fn drop(&mut self) {
        if let Some(f) = self.0.take() {
            f();
        }
    }
}
