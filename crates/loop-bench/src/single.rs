//! The default run: one rig, its loop with no viewer, with Foxglove subscribers, with telemetry
//! viewers (and one that never reads).

use crate::clients::{foxglove_client, ui, viewers, Received};
use crate::phase::{baseline, measure, print, Phase};
use crate::raw::raw_client;
use crate::rig::{bench_experiment, config, report_rig, sim_gateway, start_run, Server};
use crate::Args;
use futures_util::StreamExt;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

const RIG: &str = "sim-fig4";

/// Runs `loop-bench` / `loop-bench single` and prints its table.
pub fn run(a: &Args) -> anyhow::Result<()> {
    let secs = a.secs;
    eprintln!(
        "loop-bench: {secs} s per phase, {} Foxglove subscribers, then {} viewers in the last phase, gateway transport {:?}",
        a.foxglove, a.viewers, a.transport
    );
    let mut phases = vec![baseline(secs)];
    let server = Server::spawn(config("single"))?;
    let srv = &server.srv;
    phases.push(raw_client(
        &srv.gateway_url(),
        srv.gateway_token.as_deref(),
        secs,
    )?);
    let t0 = Instant::now();
    while srv.state.rig().status().gateway.connected {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(10),
            "raw client did not disconnect"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let gw = sim_gateway(srv, RIG, a.transport)?;
    let stats = gw.stats().clone();
    let rt = crate::client_runtime()?;
    let loop_phases = if a.foxglove > 0 { 3.0 } else { 2.0 };
    let exp = bench_experiment(loop_phases * secs + 10.0)?;
    rt.block_on(start_run(&server.ui_url(RIG), &srv.operator_token, &exp))?;
    std::thread::sleep(Duration::from_secs(1));
    phases.push(measure("loop, 0 viewers (round trip)", &stats, secs));

    // Foxglove WebSocket clients subscribed to every advertised channel (docs/telemetry.md).
    if a.foxglove > 0 {
        phases.push(foxglove_phase(&rt, srv, &stats, a.foxglove, secs)?);
    }

    let rx = Arc::new(Received::default());
    let _stuck = rt.block_on(async {
        viewers(&[server.ui_url(RIG)], a.viewers, &rx).await?;
        ui(&server.ui_url(RIG), None, "never-reads").await
    })?;
    std::thread::sleep(Duration::from_secs(1));
    let b0 = rx.bytes.load(Relaxed);
    phases.push(measure(
        &format!("loop, {} viewers + 1 never reading (round trip)", a.viewers),
        &stats,
        secs,
    ));
    let mb_s = (rx.bytes.load(Relaxed) - b0) as f64 / secs / 1e6;
    print(&phases, None);
    println!();
    println!("viewers received {mb_s:.2} MB/s in total");
    report_rig(srv, RIG, true);
    gw.shutdown();
    server.stop();
    Ok(())
}

fn foxglove_phase(
    rt: &tokio::runtime::Runtime,
    srv: &sea_server::ServerHandle,
    stats: &sea_gateway::Stats,
    n: usize,
    secs: f64,
) -> anyhow::Result<Phase> {
    let fox_bytes = Arc::new(AtomicU64::new(0));
    let fox_url = format!("ws://{}/ws/foxglove", srv.addr);
    rt.block_on(async {
        for _ in 0..n {
            let mut ws = foxglove_client(&fox_url).await?;
            let b = fox_bytes.clone();
            tokio::spawn(async move {
                while let Some(Ok(m)) = ws.next().await {
                    if let Message::Binary(m) = m {
                        b.fetch_add(m.len() as u64, Relaxed);
                    }
                }
            });
        }
        anyhow::Ok(())
    })?;
    std::thread::sleep(Duration::from_secs(1));
    let b0 = fox_bytes.load(Relaxed);
    let p = measure(
        &format!("loop, {n} Foxglove subscribers (round trip)"),
        stats,
        secs,
    );
    anyhow::ensure!(
        fox_bytes.load(Relaxed) > b0,
        "the Foxglove subscribers received nothing"
    );
    Ok(p)
}
