//! One edge's [`Request`] about one of this server's rigs, answered with a [`Reply`]. The
//! request is bounded and parsed, its edge's name checked, then its token, every time, by the
//! rule of a browser's hello ([`ws_ui::authorize`], under the failed-authentication throttle of
//! [`AppState::authenticate`]): only an operator's is accepted. Every refusal is also an audit
//! line on the rig (`who` = `<edge>/<client>`, `refused: <code>: <why>`).

use super::registry::{direct, Entry, Key};
use super::Remote;
use crate::clients::{Kick, Link};
use crate::config::token_eq;
use crate::pool::RigSlot;
use crate::state::AppState;
use crate::ws_ui;
use sea_bus::async_nats;
use sea_bus::remote::{valid_edge_name, Op, Reply, Request, MAX_REQUEST};
use sea_protocol::ui::{Role, UiHello};
use sea_protocol::{ErrorCode, ProtoError, RateLimiter, Validate, PROTOCOL_VERSION};
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::mpsc;

/// Everything a request needs.
pub struct Ctx {
    /// The server.
    pub state: Arc<AppState>,
    /// Its remote clients and counters.
    pub remote: Arc<Remote>,
    /// This server's NATS client (direct frames).
    pub nats: async_nats::Client,
}

/// A refusal: the error for the edge and the audit line's `cmd`.
struct Refusal {
    cmd: &'static str,
    error: ProtoError,
    id: Option<u64>,
}

fn refusal(cmd: &'static str, code: ErrorCode, why: impl Into<String>) -> Refusal {
    Refusal {
        cmd,
        error: ProtoError::new(code, why),
        id: None,
    }
}

/// The name an op has in the audit log.
fn cmd_of(op: &Op) -> &'static str {
    match op {
        Op::Join => "join",
        Op::Frame { .. } => "frame",
        Op::Keepalive => "keepalive",
        Op::Leave => "leave",
    }
}

/// The answer to `payload`, a request on rig `slot`'s `cmd` subject.
pub async fn answer(ctx: &Ctx, slot: &Arc<RigSlot>, payload: &[u8]) -> Reply {
    let (who, r) = match parse(payload) {
        Ok(req) => {
            let r = respond(ctx, slot, &req).await.map_err(|mut r| {
                // The browser matches the error to its frame by the frame's id.
                if let Op::Frame { text } = &req.op {
                    r.id = r.id.or_else(|| ws_ui::guess_id(text));
                }
                r
            });
            (sea_bus::remote::to_header(&req.edge, req.client), r)
        }
        Err(e) => ("?".to_string(), Err(e)),
    };
    r.unwrap_or_else(|r| {
        ctx.remote.count_refused();
        let detail = format!("refused: {:?}: {}", r.error.code, r.error.message);
        slot.with_rig(|c| c.log(&who, r.cmd, &detail));
        Reply::Refused {
            error: ws_ui::error_msg(&r.error, r.id).as_str().to_string(),
        }
    })
}

fn parse(payload: &[u8]) -> Result<Request, Refusal> {
    if payload.len() > MAX_REQUEST {
        return Err(refusal(
            "request",
            ErrorCode::TooLarge,
            format!(
                "request of {} bytes exceeds the limit of {MAX_REQUEST}",
                payload.len()
            ),
        ));
    }
    let req: Request = serde_json::from_slice(payload)
        .map_err(|e| refusal("request", ErrorCode::Malformed, format!("request: {e}")))?;
    if !valid_edge_name(&req.edge) {
        return Err(refusal(
            "request",
            ErrorCode::BadRequest,
            "edge: 1..32 characters of A-Z a-z 0-9 _ -",
        ));
    }
    Ok(req)
}

async fn respond(ctx: &Ctx, slot: &Arc<RigSlot>, req: &Request) -> Result<Reply, Refusal> {
    let cmd = cmd_of(&req.op);
    let (role, claims, user) = authenticate(&ctx.state, req).map_err(|error| Refusal {
        cmd,
        error,
        id: None,
    })?;
    if role != Role::Operator {
        return Err(refusal(
            cmd,
            ErrorCode::Forbidden,
            "only an operator acts through an edge (a viewer watches the edge)",
        ));
    }
    let key: Key = (req.edge.clone(), req.client);
    match &req.op {
        Op::Join => join(ctx, slot, req, key, (role, claims, user)),
        Op::Frame { text } => frame(ctx, slot, req, &key, text).await,
        Op::Keepalive => {
            let mut m = ctx.remote.clients.lock();
            match m.get_mut(&key) {
                Some(e) if same_client(e, slot, req) => {
                    e.last_seen = Instant::now();
                    Ok(Reply::Ok)
                }
                _ => Err(unknown(cmd)),
            }
        }
        Op::Leave => {
            let id = {
                let m = ctx.remote.clients.lock();
                m.get(&key)
                    .filter(|e| same_client(e, slot, req))
                    .map(|e| e.who.id)
            };
            if let Some(id) = id {
                ctx.remote.clients.remove(&key, Some(id));
            }
            Ok(Reply::Ok)
        }
    }
}

