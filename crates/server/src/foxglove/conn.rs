//! One Foxglove connection: registered as a viewer of the rig, its reader (bounded by
//! [`Inbound`]) and writer, and the close with a code and a reason.

use super::{
    apply_client_op, hello_frames, message_data, status, Encoded, CH_SAMPLE, CLIENT_BURST,
    CLIENT_RATE, CLIENT_REFUSALS, MAX_CLIENT_FRAME, MAX_SEND_QUEUE, SEND_TIMEOUT, SUBPROTOCOL,
};
use crate::pool::RigSlot;
use crate::state::AppState;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::IntoResponse;
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use std::collections::HashMap;
use std::sync::Arc;
use tokio::sync::broadcast;

/// Upgrade handler (the viewer-token check runs before, as middleware).
pub async fn handler(
    ws: WebSocketUpgrade,
    headers: axum::http::HeaderMap,
    uri: axum::http::Uri,
    ticket: Option<axum::Extension<crate::listen::Ticket>>,
    State(state): State<Arc<AppState>>,
) -> Response {
    let token = crate::http::token_of(&headers, &uri);
    let claims = token
        .as_deref()
        .and_then(|t| state.signed(t))
        .and_then(Result::ok);
    let ticket = ticket.map_or_else(crate::listen::Ticket::default, |axum::Extension(t)| t);
    if crate::ws_ui::is_credential(&state, token.as_deref()) {
        // An authenticated viewer is not evicted for a newcomer.
        ticket.trust();
    }
    let slot = match state.pool.resolve(crate::http::rig_of(&uri).as_deref()) {
        Ok(s) => s,
        Err(e) => return crate::http::AppError::NotFound(e.message).into_response(),
    };
    ws.protocols([SUBPROTOCOL])
        .max_message_size(MAX_CLIENT_FRAME)
        .max_frame_size(MAX_CLIENT_FRAME)
        .write_buffer_size(64 << 10)
        .max_write_buffer_size(MAX_SEND_QUEUE)
        .on_upgrade(move |s| run(s, state, slot, claims, ticket))
}

/// What to do with a client's frame ([`Inbound::admit`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Admit {
    /// Apply it.
    Apply,
    /// Ignore it, and warn.
    Refuse(String),
    /// Close the connection with this reason.
    Close(String),
}

/// The inbound limit of one client: [`CLIENT_RATE`] frames a second in bursts of
/// [`CLIENT_BURST`]; after [`CLIENT_REFUSALS`] refused frames the client is closed.
#[derive(Debug, Clone)]
pub struct Inbound(sea_protocol::RateLimiter);

impl Inbound {
    /// A full bucket at `now`.
    pub fn new(now: std::time::Instant) -> Self {
        Self(sea_protocol::RateLimiter::new(
            CLIENT_RATE,
            CLIENT_BURST,
            now,
        ))
    }

    /// Whether a frame arriving at `now` is applied.
    pub fn admit(&mut self, now: std::time::Instant) -> Admit {
        if self.0.allow(now) {
            return Admit::Apply;
        }
        if self.0.refused() >= CLIENT_REFUSALS {
            return Admit::Close(format!(
                "more than {CLIENT_RATE} frames/s: {CLIENT_REFUSALS} refused"
            ));
        }
        Admit::Refuse(format!("more than {CLIENT_RATE} frames/s: frame ignored"))
    }
}

type Sink = futures_util::stream::SplitSink<WebSocket, Message>;

/// Sends one frame; false if the client did not take it within [`SEND_TIMEOUT`] or is gone.
async fn send(sink: &mut Sink, m: Message) -> bool {
    matches!(
        tokio::time::timeout(SEND_TIMEOUT, sink.send(m)).await,
        Ok(Ok(()))
    )
}

