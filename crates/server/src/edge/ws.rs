//! `/ws/ui?rig=ID` at an edge: the rig server's hello ([`crate::ws_ui`]), then a viewer fed from
//! the rig's [`super::mirror::Mirror`] through the rig server's own writer, or (an operator's
//! token) also a client of the rig's server over NATS (`edge/operator.rs`).

use super::Edge;
use crate::clients::{Frame, Kick, Link};
use crate::listen::Ticket;
use crate::ws_gateway::{close_frame, POLICY, TRY_AGAIN};
use crate::ws_ui::{self, error_msg, guess_id, to_text, AbortOnDrop};
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, State};
use axum::response::Response;
use futures_util::stream::{SplitStream, StreamExt};
use sea_protocol::ui::{Role, ServerToUi, UiToServer};
use sea_protocol::{parse, ErrorCode, ProtoError, RateLimiter, MAX_TRANSPORT_FRAME, MAX_UI_FRAME};
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};

/// Upgrade handler.
pub async fn handler(
    ws: WebSocketUpgrade,
    peer: Option<axum::Extension<ConnectInfo<SocketAddr>>>,
    ticket: Option<axum::Extension<Ticket>>,
    uri: axum::http::Uri,
    State(edge): State<Arc<Edge>>,
) -> Response {
    let peer = peer.map(|axum::Extension(ConnectInfo(a))| a.ip());
    let ticket = ticket.map_or_else(Ticket::default, |axum::Extension(t)| t);
    let rig = crate::http::rig_of(&uri);
    ws.max_message_size(MAX_TRANSPORT_FRAME)
        .max_frame_size(MAX_TRANSPORT_FRAME)
        .on_upgrade(move |s| run(s, edge, rig, peer, ticket))
}

/// What the reader loop needs to end a connection: the writer and the way to close it.
pub(super) struct Out {
    /// Direct frames to the browser (replies, the welcome, what the rig's server sends it).
    pub tx: mpsc::Sender<Frame>,
    close: Option<oneshot::Sender<CloseFrame>>,
    writer: AbortOnDrop,
}

impl Out {
    /// Asks the writer to send what is queued, then `f`, and waits for it (bounded).
    pub async fn close(&mut self, f: CloseFrame) {
        let _ = self.close.take().map(|c| c.send(f));
        if !self.writer.0.is_finished() {
            let _ = tokio::time::timeout(Duration::from_millis(500), &mut self.writer.0).await;
        }
    }
}

/// Decrements the edge's count of connections when dropped.
struct Counted(Arc<Edge>);

impl Drop for Counted {
    fn drop(&mut self) {
        self.0.clients.fetch_sub(1, Relaxed);
    }
}

async fn run(
    mut ws: WebSocket,
    edge: Arc<Edge>,
    rig: Option<String>,
    peer: Option<IpAddr>,
    ticket: Ticket,
) {
    let state = edge.state.clone();
    let hello = match ws_ui::hello(&mut ws, &ticket).await {
        None => return,
        Some(Ok(h)) => h,
        Some(Err(e)) => return ws_ui::refuse(ws, &e).await,
    };
    let (role, claims, _user) = match state.authenticate(peer, "ui", hello.token.is_some(), || {
        ws_ui::authorize(&state, &hello)
    }) {
        Ok(r) => r,
        Err(e) => return ws_ui::refuse(ws, &e).await,
    };
    let mirror = match edge.mirrors.resolve(rig.as_deref(), Instant::now()) {
        Ok(m) => m,
        Err(e) => return ws_ui::refuse(ws, &e).await,
    };
    if hello.token.is_some() {
        // Authenticated by a token: never evicted for a newcomer (anonymous viewers may be).
        ticket.trust();
    }
    let id = state.next_client_id();
    edge.clients.fetch_add(1, Relaxed);
    let _counted = Counted(edge.clone());
    let name = ws_ui::member(id, hello.name.as_deref(), (role, claims, _user))
        .who
        .name;
    // Subscribe before the status is taken so that nothing published after it is missed.
    let telemetry_rx = mirror.telemetry.subscribe();
    let events_rx = mirror.events.subscribe();
    let Some(status) = mirror.status() else {
        let e = ProtoError::new(ErrorCode::NotFound, "no status of the rig heard yet");
        return ws_ui::refuse(ws, &e).await;
    };
    let (direct_tx, direct_rx) = mpsc::channel::<Frame>(256);
    let (sink, stream) = ws.split();
    let (close_tx, close_rx) = oneshot::channel();
    let writer = AbortOnDrop(tokio::spawn(ws_ui::writer(
        sink,
        close_rx,
        direct_rx,
        telemetry_rx,
        events_rx,
        state.cfg.viewer_send_timeout,
    )));
    let mut out = Out {
        tx: direct_tx,
        close: Some(close_tx),
        writer,
    };
    let kick = Arc::new(Kick::default());
    match role {
        Role::Viewer => {
            let welcome = ws_ui::welcome(id, Role::Viewer, &name, status);
            let _ = out.tx.try_send(to_text(&welcome));
            let mut reader = Reader::new(stream, &ticket, &kick);
            while let Some(text) = reader.next(&mut out).await {
                let _ = out.tx.try_send(viewer_reply(&text));
            }
        }
        Role::Operator => {
            let link = Link {
                tx: out.tx.clone(),
                kick: kick.clone(),
            };
            edge.links().insert(id, link);
            let _unlink = Unlink(edge.clone(), id);
            let reader = Reader::new(stream, &ticket, &kick);
            let who = super::operator::Operator {
                edge: edge.clone(),
                rig: mirror.id.clone(),
                client: id,
                token: hello.token.clone(),
                name: hello.name.clone(),
            };
            who.run(reader, &mut out).await;
        }
    }
}

