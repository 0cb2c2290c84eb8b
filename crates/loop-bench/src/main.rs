//! `loop-bench`: loopback latency of the remote loop at 2 kHz, next to a pacing-only baseline
//! measured in the same run (this VM stalls, so the baseline is what the loop is judged against).
//!
//! ```text
//! cargo run --release -p sea-loop-bench -- [--seconds 20] [--viewers 50] [--foxglove 10] [--transport direct|threaded]
//! ```
//! Phases, each `--seconds` long: (1) a thread that only paces 2 kHz ticks; (2) server + sim
//! gateway (hardware-like: ticks lost in a stall are skipped) running fig4's plant and controller
//! on a 0.05 rad 1 Hz sine (recorded) with no viewer;
//! (3) the same with `--foxglove` Foxglove WebSocket clients subscribed to every channel (skipped
//! with 0); (4) those still connected plus `--viewers` telemetry viewers connected and reading,
//! plus one that never reads. A deadline is missed when the command of a sample is not back on the gateway's pacing
//! thread before the next tick, or the tick was skipped. Round trip: measurement handed to the
//! IO thread -> its command back on the pacing thread.

use futures_util::{SinkExt, StreamExt};
use sea_gateway::pacing::{wait_until, Histogram, Schedule};
use sea_gateway::Stats;
use sea_gateway::{GatewayConfig, SimRig};
use sea_server::{Config, ServerHandle};
use serde_json::json;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

const TS: Duration = Duration::from_micros(500);

struct Phase {
    name: String,
    ticks: u64,
    hist: Vec<Duration>,
    max: Duration,
    missed: u64,
    skipped: u64,
    late: u64,
    cpu_us_per_sample: Option<f64>,
}

fn print(phases: &[Phase]) {
    println!("| phase | ticks | p50 | p99 | p99.9 | max | missed deadlines | of which skipped | late wake-ups (> Ts/2) | server CPU per sample |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for p in phases {
        let cpu = p
            .cpu_us_per_sample
            .map_or("-".to_string(), |c| format!("{c:.1} us"));
        println!(
            "| {} | {} | {} us | {} us | {} us | {:.1} ms | {} ({:.2} %) | {} | {} | {cpu} |",
            p.name,
            p.ticks,
            p.hist[0].as_micros(),
            p.hist[1].as_micros(),
            p.hist[2].as_micros(),
            p.max.as_secs_f64() * 1e3,
            p.missed,
            100.0 * p.missed as f64 / p.ticks.max(1) as f64,
            p.skipped,
            p.late,
        );
    }
}

fn quantiles(h: &Histogram) -> Vec<Duration> {
    vec![h.quantile(0.5), h.quantile(0.99), h.quantile(0.999)]
}

/// Pacing only: the same sleep-then-spin wait, nothing else.
fn baseline(secs: f64) -> Phase {
    let h = Histogram::new();
    let start = Instant::now();
    let sched = Schedule::new(start + TS, TS);
    let end = start + Duration::from_secs_f64(secs);
    let (mut k, mut ticks, mut skipped, mut missed, mut late) = (0u64, 0u64, 0u64, 0u64, 0u64);
    while Instant::now() < end {
        let deadline = sched.tick(k);
        wait_until(deadline);
        let now = Instant::now();
        let lateness = now.saturating_duration_since(deadline);
        h.record(lateness);
        ticks += 1;
        if lateness > TS / 2 {
            late += 1;
        }
        if lateness >= TS {
            missed += 1;
        }
        let current = sched.current(now);
        if current > k {
            skipped += current - k;
            missed += current - k;
            k = current;
        }
        k += 1;
    }
    Phase {
        name: "pacing only (wake-up lateness)".into(),
        ticks: ticks + skipped,
        hist: quantiles(&h),
        max: h.max(),
        missed,
        skipped,
        late,
        cpu_us_per_sample: None,
    }
}

/// CPU time (us) of the server's threads (tokio workers named `sea-srv-worker`, the recorder).
fn server_cpu_us() -> Option<f64> {
    let tick = 100.0; // USER_HZ on Linux
    let mut total = 0.0;
    for t in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !(comm.starts_with("sea-srv") || comm.starts_with("sea-recorder")) {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("stat")).ok()?;
        let after = stat.rsplit_once(')')?.1;
        let f: Vec<&str> = after.split_whitespace().collect();
        let (u, s): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
        total += (u + s) / tick * 1e6;
    }
    Some(total)
}

