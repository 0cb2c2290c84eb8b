//! Edge servers (`--edge`) on a real NATS bus (a `nats-server` on a free loopback port): one rig
//! server with a sim rig and `--public-url`, two edges in process. A viewer on each edge gets
//! every telemetry batch of a run (no gap in the samples); an operator on an edge runs fig4 to
//! completion through the rig's server, whose runs an edge's `/api/runs` answers (proxied); a forged
//! request on the rig's `cmd` subject is refused and logged; a NATS restart leaves an edge's
//! viewer fed again. Counts and states only, every wait bounded.

mod common;

use common::*;
use sea_bus::remote::{Op, Reply, Request};
use sea_bus::{BusConfig, Kind, Subjects};
use sea_gateway::{CommandWait, Gateway};
use sea_server::config::EdgeConfig;
use sea_server::{Config, ServerHandle};
use sea_test_support::nats::NatsServer;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// The rig server: on a port chosen before it starts, so its `--public-url` names it.
struct RigServer {
    h: ServerHandle,
    dir: std::path::PathBuf,
}

impl std::ops::Deref for RigServer {
    type Target = ServerHandle;
    fn deref(&self) -> &ServerHandle {
        &self.h
    }
}

impl Drop for RigServer {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A free loopback port (bound and let go: nothing else here takes ports meanwhile).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

struct Lab {
    // Dropped in this order: edges, gateway, rig server, NATS.
    edges: Vec<Srv>,
    _gw: Gateway,
    srv: RigServer,
    nats: NatsServer,
    rig: String,
    public_url: String,
    experiment: sea_core::Experiment,
}

impl Lab {
    fn start() -> Lab {
        let nats = NatsServer::start(&[]);
        let url = nats.url();
        let port = free_port();
        let public_url = format!("http://127.0.0.1:{port}");
        let mut cfg = Config::new();
        let n = DIRS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        cfg.runs_dir =
            std::env::temp_dir().join(format!("sea-edge-test-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&cfg.runs_dir);
        cfg.web_dir = cfg.runs_dir.join("no-web");
        cfg.log_stderr = false;
        cfg.stale = Duration::from_secs(30); // as common::server: no test here is about it
        cfg.bus = Some(BusConfig::new(&url, "lab"));
        cfg.public_url = Some(public_url.clone());
        let dir = cfg.runs_dir.clone();
        let h = ServerHandle::spawn(cfg, format!("127.0.0.1:{port}").parse().unwrap()).unwrap();
        let srv = RigServer { h, dir };
        let experiment = short_fig4();
        let gw = gateway(&srv, &experiment, CommandWait::Lockstep);
        let rig = status(&srv).gateway.rig.unwrap().name;
        let token = srv.operator_token.clone();
        let edges: Vec<Srv> = (1..=2)
            .map(|i| {
                let (url, token) = (url.clone(), token.clone());
                server(move |c| {
                    c.bus = Some(BusConfig::new(&url, "lab"));
                    c.edge = Some(EdgeConfig {
                        name: format!("edge-{i}"),
                    });
                    c.operator_token = token;
                })
            })
            .collect();
        let lab = Lab {
            edges,
            _gw: gw,
            srv,
            nats,
            rig,
            public_url,
            experiment,
        };
        let r = rt();
        for e in &lab.edges {
            r.block_on(lab.wait_listed(e));
        }
        lab
    }

    /// Waits (60 s) until edge `e` lists the rig and has its status (a browser may connect).
    async fn wait_listed(&self, e: &ServerHandle) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let rigs = body_json(&http_get(e, "/api/rigs").await);
            let listed = rigs
                .as_array()
                .is_some_and(|a| a.iter().any(|r| r["id"] == json!(self.rig)));
            let st = http_get(e, &format!("/api/status?rig={}", self.rig)).await;
            if listed && st.starts_with("HTTP/1.1 200") {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "the edge did not list rig {} within 60 s: {rigs}",
                self.rig
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    fn edge_ui(&self, i: usize) -> String {
        format!("{}?rig={}", self.edges[i].ui_url(), self.rig)
    }
}

fn body_json(resp: &str) -> Value {
    serde_json::from_str(resp.split("\r\n\r\n").nth(1).unwrap_or("null")).unwrap_or(Value::Null)
}

/// The status and the body of an HTTP/1.1 answer (a chunked body put together).
fn body_of(resp: &str) -> (u16, String) {
    let (head, body) = resp.split_once("\r\n\r\n").unwrap_or((resp, ""));
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let chunked = head
        .lines()
        .any(|l| l.eq_ignore_ascii_case("transfer-encoding: chunked"));
    if !chunked {
        return (status, body.to_string());
    }
    let (mut out, mut rest) = (String::new(), body);
    while let Some((size, tail)) = rest.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || tail.len() < n {
            break;
        }
        out.push_str(&tail[..n]);
        rest = tail[n..].trim_start_matches("\r\n");
    }
    (status, out)
}

/// The sample `seq` column of a telemetry batch.
fn seqs(batch: &Value) -> Vec<u64> {
    batch["seq"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect()
}

/// Reads `ui`'s telemetry until `run`'s `samples` samples arrived (60 s), asserting that the
/// sample numbering has no gap from the first batch on.
async fn every_sample_of(ui: &mut Ui, run: &str, samples: u64) {
    let f = async {
        let (mut last, mut got) = (None::<u64>, 0u64);
        while got < samples {
            let m = ui.next().await.expect("the edge closed the viewer");
            if m["type"] != "telemetry" {
                continue;
            }
            for s in seqs(&m) {
                if let Some(l) = last {
                    assert_eq!(s, l + 1, "a gap in the samples");
                }
                last = Some(s);
            }
            if m["run"] == json!(run) {
                got += m["n"].as_u64().unwrap();
            }
        }
        got
    };
    let got = tokio::time::timeout(Duration::from_secs(60), f)
        .await
        .expect("the run's samples within 60 s");
    assert_eq!(got, samples, "every sample of the run");
}

#[test]
fn a_viewer_on_each_edge_gets_every_batch_of_a_run() {
    let _s = serial();
    let lab = Lab::start();
    rt().block_on(async {
        let mut v1 = Ui::connect(&lab.edge_ui(0), None, "v1").await;
        let mut v2 = Ui::connect(&lab.edge_ui(1), None, "v2").await;
        // A viewer may ping; a command needs an operator.
        assert_eq!(v1.cmd(json!({"type":"ping"})).await["type"], "ack");
        let r = v1.cmd(json!({"type":"arm"})).await;
        assert_eq!(
            (r["type"].as_str(), r["code"].as_str()),
            (Some("error"), Some("forbidden"))
        );
        let url = lab.srv.ui_url();
        let mut op = Ui::connect(&url, Some(&lab.srv.operator_token), "op").await;
        let id = start(&mut op, &lab.experiment).await;
        let n = lab.experiment.samples();
        every_sample_of(&mut v1, &id, n).await;
        every_sample_of(&mut v2, &id, n).await;
        let bus = body_json(&http_get(&lab.edges[1], "/api/bus").await);
        assert_eq!(bus["connected"], json!(true), "{bus}");
        assert_eq!(bus["edge"], "edge-2", "{bus}");
    });
}

#[test]
fn an_operator_on_an_edge_runs_fig4_and_its_runs_are_on_the_rig_server() {
    let _s = serial();
    let lab = Lab::start();
    rt().block_on(async {
        let mut op = Ui::connect(&lab.edge_ui(0), Some(&lab.srv.operator_token), "op").await;
        let id = start(&mut op, &lab.experiment).await;
        // The operator is a viewer too: its run's end comes from the mirror.
        let ended = op
            .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 60)
            .await;
        assert_eq!(ended["reason"], "completed", "{ended}");
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let runs = body_json(&http_get(&lab.srv, "/api/runs").await);
            let listed = runs.as_array().is_some_and(|a| {
                a.iter()
                    .any(|r| r["id"] == json!(id) && r["end_reason"] == "completed")
            });
            if listed {
                break;
            }
            assert!(Instant::now() < deadline, "run {id} not listed: {runs}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        // The other edge answers run requests from the rig's server (proxied, same origin for
        // the page): the same list, the same file, byte for byte.
        let path = format!("/api/runs?rig={}", lab.rig);
        let (status, list) = body_of(&http_get(&lab.edges[1], &path).await);
        assert_eq!(status, 200, "{list}");
        let (_, direct) = body_of(&http_get(&lab.srv, &path).await);
        assert_eq!(
            serde_json::from_str::<Value>(&list).unwrap(),
            serde_json::from_str::<Value>(&direct).unwrap()
        );
        let file = format!("/api/runs/{id}.csv?rig={}", lab.rig);
        let (status, csv) = body_of(&http_get(&lab.edges[1], &file).await);
        assert_eq!(status, 200, "{csv}");
        assert_eq!(csv, body_of(&http_get(&lab.srv, &file).await).1);
        let bus = body_json(&http_get(&lab.edges[1], "/api/bus").await);
        assert_eq!(bus["rigs"][0]["url"], json!(lab.public_url), "{bus}");
        let (status, missing) = body_of(&http_get(&lab.edges[1], "/api/runs/nope.csv").await);
        assert_eq!(status, 404, "{missing}");
        // ... where the run is.
        let (_, rows) = fetch_csv(&lab.srv, &id).await;
        assert_eq!(rows.len() as u64, lab.experiment.samples());
        // An operator on the other edge asks for control: the holder on edge 1 is asked (a
        // frame of the rig's server for that one connection, through the bus).
        let mut op2 = Ui::connect(&lab.edge_ui(1), Some(&lab.srv.operator_token), "op2").await;
        let r = op2.cmd(json!({"type":"acquire"})).await;
        assert_eq!(r["code"], "forbidden", "{r}");
        let asked = op.until(|m| m["type"] == "control_request", 30).await;
        assert_eq!(asked["from"]["id"], json!(op2.id), "{asked}");
        // Given: op2 holds it now.
        op.ok(json!({"type":"handover","to":op2.id})).await;
        op2.ok(json!({"type":"disable"})).await;
    });
}

#[test]
fn a_forged_request_on_the_bus_is_refused_and_logged() {
    let _s = serial();
    let lab = Lab::start();
    rt().block_on(async {
        let client = sea_bus::async_nats::connect(lab.nats.url()).await.unwrap();
        let subject = Subjects::new("lab")
            .unwrap()
            .rig(&lab.rig, Kind::Cmd)
            .unwrap();
        for op in [
            Op::Join,
            Op::Frame {
                text: r#"{"type":"arm","id":1}"#.into(),
            },
        ] {
            let req = Request {
                edge: "forger".into(),
                client: 9,
                token: Some("not-the-operator-token".into()),
                name: Some("mallory".into()),
                op,
            };
            let body = serde_json::to_vec(&req).unwrap();
            let reply = tokio::time::timeout(
                Duration::from_secs(30),
                client.request(subject.clone(), body.into()),
            )
            .await
            .expect("a reply within 30 s")
            .unwrap();
            let r: Reply = serde_json::from_slice(&reply.payload).unwrap();
            match r {
                Reply::Refused { error } => assert!(error.contains("unauthorized"), "{error}"),
                other => panic!("{other:?}"),
            }
        }
    });
    let audit = lab.srv.state.cfg.runs_dir.join("audit.log");
    wait_for("the refusal in the audit log", 30, || {
        std::fs::read_to_string(&audit).is_ok_and(|l| {
            l.lines()
                .filter(|l| l.contains("forger/9") && l.contains("refused"))
                .count()
                >= 2
        })
    });
    // The drive did not move.
    assert_eq!(
        serde_json::to_value(status(&lab.srv).drive).unwrap(),
        "disabled"
    );
}

#[test]
fn an_edge_viewer_is_fed_again_after_a_nats_restart() {
    let _s = serial();
    let mut lab = Lab::start();
    let rt = rt();
    let url = lab.edge_ui(0);
    let mut v = rt.block_on(Ui::connect(&url, None, "v"));
    let token = lab.srv.operator_token.clone();
    let mut op = rt.block_on(Ui::connect(&url, Some(&token), "op"));
    let telemetry = |m: &Value| m["type"] == "telemetry";
    let mut last = rt.block_on(async {
        let mut last = 0;
        for _ in 0..3 {
            last = *seqs(&v.until(telemetry, 60).await).last().unwrap();
        }
        last
    });
    lab.nats.kill();
    let edge = &lab.edges[0];
    rt.block_on(async {
        let deadline = Instant::now() + Duration::from_secs(60);
        while body_json(&http_get(edge, "/api/bus").await)["connected"] != json!(false) {
            assert!(Instant::now() < deadline, "the edge did not see NATS go");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        // An operator's command cannot reach the rig's server: an error, not a hang.
        let r = op.cmd(json!({"type":"ping"})).await;
        assert_eq!(r["type"], "error", "{r}");
        // What was on its way before NATS went (bounded: nothing new comes while it is down).
        let deadline = Instant::now() + Duration::from_secs(30);
        while let Ok(Some(m)) = tokio::time::timeout(Duration::from_secs(2), v.next()).await {
            if telemetry(&m) {
                last = last.max(*seqs(&m).last().unwrap());
            }
            assert!(
                Instant::now() < deadline,
                "telemetry went on with NATS down"
            );
        }
    });
    lab.nats.restart();
    rt.block_on(async {
        let m = v.until(|m| telemetry(m) && seqs(m)[0] > last, 60).await;
        assert!(seqs(&m)[0] > last);
        let bus = body_json(&http_get(edge, "/api/bus").await);
        assert!(bus["disconnects"].as_u64() >= Some(1), "{bus}");
    });
}
