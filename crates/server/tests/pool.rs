//! The pool: several rigs on one server, each with its own loop, recorder and streams. Server
//! and simulated gateways (in process) on 127.0.0.1 port 0, bounded in count and time; nothing
//! here asserts a duration (lockstep gateways make the runs complete however slow the machine).

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use sea_gateway::{CommandWait, Gateway, GatewayConfig, SimRig};
use serde_json::{json, Value};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// An in-process simulated gateway for rig `name` (no reconnection).
fn named_gateway(
    srv: &sea_server::ServerHandle,
    e: &sea_core::Experiment,
    name: &str,
    wait: CommandWait,
) -> Gateway {
    let rig = SimRig::new(&e.plant, name, e.controller.ts_s, 0.2, 0.01).unwrap();
    let mut cfg = GatewayConfig::new(&srv.gateway_url());
    cfg.token = srv.gateway_token.clone();
    cfg.reconnect = false;
    cfg.command_wait = wait;
    sea_gateway::spawn(cfg, Box::new(rig)).unwrap()
}

/// The status of rig `id`.
fn rig_status(srv: &sea_server::ServerHandle, id: &str) -> sea_protocol::ui::Status {
    srv.state.pool.get(id).expect("the rig").status()
}

fn connected(srv: &sea_server::ServerHandle, id: &str) -> bool {
    srv.state
        .pool
        .get(id)
        .is_some_and(|s| s.status().gateway.samples > 10)
}