/// The request's token, checked as a browser's hello is (its name and token bounded too).
fn authenticate(state: &AppState, req: &Request) -> Result<ws_ui::Granted, ProtoError> {
    let hello = UiHello {
        protocol: PROTOCOL_VERSION,
        token: req.token.clone(),
        name: req.name.clone(),
    };
    sea_protocol::ui::UiToServer::Hello(hello.clone()).validate()?;
    let what = format!("ui via edge {}", req.edge);
    state.authenticate(None, &what, hello.token.is_some(), || {
        ws_ui::authorize(state, &hello)
    })
}

/// True if entry `e` is the client `req` speaks for: on this rig, with the token it joined with.
fn same_client(e: &Entry, slot: &Arc<RigSlot>, req: &Request) -> bool {
    let token = match (&e.token, &req.token) {
        (Some(a), Some(b)) => token_eq(a, b),
        (None, None) => true,
        _ => false,
    };
    Arc::ptr_eq(&e.slot, slot) && token
}

fn unknown(cmd: &'static str) -> Refusal {
    refusal(
        cmd,
        ErrorCode::NotFound,
        "this connection is not a client of the rig (expired, or joined under another token): join again",
    )
}

fn join(
    ctx: &Ctx,
    slot: &Arc<RigSlot>,
    req: &Request,
    key: Key,
    (role, claims, user): ws_ui::Granted,
) -> Result<Reply, Refusal> {
    // A second join for the same connection replaces the first.
    ctx.remote.clients.remove(&key, None);
    let id = ctx.state.next_client_id();
    let member = ws_ui::member(id, req.name.as_deref(), (role, claims, user));
    let mut who = member.who.clone();
    let kick = Arc::new(Kick::default());
    let (tx, rx) = mpsc::channel(256);
    let link = Link {
        tx,
        kick: kick.clone(),
    };
    let (name, status) = slot
        .add_client(member, link, |c| c.status())
        .map_err(|error| Refusal {
            cmd: "join",
            error,
            id: None,
        })?;
    who.name = name;
    let subject = ctx
        .state
        .bus
        .as_ref()
        .zip(slot.id())
        .and_then(|(b, rig)| b.subjects().rig(rig, sea_bus::Kind::Direct).ok());
    if let Some(subject) = subject {
        tokio::spawn(direct(
            ctx.nats.clone(),
            subject,
            key.clone(),
            id,
            rx,
            kick,
            Arc::downgrade(&ctx.remote.clients),
        ));
    }
    let welcome = ws_ui::to_text(&ws_ui::welcome(id, role, &who.name, status));
    ctx.remote.clients.lock().insert(
        key,
        Entry {
            slot: slot.clone(),
            who,
            role,
            token: req.token.clone(),
            last_seen: Instant::now(),
            rate: RateLimiter::ui(Instant::now()),
        },
    );
    Ok(Reply::Joined {
        welcome: welcome.as_str().to_string(),
    })
}

async fn frame(
    ctx: &Ctx,
    slot: &Arc<RigSlot>,
    req: &Request,
    key: &Key,
    text: &str,
) -> Result<Reply, Refusal> {
    let now = Instant::now();
    let (who, role, allowed, flood) = {
        let mut m = ctx.remote.clients.lock();
        let e = m
            .get_mut(key)
            .filter(|e| same_client(e, slot, req))
            .ok_or_else(|| unknown("frame"))?;
        e.last_seen = now;
        let allowed = e.rate.allow(now);
        (e.who.clone(), e.role, allowed, e.rate.refused() > 100)
    };
    if flood {
        ctx.remote.clients.remove(key, Some(who.id));
        return Err(Refusal {
            cmd: "frame",
            error: ProtoError::new(
                ErrorCode::RateLimited,
                "more than 50 messages/s, 100 refused",
            ),
            id: ws_ui::guess_id(text),
        });
    }
    if !allowed {
        let e = ProtoError::new(ErrorCode::RateLimited, "more than 50 messages/s");
        return Ok(Reply::Frames {
            frames: vec![ws_ui::error_msg(&e, ws_ui::guess_id(text))
                .as_str()
                .to_string()],
        });
    }
    // The frames `handle` queues: an ack or error (start_run's analysis is awaited in it).
    let (tx, mut rx) = mpsc::channel(64);
    ws_ui::handle(slot, &who, role, text, now, &tx).await;
    drop(tx);
    let mut frames = Vec::new();
    while let Ok(f) = rx.try_recv() {
        frames.push(f.as_str().to_string());
    }
    Ok(Reply::Frames { frames })
}
