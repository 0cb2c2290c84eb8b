//! Shared state and the server's own background work: what is the server's (configuration,
//! connection counters, failed-authentication throttles, refusals, revoked tokens, TLS) and the
//! pool of rigs ([`crate::pool`], each rig with its own loop state and tasks), and the server's
//! supervisor (periodic refusal summaries, signed-token expiry and revocation across the pool).
//! It must never hold a lock across an await or do blocking work on the runtime.

use crate::clock::unix_ms;
use crate::pool::{Pool, RigSlot, Shared};
use crate::{guard, listen, tokens, Config};
use std::net::IpAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

pub use crate::pool::FLOW_POLL;

/// Shared server state.
pub struct AppState {
    /// Configuration.
    pub cfg: Arc<Config>,
    /// The rigs.
    pub pool: Pool,
    /// TCP connection counters of the accept loop.
    pub conns: Arc<listen::ConnStats>,
    /// ... and of the gateway's own listener (`Config::gateway_addr`).
    pub gateway_conns: Arc<listen::ConnStats>,
    /// Failed authentications of the UI and REST tokens.
    pub auth: Mutex<guard::AuthThrottle>,
    /// Failed authentications of the gateway tokens (their own throttle: a wrong UI hello never
    /// holds a gateway back).
    pub gateway_auth: Mutex<guard::AuthThrottle>,
    /// Host/Origin refusals since the last summary.
    refusals: Mutex<crate::refusals::Refusals>,
    /// Revoked signed tokens.
    pub revoked: Mutex<tokens::Revoked>,
    /// TLS for every listener (`Config::tls`).
    pub tls: Option<tokio_rustls::TlsAcceptor>,
    /// Client ids, unique across the pool.
    next_client: AtomicU64,
    /// The NATS publisher (`Config::bus`), if any: every rig publishes on it
    /// ([`crate::bus_link`]).
    pub bus: Option<Arc<sea_bus::Publisher>>,
    /// The class service (`Config::database`): queue, sessions, bookings, health checks.
    pub class: std::sync::OnceLock<Arc<sea_class::Service>>,
    /// Edges' operators on this server's rigs (`Config::bus`, not an edge): [`crate::remote`].
    pub remote: std::sync::OnceLock<Arc<crate::remote::Remote>>,
}

impl AppState {
    /// Builds the state and starts its background work (the audit log's thread, the pool with
    /// the rigs recorded before, each with its tasks, the server's supervisor). Must be called
    /// inside a tokio runtime.
    pub fn start(cfg: Config) -> anyhow::Result<Arc<Self>> {
        let cfg = Arc::new(cfg);
        let tls = cfg.tls.as_ref().map(crate::tls::acceptor).transpose()?;
        let log = crate::logging::Log::start(crate::logging::target_of(&cfg));
        if let Err(e) = std::fs::create_dir_all(&cfg.runs_dir) {
            log.line(format!(
                "cannot create runs dir {}: {e}",
                cfg.runs_dir.display()
            ));
        }
        let audit =
            crate::audit_log::spawn(cfg.runs_dir.clone(), cfg.audit_budget_bytes, log.clone());
        // An edge publishes nothing: its own client only listens (and asks, `crate::edge`).
        let bus = cfg
            .bus
            .clone()
            .filter(|_| cfg.edge.is_none())
            .map(sea_bus::Publisher::spawn)
            .transpose()?
            .map(Arc::new);
        let pool = Pool::start(Shared {
            cfg: cfg.clone(),
            log,
            audit,
            bus: bus.clone(),
        })?;
        let state = Arc::new(Self {
            cfg,
            pool,
            conns: Arc::default(),
            gateway_conns: Arc::default(),
            auth: Mutex::default(),
            gateway_auth: Mutex::default(),
            refusals: Mutex::default(),
            revoked: Mutex::default(),
            tls,
            bus,
            next_client: AtomicU64::new(1),
            class: std::sync::OnceLock::new(),
            remote: std::sync::OnceLock::new(),
        });
        if let Some(url) = state.cfg.database.clone() {
            let svc = crate::class::start(&state, &url)?;
            let _ = state.class.set(svc);
        }
        if let Some(r) = crate::remote::start(&state) {
            let _ = state.remote.set(r);
        }
        tokio::spawn(supervisor(Arc::downgrade(&state)));
        Ok(state)
    }

