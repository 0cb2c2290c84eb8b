//! `loop-bench scale`: the loop with viewers on the rig's server against viewers on edge servers
//! fed over NATS (docs/bus.md). One run, one machine: a real `nats-server`, the rig's server in
//! process, two `sea-server --edge` processes, the viewers in process.

use crate::clients::{viewers, Received};
use crate::phase::{baseline, measure, print, Phase};
use crate::procs::{edge_server, http_get, nats_server, Proc};
use crate::rig::{bench_experiment, config, report_rig, sim_gateway, start_run, Server};
use crate::Args;
use sea_gateway::Stats;
use std::net::SocketAddr;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::{Duration, Instant};

const RIG: &str = "sim-fig4";
const LAB: &str = "lab";

/// Viewers of one phase and what they received.
struct Audience {
    rx: Arc<Received>,
    readers: Vec<tokio::task::AbortHandle>,
}

impl Audience {
    fn connect(rt: &tokio::runtime::Runtime, urls: &[String], n: usize) -> anyhow::Result<Self> {
        let rx = Arc::new(Received::default());
        let readers = rt.block_on(viewers(urls, n, &rx))?;
        Ok(Self { rx, readers })
    }

    fn close(self) {
        for r in self.readers {
            r.abort();
        }
    }
}

/// A loop phase with `aud` watching: the phase, then one line on what the viewers got.
fn watched(name: &str, stats: &Stats, secs: f64, auds: &[&Audience], edges: &[Proc]) -> Phase {
    std::thread::sleep(Duration::from_secs(1));
    let (b0, f0): (u64, u64) = auds
        .iter()
        .map(|a| (a.rx.bytes.load(Relaxed), a.rx.batches.load(Relaxed)))
        .fold((0, 0), |s, x| (s.0 + x.0, s.1 + x.1));
    let e0: Vec<Option<f64>> = edges.iter().map(Proc::cpu_us).collect();
    let s0 = stats.samples.load(Relaxed);
    let p = measure(name, stats, secs);
    let samples = stats.samples.load(Relaxed) - s0;
    let (b1, f1): (u64, u64) = auds
        .iter()
        .map(|a| (a.rx.bytes.load(Relaxed), a.rx.batches.load(Relaxed)))
        .fold((0, 0), |s, x| (s.0 + x.0, s.1 + x.1));
    let n: u64 = auds.iter().map(|a| a.readers.len() as u64).sum();
    let open: u64 = auds.iter().map(|a| a.rx.open.load(Relaxed)).sum();
    let edge_cpu: Vec<String> = edges
        .iter()
        .zip(e0)
        .map(|(e, c0)| match (c0, e.cpu_us()) {
            (Some(a), Some(b)) => format!("{:.1} us", (b - a) / samples.max(1) as f64),
            _ => "-".into(),
        })
        .collect();
    println!(
        "{name}: {open} of {n} viewers still open at the end; they received {:.2} MB/s in all, {:.1} telemetry batches/s per viewer (the rig makes 200/s); edge CPU per loop sample: [{}]",
        (b1 - b0) as f64 / secs / 1e6,
        (f1 - f0) as f64 / secs / n.max(1) as f64,
        edge_cpu.join(", ")
    );
    p
}

