//! Operators on edge servers, the rig server's side ([`sea_bus::remote`], `docs/bus.md`): with
//! `--nats` (and not `--edge`) this server announces each rig with a connected gateway on the
//! rig's `presence` subject every [`PRESENCE_EVERY`], and answers edges' requests on exactly those
//! rigs' `cmd` subjects (one subscription per rig, so NATS permissions can give a server its own
//! rigs' subjects and nothing else). A request's token is checked every time as a browser's
//! hello is ([`requests`]); a joined operator is a client of the rig like a WebSocket (its
//! lock, its commands, the audit log), reached on the rig's `direct` subject ([`registry`]), and
//! removed when its edge is silent for [`crate::Config::remote_expiry`].
//!
//! It must never block a rig: it has its own NATS client (down: requests simply do not arrive),
//! presence goes through the never-waiting [`sea_bus::Publisher`], and no lock is held across an
//! await.

pub mod registry;
pub mod requests;

use crate::pool::RigSlot;
use crate::state::AppState;
use bytes::Bytes;
use futures_util::StreamExt;
use sea_bus::async_nats;
use sea_bus::remote::{Presence, Reply, PRESENCE_EVERY};
use sea_bus::Kind;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

/// The remote clients and what was refused.
#[derive(Default)]
pub struct Remote {
    /// Every remote client.
    pub clients: Arc<registry::Registry>,
    refused: AtomicU64,
    subscribed: AtomicUsize,
}

/// What `GET /api/bus` says about the edges' operators.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RemoteStatus {
    /// Rigs whose `cmd` subject this server answers now.
    pub rigs: usize,
    /// Operators on edges that are clients of this server's rigs now.
    pub clients: usize,
    /// Requests refused so far (bad token, viewer, unknown connection, malformed).
    pub refused: u64,
}

impl Remote {
    /// Counts a refused request.
    pub fn count_refused(&self) {
        self.refused.fetch_add(1, Ordering::Relaxed);
    }

    /// Now.
    pub fn status(&self) -> RemoteStatus {
        RemoteStatus {
            rigs: self.subscribed.load(Ordering::Relaxed),
            clients: self.clients.len(),
            refused: self.refused.load(Ordering::Relaxed),
        }
    }
}

/// Starts the edges' side of a rig server (`None`: no `--nats`, or this server is an edge).
pub fn start(state: &Arc<AppState>) -> Option<Arc<Remote>> {
    let bus = state
        .cfg
        .bus
        .as_ref()
        .filter(|_| state.cfg.edge.is_none())?;
    state.bus.as_ref()?;
    let opts = match bus.auth.options() {
        Ok(o) => o,
        Err(e) => {
            state
                .pool
                .server_log("remote", &format!("no requests from edges: {e}"));
            return None;
        }
    };
    let opts = opts
        .name(&bus.name)
        .retry_on_initial_connect()
        .max_reconnects(None);
    let remote = Arc::new(Remote::default());
    tokio::spawn(run(
        Arc::downgrade(state),
        remote.clone(),
        bus.url.clone(),
        opts,
    ));
    Some(remote)
}

/// A rig's `cmd` subscription: its task answers the requests one after another (a connection's
/// frames in order) until told to stop.
struct Answering {
    subject: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Drop for Answering {
    fn drop(&mut self) {
        let _ = self.stop.take().map(|s| s.send(()));
    }
}

async fn run(
    state: Weak<AppState>,
    remote: Arc<Remote>,
    url: String,
    opts: async_nats::ConnectOptions,
) {
    let nats = match opts.connect(url.as_str()).await {
        Ok(c) => c,
        Err(e) => {
            // Only a bad URL or credentials get here (connecting itself is retried).
            if let Some(s) = state.upgrade() {
                s.pool
                    .server_log("remote", &format!("no requests from edges: {e}"));
            }
            return;
        }
    };
    let mut answering: BTreeMap<String, Answering> = BTreeMap::new();
    let mut presence = tokio::time::interval(PRESENCE_EVERY);
    presence.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut sweep = tokio::time::interval(Duration::from_millis(250));
    sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = presence.tick() => {
                let Some(s) = state.upgrade() else { return };
                reconcile(&s, &remote, &nats, &mut answering).await;
            }
            _ = sweep.tick() => {
                let Some(s) = state.upgrade() else { return };
                expire(&s, &remote);
            }
        }
    }
}

