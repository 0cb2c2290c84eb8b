//! # sea-server
//!
//! The remote lab's server: serves the page, accepts one gateway (`/ws/gateway`) whose
//! measurements it answers with the torque of the one `sea_core::Controller`, runs the drive
//! state machine, lets operators control and anyone watch (`/ws/ui`), records every sample of
//! every run to CSV, and offers a small REST API. Protocol: `docs/protocol.md`; operation:
//! `docs/server.md`.
//!
//! Shape: state in an `Arc<AppState>`; the loop state ([`drive::Core`]) behind one mutex that is
//! held for microseconds; samples leave the loop through an unbounded channel to a telemetry task
//! (batches of 50, serialised once, fanned out by a broadcast channel) and a recorder thread.
//! Tests drive [`app`] on port 0 with a real client.

pub mod config;
pub mod control;
pub mod drive;
pub mod http;
pub mod listen;
pub mod logging;
pub mod recorder;
pub mod runs;
pub mod ws_gateway;
pub mod ws_ui;

pub use config::Config;

use drive::{Core, Flow};
use sea_protocol::ui::{Batch, LoopSample, ServerToUi};
use sea_protocol::BATCH_LEN;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// A serialised text frame, shared between receivers without copying.
pub type Frame = axum::extract::ws::Utf8Bytes;

/// Milliseconds since the Unix epoch.
pub fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_millis() as u64
}

/// Shared server state.
pub struct AppState {
    /// Configuration.
    pub cfg: Arc<Config>,
    core: Mutex<Core>,
    /// Serialised telemetry batches.
    pub telemetry: broadcast::Sender<Frame>,
    /// Serialised events (status, log, run_ended) for every UI client.
    pub events: broadcast::Sender<Frame>,
    /// TCP connection counters of the accept loop.
    pub conns: Arc<listen::ConnStats>,
    next_client: AtomicU64,
}

impl AppState {
    /// Builds the state and starts its background work (recorder thread, telemetry task,
    /// supervisor task). Must be called inside a tokio runtime.
    pub fn start(cfg: Config) -> anyhow::Result<Arc<Self>> {
        let cfg = Arc::new(cfg);
        let (telemetry, _) = broadcast::channel(cfg.telemetry_capacity.max(1));
        let (events, _) = broadcast::channel(1024);
        let core = Core::new(cfg.clone())?;
        let log = core.logger().clone();
        let state = Arc::new(Self {
            cfg: cfg.clone(),
            core: Mutex::new(core),
            telemetry,
            events,
            conns: Arc::default(),
            next_client: AtomicU64::new(1),
        });
        let rec = recorder::spawn(cfg.runs_dir.clone(), state.events.clone(), log);
        tokio::spawn(flow_task(
            Arc::downgrade(&state),
            state.telemetry.clone(),
            rec,
        ));
        tokio::spawn(supervisor(Arc::downgrade(&state)));
        Ok(state)
    }

    /// Locks the loop state (never held across an await).
    pub fn core(&self) -> MutexGuard<'_, Core> {
        self.core.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `f` on the loop state, then broadcasts the events it produced (outside the lock).
    pub fn with_core<R>(&self, f: impl FnOnce(&mut Core) -> R) -> R {
        let (r, events, status) = {
            let mut c = self.core();
            let r = f(&mut c);
            let (events, changed) = c.take_events();
            (r, events, changed.then(|| c.status()))
        };
        for e in &events {
            self.publish(e);
        }
        if let Some(s) = status {
            self.publish(&ServerToUi::Status(s));
        }
        r
    }

    /// Serialises once and sends to every UI client.
    pub fn publish(&self, msg: &ServerToUi) {
        if let Ok(t) = serde_json::to_string(msg) {
            let _ = self.events.send(Frame::from(t));
        }
    }

    /// A fresh client id.
    pub fn next_client_id(&self) -> u64 {
        self.next_client.fetch_add(1, Ordering::Relaxed)
    }
}

/// Every [`FLOW_POLL`]: drains the loop's queue, batches samples for the viewers and forwards run
/// samples to the recorder, in loop order.
async fn flow_task(
    state: std::sync::Weak<AppState>,
    telemetry: broadcast::Sender<Frame>,
    rec: std::sync::mpsc::Sender<recorder::RecMsg>,
) {
    let mut buf: Vec<LoopSample> = Vec::with_capacity(BATCH_LEN);
    let mut run: Option<String> = None;
    let flush = |buf: &mut Vec<LoopSample>, run: &Option<String>| {
        if !buf.is_empty() {
            let msg = ServerToUi::Telemetry(Batch::from_samples(run.clone(), buf));
            if let Ok(t) = serde_json::to_string(&msg) {
                let _ = telemetry.send(Frame::from(t));
            }
            buf.clear();
        }
    };
    let mut tick = tokio::time::interval(FLOW_POLL);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut items: Vec<Flow> = Vec::with_capacity(1024);
    loop {
        tick.tick().await;
        match state.upgrade() {
            Some(s) => s.core().take_flow(&mut items),
            None => return,
        }
        for f in items.drain(..) {
            match f {
                Flow::Record(r) => {
                    buf.push(r.sample);
                    if run.is_some() {
                        let _ = rec.send(recorder::RecMsg::Record(r));
                    }
                    if buf.len() >= BATCH_LEN {
                        flush(&mut buf, &run);
                    }
                }
                Flow::RunStart(meta) => {
                    flush(&mut buf, &run);
                    run = Some(meta.id.clone());
                    let _ = rec.send(recorder::RecMsg::Start(meta));
                }
                Flow::RunEnd {
                    id,
                    reason,
                    samples,
                } => {
                    flush(&mut buf, &run);
                    run = None;
                    let _ = rec.send(recorder::RecMsg::End {
                        id,
                        reason,
                        samples,
                    });
                }
                Flow::Audit(line) => {
                    let _ = rec.send(recorder::RecMsg::Audit(line));
                }
            }
        }
    }
}

