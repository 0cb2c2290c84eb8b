//! An edge server (`sea-server --edge`): no rig, no gateway; the page and its viewers fed from
//! the lab's NATS bus, operators' commands sent to the rig's server over NATS request/reply
//! ([`sea_bus::remote`]). One NATS client per edge, subscribed to `sea.<lab>.>`:
//!
//! - each rig's `sample`, `status`, `log` and `run` frames go into its [`mirror::Mirror`]'s
//!   broadcast channels, which the edge's `/ws/ui` viewers read through the rig server's own
//!   writer ([`crate::ws_ui::writer`]): an edge viewer gets what a rig server's viewer gets;
//! - a rig's `presence` lists it (`GET /api/rigs`) while younger than
//!   [`sea_bus::remote::PRESENCE_EXPIRY`] and says where its runs are downloaded;
//! - a `direct` frame addressed to one of this edge's connections goes to that browser
//!   ([`sea_bus::remote::TO_HEADER`]), and closes it with [`sea_bus::remote::CLOSE_HEADER`].
//!
//! The edge checks tokens itself (the same secret and static tokens as the rig servers) to
//! decide who is a viewer; an operator's every request is checked again by the rig's server.
//! Nothing here is trusted for being on the bus: a frame reaches a browser only if its subject
//! and its `type` agree. It must never hold a lock across an await; NATS down means viewers get
//! nothing new and operators' commands are answered with an error, never a hang.

pub mod http;
pub mod mirror;
mod operator;
pub mod runs;
pub mod ws;

use crate::clients::Link;
use crate::state::AppState;
use mirror::{Listing, Mirrors, Routed};
use sea_bus::async_nats;
use sea_bus::remote::{Reply, Request, REQUEST_TIMEOUT};
use sea_bus::{Kind, Subjects};
use sea_protocol::MAX_TRANSPORT_FRAME;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::{Arc, Mutex, OnceLock, Weak};
use std::time::{Duration, Instant};

/// How often the list of rigs is checked for rigs that appeared or went (for the log).
const SWEEP_EVERY: Duration = Duration::from_secs(1);

/// One edge server's state.
pub struct Edge {
    /// The server's state (configuration, tokens, the authentication throttle, client ids).
    pub state: Arc<AppState>,
    /// This edge's name (`--edge-name`).
    pub name: String,
    /// The lab's subjects.
    pub subjects: Subjects,
    /// Every rig heard on the bus.
    pub mirrors: Mirrors,
    url: String,
    client: OnceLock<async_nats::Client>,
    connected: AtomicBool,
    disconnects: AtomicU64,
    /// The connections of this edge that a rig's server may address ([`Link`] by edge id).
    links: Mutex<HashMap<u64, Link>>,
    /// UI connections now.
    clients: AtomicUsize,
}

/// The edge's NATS state, for `GET /api/bus`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EdgeBus {
    /// The edge's name.
    pub edge: String,
    /// The NATS URL.
    pub url: String,
    /// The lab.
    pub lab: String,
    /// Connected to NATS now.
    pub connected: bool,
    /// Times the connection was lost.
    pub disconnects: u64,
    /// Bus messages taken.
    pub messages: u64,
    /// ... of them ignored (not for this edge, or not what their subject says).
    pub ignored: u64,
    /// Browser connections now.
    pub clients: usize,
    /// Every rig heard of, in id order.
    pub rigs: Vec<EdgeRig>,
}

/// One rig in [`EdgeBus`].
#[derive(Debug, Clone, serde::Serialize)]
pub struct EdgeRig {
    /// Its id.
    pub id: String,
    /// Listed: its presence is fresh.
    pub online: bool,
    /// The server that holds it (its last presence).
    pub server: Option<String>,
    /// Where that server's runs are downloaded (`--public-url`), if it says.
    pub url: Option<String>,
    /// The edge has its status (a browser may connect).
    pub status: bool,
}