/// Registers the connection as a viewer of the rig (the client limit, the token's expiry and
/// revocation); `None` if the server is full.
fn register(
    state: &AppState,
    slot: &RigSlot,
    claims: Option<&crate::tokens::Claims>,
    kick: &Arc<crate::clients::Kick>,
) -> Result<u64, sea_protocol::ProtoError> {
    let id = state.next_client_id();
    // Direct messages to a UI client (a token's drop notice) are not Foxglove's: the close
    // reason says it.
    let (tx, _) = tokio::sync::mpsc::channel(1);
    let name = claims.map_or_else(|| format!("foxglove-{id}"), |c| c.name.clone());
    let link = crate::clients::Link {
        tx,
        kick: kick.clone(),
    };
    slot.add_client(
        crate::drive::Member {
            who: sea_protocol::ui::ClientRef { id, name },
            role: sea_protocol::ui::Role::Viewer,
            token: claims.map(|c| (c.jti.clone(), c.exp)),
            user: None,
        },
        link,
        |_| (),
    )?;
    Ok(id)
}

async fn close(sink: &mut Sink, code: u16, reason: &str) {
    let f = crate::ws_gateway::close_frame(code, reason);
    let _ = tokio::time::timeout(SEND_TIMEOUT, sink.send(Message::Close(Some(f)))).await;
}

async fn run(
    ws: WebSocket,
    state: Arc<AppState>,
    slot: Arc<RigSlot>,
    claims: Option<crate::tokens::Claims>,
    ticket: crate::listen::Ticket,
) {
    use crate::ws_gateway::{POLICY, TRY_AGAIN};
    let (mut sink, mut stream) = ws.split();
    let kick = Arc::new(crate::clients::Kick::default());
    let id = match register(&state, &slot, claims.as_ref(), &kick) {
        Ok(id) => id,
        Err(e) => {
            let _ = send(&mut sink, status(2, &e.message)).await;
            close(&mut sink, TRY_AGAIN, &e.message).await;
            return;
        }
    };
    let st = slot.clone();
    let _guard = crate::ws_gateway::OnDrop(Some(move || st.remove_client(id)));
    // Subscribe before advertising so that nothing after the hello is missed.
    let mut samples = slot.foxglove.samples.subscribe();
    let mut st = slot.foxglove.state.subscribe();
    for f in hello_frames() {
        if !send(&mut sink, Message::Text(f.into())).await {
            return;
        }
    }
    let (sub_tx, mut sub_rx) = tokio::sync::watch::channel(HashMap::<u32, u64>::new());
    let (warn_tx, mut warn_rx) = tokio::sync::mpsc::channel::<String>(8);
    let (end_tx, mut end_rx) = tokio::sync::oneshot::channel::<(u16, String)>();
    let reader = tokio::spawn(async move {
        let mut subs = HashMap::new();
        let mut inbound = Inbound::new(std::time::Instant::now());
        let end = loop {
            let m = match stream.next().await {
                Some(Ok(m)) => m,
                Some(Err(e)) => {
                    break crate::ws_gateway::too_big_for(&e, MAX_CLIENT_FRAME)
                        .map(|f| (f.code, f.reason.to_string()));
                }
                None => break None,
            };
            if matches!(m, Message::Close(_)) {
                break None;
            }
            if !matches!(m, Message::Text(_) | Message::Binary(_)) {
                continue;
            }
            match inbound.admit(std::time::Instant::now()) {
                Admit::Apply => {}
                Admit::Refuse(w) => {
                    let _ = warn_tx.try_send(w);
                    continue;
                }
                Admit::Close(why) => break Some((POLICY, why)),
            }
            match m {
                Message::Text(t) => {
                    if let Some(w) = apply_client_op(t.as_str(), &mut subs) {
                        let _ = warn_tx.try_send(w);
                    }
                    if sub_tx.send(subs.clone()).is_err() {
                        break None;
                    }
                }
                _ => {
                    let _ = warn_tx.try_send("client publishing is not offered".into());
                }
            }
        };
        if let Some(e) = end {
            let _ = end_tx.send(e);
        }
    });
    let mut subs: HashMap<u32, u64> = HashMap::new();
    // The close to send when the loop ends (none: the client went away).
    let mut last: Option<(u16, String)> = None;
    loop {
        // biased: the end, subscriptions, then state, then samples (state is never behind samples)
        let alive = tokio::select! {
            biased;
            why = kick.kicked() => {
                let _ = send(&mut sink, status(2, &why)).await;
                last = Some((POLICY, why));
                false
            }
            e = &mut end_rx => {
                last = e.ok();
                false
            }
            _ = ticket.evicted() => {
                last = Some((TRY_AGAIN, "evicted: the server is at its connection limit".into()));
                false
            }
            changed = sub_rx.changed() => {
                if changed.is_err() { break; }
                subs = sub_rx.borrow_and_update().clone();
                true
            }
            Some(w) = warn_rx.recv() => send(&mut sink, status(1, &w)).await,
            m = st.recv() => match m {
                Ok(item) => {
                    let (ch, (t, data)) = &*item;
                    let mut ok = true;
                    for (sub, c) in &subs {
                        if c == ch && ok {
                            ok = send(&mut sink, Message::Binary(message_data(*sub, *t, data).into())).await;
                        }
                    }
                    ok
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    last = Some((TRY_AGAIN, format!("lagged: {n} state messages behind")));
                    false
                }
                Err(broadcast::error::RecvError::Closed) => false,
            },
            m = samples.recv() => match m {
                Ok(batch) => {
                    let ids: Vec<u32> = subs.iter().filter(|(_, c)| **c == CH_SAMPLE).map(|(s, _)| *s).collect();
                    let ok = send_batch(&mut sink, &ids, &batch).await;
                    if !ok {
                        last = Some((TRY_AGAIN, "too slow: a frame was not taken in time".into()));
                    }
                    ok
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    let why = format!("too slow: {n} sample batches behind, disconnected");
                    let _ = send(&mut sink, status(2, &why)).await;
                    last = Some((TRY_AGAIN, format!("lagged: {n} sample batches behind")));
                    false
                }
                Err(broadcast::error::RecvError::Closed) => false,
            },
        };
        if !alive {
            break;
        }
    }
    reader.abort();
    if let Some((code, why)) = last {
        close(&mut sink, code, &why).await;
    }
    // Bounded: a client that does not read cannot hold the connection open.
    let _ = tokio::time::timeout(SEND_TIMEOUT, sink.close()).await;
}

