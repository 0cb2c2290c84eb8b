//! `/ws/ui?rig=ID`: browsers, each watching (or operating) one rig of the pool
//! ([`crate::pool::Pool::resolve`]: without `rig=` the only rig, else the first connected). A
//! reader loop (hello, roles, commands) and a writer task (direct replies,
//! events, telemetry) per connection. A viewer that cannot keep up is told it lagged and dropped;
//! it never slows the loop, which only ever touches the broadcast channel.

use crate::clients::{Frame, Link};
use crate::config::token_eq;
use crate::drive::Member;
use crate::listen::Ticket;
use crate::pool::RigSlot;
use crate::state::AppState;
use crate::tokens::Claims;
use crate::ws_gateway::{close_frame, POLICY, TRY_AGAIN};
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::ConnectInfo;
use axum::extract::State;
use axum::response::Response;
use futures_util::stream::StreamExt;
use futures_util::SinkExt;
use sea_protocol::ui::{ClientRef, Role, ServerToUi, UiHello, UiToServer, UiWelcome, COLUMNS};
use sea_protocol::{
    parse, ErrorCode, ErrorMsg, ProtoError, RateLimiter, BATCH_LEN, MAX_TRANSPORT_FRAME,
    MAX_UI_FRAME, PROTOCOL_VERSION,
};
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc};

/// Upgrade handler.
pub async fn handler(
    ws: WebSocketUpgrade,
    peer: Option<axum::Extension<ConnectInfo<SocketAddr>>>,
    ticket: Option<axum::Extension<Ticket>>,
    uri: axum::http::Uri,
    State(state): State<Arc<AppState>>,
) -> Response {
    let peer = peer.map(|axum::Extension(ConnectInfo(a))| a.ip());
    let ticket = ticket.map_or_else(Ticket::default, |axum::Extension(t)| t);
    let slot = state.pool.resolve(crate::http::rig_of(&uri).as_deref());
    ws.max_message_size(MAX_TRANSPORT_FRAME)
        .max_frame_size(MAX_TRANSPORT_FRAME)
        .on_upgrade(move |s| async move {
            match slot {
                Ok(slot) => run(s, state, slot, peer, ticket).await,
                Err(e) => refuse(s, &e).await,
            }
        })
}

/// `msg` as the text frame the browser gets.
pub fn to_text(msg: &ServerToUi) -> Frame {
    Frame::from(serde_json::to_string(msg).unwrap_or_else(|_| {
        r#"{"type":"error","code":"internal","message":"serialisation"}"#.into()
    }))
}

/// The `error` frame of `e`, answering the frame with `id`.
pub fn error_msg(e: &ProtoError, id: Option<u64>) -> Frame {
    to_text(&ServerToUi::Error(ErrorMsg::from_error(e, id, None)))
}

/// Best-effort `id` of a frame that failed to parse, for the error reply: read without
/// evaluating the other fields, so a frame whose other numbers overflow (`1e999`) or whose
/// fields are unknown still gets its `id` back.
pub fn guess_id(text: &str) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct IdOnly {
        id: Option<u64>,
    }
    serde_json::from_str::<IdOnly>(text).ok()?.id
}

/// True if `token` may see lab data (REST): anyone when no viewer token is configured, else the
/// viewer or the operator token.
pub fn may_watch(state: &AppState, token: Option<&str>) -> bool {
    let cfg = &state.cfg;
    if let Some(r) = token.and_then(|t| state.signed(t)) {
        return r.is_ok();
    }
    match token {
        None => cfg.viewer_token.is_none(),
        Some(t) => {
            token_eq(t, &cfg.operator_token)
                || cfg.admin_token.as_deref().is_some_and(|a| token_eq(t, a))
                || cfg.viewer_token.as_deref().is_none_or(|v| token_eq(t, v))
        }
    }
}

/// True if `token` is a credential the server issued (the operator or viewer token, a valid
/// signed token), not merely one an open lab lets through: such a connection is trusted by the
/// accept loop ([`crate::listen::Ticket`]).
pub fn is_credential(state: &AppState, token: Option<&str>) -> bool {
    let Some(t) = token else { return false };
    if let Some(r) = state.signed(t) {
        return r.is_ok();
    }
    token_eq(t, &state.cfg.operator_token)
        || state
            .cfg
            .admin_token
            .as_deref()
            .is_some_and(|a| token_eq(t, a))
        || state
            .cfg
            .viewer_token
            .as_deref()
            .is_some_and(|v| token_eq(t, v))
}

