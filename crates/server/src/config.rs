//! Server configuration: tokens, directories, software limits, timeouts.

use sea_core::model::Params;
use sea_core::ControllerConfig;
use sea_protocol::ui::Limits;
use sea_protocol::{ErrorCode, ProtoError};
use std::hash::{BuildHasher, Hasher};
use std::path::PathBuf;
use std::time::Duration;

/// Everything the server needs to start.
#[derive(Debug, Clone)]
pub struct Config {
    /// Token that grants the operator role.
    pub operator_token: String,
    /// If set, viewers must present it.
    pub viewer_token: Option<String>,
    /// If set (the default: generated), the gateway must present it. `None` takes any gateway
    /// (tests of the protocol only; `sea-server` always has one).
    pub gateway_token: Option<String>,
    /// Per-rig gateway tokens, rig id -> token: a rig named here must present its own token
    /// (the pool's `gateway_token` is refused for it).
    pub rig_tokens: std::collections::BTreeMap<String, String>,
    /// The static admin token (the class service's admin routes; on `/ws/ui` an operator).
    pub admin_token: Option<String>,
    /// The class service's store (`sqlite://PATH`): `Some` runs the class service (queue,
    /// sessions, bookings, health checks) and closes every rig's lock to all but its session's
    /// user; `None` (the default) is the open lab, anyone with the operator token operates.
    pub database: Option<String>,
    /// Where runs are recorded (`<id>.csv` + `<id>.json`) and the audit log is appended.
    pub runs_dir: PathBuf,
    /// The built page.
    pub web_dir: PathBuf,
    /// Disk budget of the runs directory: the oldest finished runs are deleted (and the audit
    /// log says so) to stay under it, with room for the run that starts.
    pub runs_budget_bytes: u64,
    /// Free space a run leaves on the runs directory's disk: a run whose CSV would eat into it
    /// is stopped (`disk_budget`), as is one that would exceed `runs_budget_bytes`.
    pub runs_reserve_bytes: u64,
    /// The audit log's budget: `audit.log` and the rotated `audit.log.1` together take at most
    /// this ([`crate::audit_log`]).
    pub audit_budget_bytes: u64,
    /// Serve HTTPS/WSS with this certificate and key (every listener), instead of plain HTTP.
    pub tls: Option<crate::tls::TlsFiles>,
    /// Software limits (torque, link angle, velocity).
    pub limits: Limits,
    /// The rig's own model (its reference model, or one fitted to it by `sea identify`): every
    /// run's sampled loop must be stable on it, and on it with each of m1, m2 and k off by
    /// `rig_model_margin` either way, whatever nominal model the run's controller is designed on
    /// (`crate::runs::check_on_rig`).
    pub rig_model: Params,
    /// The relative margin on `rig_model` (0.1: every corner of +-10 % in m1, m2, k).
    pub rig_model_margin: f64,
    /// No measurement for this long while `ready`/`enabled` -> fault.
    pub stale: Duration,
    /// The control holder loses control after this long without a command.
    pub operator_idle: Duration,
    /// Controller used to hold position while enabled outside a run.
    pub hold: ControllerConfig,
    /// Nominal model of the hold controller.
    pub nominal: Params,
    /// A viewer whose send takes longer than this is dropped.
    pub viewer_send_timeout: Duration,
    /// Telemetry batches buffered per viewer before it counts as lagging.
    pub telemetry_capacity: usize,
    /// Print the audit log to stderr (through [`crate::logging::Log`], never blocking).
    pub log_stderr: bool,
    /// Where the log goes instead of stderr (tests).
    pub log_target: Option<crate::logging::LogTarget>,
    /// Most UI connections at once; more are refused with `busy`.
    pub max_clients: usize,
    /// Of `max_clients`, places only operators may take.
    pub operator_reserve: usize,
    /// TCP connections served at once (default: 1024, or less to stay 64 under the soft
    /// descriptor limit); see [`crate::listen`].
    pub max_connections: usize,
    /// Connections beyond `max_connections` that may only open `/ws/gateway`.
    pub gateway_reserve: usize,
    /// Connections one peer IP may hold.
    pub max_connections_per_ip: usize,
    /// A second listener that serves only `/ws/gateway` (a path no browser can crowd).
    pub gateway_addr: Option<std::net::SocketAddr>,
    /// An HTTP request's headers (and a keep-alive connection's next request) must arrive
    /// within this.
    pub header_read_timeout: Duration,
    /// Host names (besides IP literals and `localhost`) under which the server may be reached,
    /// e.g. the proxy's public name; other `Host` headers get `403` (DNS rebinding).
    pub allowed_hosts: Vec<String>,
    /// Page origins (besides the server's own) that may open `/ws/ui`, e.g.
    /// `https://lab.example.org` behind a proxy.
    pub allowed_origins: Vec<String>,
    /// The deadman's grace: nobody in control this long while ready/enabled (and no unattended
    /// run) -> run stopped, drive disabled.
    pub deadman_grace: Duration,
    /// Secret for per-user signed tokens ([`crate::tokens`]); `None`: only the static tokens.
    pub token_secret: Option<Vec<u8>>,
    /// The revocation list of signed tokens (default `<runs_dir>/revoked.txt`).
    pub revoked_file: Option<PathBuf>,
    /// A gateway connection must say hello within this.
    pub gateway_hello_timeout: Duration,
    /// A gateway connection that sends no measurement for this long is dropped (its slot freed).
    pub gateway_silence: Duration,
    /// Publish every rig's telemetry and events on this NATS bus (`--nats`, [`crate::bus_link`]).
    pub bus: Option<sea_bus::BusConfig>,
    /// Run as an edge (`--edge`, [`crate::edge`]): no rig, the page and viewers fed from the bus
    /// ([`Config::bus`] must be set), operators' commands sent to the rig's server.
    pub edge: Option<EdgeConfig>,
    /// Where this server's REST API is reachable from outside (`--public-url`), announced on the
    /// bus with each rig ([`sea_bus::remote::Presence`]) so edges can send run downloads here.
    pub public_url: Option<String>,
    /// An edge's operator not heard from for this long is removed ([`crate::remote`]; default
    /// [`sea_bus::remote::REMOTE_EXPIRY`]).
    pub remote_expiry: Duration,
}