/// Sends one batch of samples to each of the sample subscriptions `ids`; false if the client
/// did not take a frame within [`SEND_TIMEOUT`] or its send queue is full.
async fn send_batch(sink: &mut Sink, ids: &[u32], batch: &[Encoded]) -> bool {
    for (t, data) in batch {
        for sub in ids {
            let f = message_data(*sub, *t, data);
            let fed =
                tokio::time::timeout(SEND_TIMEOUT, sink.feed(Message::Binary(f.into()))).await;
            if !matches!(fed, Ok(Ok(()))) {
                return false;
            }
        }
    }
    tokio::time::timeout(SEND_TIMEOUT, sink.flush())
        .await
        .is_ok_and(|r| r.is_ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flooding_client_is_refused_then_closed() {
        let t0 = std::time::Instant::now();
        let mut i = Inbound::new(t0);
        // A burst is applied, then one frame per 1/CLIENT_RATE s.
        let applied = (0..100).filter(|_| i.admit(t0) == Admit::Apply).count();
        assert_eq!(applied, CLIENT_BURST as usize);
        let later = t0 + std::time::Duration::from_secs(1);
        let applied = (0..30).filter(|_| i.admit(later) == Admit::Apply).count();
        assert_eq!(applied, CLIENT_RATE as usize);
        // 80 + 20 refused by now: past CLIENT_REFUSALS, the next refusal closes.
        assert!(matches!(i.admit(later), Admit::Close(r) if r.contains("frames/s")));
    }
}