/// What a hello's token grants: the role, the signed token's claims if it is one, and the user
/// it names (the class service's caller: [`crate::class::caller_of`]).
pub type Granted = (Role, Option<Claims>, Option<String>);

/// The member of a rig that client `id` with the hello's `declared` name and `granted` becomes:
/// a signed token names its holder; the name a client declares is only for static tokens
/// (`client-<id>` without one). For this server's browsers and, through `crate::remote`, an
/// edge's operators.
pub fn member(id: u64, declared: Option<&str>, (role, claims, user): Granted) -> Member {
    let declared = declared.map_or_else(|| format!("client-{id}"), str::to_string);
    Member {
        who: ClientRef {
            id,
            name: claims.as_ref().map_or(declared, |c| c.name.clone()),
        },
        role,
        token: claims.as_ref().map(|c| (c.jti.clone(), c.exp)),
        user,
    }
}

/// The role of a hello's token, the signed token's claims if it is one, and its user.
pub fn authorize(state: &AppState, h: &UiHello) -> Result<Granted, ProtoError> {
    if let Some(r) = h.token.as_deref().and_then(|t| state.signed(t)) {
        return r
            .map(|c| (c.role, Some(c.clone()), Some(c.name)))
            .map_err(|e| ProtoError::new(ErrorCode::Unauthorized, e.to_string()));
    }
    let cfg = &state.cfg;
    let user = h
        .token
        .as_deref()
        .and_then(|t| crate::class::caller_of(state, t))
        .map(|c| c.name);
    let role = match h.token.as_deref() {
        Some(t) if token_eq(t, &cfg.operator_token) => Ok(Role::Operator),
        Some(t) if cfg.admin_token.as_deref().is_some_and(|a| token_eq(t, a)) => Ok(Role::Operator),
        Some(t) if cfg.viewer_token.as_deref().is_some_and(|v| token_eq(t, v)) => Ok(Role::Viewer),
        None if cfg.viewer_token.is_none() => Ok(Role::Viewer),
        _ => Err(ProtoError::new(
            ErrorCode::Unauthorized,
            "wrong or missing token",
        )),
    }?;
    Ok((role, None, user))
}

/// The connection's first frame as a hello (within 5 s): `None` if the browser went, said
/// nothing or was evicted meanwhile; `Some(Err)` is the refusal to send. For this server's
/// browsers and an edge's.
pub async fn hello(ws: &mut WebSocket, ticket: &Ticket) -> Option<Result<UiHello, ProtoError>> {
    let first = tokio::select! {
        r = tokio::time::timeout(Duration::from_secs(5), ws.recv()) => r,
        _ = ticket.evicted() => return None,
    };
    let first = match first {
        Ok(Some(Ok(Message::Text(t)))) => parse::<UiToServer>(t.as_str(), MAX_UI_FRAME),
        Ok(Some(Ok(_))) => Err(ProtoError::new(
            ErrorCode::HelloRequired,
            "first frame must be a text hello",
        )),
        _ => return None,
    };
    Some(match first {
        Ok(UiToServer::Hello(h)) => Ok(h),
        Ok(_) => Err(ProtoError::new(
            ErrorCode::HelloRequired,
            "first message must be hello",
        )),
        Err(e) => Err(e),
    })
}

