//! `loop-bench scale`: the loop with viewers on the rig's server against viewers on edge servers
//! fed over NATS (docs/bus.md). One run, one machine: a real `nats-server`, the rig's server in
//! process, two `sea-server --edge` processes, the viewers in process.
//!
//! With `--pin` every phase runs with this process (the rig's server, its gateway, the viewers
//! on the rig's server) on CPU 0 and what a deployment puts on other machines on CPU 1:
//! nats-server, the edges, and the edge viewers in `loop-bench viewers` child processes (one
//! per edge, [`viewers_child`]).

use crate::clients::{viewers, Received};
use crate::phase::{baseline, measure, Phase};
use crate::procs::{edge_server, http_get, nats_server, Proc, Viewers};
use crate::rig::{bench_experiment, config, rig_lines, sim_gateway, start_run, Server};
use crate::Args;
use sea_gateway::Stats;
use std::net::SocketAddr;
use std::path::Path;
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

/// How long connecting one phase's viewers may take.
const CONNECT_WITHIN: Duration = Duration::from_secs(180);

impl Audience {
    fn connect(rt: &tokio::runtime::Runtime, urls: &[String], n: usize) -> anyhow::Result<Self> {
        let rx = Arc::new(Received::default());
        let readers = rt
            .block_on(async { tokio::time::timeout(CONNECT_WITHIN, viewers(urls, n, &rx)).await })
            .map_err(|_| {
                anyhow::anyhow!("{n} viewers did not connect within {CONNECT_WITHIN:?}")
            })??;
        Ok(Self { rx, readers })
    }

    fn close(self) {
        for r in self.readers {
            r.abort();
        }
    }
}

/// What the viewers of a phase got, summed over its audiences.
#[derive(Clone, Copy, Default)]
struct Counts {
    bytes: u64,
    batches: u64,
    gaps: u64,
    lost: u64,
}

impl Counts {
    fn of(auds: &[&Audience]) -> Self {
        auds.iter().fold(Self::default(), |c, a| Self {
            bytes: c.bytes + a.rx.bytes.load(Relaxed),
            batches: c.batches + a.rx.batches.load(Relaxed),
            gaps: c.gaps + a.rx.gaps.load(Relaxed),
            lost: c.lost + a.rx.lost.load(Relaxed),
        })
    }
}

/// What the viewers of one phase received, and the edges' CPU.
struct Seen {
    viewers: u64,
    open: u64,
    mb_s: f64,
    batches_per_viewer_s: f64,
    gaps: u64,
    lost: u64,
    edge_cpu: Vec<String>,
}

/// One row of scale's table.
struct Row {
    phase: Phase,
    seen: Option<Seen>,
}

/// How long the viewers settle before a phase counts.
const SETTLE: Duration = Duration::from_secs(1);

/// Each edge's CPU per loop sample since `e0`.
fn edge_cpu(edges: &[Proc], e0: Vec<Option<f64>>, samples: u64) -> Vec<String> {
    edges
        .iter()
        .zip(e0)
        .map(|(e, c0)| match (c0, e.cpu_us()) {
            (Some(a), Some(b)) => format!("{:.1} us", (b - a) / samples.max(1) as f64),
            _ => "-".into(),
        })
        .collect()
}

/// A loop phase with `auds` watching (none: no viewer), edges' CPU measured too.
fn watched(name: &str, stats: &Stats, secs: f64, auds: &[&Audience], edges: &[Proc]) -> Row {
    std::thread::sleep(SETTLE);
    let c0 = Counts::of(auds);
    let e0: Vec<Option<f64>> = edges.iter().map(Proc::cpu_us).collect();
    let s0 = stats.samples.load(Relaxed);
    let phase = measure(name, stats, secs);
    let samples = stats.samples.load(Relaxed) - s0;
    let c1 = Counts::of(auds);
    let n: u64 = auds.iter().map(|a| a.readers.len() as u64).sum();
    if auds.is_empty() {
        return Row { phase, seen: None };
    }
    let edge_cpu = edge_cpu(edges, e0, samples);
    let seen = Seen {
        viewers: n,
        open: auds.iter().map(|a| a.rx.open.load(Relaxed)).sum(),
        mb_s: (c1.bytes - c0.bytes) as f64 / secs / 1e6,
        batches_per_viewer_s: (c1.batches - c0.batches) as f64 / secs / n.max(1) as f64,
        gaps: c1.gaps - c0.gaps,
        lost: c1.lost - c0.lost,
        edge_cpu,
    };
    Row {
        phase,
        seen: Some(seen),
    }
}

