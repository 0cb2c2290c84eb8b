//! Setting up what the phases measure: an in-process server, sim gateways, a running
//! controller on each rig.

use crate::clients::{command, ui};
use futures_util::StreamExt;
use sea_gateway::{Gateway, GatewayConfig, SimRig, Transport};
use sea_server::{Config, ServerHandle};
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

/// A server configuration for the bench: its own temporary runs directory (removed by
/// [`Server::stop`]), no page, no log on stderr, room for the bench's clients (which all come
/// from loopback).
pub fn config(tag: &str) -> Config {
    let mut cfg = Config::new();
    cfg.runs_dir =
        std::env::temp_dir().join(format!("sea-loop-bench-{tag}-{}", std::process::id()));
    cfg.web_dir = cfg.runs_dir.join("no-web");
    cfg.log_stderr = false;
    cfg.max_clients = 4096;
    cfg.max_connections = 4096;
    cfg.max_connections_per_ip = 4096;
    cfg
}

/// An in-process server and its runs directory.
pub struct Server {
    /// The server.
    pub srv: ServerHandle,
    runs_dir: PathBuf,
}

impl Server {
    /// Starts a server with `cfg` on a free loopback port.
    pub fn spawn(cfg: Config) -> anyhow::Result<Self> {
        let runs_dir = cfg.runs_dir.clone();
        let srv = ServerHandle::spawn(cfg, "127.0.0.1:0".parse()?)?;
        Ok(Self { srv, runs_dir })
    }

    /// `/ws/ui?rig=RIG`.
    pub fn ui_url(&self, rig: &str) -> String {
        format!("{}?rig={rig}", self.srv.ui_url())
    }

    /// Stops it and removes its runs directory.
    pub fn stop(self) {
        self.srv.stop();
        let _ = std::fs::remove_dir_all(self.runs_dir);
    }
}

/// fig4's sim rig named `name` (hardware-like pacing) connected to `srv`; returns once 100 of
/// its commands arrived (at most 20 s).
pub fn sim_gateway(
    srv: &ServerHandle,
    name: &str,
    transport: Transport,
) -> anyhow::Result<Gateway> {
    let e = fig4()?;
    let rig = SimRig::new(
        &e.plant,
        name,
        e.controller.ts_s,
        e.controller.torque_limit_nm,
        0.01,
    )?;
    let mut gcfg = GatewayConfig::new(&srv.gateway_url());
    gcfg.token = srv.gateway_token.clone();
    gcfg.transport = transport;
    let gw = sea_gateway::spawn(gcfg, Box::new(rig))?;
    let t0 = Instant::now();
    while gw.stats().cmds.load(Relaxed) < 100 {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(20),
            "gateway {name} did not connect"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(gw)
}

fn fig4() -> anyhow::Result<sea_core::Experiment> {
    sea_experiment::builtin("fig4").ok_or_else(|| anyhow::anyhow!("no fig4"))
}

/// fig4's plant and controller tracking a gentle 1 Hz sine for `duration_s`: a stall of this VM
/// with the torque held (as on hardware, nobody can zero it while the gateway is stalled) must
/// not throw the rig into a velocity-limit fault mid-measurement.
pub fn bench_experiment(duration_s: f64) -> anyhow::Result<serde_json::Value> {
    let mut e = fig4()?;
    e.name = "bench-sine".into();
    e.duration_s = duration_s;
    e.reference = sea_core::reference::Reference::Sine {
        t0_s: 0.2,
        amplitude: 0.05,
        frequency_hz: 1.0,
        offset: 0.0,
        fade_in_s: 0.5,
    };
    e.windows.clear();
    Ok(serde_json::to_value(&e)?)
}

/// An operator on `url` acquires, arms, enables and starts `exp` (recorded); its connection is
/// then read to the end on the runtime (one left unread fills, the server drops it at its send
/// timeout, and the deadman then stops the run and disables the drive).
pub async fn start_run(url: &str, token: &str, exp: &serde_json::Value) -> anyhow::Result<()> {
    let mut op = ui(url, Some(token), "bench").await?;
    command(&mut op, json!({"type":"acquire","id":1})).await?;
    command(&mut op, json!({"type":"arm","id":2})).await?;
    command(&mut op, json!({"type":"enable","id":3})).await?;
    command(&mut op, json!({"type":"start_run","id":4,"experiment":exp})).await?;
    tokio::spawn(async move { while let Some(Ok(_)) = op.next().await {} });
    Ok(())
}

/// Prints [`rig_lines`].
pub fn report_rig(srv: &ServerHandle, rig: &str, expect_run: bool) {
    for l in rig_lines(srv, rig, expect_run) {
        println!("{l}");
    }
}

/// One line on rig `rig`'s state at the end of the bench; a warning when its drive or run did
/// not last.
pub fn rig_lines(srv: &ServerHandle, rig: &str, expect_run: bool) -> Vec<String> {
    let Some(slot) = srv.state.pool.get(rig) else {
        return vec![format!("rig {rig}: not in the pool at the end")];
    };
    let st = slot.status();
    let mut out = vec![format!(
        "rig {rig}: viewers connected at the end {}; drive {:?}; gateway samples {} (server missed {}, seq gaps {})",
        st.viewers, st.drive, st.gateway.samples, st.gateway.server_missed, st.gateway.seq_gaps
    )];
    if let Some(f) = &st.fault {
        out.push(format!(
            "rig {rig}: fault during the bench: {}: {}",
            f.code, f.message
        ));
    }
    if expect_run && (st.drive != sea_protocol::status::DriveState::Enabled || st.run.is_none()) {
        out.push(format!("WARNING: rig {rig}: the drive or the run did not last the bench: its loop rows are not a running controller's"));
    }
    out
}