/// Waits (at most 60 s) until the rig's status is served by the edge at `addr`.
fn edge_knows_rig(addr: SocketAddr) -> anyhow::Result<()> {
    let t0 = Instant::now();
    loop {
        let rigs = http_get(addr, "/api/rigs").unwrap_or_default();
        let status = http_get(addr, &format!("/api/status?rig={RIG}")).unwrap_or_default();
        if rigs.contains(&format!("\"{RIG}\"")) || status.starts_with("HTTP/1.1 200") {
            return Ok(());
        }
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(60),
            "the edge at {addr} did not learn of rig {RIG}: /api/rigs said {rigs:.300}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The rig's server (in process, `bus` its NATS URL if any) with fig4's sim rig running the
/// bench experiment for `run_s`.
fn rig_server(
    a: &Args,
    rt: &tokio::runtime::Runtime,
    bus: Option<&str>,
    run_s: f64,
) -> anyhow::Result<(Server, sea_gateway::Gateway)> {
    let mut cfg = config(if bus.is_some() { "rig-bus" } else { "rig" });
    cfg.bus = bus.map(|u| sea_bus::BusConfig::new(u, LAB));
    let server = Server::spawn(cfg)?;
    let gw = sim_gateway(&server.srv, RIG, a.transport)?;
    let exp = bench_experiment(run_s)?;
    rt.block_on(start_run(
        &server.ui_url(RIG),
        &server.srv.operator_token,
        &exp,
    ))?;
    Ok((server, gw))
}

fn stop(server: Server, gw: sea_gateway::Gateway, expect_run: bool) {
    report_rig(&server.srv, RIG, expect_run);
    gw.shutdown();
    server.stop();
}

pub fn run(a: &Args) -> anyhow::Result<()> {
    let secs = a.secs;
    let (many, few) = (
        a.edge_viewers.max(a.edge_viewers_first),
        a.edge_viewers_first,
    );
    eprintln!(
        "loop-bench scale: {secs} s per phase; {} viewers on the rig's server; {few} then {many} viewers over 2 edges ({})",
        a.viewers,
        a.server_bin.display()
    );
    let rt = crate::client_runtime()?;
    let mut phases = vec![baseline(secs)];

    // Today's design without the bus: the reference of the bus's own cost.
    let (server, gw) = rig_server(a, &rt, None, 2.0 * secs + 10.0)?;
    std::thread::sleep(Duration::from_secs(1));
    phases.push(measure("no NATS: loop, 0 viewers", gw.stats(), secs));
    let aud = Audience::connect(&rt, &[server.ui_url(RIG)], a.viewers)?;
    let name = format!("no NATS: loop, {} viewers on the rig's server", a.viewers);
    phases.push(watched(&name, gw.stats(), secs, &[&aud], &[]));
    aud.close();
    stop(server, gw, true);

    let (nats, url) = nats_server()?;
    let (server, gw) = rig_server(a, &rt, Some(&url), 4.0 * secs + 60.0)?;
    let stats = gw.stats().clone();
    std::thread::sleep(Duration::from_secs(1));
    let first = phases.len();
    phases.push(measure("(a) NATS publisher: loop, 0 viewers", &stats, secs));
    let aud = Audience::connect(&rt, &[server.ui_url(RIG)], a.viewers)?;
    let name = format!(
        "(b) NATS publisher: loop, {} viewers on the rig's server",
        a.viewers
    );
    phases.push(watched(&name, &stats, secs, &[&aud], &[]));
    aud.close();

    let mut edges = Vec::new();
    let mut edge_urls = Vec::new();
    let mut missing = None;
    for i in 0..2 {
        let name = format!("bench-edge-{i}");
        match edge_server(&a.server_bin, &name, &url, LAB, &server.srv.operator_token)
            .and_then(|(p, addr)| edge_knows_rig(addr).map(|()| (p, addr)))
        {
            Ok((p, addr)) => {
                edges.push(p);
                edge_urls.push(format!("ws://{addr}/ws/ui?rig={RIG}"));
            }
            Err(e) => {
                missing = Some(e);
                break;
            }
        }
    }
    match missing {
        Some(e) => println!("THE EDGE PHASES ARE MISSING: {e:#}"),
        None => {
            let c = Audience::connect(&rt, &edge_urls, few)?;
            let name = format!("(c) loop, {few} viewers over 2 edges (rig server: NATS only)");
            phases.push(watched(&name, &stats, secs, &[&c], &edges));
            let d = Audience::connect(&rt, &edge_urls, many - few)?;
            let name = format!("(d) loop, {many} viewers over 2 edges (rig server: NATS only)");
            phases.push(watched(&name, &stats, secs, &[&c, &d], &edges));
            c.close();
            d.close();
        }
    }
    let bus = http_get(server.srv.addr, "/api/bus").unwrap_or_default();
    let reference = phases.get(first).cloned();
    print(&phases, reference.as_ref());
    println!();
    println!(
        "rig server's /api/bus at the end: {}",
        bus.split("\r\n\r\n").nth(1).unwrap_or("(no answer)")
    );
    stop(server, gw, true);
    drop(edges);
    drop(nats);
    Ok(())
}