async fn run(
    mut ws: WebSocket,
    state: Arc<AppState>,
    slot: Arc<RigSlot>,
    peer: Option<IpAddr>,
    ticket: Ticket,
) {
    let hello = match hello(&mut ws, &ticket).await {
        None => return,
        Some(Ok(h)) => h,
        Some(Err(e)) => return refuse(ws, &e).await,
    };
    let (role, claims, user) = match state.authenticate(peer, "ui", hello.token.is_some(), || {
        authorize(&state, &hello)
    }) {
        Ok(r) => r,
        Err(e) => return refuse(ws, &e).await,
    };
    let id = state.next_client_id();
    let member = member(id, hello.name.as_deref(), (role, claims, user));
    let mut who = member.who.clone();
    let kick = Arc::new(crate::clients::Kick::default());
    let (direct_tx, direct_rx) = mpsc::channel::<Frame>(256);
    // Subscribe before the welcome so that nothing published after its status is missed.
    let telemetry_rx = slot.telemetry.subscribe();
    let events_rx = slot.events.subscribe();
    let link = Link {
        tx: direct_tx.clone(),
        kick: kick.clone(),
    };
    let added = slot.add_client(member, link, |c| c.status());
    let status = match added {
        Ok((name, s)) => {
            who.name = name;
            s
        }
        Err(e) => return refuse(ws, &e).await,
    };
    if hello.token.is_some() {
        // Authenticated by a token: never evicted for a newcomer (anonymous viewers may be).
        ticket.trust();
    }
    let welcome = welcome(id, role, &who.name, status);
    let _ = direct_tx.try_send(to_text(&welcome));
    let st = slot.clone();
    let guard = crate::ws_gateway::OnDrop(Some(move || st.remove_client(id)));
    let (sink, mut stream) = ws.split();
    let (close_tx, close_rx) = tokio::sync::oneshot::channel();
    let mut close_tx = Some(close_tx);
    let mut writer = AbortOnDrop(tokio::spawn(writer(
        sink,
        close_rx,
        direct_rx,
        telemetry_rx,
        events_rx,
        state.cfg.viewer_send_timeout,
    )));
    let mut rate = RateLimiter::ui(Instant::now());
    loop {
        tokio::select! {
            _ = &mut writer.0 => break,
            why = kick.kicked() => {
                // The writer sends the error queued before, then the close frame (bounded).
                let _ = close_tx.take().map(|c| c.send(close_frame(POLICY, &why)));
                let _ = tokio::time::timeout(Duration::from_millis(200), &mut writer.0).await;
                break;
            }
            _ = ticket.evicted() => {
                let f = close_frame(TRY_AGAIN, "evicted: the server is at its connection limit");
                let _ = close_tx.take().map(|c| c.send(f));
                let _ = tokio::time::timeout(Duration::from_millis(200), &mut writer.0).await;
                break;
            }
            msg = stream.next() => {
                let text = match msg {
                    Some(Ok(Message::Text(t))) => t,
                    Some(Ok(Message::Binary(_))) => {
                        let e = ProtoError::new(ErrorCode::Malformed, "binary frames are not used in protocol 1");
                        let _ = direct_tx.try_send(error_msg(&e, None));
                        continue;
                    }
                    Some(Err(e)) => {
                        if let Some(f) = crate::ws_gateway::too_big(&e) {
                            let _ = close_tx.take().map(|c| c.send(f));
                            let _ = tokio::time::timeout(state.cfg.viewer_send_timeout, &mut writer.0).await;
                        }
                        break;
                    }
                    Some(Ok(Message::Close(_))) | None => break,
                    Some(Ok(_)) => continue,
                };
                let now = Instant::now();
                if !rate.allow(now) {
                    if rate.refused() > 100 {
                        let f = close_frame(POLICY, "more than 50 messages/s, 100 refused");
                        let _ = close_tx.take().map(|c| c.send(f));
                        let _ = tokio::time::timeout(Duration::from_millis(200), &mut writer.0).await;
                        break;
                    }
                    let e = ProtoError::new(ErrorCode::RateLimited, "more than 50 messages/s");
                    let _ = direct_tx.try_send(error_msg(&e, guess_id(text.as_str())));
                    continue;
                }
                handle(&slot, &who, role, text.as_str(), now, &direct_tx).await;
            }
        }
    }
    drop(guard);
}

/// The `welcome` of client `id` with `role` and `name`, given the rig's `status` (for this
/// server's browsers and, through `crate::remote`, an edge's operators).
pub fn welcome(id: u64, role: Role, name: &str, status: sea_protocol::ui::Status) -> ServerToUi {
    ServerToUi::Welcome(UiWelcome {
        protocol: PROTOCOL_VERSION,
        client_id: id,
        role,
        name: name.to_string(),
        // Only what the rig can run: it has encoders only, so no `measured` velocities.
        experiments: sea_experiment::builtin_names()
            .iter()
            .filter(|n| {
                sea_experiment::builtin(n).is_some_and(|e| {
                    e.controller.velocity != sea_core::velocity::VelocitySource::Measured
                })
            })
            .map(|s| s.to_string())
            .collect(),
        batch_len: BATCH_LEN,
        columns: COLUMNS.iter().map(|s| s.to_string()).collect(),
        status,
    })
}

/// Sends the error `e` and closes with it as the reason (1008, policy violation; 1013 for `busy`
/// and `rate_limited`).
pub async fn refuse(mut ws: WebSocket, e: &ProtoError) {
    let t = Duration::from_secs(2);
    let _ = tokio::time::timeout(t, ws.send(Message::Text(error_msg(e, None)))).await;
    let code = crate::ws_gateway::close_code_for(e);
    let f = close_frame(code, &format!("{:?}: {}", e.code, e.message));
    let _ = tokio::time::timeout(t, ws.send(Message::Close(Some(f)))).await;
}

