//! Measurement, not a test: the cost of the Foxglove endpoint. Runs the server in-process with
//! a simulated rig (one command per sample, 2 kHz) and N Foxglove clients on 127.0.0.1 that
//! subscribe to `/sea/sample` and `/sea/drive`, for N = 0 and N = 10 (or the counts given), and
//! prints per N: process CPU per sample (server + gateway + clients, from /proc/self/stat), the
//! gateway's round trip (median of the 500 ms p50s, worst p99) and missed commands, and the
//! samples each client received. Usage:
//! `cargo run --release -p sea-server --example foxglove_load -- [SECONDS] [N...]`

use futures_util::{SinkExt, StreamExt};
use sea_gateway::CommandWait;
use sea_gateway::{GatewayConfig, SimRig};
use sea_server::{Config, ServerHandle};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

/// utime + stime of this process, s.
fn cpu_s() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let rest = &s[s.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split(' ').collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    ticks / 100.0
}

async fn client(url: String, got: Arc<AtomicU64>) {
    let mut req = url.into_client_request().unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    let sub =
        r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":1},{"id":2,"channelId":2}]}"#;
    ws.send(Message::Text(sub.into())).await.unwrap();
    while let Some(Ok(m)) = ws.next().await {
        if let Message::Binary(b) = m {
            if b.len() > 13 && b[1] == 1 {
                got.fetch_add(1, Relaxed);
            }
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let secs: u64 = args.first().and_then(|a| a.parse().ok()).unwrap_or(20);
    let counts: Vec<usize> = if args.len() > 1 {
        args[1..].iter().map(|a| a.parse().unwrap()).collect()
    } else {
        vec![0, 10]
    };
    let e = sea_experiment::builtin("fig4").unwrap();
    println!("| Foxglove clients | samples | CPU per sample | rtt p50 (median) | rtt p99 (worst) | gateway missed | samples per client |");
    println!("|---|---|---|---|---|---|---|");
    for n in counts {
        let mut cfg = Config::new();
        cfg.runs_dir =
            std::env::temp_dir().join(format!("sea-fox-load-{}-{n}", std::process::id()));
        cfg.web_dir = cfg.runs_dir.join("no-web");
        cfg.log_stderr = false;
        let srv = ServerHandle::spawn(cfg, "127.0.0.1:0".parse().unwrap()).unwrap();
        let mut gcfg = GatewayConfig::new(&srv.gateway_url());
        gcfg.token = srv.gateway_token.clone();
        gcfg.reconnect = false;
        gcfg.command_wait = CommandWait::OneSample;
        let gw =
            sea_gateway::spawn(gcfg, Box::new(SimRig::from_experiment(&e, 0.01).unwrap())).unwrap();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let got: Vec<Arc<AtomicU64>> = (0..n).map(|_| Arc::default()).collect();
        for g in &got {
            rt.spawn(client(format!("ws://{}/ws/foxglove", srv.addr), g.clone()));
        }
        std::thread::sleep(Duration::from_secs(2));
        let st = || srv.state.core().status().gateway;
        let (s0, c0, m0) = (st().samples, cpu_s(), st().gateway_missed);
        let g0: Vec<u64> = got.iter().map(|g| g.load(Relaxed)).collect();
        let (mut p50, mut p99) = (Vec::new(), 0u64);
        let end = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < end {
            std::thread::sleep(Duration::from_millis(500));
            if let Some([a, b, _]) = st().rtt_us {
                p50.push(a);
                p99 = p99.max(b);
            }
        }
        let (s1, c1, m1) = (st().samples, cpu_s(), st().gateway_missed);
        p50.sort_unstable();
        let samples = s1 - s0;
        let per: Vec<u64> = got
            .iter()
            .zip(&g0)
            .map(|(g, a)| g.load(Relaxed) - a)
            .collect();
        let per_client = if per.is_empty() {
            "-".to_string()
        } else {
            format!(
                "{}..{}",
                per.iter().min().unwrap(),
                per.iter().max().unwrap()
            )
        };
        println!(
            "| {n} | {samples} | {:.1} us | {} us | {p99} us | {} | {per_client} |",
            (c1 - c0) / samples as f64 * 1e6,
            p50.get(p50.len() / 2).copied().unwrap_or(0),
            m1 - m0
        );
        gw.kill();
        drop(rt);
        let dir = srv.state.cfg.runs_dir.clone();
        srv.stop();
        let _ = std::fs::remove_dir_all(dir);
    }
}
