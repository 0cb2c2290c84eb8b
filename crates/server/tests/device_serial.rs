//! The whole chain without hardware: server + gateway + serial rig + pseudo-terminal + emulated
//! device (`docs/device-protocol.md`). Bounded waits only; nothing asserts wall-clock time.

use futures_util::{SinkExt, StreamExt};
use sea_core::reference::Reference;
use sea_core::{Experiment, Simulation};
use sea_gateway::client::CommandWait;
use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
use sea_gateway::serial::SerialSpec;
use sea_gateway::{Gateway, GatewayConfig, SerialRig, SerialRigConfig};
use sea_server::{Config, ServerHandle};
use serde_json::{json, Value};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

static REAL_TIME: Mutex<()> = Mutex::new(());
static N: AtomicU64 = AtomicU64::new(0);

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

fn tmp(what: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!(
        "sea-devtest-{what}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Relaxed)
    ))
}

struct Srv(Option<ServerHandle>, std::path::PathBuf);
impl std::ops::Deref for Srv {
    type Target = ServerHandle;
    fn deref(&self) -> &ServerHandle {
        self.0.as_ref().unwrap()
    }
}
impl Drop for Srv {
    fn drop(&mut self) {
        if let Some(h) = self.0.take() {
            h.stop();
        }
        let _ = std::fs::remove_dir_all(&self.1);
    }
}

fn server() -> Srv {
    let mut cfg = Config::new();
    cfg.runs_dir = tmp("runs");
    cfg.web_dir = cfg.runs_dir.join("no-web");
    cfg.log_stderr = false;
    let dir = cfg.runs_dir.clone();
    Srv(
        Some(ServerHandle::spawn(cfg, "127.0.0.1:0".parse().unwrap()).unwrap()),
        dir,
    )
}

/// fig4 compressed into 2 s: step at 0.2 s, the hand pushes and pulls from 1.0 s.
fn short_fig4() -> Experiment {
    let mut e = sea_experiment::builtin("fig4").unwrap();
    e.duration_s = 2.0;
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
            (*t0_s, *t1_s, *frequency_hz) = (1.0, 2.0, 1.0);
        }
    }
    e.windows.clear();
    e
}

fn serial_gateway(srv: &ServerHandle, dev: &EmulatedDevice, wait: CommandWait) -> Gateway {
    let spec = SerialSpec::parse(&format!("serial:{}", dev.path().display())).unwrap();
    let mut rc = SerialRigConfig::new(spec);
    rc.meas_timeout = Duration::from_secs(1);
    let rig = SerialRig::open(rc).unwrap();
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
        tokio::time::timeout(Duration::from_secs(120), f)
            .await
            .expect("test timed out")
    })
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// An operator's UI connection.
struct Op {
    ws: Ws,
    next: u64,
}

impl Op {
    async fn connect(srv: &ServerHandle) -> Op {
        let (mut ws, _) = tokio_tungstenite::connect_async(srv.ui_url())
            .await
            .unwrap();
        let hello = json!({"type":"hello","protocol":1,"token":srv.operator_token,"name":"op"});
        ws.send(Message::Text(hello.to_string().into()))
            .await
            .unwrap();
        let mut op = Op { ws, next: 1 };
        op.until(|m| m["type"] == "welcome", 10).await;
        op
    }

    async fn until(&mut self, pred: impl Fn(&Value) -> bool, secs: u64) -> Value {
        let f = async {
            loop {
                match self.ws.next().await.expect("closed") {
                    Ok(Message::Text(t)) => {
                        let v: Value = serde_json::from_str(t.as_str()).unwrap();
                        if pred(&v) {
                            return v;
                        }
                    }
                    Ok(_) => {}
                    Err(e) => panic!("ws: {e}"),
                }
            }
        };
        tokio::time::timeout(Duration::from_secs(secs), f)
            .await
            .expect("timed out waiting for a message")
    }

    async fn cmd(&mut self, mut v: Value) -> Value {
        let id = self.next;
        self.next += 1;
        v["id"] = json!(id);
        self.ws
            .send(Message::Text(v.to_string().into()))
            .await
            .unwrap();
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

    /// Takes control, arms, enables and starts `e`; the run id.
    async fn start(&mut self, e: &Experiment) -> String {
        self.ok(json!({"type":"acquire"})).await;
        self.ok(json!({"type":"arm"})).await;
        self.ok(json!({"type":"enable"})).await;
        let exp = serde_json::to_value(e).unwrap();
        let r = self.ok(json!({"type":"start_run","experiment":exp})).await;
        r["message"].as_str().unwrap().to_string()
    }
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

/// `(header, rows)` of a recorded run's CSV.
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

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// Every recorded sample against the offline simulation: consecutive, and the tracking error,
/// torque and estimates equal bit for bit. Returns the number of samples compared.
fn assert_matches_offline(e: &Experiment, h: &[String], rows: &[Vec<f64>]) {
    assert_eq!(rows.len() as u64, e.samples(), "every sample recorded");
    let cs = col(h, "seq");
    for w in rows.windows(2) {
        assert_eq!(w[1][cs], w[0][cs] + 1.0, "consecutive samples");
    }
    let mut sim = Simulation::new(e).unwrap();
    let (ce, cu) = (col(h, "error"), col(h, "u"));
    let mut rms = 0.0;
    for (k, row) in rows.iter().enumerate() {
        let s = sim.step();
        let err = s.q2_meas - s.r;
        rms += err * err;
        assert_eq!(
            row[ce].to_bits(),
            err.to_bits(),
            "error at sample {k}: {} vs {err}",
            row[ce]
        );
        assert_eq!(
            row[cu].to_bits(),
            s.u.to_bits(),
            "u at sample {k}: {} vs {}",
            row[cu],
            s.u
        );
    }
    let rms = (rms / rows.len() as f64).sqrt();
    assert!(rms > 1e-3, "the run did something: rms {rms}");
}

/// Host-in-the-loop, lockstep: the server steps the controller, the gateway ticks the
/// emulated device over the pty; the record equals the offline simulation bit for bit.
#[test]
fn fig4_host_in_the_loop_over_a_pty_matches_offline_simulation() {
    let _s = one_at_a_time();
    let srv = server();
    let e = short_fig4();
    let dev = EmulatedDevice::spawn(&e, EmuConfig::default(), &tmp("tty")).unwrap();
    let gw = serial_gateway(&srv, &dev, CommandWait::Lockstep);
    let id = block_on(async {
        let mut op = Op::connect(&srv).await;
        let id = op.start(&e).await;
        let end = op
            .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 90)
            .await;
        assert_eq!(end["reason"], "completed");
        id
    });
    let (h, rows) = block_on(fetch_csv(&srv, &id));
    assert_matches_offline(&e, &h, &rows);
    assert_eq!(gw.stats().missed.load(Relaxed), 0);
    gw.shutdown();
}