fn reply(id: Option<u64>, cmd: &str, r: &Result<String, ProtoError>) -> Frame {
    match r {
        Ok(message) => to_text(&ServerToUi::Ack {
            id,
            cmd: cmd.to_string(),
            message: message.clone(),
        }),
        Err(e) => error_msg(e, id),
    }
}

/// Handles one frame and queues its reply. A reply to an accepted command is queued while the
/// rig is still locked, so it reaches the client before anything the command causes (its log
/// entry, the status, a run's `run_started`): the writer prefers direct replies.
pub async fn handle(
    state: &Arc<RigSlot>,
    who: &ClientRef,
    role: Role,
    text: &str,
    now: Instant,
    tx: &mpsc::Sender<Frame>,
) {
    let cmd = match parse::<UiToServer>(text, MAX_UI_FRAME) {
        Ok(c) => c,
        Err(e) => {
            let _ = tx.try_send(error_msg(&e, guess_id(text)));
            return;
        }
    };
    let id = cmd.id();
    match &cmd {
        UiToServer::StartRun {
            experiment,
            overrides,
            unattended,
            run_mode,
            ..
        } => {
            if let Err(e) = start_run(
                state,
                who,
                role,
                experiment,
                (overrides.as_ref(), *unattended, *run_mode),
                now,
                id,
                tx,
            )
            .await
            {
                let _ = tx.try_send(error_msg(&e, id));
            }
        }
        other => state.with_rig(|c| {
            let r = c.command(who, role, other, now);
            let _ = tx.try_send(reply(id, other.name(), &r));
        }),
    }
}

#[allow(clippy::too_many_arguments)]
async fn start_run(
    state: &Arc<RigSlot>,
    who: &ClientRef,
    role: Role,
    experiment: &serde_json::Value,
    (overrides, unattended, run_mode): (
        Option<&sea_protocol::ui::Overrides>,
        bool,
        Option<sea_protocol::gateway::RunMode>,
    ),
    now: Instant,
    id: Option<u64>,
    tx: &mpsc::Sender<Frame>,
) -> Result<(), ProtoError> {
    let who_s = format!("{}#{}", who.name, who.id);
    let log_refusal = |e: ProtoError| {
        state.with_rig(|c| {
            if role == Role::Viewer {
                c.viewer_refused();
            } else {
                c.log(
                    &who_s,
                    "start_run",
                    &format!("refused: {:?}: {}", e.code, e.message),
                )
            }
        });
        e
    };
    // Cheap checks first, under the lock; then the analysis off the lock and off the runtime.
    let rig = {
        let c = state.rig();
        if role != Role::Operator {
            drop(c);
            return Err(log_refusal(ProtoError::new(
                ErrorCode::Forbidden,
                "viewers cannot send control commands",
            )));
        }
        c.rig_info().cloned()
    };
    let Some(rig) = rig else {
        return Err(log_refusal(ProtoError::new(
            ErrorCode::NoGateway,
            "start_run needs a connected gateway",
        )));
    };
    let (cfg, exp, ov, op) = (
        state.cfg(),
        experiment.clone(),
        overrides.cloned(),
        who_s.clone(),
    );
    let prepared = tokio::task::spawn_blocking(move || {
        crate::runs::prepare_run(&cfg, &rig, &exp, ov.as_ref(), &op)
    })
    .await
    .unwrap_or_else(|e| Err(ProtoError::new(ErrorCode::Internal, e.to_string())));
    let mut pending = prepared.map_err(log_refusal)?;
    pending.unattended = unattended;
    pending.requested_mode = run_mode;
    let r = state.with_rig(|c| {
        let r = c.start_run(who, role, pending, now);
        if let Ok(run_id) = &r {
            let _ = tx.try_send(reply(id, "start_run", &r));
            c.log(&who_s, "start_run", &format!("accepted: {run_id}"));
        }
        r
    });
    r.map(|_| ()).map_err(log_refusal)
}