/// Subscribes to the `cmd` subject of every rig with a gateway, drops the others', then
/// announces each (after the NATS server has the new subscriptions: an edge that saw a rig's
/// presence finds its requests answered).
async fn reconcile(
    state: &Arc<AppState>,
    remote: &Arc<Remote>,
    nats: &async_nats::Client,
    answering: &mut BTreeMap<String, Answering>,
) {
    let Some(bus) = state.bus.clone() else { return };
    let online: BTreeMap<String, Arc<RigSlot>> = state
        .pool
        .rigs()
        .into_iter()
        .filter_map(|s| Some((s.bus_rig()?, s)))
        .collect();
    let gone: Vec<String> = answering
        .keys()
        .filter(|id| !online.contains_key(*id))
        .cloned()
        .collect();
    for id in gone {
        if let Some(a) = answering.remove(&id) {
            if let Some(slot) = state.pool.get(&id) {
                let detail = format!("no gateway: requests on {} no longer answered", a.subject);
                slot.with_rig(|c| c.log("server", "remote", &detail));
            }
        }
    }
    let mut added = false;
    for (id, slot) in &online {
        if answering.contains_key(id) {
            continue;
        }
        let Ok(subject) = bus.subjects().rig(id, Kind::Cmd) else {
            continue;
        };
        match nats.subscribe(subject.clone()).await {
            Ok(sub) => {
                let (stop, stopped) = tokio::sync::oneshot::channel();
                let ctx = requests::Ctx {
                    state: state.clone(),
                    remote: remote.clone(),
                    nats: nats.clone(),
                };
                tokio::spawn(answer_all(ctx, Arc::downgrade(slot), sub, stopped));
                let detail = format!("answering edges' requests on {subject}");
                slot.with_rig(|c| c.log("server", "remote", &detail));
                answering.insert(
                    id.clone(),
                    Answering {
                        subject,
                        stop: Some(stop),
                    },
                );
                added = true;
            }
            Err(e) => slot.log().line(format!("remote: subscribe {subject}: {e}")),
        }
    }
    remote.subscribed.store(answering.len(), Ordering::Relaxed);
    if added {
        confirmed(nats).await;
    }
    let public = state.cfg.public_url.clone();
    for (id, slot) in &online {
        let Some(summary) = slot.summary() else {
            continue;
        };
        let p = Presence {
            rig: crate::http::rig_entry(summary),
            server: state
                .cfg
                .bus
                .as_ref()
                .map(|b| b.name.clone())
                .unwrap_or_default(),
            url: public.clone(),
        };
        if let Ok(json) = serde_json::to_vec(&p) {
            bus.publish(id, Kind::Presence, Bytes::from(json));
        }
    }
}

/// Waits (at most 5 s) until the NATS server has processed everything this client sent: a
/// message to a fresh inbox of its own comes back only after it (a connection's operations are
/// handled in order).
async fn confirmed(nats: &async_nats::Client) {
    let probe = nats.new_inbox();
    let Ok(mut echo) = nats.subscribe(probe.clone()).await else {
        return;
    };
    if nats.publish(probe, Bytes::new()).await.is_ok() {
        let _ = tokio::time::timeout(Duration::from_secs(5), echo.next()).await;
    }
}

/// Answers every request of one rig's subscription, in order, until `stop` (or the rig is gone).
async fn answer_all(
    ctx: requests::Ctx,
    slot: Weak<RigSlot>,
    mut sub: async_nats::Subscriber,
    mut stop: tokio::sync::oneshot::Receiver<()>,
) {
    loop {
        let msg = tokio::select! {
            _ = &mut stop => return,
            m = sub.next() => match m { Some(m) => m, None => return },
        };
        let Some(slot) = slot.upgrade() else { return };
        let Some(reply_to) = msg.reply.clone() else {
            slot.log().line(format!(
                "remote: a request on {} without a reply subject: ignored",
                msg.subject
            ));
            continue;
        };
        let reply: Reply = requests::answer(&ctx, &slot, &msg.payload).await;
        if let Ok(json) = serde_json::to_vec(&reply) {
            let _ = ctx.nats.publish(reply_to, Bytes::from(json)).await;
        }
    }
}

/// Removes the remote clients whose edge has been silent for the expiry (as a closed WebSocket:
/// the operator lock is released, the deadman runs), each with an audit line on its rig.
fn expire(state: &AppState, remote: &Remote) {
    let expiry = state.cfg.remote_expiry;
    for ((edge, client), e) in remote.clients.sweep(Instant::now(), expiry) {
        let who = sea_bus::remote::to_header(&edge, client);
        let detail = format!(
            "{}#{}: nothing from the edge for {} ms: removed",
            e.who.name,
            e.who.id,
            expiry.as_millis()
        );
        e.slot.with_rig(|c| c.log(&who, "expired", &detail));
    }
}