/// Waits (at most 30 s, on the test's runtime) until `cond` holds.
async fn until(what: &str, cond: impl Fn() -> bool) {
    for _ in 0..1500 {
        if cond() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("timed out waiting for {what}");
}

/// The JSON body of a REST reply, with its status line.
async fn get_json(srv: &sea_server::ServerHandle, path: &str) -> (String, Value) {
    let r = http_get(srv, path).await;
    let status = r.lines().next().unwrap_or_default().to_string();
    let body = r.split("\r\n\r\n").nth(1).unwrap_or_default();
    (status, serde_json::from_str(body).unwrap_or(Value::Null))
}

async fn ui_on(srv: &sea_server::ServerHandle, rig: &str, name: &str) -> Ui {
    let url = format!("{}?rig={rig}", srv.ui_url());
    Ui::connect(&url, Some(&srv.operator_token), name).await
}

/// Waits for the end of run `id` on `op`'s rig; returns its reason and sample count.
async fn run_end(op: &mut Ui, id: &str, secs: u64) -> (String, u64) {
    let m = op
        .until(|m| m["type"] == "run_ended" && m["run_id"] == id, secs)
        .await;
    (
        m["reason"].as_str().unwrap().to_string(),
        m["samples"].as_u64().unwrap(),
    )
}

/// Three rigs connect and are listed; two operators run fig4 on two rigs at once, each run
/// recorded complete in its own rig's directory; the third rig's gateway dies mid-run (its drive
/// faults) and neither of the other runs notices.
#[test]
fn three_rigs_two_runs_at_once_and_a_dead_gateway_stays_on_its_rig() {
    let _s = serial();
    let srv = server(|_| {});
    let e = short_fig4();
    let g1 = named_gateway(&srv, &e, "sim-1", CommandWait::Lockstep);
    let g2 = named_gateway(&srv, &e, "sim-2", CommandWait::Lockstep);
    let g3 = named_gateway(&srv, &e, "sim-3", CommandWait::Lockstep);
    for id in ["sim-1", "sim-2", "sim-3"] {
        wait_for(id, 30, || connected(&srv, id));
    }
    block_on(async {
        let (st, rigs) = get_json(&srv, "/api/rigs").await;
        assert!(st.contains("200"), "{st}");
        let ids: Vec<&str> = rigs
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["id"].as_str().unwrap())
            .collect();
        assert_eq!(ids, ["sim-1", "sim-2", "sim-3"], "{rigs}");
        for r in rigs.as_array().unwrap() {
            assert_eq!(r["kind"], "sim");
            assert_eq!(r["state"], "unknown", "{r}");
            assert_eq!(r["identity"]["name"], r["id"]);
            assert!(r["identity"]["session"].is_string(), "{r}");
        }
        let mut op1 = ui_on(&srv, "sim-1", "alice").await;
        let mut op2 = ui_on(&srv, "sim-2", "bob").await;
        let mut op3 = ui_on(&srv, "sim-3", "carol").await;
        // Each operator holds their own rig's lock: the locks are per rig.
        let id1 = start(&mut op1, &e).await;
        let id2 = start(&mut op2, &e).await;
        let id3 = start(&mut op3, &e).await;
        let (_, rigs) = get_json(&srv, "/api/rigs").await;
        for r in rigs.as_array().unwrap() {
            assert_eq!(r["state"], "in_session", "{r}");
        }
        assert_eq!(rigs[0]["holder"], "alice");
        // Rig 3's gateway dies while its run is going.
        op3.until(|m| m["type"] == "telemetry" && m["run"] == id3.as_str(), 30)
            .await;
        g3.shutdown();
        let (why3, _) = run_end(&mut op3, &id3, 30).await;
        assert_ne!(why3, "completed");
        let (why1, n1) = run_end(&mut op1, &id1, 90).await;
        let (why2, n2) = run_end(&mut op2, &id2, 90).await;
        assert_eq!((why1.as_str(), n1), ("completed", e.samples()));
        assert_eq!((why2.as_str(), n2), ("completed", e.samples()));
        assert_eq!(
            rig_status(&srv, "sim-3").drive,
            sea_protocol::ui::DriveState::Fault
        );
        assert_eq!(rig_status(&srv, "sim-1").fault, None);
        // Each rig lists and serves its own runs only.
        for (rig, mine, other) in [("sim-1", &id1, &id2), ("sim-2", &id2, &id1)] {
            let (_, runs) = get_json(&srv, &format!("/api/runs?rig={rig}")).await;
            let ids: Vec<&str> = runs
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r["id"].as_str().unwrap())
                .collect();
            assert_eq!(ids, [mine.as_str()], "{rig}: {runs}");
            let csv = http_get(&srv, &format!("/api/runs/{mine}.csv?rig={rig}")).await;
            let (_, rows) = parse_csv(csv.split("\r\n\r\n").nth(1).unwrap());
            assert_eq!(rows.len() as u64, e.samples(), "{rig}");
            // (Run ids are unique per rig: two runs started in the same second on two rigs
            // may share one.)
            if mine != other {
                let theirs = http_get(&srv, &format!("/api/runs/{other}.csv?rig={rig}")).await;
                assert!(theirs.starts_with("HTTP/1.1 404"), "{theirs:.100}");
            }
        }
        let root = &srv.state.cfg.runs_dir;
        assert!(root.join("sim-1").join(format!("{id1}.csv")).is_file());
        assert!(root.join("sim-2").join(format!("{id2}.csv")).is_file());
        assert!(root.join("sim-3").join(format!("{id3}.csv")).is_file());
        // Rig 3 is offline, still listed; without `rig=` a request gets the first connected rig.
        wait_for("sim-3 offline", 20, || {
            !rig_status(&srv, "sim-3").gateway.connected
        });
        let (_, rigs) = get_json(&srv, "/api/rigs").await;
        assert_eq!(rigs[2]["state"], "offline", "{rigs}");
        assert_eq!(rigs[2]["identity"]["name"], "sim-3");
        let (_, st) = get_json(&srv, "/api/status").await;
        assert_eq!(st["gateway"]["rig"]["name"], "sim-1", "{st}");
        // An unknown rig: 404 with a JSON error over REST, an error reply over WebSocket.
        let (st, body) = get_json(&srv, "/api/status?rig=nope").await;
        assert!(
            st.contains("404") && body["error"].is_string(),
            "{st} {body}"
        );
        let mut ws = Ui::raw(&format!("{}?rig=nope", srv.ui_url())).await;
        let m = match ws.next().await {
            Some(Ok(Message::Text(t))) => serde_json::from_str::<Value>(t.as_str()).unwrap(),
            other => panic!("{other:?}"),
        };
        assert_eq!(m["code"], "not_found", "{m}");
    });
    g1.shutdown();
    g2.shutdown();
}

