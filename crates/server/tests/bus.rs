//! The server on a real NATS bus (`--nats`; a `nats-server` on a free loopback port): every
//! telemetry batch of a run reaches a bus subscriber in order, with no gap in the bus's numbering
//! nor in the samples; NATS killed and restarted mid-run leaves the run complete and recorded in
//! full, and the subscriber is fed again. Counts and states only, every wait bounded.

mod common;

use common::*;
use sea_bus::{Auth, BusConfig, Feed, FeedMessage, Kind};
use sea_gateway::CommandWait;
use sea_test_support::nats::NatsServer;
use serde_json::{json, Value};
use std::time::Duration;

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

async fn next(feed: &mut Feed) -> FeedMessage {
    tokio::time::timeout(Duration::from_secs(30), feed.next())
        .await
        .expect("timed out waiting for a bus message")
        .expect("the subscription ended")
}

fn json_of(m: &FeedMessage) -> Value {
    serde_json::from_slice(&m.payload).unwrap()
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

#[test]
fn every_batch_of_a_run_reaches_the_bus_in_order() {
    let _s = serial();
    let nats = NatsServer::start(&[]);
    let url = nats.url();
    let srv = server(|c| c.bus = Some(BusConfig::new(&url, "lab")));
    let e = short_fig4();
    let _gw = gateway(&srv, &e, CommandWait::Lockstep);
    let rig = status(&srv).gateway.rig.unwrap().name;
    rt().block_on(async {
        let mut feed = Feed::connect(&nats.url(), &Auth::None, "lab", Some(&rig))
            .await
            .unwrap();
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = start(&mut op, &e).await;
        let (mut last_bus_seq, mut run_samples, mut last_sample) = (None::<u64>, 0u64, None::<u64>);
        let mut drives = Vec::new();
        let ended = loop {
            let m = next(&mut feed).await;
            assert_eq!(m.rig, rig);
            let v = json_of(&m);
            match m.kind {
                Kind::Sample => {
                    let seq = m.seq.unwrap();
                    if let Some(l) = last_bus_seq {
                        assert_eq!(seq, l + 1, "a gap in the bus's numbering");
                    }
                    last_bus_seq = Some(seq);
                    for s in seqs(&v) {
                        if let Some(l) = last_sample {
                            assert_eq!(s, l + 1, "a gap in the samples");
                        }
                        last_sample = Some(s);
                    }
                    if v["run"] == json!(id) {
                        run_samples += v["n"].as_u64().unwrap();
                    }
                }
                Kind::Drive => drives.push(v["state"].as_str().unwrap().to_string()),
                Kind::Run if v["type"] == "run_ended" => break v,
                _ => {}
            }
        };
        assert_eq!(ended["run_id"], json!(id));
        assert_eq!(ended["reason"], "completed");
        // The run's batches all reached the bus before its end did.
        assert_eq!(run_samples, e.samples());
        assert!(drives.iter().any(|d| d == "enabled"), "{drives:?}");
        let resp = http_get(&srv, "/api/bus").await;
        let bus: Value = serde_json::from_str(resp.split("\r\n\r\n").nth(1).unwrap()).unwrap();
        assert_eq!(
            (bus["connected"].as_bool(), bus["dropped"].as_u64()),
            (Some(true), Some(0)),
            "{bus}"
        );
    });
}

#[test]
fn a_nats_restart_mid_run_leaves_the_run_complete_and_the_feed_resumes() {
    let _s = serial();
    let mut nats = NatsServer::start(&[]);
    let url = nats.url();
    let srv = server(|c| c.bus = Some(BusConfig::new(&url, "lab")));
    let mut e = short_fig4();
    e.duration_s = 6.0;
    let _gw = gateway(&srv, &e, CommandWait::Lockstep);
    let rig = status(&srv).gateway.rig.unwrap().name;
    let rt = rt();
    let (id, before) = rt.block_on(async {
        let mut feed = Feed::connect(&nats.url(), &Auth::None, "lab", Some(&rig))
            .await
            .unwrap();
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = start(&mut op, &e).await;
        // Some of the run's batches on the bus, then NATS dies.
        let mut last = 0;
        for _ in 0..3 {
            loop {
                let m = next(&mut feed).await;
                if m.kind == Kind::Sample && json_of(&m)["run"] == json!(id) {
                    last = m.seq.unwrap();
                    break;
                }
            }
        }
        std::mem::forget(op); // keeps the operator connected (the deadman) while NATS restarts
        (id, last)
    });
    nats.kill();
    wait_for("the server to see the bus gone", 30, || {
        !srv.state.bus.as_ref().unwrap().status().connected
    });
    let audit = srv.state.cfg.runs_dir.join("audit.log");
    let said = |what: &'static str| {
        let audit = audit.clone();
        move || {
            std::fs::read_to_string(&audit).is_ok_and(|l| {
                l.lines()
                    .any(|l| l.contains("\"cmd\":\"bus\"") && l.contains(what))
            })
        }
    };
    wait_for("the log to say the bus is lost", 30, said("not connected"));
    nats.restart();
    wait_for("the log to say the bus is back", 30, said("connected to"));
    wait_for("the server to reconnect to the bus", 30, || {
        srv.state.bus.as_ref().unwrap().status().connected
    });
    rt.block_on(async {
        let mut feed = Feed::connect(&nats.url(), &Auth::None, "lab", Some(&rig))
            .await
            .unwrap();
        let m = loop {
            let m = next(&mut feed).await;
            if m.kind == Kind::Sample {
                break m;
            }
        };
        assert!(
            m.seq.unwrap() > before,
            "numbering goes on after the restart"
        );
        // The recorder finishes the run's files a moment after the loop ended it.
        let mut reason = Value::Null;
        for _ in 0..600 {
            let list = http_get(&srv, "/api/runs").await;
            let runs: Value = serde_json::from_str(list.split("\r\n\r\n").nth(1).unwrap()).unwrap();
            reason = runs[0]["end_reason"].clone();
            if runs[0]["id"] == json!(id) && !reason.is_null() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert_eq!(reason, "completed", "the run ended without a fault");
        let (_, rows) = fetch_csv(&srv, &id).await;
        assert_eq!(rows.len() as u64, e.samples(), "recorded in full");
    });
}