/// The writer task of one connection: direct replies first, then a requested close, events and
/// telemetry; a lagging receiver gets `lagged` and a close (1013). Generic over the sink so a test
/// can feed it.
pub async fn writer<S: futures_util::Sink<Message> + Unpin>(
    mut sink: S,
    mut close: tokio::sync::oneshot::Receiver<axum::extract::ws::CloseFrame>,
    mut direct: mpsc::Receiver<Frame>,
    mut telemetry: broadcast::Receiver<Frame>,
    mut events: broadcast::Receiver<Frame>,
    timeout: Duration,
) {
    let lagged = |n: u64| to_text(&ServerToUi::Lagged { skipped: n });
    let lagged_close = |n: u64, what: &str| {
        Message::Close(Some(close_frame(
            TRY_AGAIN,
            &format!("lagged: {n} {what} behind"),
        )))
    };
    loop {
        let text: Frame = tokio::select! {
            biased;
            // Direct replies first: an error queued before a close is sent before it.
            d = direct.recv() => match d { Some(t) => t, None => return },
            c = &mut close => {
                if let Ok(f) = c {
                    let _ = tokio::time::timeout(timeout, sink.send(Message::Close(Some(f)))).await;
                }
                return;
            }
            e = events.recv() => match e {
                Ok(t) => t,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    let _ = tokio::time::timeout(timeout, sink.send(Message::Text(lagged(n)))).await;
                    let _ = tokio::time::timeout(timeout, sink.send(lagged_close(n, "events"))).await;
                    return;
                }
                Err(broadcast::error::RecvError::Closed) => return,
            },
            t = telemetry.recv() => match t {
                Ok(t) => t,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    let _ = tokio::time::timeout(timeout, sink.send(Message::Text(lagged(n)))).await;
                    let _ = tokio::time::timeout(timeout, sink.send(lagged_close(n, "telemetry batches"))).await;
                    return;
                }
                Err(broadcast::error::RecvError::Closed) => return,
            },
        };
        match tokio::time::timeout(timeout, sink.send(Message::Text(text))).await {
            Ok(Ok(())) => {}
            _ => return,
        }
    }
}

/// Aborts the task when dropped, so a reader that ends for any reason takes its writer along.
pub struct AbortOnDrop(pub tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_id_of_a_bad_frame_is_read_when_it_can_be() {
        for (frame, want) in [
            (
                r#"{"type":"start_run","id":7,"experiment":{"duration_s":1e999}}"#,
                Some(7),
            ),
            (r#"{"duration_s":1e999,"id":8,"type":"arm"}"#, Some(8)),
            (r#"{"type":"nope","id":9}"#, Some(9)),
            (r#"{"type":"arm","id":1e999}"#, None),
            (r#"{"type":"arm","id":"x"}"#, None),
            ("not json", None),
        ] {
            assert_eq!(super::guess_id(frame), want, "{frame}");
        }
    }

    /// A viewer whose telemetry receiver fell behind gets `lagged`, then close 1013 with the
    /// reason (no clock: the channel is overfilled before the writer runs).
    #[tokio::test]
    async fn a_lagging_viewer_is_told_and_closed_with_a_reason() {
        use axum::extract::ws::Message;
        use std::sync::{Arc, Mutex};
        let sent = Arc::new(Mutex::new(Vec::<Message>::new()));
        let out = sent.clone();
        let sink = Box::pin(futures_util::sink::unfold((), move |(), m: Message| {
            let out = out.clone();
            async move {
                out.lock().unwrap().push(m);
                Ok::<_, axum::Error>(())
            }
        }));
        let (tel_tx, tel_rx) = tokio::sync::broadcast::channel(2);
        let (ev_tx, ev_rx) = tokio::sync::broadcast::channel::<super::Frame>(2);
        for i in 0..5 {
            tel_tx
                .send(super::Frame::from(format!("batch {i}")))
                .unwrap();
        }
        let (_direct_tx, direct_rx) = tokio::sync::mpsc::channel(1);
        let (_close_tx, close_rx) = tokio::sync::oneshot::channel();
        super::writer(
            sink,
            close_rx,
            direct_rx,
            tel_rx,
            ev_rx,
            std::time::Duration::from_secs(2),
        )
        .await;
        drop(ev_tx);
        let sent = sent.lock().unwrap();
        assert_eq!(sent.len(), 2, "{sent:?}");
        assert!(matches!(&sent[0], Message::Text(t) if t.as_str().contains("\"lagged\"")));
        match &sent[1] {
            Message::Close(Some(f)) => {
                assert_eq!(f.code, 1013);
                assert_eq!(f.reason.as_str(), "lagged: 3 telemetry batches behind");
            }
            m => panic!("{m:?}"),
        }
    }
}
