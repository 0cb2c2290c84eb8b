//! `sea-server`: the remote lab's server. See `docs/server.md`.

use anyhow::{bail, Context};
use clap::Parser;
use sea_server::{AppState, Config};
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

/// The remote lab's server: the page, the gateway's loop, operators and viewers, recordings.
#[derive(Debug, Parser)]
#[command(name = "sea-server", version)]
#[command(
    after_help = "environment: SEA_OPERATOR_TOKEN, SEA_GATEWAY_TOKEN (else generated ones \
are printed), SEA_VIEWER_TOKEN (else anyone may watch)"
)]
struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: SocketAddr,
    /// Also serve `/ws/gateway`, and only that, on this address: a path for the rig that no
    /// browser connection can crowd (bind it to loopback or the rig's network).
    #[arg(long, value_name = "ADDR")]
    gateway_addr: Option<SocketAddr>,
    /// The built page.
    #[arg(long, default_value = "web/dist", value_name = "DIR")]
    web_dir: PathBuf,
    /// Where runs and the audit log are written.
    #[arg(long, default_value = "runs", value_name = "DIR")]
    runs_dir: PathBuf,
    /// Read the operator token from FILE.
    #[arg(long, value_name = "FILE")]
    operator_token_file: Option<PathBuf>,
    /// Read the gateway token from FILE.
    #[arg(long, value_name = "FILE")]
    gateway_token_file: Option<PathBuf>,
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
    /// No log on stderr (the audit log in the runs directory is still written).
    #[arg(long)]
    quiet: bool,
}

fn read_token(f: &PathBuf) -> anyhow::Result<String> {
    Ok(std::fs::read_to_string(f)
        .with_context(|| f.display().to_string())?
        .trim()
        .to_string())
}

/// Prints a line to stdout; a closed stdout is not a reason to stop.
macro_rules! say {
    ($($t:tt)*) => {{
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let mut cfg = Config::new();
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
    cfg.viewer_token = env("SEA_VIEWER_TOKEN");
    cfg.web_dir = a.web_dir.clone();
    cfg.gateway_addr = a.gateway_addr;
    cfg.runs_dir = a.runs_dir.clone();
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
    cfg.log_stderr = !a.quiet;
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
        let state = AppState::start(cfg)?;
        say!("sea-server listening on http://{local}/");
        say!(
            "  page:    http://{local}/{}",
            if web.is_dir() {
                ""
            } else {
                "  (web dir missing: a placeholder page is served)"
            }
        );
        say!("  gateway: ws://{local}/ws/gateway");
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
        // WebSocket connections never end by themselves, so no graceful drain: on Ctrl-C the run
        // is ended (files completed), then the process exits and every connection is cut (the
        // gateway's watchdog zeroes the torque).
        tokio::select! {
            r = sea_server::serve(listener, state.clone(), std::future::pending()) => r?,
            _ = shutdown_signal() => {
                state.core().logger().line("shutting down");
                state.with_core(|c| c.shutdown());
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
