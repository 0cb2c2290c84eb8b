//! `sea-server`: the remote lab's server. See `docs/server.md`.

use anyhow::{bail, Context};
use sea_server::{AppState, Config};
use std::net::SocketAddr;
use std::time::Duration;

const USAGE: &str = "usage: sea-server [--addr 127.0.0.1:8080] [--web-dir web/dist] [--runs-dir runs] \
[--operator-token-file FILE] [--stale-ms 250] [--operator-idle-s 300] [--max-torque NM] [--max-link-rad RAD] \
[--max-velocity RAD_S] [--quiet]
environment: SEA_OPERATOR_TOKEN (else a generated one is printed), SEA_VIEWER_TOKEN, SEA_GATEWAY_TOKEN";

fn main() -> anyhow::Result<()> {
    let mut cfg = Config::new();
    let mut addr: SocketAddr = "127.0.0.1:8080".parse()?;
    let mut generated = true;
    if let Ok(t) = std::env::var("SEA_OPERATOR_TOKEN") {
        cfg.operator_token = t;
        generated = false;
    }
    cfg.viewer_token = std::env::var("SEA_VIEWER_TOKEN")
        .ok()
        .filter(|t| !t.is_empty());
    cfg.gateway_token = std::env::var("SEA_GATEWAY_TOKEN")
        .ok()
        .filter(|t| !t.is_empty());
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = |what: &str| {
            args.next()
                .with_context(|| format!("{what} needs a value\n{USAGE}"))
        };
        match a.as_str() {
            "--addr" => addr = val("--addr")?.parse().context("--addr")?,
            "--web-dir" => cfg.web_dir = val("--web-dir")?.into(),
            "--runs-dir" => cfg.runs_dir = val("--runs-dir")?.into(),
            "--operator-token-file" => {
                let f = val("--operator-token-file")?;
                cfg.operator_token = std::fs::read_to_string(&f)
                    .with_context(|| f.clone())?
                    .trim()
                    .to_string();
                generated = false;
            }
            "--stale-ms" => {
                cfg.stale = Duration::from_millis(val("--stale-ms")?.parse().context("--stale-ms")?)
            }
            "--operator-idle-s" => {
                cfg.operator_idle = Duration::from_secs(
                    val("--operator-idle-s")?
                        .parse()
                        .context("--operator-idle-s")?,
                )
            }
            "--max-torque" => {
                cfg.limits.torque_nm = val("--max-torque")?.parse().context("--max-torque")?
            }
            "--max-link-rad" => {
                cfg.limits.link_rad = val("--max-link-rad")?.parse().context("--max-link-rad")?
            }
            "--max-velocity" => {
                cfg.limits.velocity_rad_s =
                    val("--max-velocity")?.parse().context("--max-velocity")?
            }
            "--quiet" => cfg.log_stderr = false,
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            other => bail!("unknown argument {other:?}\n{USAGE}"),
        }
    }
    if cfg.operator_token.len() < 8 {
        bail!("the operator token must have at least 8 characters");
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
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("bind {addr}"))?;
        let local = listener.local_addr()?;
        let web = cfg.web_dir.clone();
        let token = cfg.operator_token.clone();
        let state = AppState::start(cfg)?;
        println!("sea-server listening on http://{local}/");
        println!(
            "  page:    http://{local}/{}",
            if web.is_dir() {
                ""
            } else {
                "  (web dir missing: a placeholder page is served)"
            }
        );
        println!("  gateway: ws://{local}/ws/gateway");
        if generated {
            println!("  operator token (generated): {token}");
        } else {
            println!("  operator token: from SEA_OPERATOR_TOKEN / --operator-token-file");
        }
        // WebSocket connections never end by themselves, so no graceful drain: on Ctrl-C the run
        // is ended (files completed), then the process exits and every connection is cut (the
        // gateway's watchdog zeroes the torque).
        tokio::select! {
            r = sea_server::serve(listener, state.clone(), std::future::pending()) => r?,
            _ = shutdown_signal() => {
                eprintln!("sea-server: shutting down");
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