fn measure(name: &str, stats: &Stats, secs: f64) -> Phase {
    stats.rtt.reset();
    let (s0, m0, k0, l0) = (
        stats.samples.load(Relaxed),
        stats.deadline_missed.load(Relaxed),
        stats.skipped.load(Relaxed),
        stats.late.load(Relaxed),
    );
    let c0 = server_cpu_us();
    std::thread::sleep(Duration::from_secs_f64(secs));
    let (s1, m1, k1, l1) = (
        stats.samples.load(Relaxed),
        stats.deadline_missed.load(Relaxed),
        stats.skipped.load(Relaxed),
        stats.late.load(Relaxed),
    );
    let c1 = server_cpu_us();
    let samples = s1 - s0;
    Phase {
        name: name.into(),
        ticks: samples + (k1 - k0),
        hist: quantiles(&stats.rtt),
        max: stats.rtt.max(),
        missed: m1 - m0,
        skipped: k1 - k0,
        late: l1 - l0,
        cpu_us_per_sample: c0.zip(c1).map(|(a, b)| (b - a) / samples.max(1) as f64),
    }
}

/// Transport floor: a raw synchronous WebSocket client on the pacing thread itself (no thread
/// handoff), speaking the gateway protocol to the server with the drive disabled.
fn raw_client(url: &str, token: Option<&str>, secs: f64) -> anyhow::Result<Phase> {
    use tokio_tungstenite::tungstenite;
    let addr = url
        .trim_start_matches("ws://")
        .split('/')
        .next()
        .unwrap_or_default()
        .to_string();
    let stream = std::net::TcpStream::connect(addr)?;
    stream.set_nodelay(true)?;
    let (mut ws, _) =
        tungstenite::client::client(url, stream).map_err(|e| anyhow::anyhow!("{e}"))?;
    let rig = json!({"name":"raw","kind":"sim","motor_counts_per_rev":8192,"link_counts_per_rev":4096,
                     "ts_s":0.0005,"torque_limit_nm":0.2,"watchdog_s":0.01});
    ws.send(Message::Text(
        json!({"type":"hello","protocol":1,"rig":rig,"token":token})
            .to_string()
            .into(),
    ))?;
    let welcome = ws.read()?;
    anyhow::ensure!(
        welcome.to_text().unwrap_or("").contains("\"welcome\""),
        "the server refused the raw client: {welcome}"
    );
    ws.get_ref()
        .set_read_timeout(Some(Duration::from_millis(100)))?;
    let h = Histogram::new();
    let start = Instant::now();
    let sched = Schedule::new(start + TS, TS);
    let end = start + Duration::from_secs_f64(secs);
    let (mut k, mut ticks, mut missed, mut late) = (0u64, 0u64, 0u64, 0u64);
    while Instant::now() < end {
        let deadline = sched.tick(k);
        wait_until(deadline);
        if Instant::now() > deadline + TS / 2 {
            late += 1;
        }
        let sent = Instant::now();
        let m = json!({"type":"meas","seq":k,"t_us":0,"q1":0,"q2":0,"applied_nm":0.0,"missed":0,"late":0});
        ws.send(Message::Text(m.to_string().into()))?;
        loop {
            if let Message::Text(t) = ws.read()? {
                if t.as_str().starts_with(r#"{"type":"cmd""#) {
                    break;
                }
            }
        }
        let now = Instant::now();
        h.record(now - sent);
        if now > sched.tick(k + 1) {
            missed += 1;
        }
        ticks += 1;
        let current = sched.current(Instant::now());
        if current > k {
            missed += current - k;
            ticks += current - k;
            k = current;
        }
        k += 1;
    }
    let _ = ws.close(None);
    Ok(Phase {
        name: "raw sync client on the pacing thread, drive disabled (round trip)".into(),
        ticks,
        hist: quantiles(&h),
        max: h.max(),
        missed,
        skipped: 0,
        late,
        cpu_us_per_sample: None,
    })
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn ui(url: &str, token: Option<&str>, name: &str) -> anyhow::Result<Ws> {
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await?;
    let hello = json!({"type":"hello","protocol":1,"token":token,"name":name});
    ws.send(Message::Text(hello.to_string().into())).await?;
    Ok(ws)
}

async fn command(ws: &mut Ws, v: serde_json::Value) -> anyhow::Result<()> {
    let id = v["id"].clone();
    ws.send(Message::Text(v.to_string().into())).await?;
    while let Some(m) = ws.next().await {
        if let Message::Text(t) = m? {
            let r: serde_json::Value = serde_json::from_str(t.as_str())?;
            if r["id"] == id && (r["type"] == "ack" || r["type"] == "error") {
                anyhow::ensure!(r["type"] == "ack", "{v} -> {r}");
                return Ok(());
            }
        }
    }
    anyhow::bail!("closed")
}

/// A Foxglove WebSocket client (`foxglove.websocket.v1`) subscribed to every channel the server
/// advertises.
async fn foxglove_client(url: &str) -> anyhow::Result<Ws> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut req = url.into_client_request()?;
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1".parse()?);
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await?;
    loop {
        let Some(m) = tokio::time::timeout(Duration::from_secs(10), ws.next()).await? else {
            anyhow::bail!("closed before advertise");
        };
        let Message::Text(t) = m? else { continue };
        let v: serde_json::Value = serde_json::from_str(t.as_str())?;
        if v["op"] != "advertise" {
            continue;
        }
        let subs: Vec<serde_json::Value> = v["channels"]
            .as_array()
            .map(|c| {
                c.iter()
                    .enumerate()
                    .map(|(i, c)| json!({"id": i, "channelId": c["id"]}))
                    .collect()
            })
            .unwrap_or_default();
        let sub = json!({"op": "subscribe", "subscriptions": subs});
        ws.send(Message::Text(sub.to_string().into())).await?;
        return Ok(ws);
    }
}