impl Edge {
    /// The edge of `state` (`Config::edge` and `Config::bus` set) with its NATS client
    /// connecting in the background (for ever: NATS not up yet is not an error, `GET /api/bus`
    /// says so). Must be called inside a tokio runtime.
    pub fn start(state: Arc<AppState>) -> anyhow::Result<Arc<Self>> {
        let cfg = state.cfg.clone();
        let (Some(edge), Some(bus)) = (&cfg.edge, &cfg.bus) else {
            anyhow::bail!("an edge needs Config::edge and Config::bus (--edge --nats URL)");
        };
        let subjects = Subjects::new(&bus.lab)?;
        let e = Arc::new(Self {
            mirrors: Mirrors::new(&edge.name, cfg.telemetry_capacity),
            name: edge.name.clone(),
            subjects,
            url: bus.url.clone(),
            client: OnceLock::new(),
            connected: AtomicBool::new(false),
            disconnects: AtomicU64::new(0),
            links: Mutex::default(),
            clients: AtomicUsize::new(0),
            state,
        });
        let weak = Arc::downgrade(&e);
        let events = weak.clone();
        let opts = bus
            .auth
            .options()?
            .name(format!("sea-edge {}", edge.name))
            .retry_on_initial_connect()
            .max_reconnects(None)
            .request_timeout(Some(REQUEST_TIMEOUT))
            .event_callback(move |ev| {
                let e = events.clone();
                async move {
                    if let Some(e) = e.upgrade() {
                        e.on_event(ev);
                    }
                }
            });
        tokio::spawn(run(weak, opts, bus.url.clone()));
        Ok(e)
    }

    fn log(&self, detail: &str) {
        self.state.pool.server_log("edge", detail);
    }

    fn on_event(&self, ev: async_nats::Event) {
        match ev {
            async_nats::Event::Connected => {
                self.connected.store(true, Relaxed);
                self.log(&format!(
                    "{}: connected to NATS {} (lab {})",
                    self.name,
                    self.url,
                    self.subjects.lab()
                ));
            }
            async_nats::Event::Disconnected => {
                self.connected.store(false, Relaxed);
                self.disconnects.fetch_add(1, Relaxed);
                self.log(&format!(
                    "{}: disconnected from NATS {}: viewers get nothing new, operators' commands fail until it is back",
                    self.name, self.url
                ));
            }
            async_nats::Event::Closed => self.connected.store(false, Relaxed),
            other => self.log(&format!("{}: NATS {other}", self.name)),
        }
    }

    /// Whether the NATS client is connected now.
    pub fn connected(&self) -> bool {
        self.connected.load(Relaxed)
            || self
                .client
                .get()
                .is_some_and(|c| c.connection_state() == async_nats::connection::State::Connected)
    }

    /// The state for `GET /api/bus`.
    pub fn bus(&self) -> EdgeBus {
        let now = Instant::now();
        let (messages, ignored) = self.mirrors.counts();
        EdgeBus {
            edge: self.name.clone(),
            url: self.url.clone(),
            lab: self.subjects.lab().to_string(),
            connected: self.connected(),
            disconnects: self.disconnects.load(Relaxed),
            messages,
            ignored,
            clients: self.clients.load(Relaxed),
            rigs: self
                .mirrors
                .all()
                .into_iter()
                .map(|m| {
                    let p = m.presence(now);
                    EdgeRig {
                        id: m.id.clone(),
                        online: p.is_some(),
                        server: p.as_ref().map(|p| p.server.clone()),
                        url: p.and_then(|p| p.url),
                        status: m.status().is_some(),
                    }
                })
                .collect(),
        }
    }