    /// The rig a request without `?rig=` gets ([`Pool::resolve`]), or the vacant slot when
    /// that names none: for tests and benchmarks of a one-rig server.
    pub fn rig(&self) -> Arc<RigSlot> {
        self.pool
            .resolve(None)
            .unwrap_or_else(|_| self.pool.slots().pop().expect("the vacant slot"))
    }

    /// The Host/Origin refusals not yet summed up.
    pub fn refusals(&self) -> MutexGuard<'_, crate::refusals::Refusals> {
        self.refusals.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Checks `token_ok` for a peer under the failed-authentication throttle of its credential
    /// (`what == "gateway"`: the gateway token's; else the UI and REST tokens'): a peer that
    /// failed too often lately, or (when it `presented` a token) any peer when all together did,
    /// is refused (`rate_limited`) whatever it presents; a failure is counted and logged
    /// (`auth_failed`, with the peer and what it tried to open).
    pub fn authenticate<R>(
        &self,
        peer: Option<IpAddr>,
        what: &str,
        presented: bool,
        check: impl FnOnce() -> Result<R, sea_protocol::ProtoError>,
    ) -> Result<R, sea_protocol::ProtoError> {
        let now = Instant::now();
        let throttle = if what == "gateway" {
            &self.gateway_auth
        } else {
            &self.auth
        };
        let lock = || throttle.lock().unwrap_or_else(|p| p.into_inner());
        lock().check(peer, now, presented)?;
        let r = check();
        if r.is_err() {
            lock().failed(peer, now, presented);
            let from = peer.map_or("?".to_string(), |p| p.to_string());
            self.pool
                .server_log("auth_failed", &format!("{what} from {from}"));
        }
        r
    }

    /// The revocation list's path.
    pub fn revoked_path(&self) -> std::path::PathBuf {
        self.cfg
            .revoked_file
            .clone()
            .unwrap_or_else(|| self.cfg.runs_dir.join("revoked.txt"))
    }

    /// Verifies a signed token (`None` if `token` is not one or no secret is configured).
    pub fn signed(&self, token: &str) -> Option<Result<tokens::Claims, tokens::TokenError>> {
        let secret = self.cfg.token_secret.as_deref()?;
        if !token.starts_with(tokens::PREFIX) {
            return None;
        }
        let revoked = self.revoked.lock().unwrap_or_else(|p| p.into_inner());
        Some(tokens::verify(secret, token, unix_ms() / 1000, |j| {
            revoked.contains(j)
        }))
    }

    /// A fresh client id.
    pub fn next_client_id(&self) -> u64 {
        self.next_client.fetch_add(1, Ordering::Relaxed)
    }
}

/// Every second: the bus's state when it changed; the Host/Origin refusals summed up; with signed tokens, a changed revocation
/// list is read and expired or revoked tokens' connections are dropped on every rig.
async fn supervisor(state: std::sync::Weak<AppState>) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut bus_up: Option<bool> = None;
    loop {
        tick.tick().await;
        let Some(s) = state.upgrade() else { return };
        if let Some(bus) = &s.bus {
            // The bus's state changes go to the log (no rig ever waits for the bus).
            let b = bus.status();
            if Some(b.connected) != bus_up {
                bus_up = Some(b.connected);
                let detail = if b.connected {
                    format!("connected to {} (lab {})", b.url, b.lab)
                } else {
                    format!(
                        "not connected to {} ({}); {} messages dropped so far",
                        b.url,
                        b.last_error.as_deref().unwrap_or("no answer"),
                        b.dropped
                    )
                };
                s.pool.server_log("bus", &detail);
            }
        }
        let summary = s.refusals().summary(Instant::now());
        if let Some(line) = summary {
            s.pool.server_log("refused_requests", &line);
        }
        if s.cfg.token_secret.is_some() {
            let path = s.revoked_path();
            let r = tokio::task::spawn_blocking({
                let s = s.clone();
                move || {
                    let mut r = s.revoked.lock().unwrap_or_else(|p| p.into_inner());
                    r.reload(&path);
                }
            });
            let _ = r.await;
            let now_s = unix_ms() / 1000;
            let revoked = s
                .revoked
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .snapshot();
            for slot in s.pool.slots() {
                slot.with_rig(|c| c.drop_tokens(now_s, |j| revoked.contains(j)));
            }
        }
    }
}