fn main() -> anyhow::Result<()> {
    let (mut secs, mut viewers, mut foxglove) = (20.0f64, 50usize, 10usize);
    let mut transport = sea_gateway::Transport::Direct;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seconds" => secs = args.next().unwrap_or_default().parse()?,
            "--viewers" => viewers = args.next().unwrap_or_default().parse()?,
            "--foxglove" => foxglove = args.next().unwrap_or_default().parse()?,
            "--transport" => {
                transport = match args.next().as_deref() {
                    Some("direct") => sea_gateway::Transport::Direct,
                    Some("threaded") => sea_gateway::Transport::Threaded,
                    other => anyhow::bail!("--transport direct|threaded, got {other:?}"),
                }
            }
            "--bench" => {}
            other => anyhow::bail!(
                "unknown argument {other}; usage: loop-bench [--seconds S] [--viewers N] [--foxglove N]"
            ),
        }
    }
    eprintln!("loop-bench: {secs} s per phase, {foxglove} Foxglove subscribers, then {viewers} viewers in the last phase, gateway transport {transport:?}");
    let mut phases = vec![baseline(secs)];

    let mut cfg = Config::new();
    cfg.runs_dir = std::env::temp_dir().join(format!("sea-loop-bench-{}", std::process::id()));
    cfg.web_dir = cfg.runs_dir.join("no-web");
    cfg.log_stderr = false;
    let runs_dir = cfg.runs_dir.clone();
    let srv = ServerHandle::spawn(cfg, "127.0.0.1:0".parse()?)?;
    phases.push(raw_client(
        &srv.gateway_url(),
        srv.gateway_token.as_deref(),
        secs,
    )?);
    let t0 = Instant::now();
    while srv.state.core().status().gateway.connected {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(10),
            "raw client did not disconnect"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let e = sea_experiment::builtin("fig4").ok_or_else(|| anyhow::anyhow!("no fig4"))?;
    // CatchUp: a stall of this VM pauses the simulated world instead of letting the held torque
    // act for the whole stall (which on this VM drives the plant into a limit fault); the
    // deadline count below treats every late tick as missed either way.
    let rig = SimRig::from_experiment(&e, 0.01)?;
    let mut gcfg = GatewayConfig::new(&srv.gateway_url());
    gcfg.token = srv.gateway_token.clone();
    gcfg.transport = transport;
    let gw = sea_gateway::spawn(gcfg, Box::new(rig))?;
    let stats = gw.stats().clone();
    let t0 = Instant::now();
    while stats.cmds.load(Relaxed) < 100 {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(20),
            "gateway did not connect"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("bench-clients")
        .enable_all()
        .build()?;
    let ui_url = srv.ui_url();
    let token = srv.operator_token.clone();
    // fig4's plant and controller tracking a gentle 1 Hz sine: a stall of this VM with the torque
    // held (as on hardware, nobody can zero it while the gateway is stalled) must not throw the
    // rig into a velocity-limit fault mid-measurement.
    let mut bench_e = e.clone();
    bench_e.name = "bench-sine".into();
    let loop_phases = if foxglove > 0 { 3.0 } else { 2.0 };
    bench_e.duration_s = loop_phases * secs + 10.0;
    bench_e.reference = sea_core::reference::Reference::Sine {
        t0_s: 0.2,
        amplitude: 0.05,
        frequency_hz: 1.0,
        offset: 0.0,
        fade_in_s: 0.5,
    };
    bench_e.windows.clear();
    let exp = serde_json::to_value(&bench_e)?;
    let _op = rt.block_on(async {
        let mut op = ui(&ui_url, Some(&token), "bench").await?;
        command(&mut op, json!({"type":"acquire","id":1})).await?;
        command(&mut op, json!({"type":"arm","id":2})).await?;
        command(&mut op, json!({"type":"enable","id":3})).await?;
        command(&mut op, json!({"type":"start_run","id":4,"experiment":exp})).await?;
        // The operator's connection is read to the end: one left unread fills, the server drops
        // it at its send timeout, and the deadman then stops the run and disables the drive.
        anyhow::Ok(tokio::spawn(async move {
            while let Some(Ok(_)) = op.next().await {}
        }))
    })?;
    std::thread::sleep(Duration::from_secs(1));
    phases.push(measure("loop, 0 viewers (round trip)", &stats, secs));

    // Foxglove WebSocket clients subscribed to every advertised channel (docs/telemetry.md).
    let fox_bytes = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    if foxglove > 0 {
        let fox_url = format!("ws://{}/ws/foxglove", srv.addr);
        rt.block_on(async {
            for _ in 0..foxglove {
                let mut ws = foxglove_client(&fox_url).await?;
                let n = fox_bytes.clone();
                tokio::spawn(async move {
                    while let Some(Ok(m)) = ws.next().await {
                        if let Message::Binary(b) = m {
                            n.fetch_add(b.len() as u64, Relaxed);
                        }
                    }
                });
            }
            anyhow::Ok(())
        })?;
        std::thread::sleep(Duration::from_secs(1));
        let b0 = fox_bytes.load(Relaxed);
        phases.push(measure(
            &format!("loop, {foxglove} Foxglove subscribers (round trip)"),
            &stats,
            secs,
        ));
        anyhow::ensure!(
            fox_bytes.load(Relaxed) > b0,
            "the Foxglove subscribers received nothing"
        );
    }

    let received = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let _stuck = rt.block_on(async {
        let mut tasks = Vec::new();
        for i in 0..viewers {
            let mut ws = ui(&ui_url, None, &format!("v{i}")).await?;
            let n = received.clone();
            tasks.push(tokio::spawn(async move {
                while let Some(Ok(m)) = ws.next().await {
                    if let Message::Text(t) = m {
                        n.fetch_add(t.len() as u64, Relaxed);
                    }
                }
            }));
        }
        ui(&ui_url, None, "never-reads").await
    })?;
    std::thread::sleep(Duration::from_secs(1));
    let b0 = received.load(Relaxed);
    phases.push(measure(
        &format!("loop, {viewers} viewers + 1 never reading (round trip)"),
        &stats,
        secs,
    ));
    let mb_s = (received.load(Relaxed) - b0) as f64 / secs / 1e6;
    let st = srv.state.core().status();
    print(&phases);
    println!();
    println!(
        "viewers received {mb_s:.2} MB/s in total; viewers connected at the end: {}; drive {:?}; gateway samples {} (server missed {}, seq gaps {})",
        st.viewers, st.drive, st.gateway.samples, st.gateway.server_missed, st.gateway.seq_gaps
    );
    if let Some(f) = &st.fault {
        println!("fault during the bench: {}: {}", f.code, f.message);
    }
    if st.drive != sea_protocol::status::DriveState::Enabled || st.run.is_none() {
        println!("WARNING: the drive or the run did not last the bench: the loop rows are not a running controller's");
    }
    gw.shutdown();
    srv.stop();
    let _ = std::fs::remove_dir_all(runs_dir);
    Ok(())
}