/// A loop phase watched by `n` viewers over `urls` in `loop-bench viewers` processes on CPU
/// `pin` (one per URL, `n` split evenly): they connect, then all count over the same window
/// as the loop's phase (each settles [`SETTLE`] after the go, as [`watched`] does).
fn watched_apart(
    name: &str,
    stats: &Stats,
    secs: f64,
    urls: &[String],
    n: usize,
    pin: usize,
    edges: &[Proc],
) -> anyhow::Result<Row> {
    let k = urls.len().max(1);
    let mut procs = urls
        .iter()
        .enumerate()
        .map(|(i, u)| Viewers::spawn(u, n / k + usize::from(i < n % k), secs, Some(pin)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut connected = 0;
    for v in &mut procs {
        let ready = v.line(CONNECT_WITHIN + Duration::from_secs(10))?;
        connected += ready["connected"].as_u64().unwrap_or(0);
    }
    for v in &mut procs {
        v.go()?;
    }
    std::thread::sleep(SETTLE);
    let e0: Vec<Option<f64>> = edges.iter().map(Proc::cpu_us).collect();
    let s0 = stats.samples.load(Relaxed);
    let phase = measure(name, stats, secs);
    let samples = stats.samples.load(Relaxed) - s0;
    let edge_cpu = edge_cpu(edges, e0, samples);
    let (mut c, mut open) = (Counts::default(), 0);
    for v in &mut procs {
        let r = v.line(Duration::from_secs_f64(secs) + Duration::from_secs(60))?;
        let f = |k: &str| r[k].as_u64().unwrap_or(0);
        c.bytes += f("bytes");
        c.batches += f("batches");
        c.gaps += f("gaps");
        c.lost += f("lost");
        open += f("open");
    }
    let seen = Seen {
        viewers: connected,
        open,
        mb_s: c.bytes as f64 / secs / 1e6,
        batches_per_viewer_s: c.batches as f64 / secs / connected.max(1) as f64,
        gaps: c.gaps,
        lost: c.lost,
        edge_cpu,
    };
    Ok(Row {
        phase,
        seen: Some(seen),
    })
}

/// `loop-bench viewers --url URL --count N --seconds S` (hidden; scale's `--pin` starts it on
/// the edges' CPU): connects N viewers to URL on its own runtime and prints
/// `{"ready":true,"connected":N}`; after a line on stdin (or its end: then it stops) it settles
/// [`SETTLE`], counts for S seconds and prints one JSON line: viewers connected, still open,
/// telemetry batches, gaps, samples lost, bytes, seconds. Waits for the go at most
/// [`CONNECT_WITHIN`].
pub fn viewers_child(a: &Args) -> anyhow::Result<()> {
    use std::io::{BufRead, Write};
    let rt = crate::client_runtime()?;
    let aud = Audience::connect(&rt, std::slice::from_ref(&a.url), a.count)?;
    let connected = aud.readers.len();
    let mut out = std::io::stdout();
    writeln!(
        out,
        "{}",
        serde_json::json!({"ready": true, "connected": connected})
    )?;
    out.flush()?;
    let (tx, go) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut l = String::new();
        let n = std::io::stdin().lock().read_line(&mut l).unwrap_or(0);
        let _ = tx.send(n > 0);
    });
    match go.recv_timeout(CONNECT_WITHIN) {
        Ok(true) => {}
        _ => anyhow::bail!("viewers: no go from the bench (it closed stdin or took too long)"),
    }
    std::thread::sleep(SETTLE);
    let c0 = Counts::of(&[&aud]);
    std::thread::sleep(Duration::from_secs_f64(a.secs));
    let c1 = Counts::of(&[&aud]);
    let counts = serde_json::json!({
        "connected": connected,
        "open": aud.rx.open.load(Relaxed),
        "batches": c1.batches - c0.batches,
        "gaps": c1.gaps - c0.gaps,
        "lost": c1.lost - c0.lost,
        "bytes": c1.bytes - c0.bytes,
        "seconds": a.secs,
    });
    writeln!(out, "{counts}")?;
    out.flush()?;
    aud.close();
    Ok(())
}