/// An edge server's settings (`--edge`).
#[derive(Debug, Clone)]
pub struct EdgeConfig {
    /// The edge's name among the lab's edges (`--edge-name`, [`sea_bus::remote::valid_edge_name`]).
    pub name: String,
}

impl Config {
    /// The token the gateway of rig `id` must present: its own ([`Config::rig_tokens`]), else
    /// the pool's ([`Config::gateway_token`]); `None`: any gateway may connect.
    pub fn gateway_token_for(&self, id: &str) -> Option<&str> {
        self.rig_tokens
            .get(id)
            .or(self.gateway_token.as_ref())
            .map(String::as_str)
    }
}

/// A built-in experiment, without `sea_experiment::builtin`'s panic on a broken scenario file.
pub fn builtin(name: &str) -> Result<sea_core::Experiment, ProtoError> {
    sea_experiment::load_builtin(name).map_err(|e| {
        let msg = match e {
            sea_experiment::BuiltinError::Unknown { .. } => format!("experiment: {e}"),
            sea_experiment::BuiltinError::Invalid { .. } => e.to_string(),
        };
        ProtoError::new(ErrorCode::InvalidSettings, msg)
    })
}

impl Config {
    /// Defaults: generated operator token, `runs/`, `web/dist`, limits 0.2 N m, 3 rad, 300 rad/s,
    /// stale 250 ms, idle 300 s, the fig4 controller for holding, the bench of the paper (fig4's
    /// plant) as the rig's model with a 10 % margin.
    pub fn new() -> Self {
        let (hold, nominal, rig_model) = match builtin("fig4") {
            Ok(e) => (e.controller, e.nominal, e.plant.params),
            Err(_) => (
                ControllerConfig::default(),
                Params::default(),
                Params::default(),
            ),
        };
        Self {
            operator_token: generate_token(),
            viewer_token: None,
            gateway_token: Some(generate_token()),
            rig_tokens: Default::default(),
            admin_token: None,
            database: None,
            runs_dir: PathBuf::from("runs"),
            web_dir: PathBuf::from("web/dist"),
            runs_budget_bytes: 10 << 30,
            runs_reserve_bytes: 256 << 20,
            audit_budget_bytes: 64 << 20,
            tls: None,
            limits: Limits {
                torque_nm: 0.2,
                link_rad: 3.0,
                velocity_rad_s: 300.0,
            },
            rig_model,
            rig_model_margin: 0.1,
            stale: Duration::from_millis(250),
            operator_idle: Duration::from_secs(300),
            hold,
            nominal,
            viewer_send_timeout: Duration::from_secs(2),
            telemetry_capacity: 64,
            log_stderr: true,
            log_target: None,
            max_clients: 256,
            operator_reserve: 16,
            max_connections: crate::listen::fd_budget(4).unwrap_or(1024).min(1024),
            gateway_reserve: 4,
            max_connections_per_ip: 256,
            gateway_addr: None,
            header_read_timeout: Duration::from_secs(10),
            allowed_hosts: Vec::new(),
            allowed_origins: Vec::new(),
            deadman_grace: Duration::from_secs(5),
            token_secret: None,
            revoked_file: None,
            gateway_hello_timeout: Duration::from_secs(5),
            gateway_silence: Duration::from_secs(2),
            bus: None,
            edge: None,
            public_url: None,
            remote_expiry: sea_bus::remote::REMOTE_EXPIRY,
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Self::new()
    }
}

/// 128 random bits as hex, from the OS-seeded keys of `RandomState` (no extra dependency).
pub fn generate_token() -> String {
    let word = || {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u128(
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap_or_default()
                .as_nanos(),
        );
        h.finish()
    };
    format!("{:016x}{:016x}", word(), word())
}

/// Compares tokens without an early exit (no timing side channel on the content).
pub fn token_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let mut diff = a.len() ^ b.len();
    for i in 0..a.len().max(b.len()) {
        diff |= (*a.get(i).unwrap_or(&0) ^ *b.get(i).unwrap_or(&0)) as usize;
    }
    diff == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens() {
        let (a, b) = (generate_token(), generate_token());
        assert_eq!(a.len(), 32);
        assert_ne!(a, b);
        assert!(token_eq(&a, &a.clone()));
        assert!(!token_eq(&a, &b));
        assert!(!token_eq("abc", "abcd"));
    }
}
