//! Helpers shared by the server's end-to-end tests.
#![allow(dead_code)]

use futures_util::{SinkExt, StreamExt};
use sea_core::reference::Reference;
use sea_core::Experiment;
use sea_gateway::CommandWait;
use sea_gateway::{Gateway, GatewayConfig, SimRig};
use sea_server::{Config, ServerHandle};
use serde_json::{json, Value};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

pub static REAL_TIME: Mutex<()> = Mutex::new(());
pub static DIRS: AtomicU64 = AtomicU64::new(0);

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    REAL_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// A test server; its runs directory goes away with it unless handed on.
pub struct Srv {
    h: Option<ServerHandle>,
    dir: Option<std::path::PathBuf>,
}

impl std::ops::Deref for Srv {
    type Target = ServerHandle;
    fn deref(&self) -> &ServerHandle {
        self.h.as_ref().expect("running")
    }
}

impl Srv {
    /// Stops the server (every connection cut).
    pub fn stop(mut self) {
        if let Some(h) = self.h.take() {
            h.stop();
        }
    }
    /// Stops the server and keeps its runs directory for the next one.
    pub fn stop_keeping_runs(mut self) -> std::path::PathBuf {
        let dir = self.dir.take().expect("dir");
        self.stop();
        dir
    }
}

impl Drop for Srv {
    fn drop(&mut self) {
        if let Some(h) = self.h.take() {
            h.stop();
        }
        if let Some(d) = self.dir.take() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

pub fn server(tweak: impl FnOnce(&mut Config)) -> Srv {
    let mut cfg = Config::new();
    let n = DIRS.fetch_add(1, Relaxed);
    cfg.runs_dir = std::env::temp_dir().join(format!("sea-server-test-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cfg.runs_dir);
    cfg.web_dir = cfg.runs_dir.join("no-web");
    cfg.log_stderr = false;
    // A stall of this VM (hundreds of ms under load) stalls the gateway thread and the server's
    // supervisor alike: with the 250 ms default the supervisor may wake first and fault the drive
    // `stale_measurement` although nothing was lost. No test here is about that rule (the drive's
    // unit tests check it on a virtual clock, `drive/tests.rs`), so it is set out of reach; a
    // lost gateway is still seen at once (its connection closes).
    cfg.stale = Duration::from_secs(30);
    tweak(&mut cfg);
    let dir = Some(cfg.runs_dir.clone());
    Srv {
        h: Some(ServerHandle::spawn(cfg, "127.0.0.1:0".parse().unwrap()).unwrap()),
        dir,
    }
}

/// fig4 compressed into 3 s: step at 0.2 s, the hand pushes and pulls from 1.5 s.
pub fn short_fig4() -> Experiment {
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

pub fn gateway(srv: &ServerHandle, e: &Experiment, wait: CommandWait) -> Gateway {
    let rig = SimRig::from_experiment(e, 0.01).unwrap();
    gateway_for(srv, Box::new(rig), wait)
}

/// A gateway for `rig` (no reconnection), once the server has seen its first measurements.
pub fn gateway_for(
    srv: &ServerHandle,
    rig: Box<dyn sea_gateway::Rig>,
    wait: CommandWait,
) -> Gateway {
    let mut cfg = GatewayConfig::new(&srv.gateway_url());
    cfg.token = srv.gateway_token.clone();
    cfg.reconnect = false;
    cfg.command_wait = wait;
    let g = sea_gateway::spawn(cfg, rig).unwrap();
    wait_for("gateway connected", 20, || {
        srv.state.core().status().gateway.samples > 10
    });
    g
}

pub use sea_test_support::wait_for;

pub fn block_on<F: std::future::Future>(f: F) -> F::Output {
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

pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

pub struct Ui {
    pub ws: Ws,
    pub id: u64,
    pub next_cmd: u64,
}

impl Ui {
    pub async fn raw(url: &str) -> Ws {
        tokio_tungstenite::connect_async(url).await.unwrap().0
    }

    pub async fn connect(url: &str, token: Option<&str>, name: &str) -> Ui {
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

    pub async fn send_text(&mut self, t: String) {
        self.ws.send(Message::Text(t.into())).await.unwrap();
    }

    pub async fn next(&mut self) -> Option<Value> {
        loop {
            match self.ws.next().await? {
                Ok(Message::Text(t)) => return Some(serde_json::from_str(t.as_str()).unwrap()),
                Ok(Message::Close(_)) | Err(_) => return None,
                Ok(_) => {}
            }
        }
    }

    pub async fn until(&mut self, pred: impl Fn(&Value) -> bool, secs: u64) -> Value {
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
    pub async fn cmd(&mut self, mut v: Value) -> Value {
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

    pub async fn ok(&mut self, v: Value) -> Value {
        let r = self.cmd(v.clone()).await;
        assert_eq!(r["type"], "ack", "{v} -> {r}");
        r
    }
}

/// Operator takes control, arms, enables and starts `e`; returns the run id.
pub async fn start(op: &mut Ui, e: &Experiment) -> String {
    op.ok(json!({"type":"acquire"})).await;
    op.ok(json!({"type":"arm"})).await;
    op.ok(json!({"type":"enable"})).await;
    let exp = serde_json::to_value(e).unwrap();
    let r = op.ok(json!({"type":"start_run","experiment":exp})).await;
    r["message"].as_str().unwrap().to_string()
}

/// `(header, rows)` of a recorded run's CSV, fetched over REST.
pub async fn fetch_csv(srv: &ServerHandle, id: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = http_get(srv, &format!("/api/runs/{id}.csv")).await;
    parse_csv(text.split("\r\n\r\n").nth(1).unwrap())
}

/// `(header, rows)` of a CSV of the one telemetry layout; an empty cell is an absent value (NaN).
pub fn parse_csv(body: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    sea_telemetry::parse_csv(body).expect("a CSV of the telemetry layout")
}

pub async fn http_get(srv: &ServerHandle, path: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
        srv.addr
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.unwrap();
    String::from_utf8(out).unwrap()
}

pub fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

pub fn status(srv: &ServerHandle) -> sea_protocol::ui::Status {
    srv.state.core().status()
}

pub async fn http_get_with(srv: &ServerHandle, path: &str, headers: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: {}\r\n{headers}Connection: close\r\n\r\n",
        srv.addr
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.unwrap();
    String::from_utf8_lossy(&out).into_owned()
}

/// Reads a recording's MCAP file and checks it against the same run's CSV (`header`, `rows`):
/// every MCAP sample equals its CSV row bit for bit (absent = empty cell = left out). `complete`:
/// the file was finalised and holds every row. Returns the samples in the MCAP file.
pub fn assert_mcap_matches_csv(
    path: &std::path::Path,
    header: &[String],
    rows: &[Vec<f64>],
    complete: bool,
) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let (msgs, finalised) = sea_telemetry::read_messages(&bytes).unwrap();
    assert_eq!(finalised, complete, "{}", path.display());
    assert_eq!(header, sea_core::telemetry::NAMES);
    let samples: Vec<_> = msgs
        .iter()
        .filter(|m| m.topic == sea_telemetry::TOPIC_SAMPLE)
        .collect();
    if complete {
        assert_eq!(samples.len(), rows.len(), "every sample in the MCAP file");
        let topics: Vec<&str> = msgs.iter().map(|m| m.topic.as_str()).collect();
        assert_eq!(topics[0], sea_telemetry::TOPIC_RUN);
        assert_eq!(topics[1], sea_telemetry::TOPIC_DRIVE);
        assert_eq!(*topics.last().unwrap(), sea_telemetry::TOPIC_RUN);
    }
    assert!(samples.len() <= rows.len());
    for (k, (m, r)) in samples.iter().zip(rows).enumerate() {
        let got = sea_telemetry::parse_sample_json(&m.data).unwrap().values();
        for (i, name) in header.iter().enumerate() {
            assert_eq!(got[i].to_bits(), r[i].to_bits(), "sample {k} {name}");
        }
    }
    samples.len()
}
