//! # sea-server
//!
//! ## What the server must never do
//!
//! - send torque without a valid gateway session, an armed and enabled drive and a controller
//!   whose every value is finite and within the limits: anything else answers zero torque;
//! - leave fault except by an operator's `reset`;
//! - block the loop on anything: a viewer, the recorder, the disk, the log, a lock held across an
//!   await (the rig's lock is held for microseconds; samples leave through a queue);
//! - trust a message: every frame is size-limited, rate-limited and parsed into a typed message
//!   before it reaches the rig, every token compared in constant time;
//! - let a viewer change anything, or a flood of viewers lock an operator out;
//! - lose a recorded sample the loop processed (the crash journal holds what the CSV lacks).
//!
//! The remote lab's server: serves the page, holds a pool of rigs (one per gateway on
//! `/ws/gateway`, named by its hello), answers each rig's measurements with the torque of its
//! own `sea_core::Controller`, runs each rig's drive state machine, lets operators control and
//! anyone watch (`/ws/ui?rig=ID`), records every sample of every run to CSV (per rig, under
//! `<runs>/<rig-id>/`), and offers a small REST API. Protocol: `docs/protocol.md`; operation:
//! `docs/server.md`.
//!
//! ## Shape
//!
//! Imports run one way, from the front door to the leaves:
//! `lib` -> `ws_gateway` / `ws_ui` / `foxglove` / `http` -> `state` (the server's state and
//! supervisor) -> `pool` (the rigs: one [`pool::RigSlot`] each, with its tasks) -> `drive` (one
//! rig's loop: [`drive::Rig`], its state machine
//! [`drive::machine`]; no tokio, no axum) and `recorder`
//! -> `flow` (what leaves the loop, plain data), `run_files`, `clock`. The client registry's
//! WebSocket side is [`clients`]. Tests drive [`app`] on port 0 with a real client.

pub mod audit_log;
pub mod blackbox;
pub mod bus_link;
pub mod class;
pub mod clients;
pub mod clock;
pub mod config;
pub mod drive;
pub mod edge;
pub mod flow;
pub mod foxglove;
pub mod guard;
pub mod http;
pub mod listen;
pub mod logging;
pub mod mcap_sink;
pub mod operator_lock;
pub mod pool;
pub mod recorder;
pub mod recorder_ring;
pub mod refusals;
pub mod remote;
pub mod retention;
pub mod run_files;
pub mod runs;
pub mod state;
pub mod tls;
pub mod tokens;
pub mod ws_gateway;
pub mod ws_ui;

pub use config::Config;

pub use clients::Frame;
pub use clock::unix_ms;
pub use state::{AppState, FLOW_POLL};

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

/// The whole HTTP surface: WebSockets, REST, static page.
pub fn app(state: Arc<AppState>) -> axum::Router {
    use axum::routing::get;
    let web = http::static_service(&state.cfg.web_dir);
    // Lab data: the same access rule as /ws/ui.
    let mut data = axum::Router::new()
        .route("/api/status", get(http::status))
        .route("/api/bus", get(http::bus))
        .route("/api/runs", get(http::runs))
        .route("/api/runs/{file}", get(http::run_file))
        .route("/ws/foxglove", get(foxglove::handler));
    // The pool's list: the class service's (with sessions and health) when it runs.
    let class = state.class.get().map(|svc| {
        sea_class::http::router(svc.clone(), class::auth(&state)).layer(
            axum::middleware::from_fn_with_state(state.clone(), http::require_viewer_for_rigs),
        )
    });
    if class.is_none() {
        data = data.route("/api/rigs", get(http::rigs));
    }
    let data = data.route_layer(axum::middleware::from_fn_with_state(
        state.clone(),
        http::require_viewer,
    ));
    let mut router = axum::Router::new()
        .route("/ws/gateway", get(ws_gateway::handler))
        .route("/ws/ui", get(ws_ui::handler))
        .route("/api/health", get(http::health))
        .route("/api/experiments", get(http::experiments))
        .merge(data);
    if let Some(class) = class {
        router = router.merge(class.with_state(()));
    }
    router
        .fallback_service(web)
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            guard::check_request,
        ))
        .with_state(state)
}

/// Serves [`app`] (an edge: [`edge::app`]) on `listener` (TCP_NODELAY, the limits of [`listen`]) until `shutdown`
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
    let tls = state.tls.clone();
    // An edge (`Config::edge`) serves its own app: no rig, no gateways.
    let router = if state.cfg.edge.is_some() {
        edge::app(state).map_err(std::io::Error::other)?
    } else {
        app(state)
    };
    listen::serve(listener, router, limits, stats, shutdown, tls).await
}

/// Serves only `/ws/gateway` on `listener` (the gateway's own port, `Config::gateway_addr`):
/// at most 4 connections, no browser routes, plain `ws://` even when the main listener has TLS.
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
    // Plain even with TLS on the main listener: sea-gateway speaks ws:// only, and this port is
    // meant for loopback or the rig's own network.
    let tls = None;
    let stats = state.gateway_conns.clone();
    let router = axum::Router::new()
        .route("/ws/gateway", axum::routing::get(ws_gateway::handler))
        .with_state(state);
    listen::serve(listener, router, limits, stats, std::future::pending(), tls).await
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