/// A gateway that stops reading its commands (its socket's receive buffer full) holds nothing
/// another rig needs: the other rig's run, in lockstep, completes while it is stuck.
#[test]
fn a_gateway_that_stops_reading_does_not_delay_another_rig() {
    let _s = serial();
    let srv = server(|c| c.gateway_silence = Duration::from_secs(60));
    let e = short_fig4();
    let token = srv.gateway_token.clone().unwrap();
    block_on(async {
        // The slow rig: a raw client with a small receive buffer that sends measurements at
        // 2 kHz and never reads a reply.
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        sock.set_recv_buffer_size(4096).unwrap();
        let tcp = sock.connect(srv.addr).await.unwrap();
        let (mut slow, _) = tokio_tungstenite::client_async(srv.gateway_url(), tcp)
            .await
            .unwrap();
        let hello = json!({"type":"hello","protocol":1,"token":token,"rig":{"name":"slow-a",
            "kind":"sim","motor_counts_per_rev":8192,"link_counts_per_rev":4096,"ts_s":0.0005,
            "torque_limit_nm":0.2,"watchdog_s":0.01}});
        slow.send(Message::Text(hello.to_string().into()))
            .await
            .unwrap();
        let (mut slow_tx, slow_rx) = slow.split();
        let flood = tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_micros(500));
            for seq in 0u64.. {
                tick.tick().await;
                let m = json!({"type":"meas","seq":seq,"t_us":seq * 500,"q1":0,"q2":0,
                    "applied_nm":0.0,"missed":0,"late":0});
                if slow_tx
                    .send(Message::Text(m.to_string().into()))
                    .await
                    .is_err()
                {
                    return seq;
                }
            }
            0
        });
        let sent_before = |srv: &sea_server::ServerHandle| {
            srv.state
                .pool
                .get("slow-a")
                .map_or(0, |s| s.status().gateway.samples)
        };
        until("the slow rig measures", || sent_before(&srv) > 10).await;
        let gb = named_gateway(&srv, &e, "fast-b", CommandWait::Lockstep);
        until("fast-b", || connected(&srv, "fast-b")).await;
        let mut op = ui_on(&srv, "fast-b", "bob").await;
        let id = start(&mut op, &e).await;
        let (why, n) = run_end(&mut op, &id, 90).await;
        assert_eq!((why.as_str(), n), ("completed", e.samples()));
        let slow_rig = srv.state.pool.get("slow-a").unwrap().status().gateway;
        eprintln!(
            "while fast-b ran {n} samples, the unread slow-a had {} measurements taken",
            slow_rig.samples
        );
        assert!(slow_rig.connected, "the slow rig is still connected");
        flood.abort();
        drop(slow_rx);
        gb.shutdown();
    });
}

/// A raw gateway connection's first reply to a hello for `name` with `token`.
async fn hello_reply(srv: &sea_server::ServerHandle, name: &str, token: Option<&str>) -> Value {
    let mut ws = Ui::raw(&srv.gateway_url()).await;
    let hello = json!({"type":"hello","protocol":1,"token":token,"rig":{"name":name,"kind":"sim",
        "motor_counts_per_rev":8192,"link_counts_per_rev":4096,"ts_s":0.0005,
        "torque_limit_nm":0.2,"watchdog_s":0.01}});
    ws.send(Message::Text(hello.to_string().into()))
        .await
        .unwrap();
    match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
        Ok(Some(Ok(Message::Text(t)))) => serde_json::from_str(t.as_str()).unwrap(),
        other => panic!("{other:?}"),
    }
}

/// A name that is connected is refused `busy`; a name that is no safe path is refused
/// `bad_request` (and makes no directory); a rig with its own token refuses the pool's.
#[test]
fn names_are_checked_busy_is_busy_and_a_rig_may_have_its_own_token() {
    let _s = serial();
    let srv = server(|c| {
        c.rig_tokens
            .insert("own-token".into(), "the-rig-secret-1".into());
    });
    let pool_token = srv.gateway_token.clone().unwrap();
    let e = short_fig4();
    let g = named_gateway(&srv, &e, "sim-1", CommandWait::Lockstep);
    wait_for("sim-1", 30, || connected(&srv, "sim-1"));
    block_on(async {
        let r = hello_reply(&srv, "sim-1", Some(&pool_token)).await;
        assert_eq!(r["code"], "busy", "{r}");
        for bad in ["..", ".", "a/b", "x y", &"x".repeat(65)] {
            let r = hello_reply(&srv, bad, Some(&pool_token)).await;
            assert_eq!(r["type"], "error", "{bad:?}: {r}");
            assert_ne!(r["code"], "busy", "{bad:?}: {r}");
        }
        let r = hello_reply(&srv, "own-token", Some(&pool_token)).await;
        assert_eq!(r["code"], "unauthorized", "{r}");
        let r = hello_reply(&srv, "own-token", Some("the-rig-secret-1")).await;
        assert_eq!(r["type"], "welcome", "{r}");
        let r = hello_reply(&srv, "other", Some("the-rig-secret-1")).await;
        assert_eq!(r["code"], "unauthorized", "{r}");
    });
    let root = &srv.state.cfg.runs_dir;
    let dirs: Vec<String> = std::fs::read_dir(root)
        .unwrap()
        .flatten()
        .filter(|e| e.file_type().unwrap().is_dir())
        .map(|e| e.file_name().into_string().unwrap())
        .collect();
    let mut dirs = dirs;
    dirs.sort();
    assert_eq!(dirs, ["own-token", "sim-1"]);
    g.shutdown();
}
