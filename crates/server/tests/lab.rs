//! End-to-end tests: server + simulated gateway on 127.0.0.1 (port 0), real WebSocket clients.
//! Real-time tests run one at a time (a lock), every wait is bounded, and nothing asserts on
//! wall-clock timing (this VM stalls): only counts and states.

use futures_util::{SinkExt, StreamExt};
use sea_core::reference::Reference;
use sea_core::{Experiment, Simulation};
use sea_gateway::client::CommandWait;
use sea_gateway::{Gateway, GatewayConfig, SimRig};
use sea_server::{Config, ServerHandle};
use serde_json::{json, Value};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

static REAL_TIME: Mutex<()> = Mutex::new(());
static DIRS: AtomicU64 = AtomicU64::new(0);

fn serial() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

fn server(tweak: impl FnOnce(&mut Config)) -> ServerHandle {
    let mut cfg = Config::new();
    let n = DIRS.fetch_add(1, Relaxed);
    cfg.runs_dir = std::env::temp_dir().join(format!("sea-server-test-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cfg.runs_dir);
    cfg.web_dir = cfg.runs_dir.join("no-web");
    cfg.log_stderr = false;
    tweak(&mut cfg);
    ServerHandle::spawn(cfg, "127.0.0.1:0".parse().unwrap()).unwrap()
}

/// fig4 compressed into 3 s: step at 0.2 s, the hand pushes and pulls from 1.5 s.
fn short_fig4() -> Experiment {
    let mut e = sea_experiment::builtin("fig4").unwrap();
    e.duration_s = 3.0;
    if let Reference::Step { t0_s, .. } = &mut e.reference {
        *t0_s = 0.2;
    }
    for d in &mut e.disturbances {
        if let sea_core::experiment::Profile::PushPull {
            t0_s,
            t1_s,
            frequency_hz,
            ..
        } = &mut d.profile
        {
            (*t0_s, *t1_s, *frequency_hz) = (1.5, 3.0, 1.0);
        }
    }
    e.windows.clear();
    e
}

fn gateway(srv: &ServerHandle, e: &Experiment, wait: CommandWait) -> Gateway {
    let rig = SimRig::from_experiment(e, 0.01).unwrap();
    let mut cfg = GatewayConfig::new(&srv.gateway_url());
    cfg.reconnect = false;
    cfg.command_wait = wait;
    let g = sea_gateway::spawn(cfg, Box::new(rig)).unwrap();
    wait_for("gateway connected", 20, || {
        srv.state.core().status().gateway.samples > 10
    });
    g
}

fn wait_for(what: &str, secs: u64, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn block_on<F: std::future::Future>(f: F) -> F::Output {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(90), f)
            .await
            .expect("test timed out")
    })
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

struct Ui {
    ws: Ws,
    id: u64,
    next_cmd: u64,
}

impl Ui {
    async fn raw(url: &str) -> Ws {
        tokio_tungstenite::connect_async(url).await.unwrap().0
    }

    async fn connect(url: &str, token: Option<&str>, name: &str) -> Ui {
        let mut ws = Self::raw(url).await;
        let hello = json!({"type":"hello","protocol":1,"token":token,"name":name});
        ws.send(Message::Text(hello.to_string().into()))
            .await
            .unwrap();
        let mut ui = Ui {
            ws,
            id: 0,
            next_cmd: 1,
        };
        let w = ui.until(|m| m["type"] == "welcome", 10).await;
        ui.id = w["client_id"].as_u64().unwrap();
        ui
    }

    async fn send_text(&mut self, t: String) {
        self.ws.send(Message::Text(t.into())).await.unwrap();
    }

    async fn next(&mut self) -> Option<Value> {
        loop {
            match self.ws.next().await? {
                Ok(Message::Text(t)) => return Some(serde_json::from_str(t.as_str()).unwrap()),
                Ok(Message::Close(_)) | Err(_) => return None,
                Ok(_) => {}
            }
        }
    }

    async fn until(&mut self, pred: impl Fn(&Value) -> bool, secs: u64) -> Value {
        let f = async {
            loop {
                let m = self.next().await.expect("connection closed while waiting");
                if pred(&m) {
                    return m;
                }
            }
        };
        tokio::time::timeout(Duration::from_secs(secs), f)
            .await
            .expect("timed out waiting for a message")
    }

    /// Sends a command with a fresh id; returns the ack or error replying to it.
    async fn cmd(&mut self, mut v: Value) -> Value {
        let id = self.next_cmd;
        self.next_cmd += 1;
        v["id"] = json!(id);
        self.send_text(v.to_string()).await;
        self.until(
            |m| (m["type"] == "ack" || m["type"] == "error") && m["id"] == json!(id),
            30,
        )
        .await
    }

    async fn ok(&mut self, v: Value) -> Value {
        let r = self.cmd(v.clone()).await;
        assert_eq!(r["type"], "ack", "{v} -> {r}");
        r
    }
}

/// Operator takes control, arms, enables and starts `e`; returns the run id.
async fn start(op: &mut Ui, e: &Experiment) -> String {
    op.ok(json!({"type":"acquire"})).await;
    op.ok(json!({"type":"arm"})).await;
    op.ok(json!({"type":"enable"})).await;
    let exp = serde_json::to_value(e).unwrap();
    let r = op.ok(json!({"type":"start_run","experiment":exp})).await;
    r["message"].as_str().unwrap().to_string()
}

/// `(header, rows)` of a recorded run's CSV, fetched over REST.
async fn fetch_csv(srv: &ServerHandle, id: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = http_get(srv, &format!("/api/runs/{id}.csv")).await;
    let body = text.split("\r\n\r\n").nth(1).unwrap().to_string();
    let mut lines = body.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

async fn http_get(srv: &ServerHandle, path: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
    let req = format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.unwrap();
    String::from_utf8(out).unwrap()
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// Server + sim gateway run fig4 (compressed to 3 s) in real time; the recorded tracking error
/// matches the offline simulation of the same experiment.
///
/// The sim gateway runs in lockstep (each sample waits up to 1 s for its command, so stalls of
/// this VM or a slow debug build do not change the simulated world; real-time misses are what
/// `loop-bench` measures). Tolerance: with no missed command the remote loop computes exactly
/// what the offline simulation does, so the error traces agree to 1e-9 rad (measured: bit for
/// bit). If a command was missed anyway (a stall over 1 s), the RMS error must agree within
/// 10 % + 2e-4 rad.
#[test]
fn fig4_matches_offline_simulation() {
    let _s = serial();
    let srv = server(|_| {});
    let e = short_fig4();
    let gw = gateway(&srv, &e, CommandWait::Lockstep);
    let missed_before = gw.stats().missed.load(Relaxed);
    let id = block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = start(&mut op, &e).await;
        let end = op
            .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 60)
            .await;
        assert_eq!(end["reason"], "completed");
        assert_eq!(end["samples"], json!(e.samples()));
        id
    });
    let missed = gw.stats().missed.load(Relaxed) - missed_before;
    let (h, rows) = block_on(fetch_csv(&srv, &id));
    assert_eq!(rows.len() as u64, e.samples(), "every sample recorded");
    let (ci, cs) = (col(&h, "error"), col(&h, "seq"));
    for w in rows.windows(2) {
        assert_eq!(w[1][cs], w[0][cs] + 1.0, "consecutive samples");
    }
    let mut sim = Simulation::new(&e).unwrap();
    let offline: Vec<f64> = (0..e.samples())
        .map(|_| sim.step())
        .map(|s| s.q2_meas - s.r)
        .collect();
    let remote: Vec<f64> = rows.iter().map(|r| r[ci]).collect();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let max_diff = offline
        .iter()
        .zip(&remote)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let (ro, rr) = (rms(&offline), rms(&remote));
    eprintln!("fig4: rms offline {ro:.3e} remote {rr:.3e} max diff {max_diff:.3e} rad; gateway missed {missed}");
    if missed == 0 {
        assert!(max_diff < 1e-9, "identical loop, max diff {max_diff}");
    } else {
        assert!(
            (rr - ro).abs() < 0.1 * ro + 2e-4,
            "rms offline {ro} remote {rr} ({missed} missed)"
        );
    }
    assert!(ro > 1e-3, "the run did something: rms {ro}");
    gw.shutdown();
}