    /// Sends `req` to rig `rig`'s server and waits (at most [`REQUEST_TIMEOUT`]) for its reply;
    /// `Err` says why there is none (NATS down, no server holds the rig, timeout).
    pub async fn request(&self, rig: &str, req: &Request) -> Result<Reply, String> {
        let client = self
            .client
            .get()
            .ok_or_else(|| "the edge is not connected to NATS yet".to_string())?;
        let subject = self
            .subjects
            .rig(rig, Kind::Cmd)
            .map_err(|e| e.to_string())?;
        let body = serde_json::to_vec(req).map_err(|e| e.to_string())?;
        let reply = tokio::time::timeout(
            REQUEST_TIMEOUT + Duration::from_secs(1),
            client.request(subject, body.into()),
        )
        .await
        .map_err(|_| format!("no reply within {} s", REQUEST_TIMEOUT.as_secs()))?
        .map_err(|e| e.to_string())?;
        if reply.payload.len() > MAX_TRANSPORT_FRAME {
            return Err(format!("a reply of {} bytes", reply.payload.len()));
        }
        serde_json::from_slice(&reply.payload).map_err(|e| format!("a reply that is not one: {e}"))
    }

    fn links(&self) -> std::sync::MutexGuard<'_, HashMap<u64, Link>> {
        self.links.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Takes one bus message.
    fn take(&self, m: &async_nats::Message, now: Instant) {
        let Some((rig, kind)) = self
            .subjects
            .parse(m.subject.as_str())
            .filter(|(_, k)| *k != Kind::Cmd)
        else {
            return;
        };
        let Routed::Direct(d) = self
            .mirrors
            .take(&rig, kind, m.headers.as_ref(), &m.payload, now)
        else {
            return;
        };
        let links = self.links();
        let Some(link) = links.get(&d.client) else {
            return; // gone already
        };
        if let Some(f) = d.frame {
            // A full queue drops the frame: that connection's writer is lagging.
            let _ = link.tx.try_send(f);
        }
        if let Some(why) = d.close {
            link.kick.kick(&why);
        }
    }

    fn sweep(&self, now: Instant) {
        for change in self.mirrors.sweep(now) {
            match change {
                Listing::Appeared { rig, server } => self.log(&format!(
                    "{}: rig {rig} online (held by {server})",
                    self.name
                )),
                Listing::Gone { rig } => self.log(&format!(
                    "{}: rig {rig} offline (no presence for {} s)",
                    self.name,
                    sea_bus::remote::PRESENCE_EXPIRY.as_secs()
                )),
            }
        }
    }
}

/// Connects, subscribes to the lab and takes its messages until the edge is gone (the client
/// reconnects and subscribes again by itself).
async fn run(edge: Weak<Edge>, opts: async_nats::ConnectOptions, url: String) {
    use futures_util::StreamExt;
    let subject = match edge.upgrade() {
        Some(e) => e.subjects.everything(),
        None => return,
    };
    let client = match opts.connect(url.as_str()).await {
        Ok(c) => c,
        Err(e) => {
            // Only a bad URL or bad credentials get here (connecting itself is retried).
            if let Some(edge) = edge.upgrade() {
                edge.log(&format!("{}: cannot use NATS {url}: {e}", edge.name));
            }
            return;
        }
    };
    let mut sub = match client.subscribe(subject.clone()).await {
        Ok(s) => s,
        Err(e) => {
            if let Some(edge) = edge.upgrade() {
                edge.log(&format!(
                    "{}: cannot subscribe to {subject}: {e}",
                    edge.name
                ));
            }
            return;
        }
    };
    match edge.upgrade() {
        Some(e) => {
            let _ = e.client.set(client);
        }
        None => return,
    }
    let mut tick = tokio::time::interval(SWEEP_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            m = sub.next() => {
                let (Some(m), Some(e)) = (m, edge.upgrade()) else { return };
                e.take(&m, Instant::now());
            }
            _ = tick.tick() => {
                let Some(e) = edge.upgrade() else { return };
                e.sweep(Instant::now());
            }
        }
    }
}

/// The edge's HTTP surface: `/ws/ui`, the REST routes of [`http`], the page.
pub fn app(state: Arc<AppState>) -> anyhow::Result<axum::Router> {
    let edge = Edge::start(state.clone())?;
    Ok(http::router(edge, state))
}