/// Removes an operator's [`Link`] from the edge when dropped.
struct Unlink(Arc<Edge>, u64);

impl Drop for Unlink {
    fn drop(&mut self) {
        self.0.links().remove(&self.1);
    }
}

/// The answer to a viewer's frame, as a rig server gives it: a ping is acknowledged, a frame
/// that does not parse is an error with its id, anything else (a second hello too) needs an
/// operator.
pub fn viewer_reply(text: &str) -> Frame {
    match parse::<UiToServer>(text, MAX_UI_FRAME) {
        Err(e) => error_msg(&e, guess_id(text)),
        Ok(UiToServer::Ping { id, .. }) => to_text(&ServerToUi::Ack {
            id,
            cmd: "ping".into(),
            message: String::new(),
        }),
        Ok(cmd) => error_msg(
            &ProtoError::new(ErrorCode::Forbidden, "viewers cannot send control commands"),
            cmd.id(),
        ),
    }
}

/// The browser's frames after its hello, rate-limited as a rig server limits them; ends (with
/// the close frame sent) on a close, a kick, an eviction, an error or the writer's end.
pub(super) struct Reader<'a> {
    stream: SplitStream<WebSocket>,
    ticket: &'a Ticket,
    kick: &'a Kick,
    rate: RateLimiter,
}

impl<'a> Reader<'a> {
    fn new(stream: SplitStream<WebSocket>, ticket: &'a Ticket, kick: &'a Kick) -> Self {
        Self {
            stream,
            ticket,
            kick,
            rate: RateLimiter::ui(Instant::now()),
        }
    }

    /// The next text frame the browser sent that its rate allows (`None`: the connection ends;
    /// whatever close frame it needs was sent).
    pub async fn next(&mut self, out: &mut Out) -> Option<String> {
        loop {
            if out.writer.0.is_finished() {
                return None;
            }
            let msg = tokio::select! {
                _ = &mut out.writer.0 => return None,
                why = self.kick.kicked() => {
                    out.close(close_frame(POLICY, &why)).await;
                    return None;
                }
                _ = self.ticket.evicted() => {
                    let f = close_frame(TRY_AGAIN, "evicted: the server is at its connection limit");
                    out.close(f).await;
                    return None;
                }
                m = self.stream.next() => m,
            };
            let text = match msg {
                Some(Ok(Message::Text(t))) => t,
                Some(Ok(Message::Binary(_))) => {
                    let e = ProtoError::new(
                        ErrorCode::Malformed,
                        "binary frames are not used in protocol 1",
                    );
                    let _ = out.tx.try_send(error_msg(&e, None));
                    continue;
                }
                Some(Err(e)) => {
                    if let Some(f) = crate::ws_gateway::too_big(&e) {
                        out.close(f).await;
                    }
                    return None;
                }
                Some(Ok(Message::Close(_))) | None => return None,
                Some(Ok(_)) => continue,
            };
            if !self.rate.allow(Instant::now()) {
                if self.rate.refused() > 100 {
                    out.close(close_frame(POLICY, "more than 50 messages/s, 100 refused"))
                        .await;
                    return None;
                }
                let e = ProtoError::new(ErrorCode::RateLimited, "more than 50 messages/s");
                let _ = out.tx.try_send(error_msg(&e, guess_id(text.as_str())));
                continue;
            }
            return Some(text.as_str().to_string());
        }
    }

    /// As [`Reader::next`], or `Err` with what `tick` gave if it resolves first.
    pub async fn next_or<F: std::future::Future>(
        &mut self,
        out: &mut Out,
        tick: F,
    ) -> Result<Option<String>, F::Output> {
        tokio::select! {
            t = self.next(out) => Ok(t),
            x = tick => Err(x),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_viewer_is_answered_as_a_rig_server_answers_it() {
        let r = |t: &str| super::viewer_reply(t).as_str().to_string();
        assert!(r(r#"{"type":"ping","id":4}"#).contains(r#""type":"ack""#));
        let arm = r(r#"{"type":"arm","id":5}"#);
        assert!(
            arm.contains("forbidden") && arm.contains(r#""id":5"#),
            "{arm}"
        );
        assert!(r(r#"{"type":"nope","id":6}"#).contains(r#""id":6"#));
        assert!(r(r#"{"type":"hello","protocol":1}"#).contains("forbidden"));
    }
}