/// `--pin`: checks `taskset` and at least 2 CPUs, then pins every thread of this process to
/// CPU 0 (`taskset -a -cp 0 PID`; threads started later inherit it). The CPU the rest goes to.
fn pin_self() -> anyhow::Result<usize> {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    anyhow::ensure!(
        cpus >= 2,
        "--pin needs at least 2 CPUs (this process may use {cpus})"
    );
    let out = std::process::Command::new("taskset")
        .args(["-a", "-cp", "0", &std::process::id().to_string()])
        .output()
        .map_err(|e| {
            anyhow::anyhow!("--pin needs taskset (util-linux: apt-get install util-linux): {e}")
        })?;
    anyhow::ensure!(
        out.status.success(),
        "taskset -a -cp 0 {} failed: {}",
        std::process::id(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let now = std::thread::available_parallelism().map_or(0, |n| n.get());
    anyhow::ensure!(
        now == 1,
        "after taskset this process may still use {now} CPUs"
    );
    Ok(1)
}

/// Scale's table: the loop's columns, the viewers' and the edges'.
fn print_rows(rows: &[Row]) {
    println!("| phase | ticks | p50 | p99 | p99.9 | max | missed deadlines | rig server CPU per sample | viewers open / connected | telemetry batches/s per viewer | gaps, all viewers (samples lost) | MB/s to viewers | edge CPU per loop sample |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for Row { phase: p, seen } in rows {
        let cpu = p
            .cpu_us_per_sample
            .map_or("-".to_string(), |c| format!("{c:.1} us"));
        let viewers = seen.as_ref().map_or("0 | - | - | -".to_string(), |s| {
            format!(
                "{} / {} | {:.1} | {} ({}) | {:.2}",
                s.open, s.viewers, s.batches_per_viewer_s, s.gaps, s.lost, s.mb_s
            )
        });
        let edges = seen
            .as_ref()
            .filter(|s| !s.edge_cpu.is_empty())
            .map_or("-".to_string(), |s| s.edge_cpu.join(", "));
        println!(
            "| {} | {} | {} us | {} us | {} us | {:.1} ms | {} ({:.2} %), {} skipped | {cpu} | {viewers} | {edges} |",
            p.name,
            p.ticks,
            p.hist[0].as_micros(),
            p.hist[1].as_micros(),
            p.hist[2].as_micros(),
            p.max.as_secs_f64() * 1e3,
            p.missed,
            100.0 * p.missed as f64 / p.ticks.max(1) as f64,
            p.skipped,
        );
    }
}

/// The binary must exist and have `--edge` (the edge mode, crates/server/src/edge).
fn check_server_bin(bin: &Path) -> anyhow::Result<()> {
    let out = std::process::Command::new(bin).arg("--help").output().map_err(|e| {
        anyhow::anyhow!(
            "cannot run {} ({e}): build it with `cargo build --release -p sea-server`, or name it with --server-bin",
            bin.display()
        )
    })?;
    let help = String::from_utf8_lossy(&out.stdout);
    anyhow::ensure!(
        help.contains("--edge"),
        "{} has no --edge (the edge mode): rebuild it with `cargo build --release -p sea-server` from a tree with crates/server/src/edge",
        bin.display()
    );
    Ok(())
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

/// Stops them; the lines on the rig's state at the end.
fn stop(server: Server, gw: sea_gateway::Gateway, expect_run: bool) -> Vec<String> {
    let lines = rig_lines(&server.srv, RIG, expect_run)
        .into_iter()
        .map(|l| {
            format!(
                "{} {l}",
                server
                    .srv
                    .state
                    .cfg
                    .bus
                    .as_ref()
                    .map_or("(no NATS)", |_| "(NATS)")
            )
        })
        .collect();
    gw.shutdown();
    server.stop();
    lines
}

/// Runs `loop-bench scale` and prints its table.
pub fn run(a: &Args) -> anyhow::Result<()> {
    let secs = a.secs;
    let (many, few) = (
        a.edge_viewers.max(a.edge_viewers_first),
        a.edge_viewers_first,
    );
    check_server_bin(&a.server_bin)?;
    // Before any thread of the rig's server or the clients' runtime starts.
    let pin = if a.pin { Some(pin_self()?) } else { None };
    if pin.is_some() {
        println!("--pin: CPU 0 holds this process: the rig's server, its sim gateway (and the pacing-only baseline), and the phases' viewers on the rig's server (in process: they share CPU 0 with the loop, as they share the rig's machine today); CPU 1 holds what a deployment puts on other machines: nats-server, the 2 edges and their viewers (`loop-bench viewers` processes, one per edge). Every phase runs so pinned.");
        println!();
    }
    eprintln!(
        "loop-bench scale: {secs} s per phase; {} viewers on the rig's server; {few} then {many} viewers over 2 edges ({})",
        a.viewers,
        a.server_bin.display()
    );
    let rt = crate::client_runtime()?;
    let mut rows = vec![Row {
        phase: baseline(secs),
        seen: None,
    }];

    // Today's design without the bus: the reference of the bus's own cost.
    let (server, gw) = rig_server(a, &rt, None, 2.0 * secs + 30.0)?;
    rows.push(watched(
        "no NATS: loop, 0 viewers",
        gw.stats(),
        secs,
        &[],
        &[],
    ));
    let aud = Audience::connect(&rt, &[server.ui_url(RIG)], a.viewers)?;
    // With --pin the local viewers are in this process: on CPU 0 with the loop.
    let local = if pin.is_some() {
        " (in process: CPU 0, with the loop)"
    } else {
        ""
    };
    let name = format!(
        "no NATS: loop, {} viewers on the rig's server{local}",
        a.viewers
    );
    rows.push(watched(&name, gw.stats(), secs, &[&aud], &[]));
    aud.close();
    let mut notes = stop(server, gw, true);

    let (nats, url) = nats_server(pin)?;
    let (server, gw) = rig_server(a, &rt, Some(&url), 4.0 * secs + 400.0)?;
    let stats = gw.stats().clone();
    rows.push(watched(
        "(a) NATS publisher: loop, 0 viewers",
        &stats,
        secs,
        &[],
        &[],
    ));
    let aud = Audience::connect(&rt, &[server.ui_url(RIG)], a.viewers)?;
    let name = format!(
        "(b) NATS publisher: loop, {} viewers on the rig's server{local}",
        a.viewers
    );
    rows.push(watched(&name, &stats, secs, &[&aud], &[]));
    aud.close();

    let mut edges = Vec::new();
    let mut edge_urls = Vec::new();
    let mut missing = None;
    for i in 1..=2 {
        let name = format!("e{i}");
        match edge_server(
            pin,
            &a.server_bin,
            &name,
            &url,
            LAB,
            &server.srv.operator_token,
        )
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
    let edge_phases = match (missing, pin) {
        (Some(e), _) => Err(e),
        (None, Some(cpu)) => (|| {
            for (tag, n) in [("c", few), ("d", many)] {
                let name = format!("({tag}) loop, {n} viewers over 2 edges (rig server: NATS only; viewers in 2 processes on CPU {cpu})");
                rows.push(watched_apart(
                    &name, &stats, secs, &edge_urls, n, cpu, &edges,
                )?);
            }
            anyhow::Ok(())
        })(),
        (None, None) => (|| {
            let c = Audience::connect(&rt, &edge_urls, few)?;
            let name = format!("(c) loop, {few} viewers over 2 edges (rig server: NATS only)");
            rows.push(watched(&name, &stats, secs, &[&c], &edges));
            let d = Audience::connect(&rt, &edge_urls, many - few)?;
            let name = format!("(d) loop, {many} viewers over 2 edges (rig server: NATS only)");
            rows.push(watched(&name, &stats, secs, &[&c, &d], &edges));
            c.close();
            d.close();
            anyhow::Ok(())
        })(),
    };
    let bus = http_get(server.srv.addr, "/api/bus").unwrap_or_default();
    print_rows(&rows);
    println!();
    if let Err(e) = &edge_phases {
        println!("THE EDGE PHASES ARE MISSING: {e:#}");
    }
    println!(
        "(a rig's telemetry is {} batches/s: {} samples each at 2 kHz. gaps: breaks in a viewer's sample numbers, summed over the viewers; ticks the rig's gateway skipped (the missed column) show as gaps to every viewer. edge CPU: each edge process's user+system time over the loop's samples)",
        2000 / sea_protocol::BATCH_LEN,
        sea_protocol::BATCH_LEN
    );
    println!(
        "rig server's /api/bus at the end: {}",
        bus.split("\r\n\r\n").nth(1).unwrap_or("(no answer)")
    );
    notes.extend(stop(server, gw, true));
    for n in notes {
        println!("{n}");
    }
    drop(edges);
    drop(nats);
    Ok(())
}
