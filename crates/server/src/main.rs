//! `sea-server`: the remote lab's server. See `docs/server.md`.

use anyhow::{bail, Context};
use clap::Parser;
use sea_server::{AppState, Config};
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// Prints a line to stdout; a closed stdout is not a reason to stop.
macro_rules! say {
    ($($t:tt)*) => {{
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// The remote lab's server: the page, the gateway's loop, operators and viewers, recordings.
#[derive(Debug, Parser)]
#[command(name = "sea-server", version)]
#[command(
    after_help = "environment: SEA_OPERATOR_TOKEN, SEA_GATEWAY_TOKEN (else generated ones \
are printed), SEA_VIEWER_TOKEN (else anyone may watch), SEA_ADMIN_TOKEN (the class service's \
admin; else none)"
)]
struct Args {
    /// Admin commands (signed tokens); without one, the server runs.
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Secret for per-user signed tokens (at least 16 bytes); enables them.
    #[arg(long, value_name = "FILE")]
    token_secret_file: Option<PathBuf>,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: SocketAddr,
    /// Also serve `/ws/gateway`, and only that, on this address: a path for the rig that no
    /// browser connection can crowd (bind it to loopback or the rig's network).
    #[arg(long, value_name = "ADDR")]
    gateway_addr: Option<SocketAddr>,
    /// A host name the server may be reached under (besides IP literals and localhost), e.g. the
    /// proxy's public name; repeatable. Other Host headers get 403 (DNS rebinding).
    #[arg(long, value_name = "NAME")]
    allowed_host: Vec<String>,
    /// A page origin besides the server's own that may use it, e.g. https://lab.example.org;
    /// repeatable.
    #[arg(long, value_name = "ORIGIN")]
    allowed_origin: Vec<String>,
    /// Serve HTTPS/WSS with this PEM certificate chain (with --tls-key). The gateway then
    /// connects on --gateway-addr (plain ws://: sea-gateway has no TLS client).
    #[arg(long, value_name = "PEM", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "PEM", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// The built page.
    #[arg(long, default_value = "web/dist", value_name = "DIR")]
    web_dir: PathBuf,
    /// Where runs and the audit log are written.
    #[arg(long, default_value = "runs", value_name = "DIR")]
    runs_dir: PathBuf,
    /// Disk budget of the runs directory; the oldest finished runs are deleted to stay under it.
    #[arg(long, default_value_t = 10 * 1024, value_name = "MB")]
    runs_budget_mb: u64,
    /// Free disk space a run must leave; a run that would use it is stopped (disk_budget).
    #[arg(long, default_value_t = 256, value_name = "MB")]
    runs_reserve_mb: u64,
    /// Disk budget of the audit log (audit.log and the rotated audit.log.1 together).
    #[arg(long, default_value_t = 64, value_name = "MB")]
    audit_budget_mb: u64,
    /// Read the operator token from FILE.
    #[arg(long, value_name = "FILE")]
    operator_token_file: Option<PathBuf>,
    /// Read the pool's gateway token from FILE (any rig without its own token presents it).
    #[arg(long, value_name = "FILE")]
    gateway_token_file: Option<PathBuf>,
    /// Read the static admin token from FILE (or SEA_ADMIN_TOKEN): the class service's admin
    /// routes; an operator on /ws/ui.
    #[arg(long, value_name = "FILE")]
    admin_token_file: Option<PathBuf>,
    /// Run the class service (queue, sessions, bookings, health checks; docs/server.md, "The
    /// class service"): every rig's operator lock is then only for its session's user. On by
    /// itself with an admin token or --database.
    #[arg(long)]
    class: bool,
    /// The class service's store (implies --class); default sqlite://<runs-dir>/lab.sqlite.
    #[arg(long, value_name = "URL")]
    database: Option<String>,
    /// Rig NAME's own gateway token, read from FILE; repeatable. That rig's gateway must present
    /// it (the pool's token is refused for it). A file, not the token: arguments show in `ps`.
    #[arg(long, value_name = "NAME=FILE", value_parser = parse_rig_token)]
    rig_token_file: Vec<(String, PathBuf)>,
    /// Fault after this long without a measurement while ready/enabled.
    #[arg(long, default_value_t = 250, value_name = "MS")]
    stale_ms: u64,
    /// The control holder loses control after this long without a command.
    #[arg(long, default_value_t = 300, value_name = "S")]
    operator_idle_s: u64,
    /// Software torque limit.
    #[arg(long, value_name = "NM")]
    max_torque: Option<f64>,
    /// Software link-angle limit.
    #[arg(long, value_name = "RAD")]
    max_link_rad: Option<f64>,
    /// Software velocity limit.
    #[arg(long, value_name = "RAD_S")]
    max_velocity: Option<f64>,
    /// The rig's own model, a JSON object {"m1","m2","k","b1","b2"} (SI: its reference model,
    /// or the one `sea identify` fitted); every run must be stable on it (default: the bench of
    /// the paper, fig4's plant).
    #[arg(long, value_name = "FILE")]
    rig_model: Option<PathBuf>,
    /// Relative margin on --rig-model: runs must be stable with m1, m2 and k off by this much.
    #[arg(long, default_value_t = 0.1, value_name = "FRACTION")]
    rig_model_margin: f64,
    /// No log on stderr (the audit log in the runs directory is still written).
    #[arg(long)]
    quiet: bool,
    /// Publish every rig's telemetry and events on this NATS server (docs/scale.md), e.g.
    /// nats://127.0.0.1:4222. Credentials: --nats-credentials, or SEA_NATS_USER with
    /// SEA_NATS_PASSWORD, or SEA_NATS_NKEY.
    #[arg(long, value_name = "URL")]
    nats: Option<String>,
    /// The lab's name on the bus (subjects sea.<LAB>.<rig>.<kind>).
    #[arg(long, default_value = "lab", value_name = "LAB", requires = "nats")]
    nats_lab: String,
    /// A NATS credentials file: user=/password= lines, an NKey seed, or a .creds file.
    #[arg(long, value_name = "FILE", requires = "nats")]
    nats_credentials: Option<PathBuf>,
    /// Run as an edge: no rig and no gateways; the page, viewers fed from --nats, operators'
    /// commands sent to the rig's server over NATS (docs/scale.md).
    #[arg(long, requires = "nats")]
    edge: bool,
    /// The edge's name among the lab's edges (1..32 of A-Z a-z 0-9 _ -; default edge-<port>).
    #[arg(long, value_name = "NAME", requires = "edge")]
    edge_name: Option<String>,
    /// Where this server's REST API is reachable from outside (e.g. http://rig-a.lab:8080/),
    /// announced on the bus so edges can send run downloads here.
    #[arg(long, value_name = "URL", requires = "nats")]
    public_url: Option<String>,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    /// Per-user signed tokens (docs/server.md, "Per-user tokens").
    Token {
        #[command(subcommand)]
        cmd: TokenCmd,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum RoleArg {
    Operator,
    Viewer,
}

#[derive(Debug, clap::Subcommand)]
enum TokenCmd {
    /// Prints a new signed token (and its id, for revocation).
    Issue {
        /// The server's secret.
        #[arg(long, value_name = "FILE")]
        secret_file: PathBuf,
        /// Role it grants.
        #[arg(long, value_enum)]
        role: RoleArg,
        /// The holder's name, shown to everyone.
        #[arg(long)]
        name: String,
        /// Valid for this long from --not-before: 90s, 30m, 2h, 7d (or seconds); at most 90d.
        #[arg(long, default_value = "2h", value_parser = sea_server::tokens::parse_validity)]
        valid_for: u64,
        /// Not valid before this Unix time, s (default now).
        #[arg(long, value_name = "UNIX_S")]
        not_before: Option<u64>,
        /// The holder's group (the class service's policies; default `default`).
        #[arg(long, value_name = "NAME")]
        group: Option<String>,
        /// The token may use the class service's admin routes.
        #[arg(long)]
        admin: bool,
    },
    /// Revokes a token by its id: the server drops its connections within a second.
    Revoke {
        /// The id `issue` printed.
        jti: String,
        /// The server's runs directory (the list is `<runs-dir>/revoked.txt`).
        #[arg(long, default_value = "runs", value_name = "DIR")]
        runs_dir: PathBuf,
    },
    /// Writes a new random secret (32 bytes, hex) to FILE, readable by the owner only.
    Secret {
        /// Where.
        file: PathBuf,
    },
}

fn read_secret(f: &PathBuf) -> anyhow::Result<Vec<u8>> {
    let s = read_token(f)?.into_bytes();
    if s.len() < sea_server::tokens::MIN_SECRET {
        bail!(
            "{}: the secret must have at least {} bytes",
            f.display(),
            sea_server::tokens::MIN_SECRET
        );
    }
    Ok(s)
}

fn token_cmd(cmd: TokenCmd) -> anyhow::Result<()> {
    use sea_server::tokens;
    match cmd {
        TokenCmd::Issue {
            secret_file,
            role,
            name,
            valid_for,
            not_before,
            group,
            admin,
        } => {
            sea_protocol::limits::text("name", &name, 64)
                .map_err(|e| anyhow::anyhow!("{}", e.message))?;
            if let Some(g) = &group {
                sea_protocol::limits::text("group", g, 64)
                    .map_err(|e| anyhow::anyhow!("{}", e.message))?;
            }
            let nbf = not_before.unwrap_or(sea_server::unix_ms() / 1000);
            let claims = tokens::Claims {
                role: match role {
                    RoleArg::Operator => sea_protocol::ui::Role::Operator,
                    RoleArg::Viewer => sea_protocol::ui::Role::Viewer,
                },
                name,
                nbf,
                exp: nbf.saturating_add(valid_for),
                jti: tokens::random_hex(),
                group,
                scope: admin.then(|| "admin".to_string()),
            };
            let t = tokens::issue(&read_secret(&secret_file)?, &claims);
            say!("{t}");
            let _ = writeln!(
                std::io::stderr(),
                "id {} ({:?} {}, valid {}..{} Unix s)",
                claims.jti,
                claims.role,
                claims.name,
                claims.nbf,
                claims.exp
            );
        }
        TokenCmd::Revoke { jti, runs_dir } => {
            if jti.is_empty() || !jti.chars().all(|c| c.is_ascii_alphanumeric()) {
                bail!("{jti:?}: not a token id");
            }
            std::fs::create_dir_all(&runs_dir)?;
            let path = runs_dir.join("revoked.txt");
            let mut f = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&path)
                .with_context(|| path.display().to_string())?;
            writeln!(f, "{jti}")?;
            say!("revoked {jti} (in {})", path.display());
        }
        TokenCmd::Secret { file } => {
            let secret = format!("{}{}", tokens::random_hex(), tokens::random_hex());
            #[cfg(unix)]
            {
                use std::os::unix::fs::OpenOptionsExt;
                let mut f = std::fs::OpenOptions::new()
                    .create_new(true)
                    .write(true)
                    .mode(0o600)
                    .open(&file)
                    .with_context(|| file.display().to_string())?;
                writeln!(f, "{secret}")?;
            }
            #[cfg(not(unix))]
            std::fs::write(&file, format!("{secret}\n"))?;
            say!("wrote a new secret to {}", file.display());
        }
    }
    Ok(())
}

fn parse_rig_token(s: &str) -> Result<(String, PathBuf), String> {
    let (name, file) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected NAME=FILE"))?;
    if !sea_server::pool::valid_rig_id(name) {
        return Err(format!(
            "{name:?}: a rig id is 1..64 of A-Z a-z 0-9 _ . - (not . or ..)"
        ));
    }
    Ok((name.to_string(), PathBuf::from(file)))
}

fn read_token(f: &PathBuf) -> anyhow::Result<String> {
    Ok(std::fs::read_to_string(f)
        .with_context(|| f.display().to_string())?
        .trim()
        .to_string())
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    if let Some(Cmd::Token { cmd }) = a.cmd {
        return token_cmd(cmd);
    }
    let mut cfg = Config::new();
    if let Some(f) = &a.token_secret_file {
        cfg.token_secret = Some(read_secret(f)?);
    }
    // The tokens come from the environment (or a file), never from an argument: clap's `env`
    // would also accept `--operator-token TOKEN`, which `ps` shows to every user of the machine.
    let env = |k: &str| std::env::var(k).ok().filter(|t| !t.is_empty());
    let mut op_generated = true;
    if let Some(t) = env("SEA_OPERATOR_TOKEN") {
        cfg.operator_token = t;
        op_generated = false;
    }
    if let Some(f) = &a.operator_token_file {
        cfg.operator_token = read_token(f)?;
        op_generated = false;
    }
    let mut gw_generated = true;
    if let Some(t) = env("SEA_GATEWAY_TOKEN") {
        cfg.gateway_token = Some(t);
        gw_generated = false;
    }
    if let Some(f) = &a.gateway_token_file {
        cfg.gateway_token = Some(read_token(f)?);
        gw_generated = false;
    }
    for (name, f) in &a.rig_token_file {
        let t = read_token(f)?;
        if t.len() < 8 {
            bail!(
                "{}: rig {name}'s token must have at least 8 characters",
                f.display()
            );
        }
        cfg.rig_tokens.insert(name.clone(), t);
    }
    cfg.viewer_token = env("SEA_VIEWER_TOKEN");
    cfg.admin_token = env("SEA_ADMIN_TOKEN");
    if let Some(f) = &a.admin_token_file {
        cfg.admin_token = Some(read_token(f)?);
    }
    if cfg.admin_token.as_ref().is_some_and(|t| t.len() < 8) {
        bail!("the admin token must have at least 8 characters");
    }
    // A class lab has an admin: the admin token turns the class service on too.
    if a.class || a.database.is_some() || cfg.admin_token.is_some() {
        cfg.database =
            Some(a.database.clone().unwrap_or_else(|| {
                format!("sqlite://{}", a.runs_dir.join("lab.sqlite").display())
            }));
    }
    cfg.web_dir = a.web_dir.clone();
    cfg.gateway_addr = a.gateway_addr;
    cfg.tls = match (&a.tls_cert, &a.tls_key) {
        (Some(cert), Some(key)) => Some(sea_server::tls::TlsFiles {
            cert: cert.clone(),
            key: key.clone(),
        }),
        _ => None,
    };
    cfg.allowed_hosts = a.allowed_host.clone();
    cfg.allowed_origins = a.allowed_origin.clone();
    cfg.runs_dir = a.runs_dir.clone();
    cfg.runs_budget_bytes = a.runs_budget_mb << 20;
    cfg.runs_reserve_bytes = a.runs_reserve_mb << 20;
    cfg.audit_budget_bytes = a.audit_budget_mb.max(1) << 20;
    cfg.stale = Duration::from_millis(a.stale_ms);
    cfg.operator_idle = Duration::from_secs(a.operator_idle_s);
    if let Some(v) = a.max_torque {
        cfg.limits.torque_nm = v;
    }
    if let Some(v) = a.max_link_rad {
        cfg.limits.link_rad = v;
    }
    if let Some(v) = a.max_velocity {
        cfg.limits.velocity_rad_s = v;
    }
    if let Some(f) = &a.rig_model {
        let text = std::fs::read_to_string(f).with_context(|| f.display().to_string())?;
        cfg.rig_model =
            serde_json::from_str(&text).with_context(|| format!("{}: rig model", f.display()))?;
        if let Err(e) = cfg.rig_model.validate() {
            bail!("{}: {e}", f.display());
        }
    }
    if !(0.0..0.9).contains(&a.rig_model_margin) {
        bail!("--rig-model-margin must be in [0, 0.9)");
    }
    cfg.rig_model_margin = a.rig_model_margin;
    cfg.log_stderr = !a.quiet;
    if let Some(url) = &a.nats {
        let mut bus = sea_bus::BusConfig::new(url, &a.nats_lab);
        sea_bus::Subjects::new(&a.nats_lab).map_err(|e| anyhow::anyhow!("--nats-lab: {e}"))?;
        bus.auth = match &a.nats_credentials {
            Some(f) => sea_bus::Auth::from_file(f)?,
            None => sea_bus::Auth::from_env()?.unwrap_or_default(),
        };
        // What an edge names as the server that holds a rig (its presence) and NATS monitoring
        // shows: where this server is reached.
        let at = a.public_url.clone().unwrap_or_else(|| a.addr.to_string());
        bus.name = format!("sea-server {at}");
        cfg.bus = Some(bus);
    }
    if a.edge {
        let name = a
            .edge_name
            .clone()
            .unwrap_or_else(|| format!("edge-{}", a.addr.port()));
        if !sea_bus::remote::valid_edge_name(&name) {
            bail!("--edge-name {name:?}: 1..32 characters of A-Z a-z 0-9 _ -");
        }
        cfg.edge = Some(sea_server::config::EdgeConfig { name });
    }
    cfg.public_url = a.public_url.clone();
    for (what, t) in [
        ("operator", Some(&cfg.operator_token)),
        ("gateway", cfg.gateway_token.as_ref()),
    ] {
        if t.is_some_and(|t| t.len() < 8) {
            bail!("the {what} token must have at least 8 characters");
        }
    }
    for (what, v) in [
        ("--max-torque", cfg.limits.torque_nm),
        ("--max-link-rad", cfg.limits.link_rad),
        ("--max-velocity", cfg.limits.velocity_rad_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{what} must be positive and finite");
        }
    }
    let addr = a.addr;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("bind {addr}"))?;
        let local = listener.local_addr()?;
        let gw_listener = match cfg.gateway_addr {
            Some(g) => Some(
                tokio::net::TcpListener::bind(g)
                    .await
                    .with_context(|| format!("bind {g}"))?,
            ),
            None => None,
        };
        let web = cfg.web_dir.clone();
        let (token, gw_token) = (cfg.operator_token.clone(), cfg.gateway_token.clone());
        let open_viewers = cfg.viewer_token.is_none();
        let rig_token_names: Vec<String> = cfg.rig_tokens.keys().cloned().collect();
        let class_db = cfg.database.clone();
        let (http, ws) = if cfg.tls.is_some() {
            ("https", "wss")
        } else {
            ("http", "ws")
        };
        let edge = cfg
            .edge
            .as_ref()
            .zip(cfg.bus.as_ref())
            .map(|(e, b)| format!("edge {} of lab {} on NATS {}", e.name, b.lab, b.url));
        let state = AppState::start(cfg)?;
        if let Some(edge) = &edge {
            // No rig, no gateway: sea_server::serve serves the edge's app (sea_server::edge).
            say!("sea-server {edge}, listening on {http}://{local}/");
            say!("  page:    {http}://{local}/?rig=ID  (the rigs: {http}://{local}/api/rigs)");
            if op_generated {
                say!("  operator token (generated): {token}  (the rig servers' must be the same)");
            }
        } else {
            say!("sea-server listening on {http}://{local}/");
            say!(
                "  page:    {http}://{local}/{}",
                if web.is_dir() {
                    ""
                } else {
                    "  (web dir missing: a placeholder page is served)"
                }
            );
            say!(
                "  gateway: {ws}://{local}/ws/gateway{}",
                if ws == "wss" && gw_listener.is_none() {
                    "  (sea-gateway speaks ws:// only: give the server --gateway-addr for it)"
                } else {
                    ""
                }
            );
            if let Some(l) = gw_listener {
                say!(
                    "  gateway (reserved port): ws://{}/ws/gateway",
                    l.local_addr()?
                );
                tokio::spawn(sea_server::serve_gateway_port(l, state.clone()));
            }
            if op_generated {
                say!("  operator token (generated): {token}");
            } else {
                say!("  operator token: from SEA_OPERATOR_TOKEN / --operator-token-file");
            }
            match (&gw_token, gw_generated) {
                (Some(t), true) => {
                    say!("  gateway token (generated): {t}  (sea-gateway --token or SEA_GATEWAY_TOKEN)")
                }
                _ => say!("  gateway token: from SEA_GATEWAY_TOKEN / --gateway-token-file"),
            }
            if let Some(db) = &class_db {
                say!("  class service: on, store {db} (queue, sessions, bookings, health checks)");
            }
            for name in &rig_token_names {
                say!("  rig {name}: its own gateway token (--rig-token-file)");
            }
            if !addr.ip().is_loopback() {
                let mut w = Vec::new();
                if open_viewers {
                    w.push("anyone who can reach it may watch (SEA_VIEWER_TOKEN unset)");
                }
                if op_generated || gw_generated {
                    w.push("share the generated tokens only over a trusted channel");
                }
                w.push("traffic is plain HTTP: put a TLS proxy in front (docs/server.md)");
                for x in w {
                    say!("  WARNING: listening on {addr}, not loopback: {x}");
                }
            }
        }
        // WebSocket connections never end by themselves, so no graceful drain: on Ctrl-C the run
        // is ended (files completed), then the process exits and every connection is cut (the
        // gateway's watchdog zeroes the torque).
        tokio::select! {
            r = sea_server::serve(listener, state.clone(), std::future::pending()) => r?,
            _ = shutdown_signal() => {
                state.rig().logger().line("shutting down");
                for slot in state.pool.slots() {
                    slot.with_rig(|c| c.shutdown());
                }
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
        }
        anyhow::Ok(())
    })
}

/// Ctrl-C or SIGTERM (what `kill` and scripts/run-lab.sh send).
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