/// How often the telemetry task drains the loop's queue.
pub const FLOW_POLL: Duration = Duration::from_millis(5);

/// Every 50 ms: stale measurements and idle operators; every 500 ms: a status broadcast.
async fn supervisor(state: std::sync::Weak<AppState>) {
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut n = 0u64;
    loop {
        tick.tick().await;
        let Some(s) = state.upgrade() else { return };
        s.with_core(|c| c.supervise(Instant::now()));
        n += 1;
        if n.is_multiple_of(10) {
            let st = {
                let mut c = s.core();
                c.roll_rtt();
                c.status()
            };
            s.publish(&ServerToUi::Status(st));
        }
    }
}

/// The whole HTTP surface: WebSockets, REST, static page.
pub fn app(state: Arc<AppState>) -> axum::Router {
    use axum::routing::get;
    let web = http::static_service(&state.cfg.web_dir);
    // Lab data: the same access rule as /ws/ui.
    let data = axum::Router::new()
        .route("/api/status", get(http::status))
        .route("/api/runs", get(http::runs))
        .route("/api/runs/{file}", get(http::run_file))
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            http::require_viewer,
        ));
    axum::Router::new()
        .route("/ws/gateway", get(ws_gateway::handler))
        .route("/ws/ui", get(ws_ui::handler))
        .route("/api/health", get(http::health))
        .route("/api/experiments", get(http::experiments))
        .merge(data)
        .fallback_service(web)
        .with_state(state)
}

/// Serves [`app`] on `listener` (TCP_NODELAY, the limits of [`listen`]) until `shutdown`
/// resolves.
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: Arc<AppState>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let limits = listen::ListenLimits {
        max_connections: state.cfg.max_connections,
        gateway_reserve: state.cfg.gateway_reserve,
        max_per_ip: state.cfg.max_connections_per_ip,
        header_read_timeout: state.cfg.header_read_timeout,
    };
    let stats = state.conns.clone();
    listen::serve(listener, app(state), limits, stats, shutdown).await
}

/// Serves only `/ws/gateway` on `listener` (the gateway's own port, `Config::gateway_addr`):
/// at most 4 connections, no browser routes.
pub async fn serve_gateway_port(
    listener: tokio::net::TcpListener,
    state: Arc<AppState>,
) -> std::io::Result<()> {
    let limits = listen::ListenLimits {
        max_connections: 4,
        gateway_reserve: 0,
        max_per_ip: 4,
        header_read_timeout: state.cfg.header_read_timeout,
    };
    let router = axum::Router::new()
        .route("/ws/gateway", axum::routing::get(ws_gateway::handler))
        .with_state(state);
    listen::serve(
        listener,
        router,
        limits,
        Arc::default(),
        std::future::pending(),
    )
    .await
}

/// A server on its own thread and runtime (2 workers), for tests and benchmarks. Dropping or
/// [`ServerHandle::stop`] ends the runtime: every connection is cut, as if the process died.
pub struct ServerHandle {
    /// Bound address.
    pub addr: SocketAddr,
    /// The gateway's own listener, if `Config::gateway_addr` was set.
    pub gateway_addr: Option<SocketAddr>,
    /// The operator token in use.
    pub operator_token: String,
    /// The gateway token in use (`None`: the server takes any gateway).
    pub gateway_token: Option<String>,
    /// The state (for inspection).
    pub state: Arc<AppState>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ServerHandle {
    /// Starts a server on `addr` (use port 0 for a free port).
    pub fn spawn(cfg: Config, addr: SocketAddr) -> anyhow::Result<Self> {
        let (tx, rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let token = cfg.operator_token.clone();
        let gateway_token = cfg.gateway_token.clone();
        let thread = std::thread::Builder::new()
            .name("sea-server".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(2)
                    .thread_name("sea-srv-worker")
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        let _ = tx.send(Err(anyhow::Error::from(e)));
                        return;
                    }
                };
                rt.block_on(async move {
                    let started = async {
                        let listener = tokio::net::TcpListener::bind(addr).await?;
                        let gw = match cfg.gateway_addr {
                            Some(a) => Some(tokio::net::TcpListener::bind(a).await?),
                            None => None,
                        };
                        let state = AppState::start(cfg)?;
                        anyhow::Ok((listener, gw, state))
                    }
                    .await;
                    match started {
                        Ok((listener, gw, state)) => {
                            let local = listener.local_addr().expect("bound");
                            let gw_local = gw.as_ref().and_then(|l| l.local_addr().ok());
                            if let Some(gw) = gw {
                                tokio::spawn(serve_gateway_port(gw, state.clone()));
                            }
                            let _ = tx.send(Ok((local, gw_local, state.clone())));
                            let server =
                                tokio::spawn(serve(listener, state, std::future::pending()));
                            let _ = stop_rx.await;
                            server.abort();
                        }
                        Err(e) => {
                            let _ = tx.send(Err(e));
                        }
                    }
                });
                rt.shutdown_timeout(Duration::from_secs(1));
            })?;
        let (addr, gateway_addr, state) = rx.recv()??;
        Ok(Self {
            addr,
            gateway_addr,
            operator_token: token,
            gateway_token,
            state,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// `ws://addr/ws/gateway`.
    pub fn gateway_url(&self) -> String {
        format!("ws://{}/ws/gateway", self.addr)
    }

    /// `ws://addr/ws/ui`.
    pub fn ui_url(&self) -> String {
        format!("ws://{}/ws/ui", self.addr)
    }

    /// Stops the server and cuts every connection.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}
