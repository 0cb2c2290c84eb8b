//! End-to-end tests: server + simulated gateway on 127.0.0.1 (port 0), real WebSocket clients.
//! Real-time tests run one at a time (a lock), every wait is bounded, and nothing asserts on
//! wall-clock timing (this VM stalls): only counts and states.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use sea_core::{Experiment, Simulation};
use sea_gateway::CommandWait;
use serde_json::{json, Value};
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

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
        let started = op.until(|m| m["type"] == "run_started", 30).await;
        assert_eq!(started["run_id"], json!(id));
        let as_run: Experiment = serde_json::from_value(started["experiment"].clone()).unwrap();
        assert_eq!(as_run, e, "run_started carries the experiment as run");
        let batch = op
            .until(|m| m["type"] == "telemetry" && m["run"] == json!(id), 30)
            .await;
        let n = batch["n"].as_u64().unwrap() as usize;
        assert!(n > 0 && n <= 50);
        for c in sea_protocol::ui::COLUMNS.iter().chain(["seq"].iter()) {
            assert_eq!(batch[*c].as_array().map(|a| a.len()), Some(n), "column {c}");
        }
        let end = op
            .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 60)
            .await;
        assert_eq!(end["reason"], "completed");
        assert_eq!(
            end["samples"],
            json!(e.samples()),
            "{end} {:?}",
            status(&srv).fault
        );
        id
    });
    let missed = gw.stats().missed.load(Relaxed) - missed_before;
    let (h, rows) = block_on(fetch_csv(&srv, &id));
    assert_eq!(rows.len() as u64, e.samples(), "every sample recorded");
    // the one telemetry layout (same header as the CLI's and the page's CSV); a rig has no truth
    assert_eq!(h, sea_core::telemetry::NAMES);
    assert!(rows.iter().all(|r| r[col(&h, "q2_true")].is_nan()));
    assert!(rows.iter().all(|r| r[col(&h, "q2_counts")].is_finite()));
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
    // Runs survive a restart: a new server on the same directory lists and serves it.
    let dir = srv.stop_keeping_runs();
    // The rig records into its own directory of the runs directory, `<runs>/<rig-id>/`.
    let rig_dir = dir.join("sim-fig4");
    // the same run as MCAP beside the CSV, finalised, every sample equal
    common::assert_mcap_matches_csv(&rig_dir.join(format!("{id}.mcap")), &h, &rows, true);
    let size = |ext: &str| {
        std::fs::metadata(rig_dir.join(format!("{id}.{ext}")))
            .unwrap()
            .len()
    };
    let per_min = |b: u64| b as f64 / rows.len() as f64 * 120_000.0 / 1e6;
    eprintln!(
        "recording of {} samples: CSV {} bytes ({:.1} MB per minute at 2 kHz), MCAP {} bytes ({:.1} MB per minute)",
        rows.len(),
        size("csv"),
        per_min(size("csv")),
        size("mcap"),
        per_min(size("mcap"))
    );
    let again = server(move |c| c.runs_dir = dir);
    block_on(async {
        let list = http_get(&again, "/api/runs").await;
        assert!(
            list.contains(&format!("\"id\":\"{id}\""))
                && list.contains("\"end_reason\":\"completed\""),
            "{list:.300}"
        );
        assert_eq!(fetch_csv(&again, &id).await.1.len() as u64, e.samples());
    });
}

/// Kill the gateway mid-run: the server goes to fault (gateway_lost), the run's recording is
/// complete up to the last sample, and the server still serves.
#[test]
fn gateway_killed_mid_run_faults_and_keeps_recording() {
    let _s = serial();
    let srv = server(|_| {});
    let e = sea_experiment::builtin("fig4").unwrap();
    let gw = gateway(&srv, &e, CommandWait::OneSample);
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = start(&mut op, &e).await;
        wait_for("run samples", 30, || {
            status(&srv).run.is_some_and(|r| r.samples > 1000)
        });
        gw.kill();
        // The fault status and run_ended come from different tasks: either may come first.
        let (mut st, mut end) = (None, None);
        while st.is_none() || end.is_none() {
            let m = op
                .until(
                    |m| {
                        (m["type"] == "status" && m["drive"] == "fault") || m["type"] == "run_ended"
                    },
                    20,
                )
                .await;
            if m["type"] == "status" {
                st.get_or_insert(m);
            } else {
                end = Some(m);
            }
        }
        let (st, end) = (st.unwrap(), end.unwrap());
        assert_eq!(st["fault"]["code"], "gateway_lost");
        assert_eq!(end["run_id"], json!(id));
        assert_eq!(end["reason"], "gateway_lost");
        let n = end["samples"].as_u64().unwrap();
        assert!(n > 1000);
        let (_, rows) = fetch_csv(&srv, &id).await;
        assert_eq!(rows.len() as u64, n, "recording kept every sample");
        let meta: Value = serde_json::from_str(
            http_get(&srv, &format!("/api/runs/{id}.json"))
                .await
                .split("\r\n\r\n")
                .nth(1)
                .unwrap(),
        )
        .unwrap();
        assert_eq!(meta["end_reason"], "gateway_lost");
        assert!(http_get(&srv, "/api/health").await.contains("\"ok\":true"));
        // A fault needs an explicit reset, even with a gateway back.
        let r = op.cmd(json!({"type":"arm"})).await;
        assert_eq!(r["code"], "invalid_state");
        op.ok(json!({"type":"reset"})).await;
        assert_eq!(status(&srv).drive, sea_protocol::ui::DriveState::Disabled);
    });
}

/// Stop the server mid-run: the sim gateway applies zero torque with its rig disabled, and never
/// held a torque without a fresh command for more than one sample.
#[test]
fn server_stopped_gateway_goes_to_zero_torque() {
    let _s = serial();
    let srv = server(|_| {});
    let e = short_fig4();
    let gw = gateway(&srv, &e, CommandWait::OneSample);
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        start(&mut op, &e).await;
    });
    let st = gw.stats().clone();
    wait_for("torque applied", 30, || {
        st.torque_nm() != 0.0 && st.enabled.load(Relaxed)
    });
    srv.stop();
    wait_for("gateway disconnected with zero torque", 30, || {
        !st.connected.load(Relaxed) && st.torque_nm() == 0.0 && !st.enabled.load(Relaxed)
    });
    assert!(
        st.max_unconfirmed_nonzero.load(Relaxed) <= 1,
        "held torque for at most one sample"
    );
    let s0 = st.samples.load(Relaxed);
    wait_for("pacing goes on", 30, || st.samples.load(Relaxed) > s0 + 20);
    assert_eq!(st.torque_nm(), 0.0);
    gw.shutdown();
}

/// A raw gateway sends malformed, oversized, NaN, out-of-range, repeated and wrong-version frames:
/// each gets an error reply with the right code and the loop answers the next good measurement.
/// Then a browser does the same on /ws/ui.
#[test]
fn bad_messages_get_error_replies_and_the_loop_goes_on() {
    let srv = server(|_| {});
    block_on(async {
        let mut gw = Ui::raw(&srv.gateway_url()).await;
        let rig = json!({"name":"raw","kind":"sim","motor_counts_per_rev":8192,"link_counts_per_rev":4096,
                         "ts_s":0.0005,"torque_limit_nm":0.2,"watchdog_s":0.01});
        let hello = json!({"type":"hello","protocol":1,"rig":rig,"token":srv.gateway_token});
        gw.send(Message::Text(hello.to_string().into()))
            .await
            .unwrap();
        let mut g = Ui {
            ws: gw,
            id: 0,
            next_cmd: 0,
        };
        let w = g.until(|_| true, 10).await;
        assert_eq!(w["type"], "welcome");
        let meas = |seq: u64| {
            json!({"type":"meas","seq":seq,"t_us":seq*500,"q1":3,"q2":1,"applied_nm":0.0,"missed":0,"late":0}).to_string()
        };
        let mut seq = 0;
        let bad: Vec<(String, &str)> = vec![
            ("not json".into(), "malformed"),
            (
                format!("{{\"type\":\"meas\",\"pad\":\"{}\"}}", "x".repeat(5000)),
                "too_large",
            ),
            (
                meas(1).replace("\"applied_nm\":0.0", "\"applied_nm\":NaN"),
                "malformed",
            ),
            (
                meas(1).replace("\"applied_nm\":0.0", "\"applied_nm\":1e999"),
                "malformed",
            ),
            (
                meas(1).replace("\"q1\":3", "\"q1\":9999999999999"),
                "out_of_range",
            ),
            (
                meas(1).replace("\"applied_nm\":0.0", "\"applied_nm\":50"),
                "out_of_range",
            ),
            (hello.to_string(), "hello_required"),
            (meas(0), "stale_seq"),
        ];
        for (frame, code) in &bad {
            seq += 1;
            g.send_text(meas(seq)).await;
            let c = g.until(|_| true, 10).await;
            assert_eq!(
                (c["type"].as_str(), c["seq"].as_u64()),
                (Some("cmd"), Some(seq)),
                "{c}"
            );
            g.send_text(frame.clone()).await;
            let r = g.until(|_| true, 10).await;
            assert_eq!(
                (r["type"].as_str(), r["code"].as_str()),
                (Some("error"), Some(*code)),
                "{frame:.80} -> {r}"
            );
        }
        g.ws.send(Message::Binary(vec![1u8, 2, 3].into()))
            .await
            .unwrap();
        assert_eq!(g.until(|_| true, 10).await["code"], "malformed");
        seq += 1;
        g.send_text(meas(seq)).await;
        assert_eq!(g.until(|_| true, 10).await["seq"], json!(seq));
        assert!(status(&srv).gateway.server_missed >= 8);

        // Browsers.
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        let ui_bad: Vec<(String, &str)> = vec![
            ("{".into(), "malformed"),
            (r#"{"type":"launch_missiles","id":5}"#.into(), "malformed"),
            (format!(r#"{{"type":"ping","pad":"{}"}}"#, "x".repeat(70_000)), "too_large"),
            (r#"{"type":"start_run","id":6,"experiment":"fig4","overrides":{"dob_bandwidth_rad_s":NaN}}"#.into(), "malformed"),
            (r#"{"type":"start_run","id":7,"experiment":"fig4","overrides":{"dob_bandwidth_rad_s":-5}}"#.into(), "out_of_range"),
            (r#"{"type":"start_run","id":8,"experiment":"fig4","overrides":{"torque_limit_nm":5}}"#.into(), "out_of_range"),
            (r#"{"type":"start_run","id":9,"experiment":"no-such"}"#.into(), "invalid_settings"),
            (r#"{"type":"start_run","id":10,"experiment":"fig4","overrides":{"observer":"paper","dob_bandwidth_rad_s":2000}}"#.into(), "unstable"),
            (r#"{"type":"start_run","id":14,"experiment":"nominal"}"#.into(), "invalid_settings"),
            (r#"{"type":"start_run","id":11,"experiment":"fig4"}"#.into(), "invalid_state"),
            (r#"{"type":"enable","id":12}"#.into(), "invalid_state"),
            (r#"{"type":"handover","id":13,"to":999}"#.into(), "out_of_range"),
            (r#"{"type":"hello","protocol":1}"#.into(), "hello_required"),
        ];
        for (frame, code) in &ui_bad {
            op.send_text(frame.clone()).await;
            let r = op
                .until(|m| m["type"] == "error" || m["type"] == "ack", 30)
                .await;
            assert_eq!(r["code"].as_str(), Some(*code), "{frame:.80} -> {r}");
        }
        op.ok(json!({"type":"ping"})).await;
        // Rate: a burst of 140 pings; the bucket holds 100 (minus what this test used so far).
        for i in 0..140 {
            op.send_text(json!({"type":"ping","id":1000 + i}).to_string())
                .await;
        }
        let (mut acks, mut limited) = (0, 0);
        while acks + limited < 140 {
            let m = op
                .until(|m| m["id"].as_u64().is_some_and(|id| id >= 1000), 30)
                .await;
            match m["type"].as_str() {
                Some("ack") => acks += 1,
                _ if m["code"] == "rate_limited" => limited += 1,
                _ => panic!("{m}"),
            }
        }
        assert!(acks >= 50 && limited >= 1, "acks {acks} limited {limited}");
        for (hello, code) in [
            (json!({"type":"hello","protocol":2}), "version"),
            (json!({"type":"acquire"}), "hello_required"),
            (
                json!({"type":"hello","protocol":1,"token":"wrong-token"}),
                "unauthorized",
            ),
        ] {
            let mut c = Ui {
                ws: Ui::raw(&srv.ui_url()).await,
                id: 0,
                next_cmd: 0,
            };
            c.send_text(hello.to_string()).await;
            assert_eq!(c.until(|_| true, 10).await["code"], code);
            assert!(c.next().await.is_none(), "closed after {code}");
        }
        // The loop still answers.
        seq += 1;
        g.send_text(meas(seq)).await;
        assert_eq!(g.until(|m| m["type"] == "cmd", 10).await["seq"], json!(seq));
    });
}

/// Viewers see everything and control nothing; each refusal is answered to that viewer and
/// counted (not broadcast, see tests/hardening.rs).
#[test]
fn viewers_cannot_send_control_commands() {
    let srv = server(|_| {});
    block_on(async {
        let mut v = Ui::connect(&srv.ui_url(), None, "mallory").await;
        let cmds = [
            "acquire", "release", "arm", "enable", "disable", "stop", "reset", "stop_run",
        ];
        for cmd in cmds {
            let r = v.cmd(json!({"type":cmd})).await;
            assert_eq!(r["code"], "forbidden", "{cmd}: {r}");
        }
        let r = v.cmd(json!({"type":"start_run","experiment":"fig4"})).await;
        assert_eq!(r["code"], "forbidden");
        v.ok(json!({"type":"ping"})).await;
        assert!(status(&srv).control.holder.is_none());
        assert_eq!(status(&srv).viewer_refusals, cmds.len() as u64 + 1);
    });
}

/// Two operators race for control: exactly one wins each round; the holder hands over; an idle
/// holder loses control. The races run with the default idle timeout (300 s): with a short one a
/// stall of this VM between two commands took control away mid-round; the idle rule gets its
/// own server with a 300 ms timeout, where only "eventually lost" is checked.
#[test]
fn two_operators_racing_for_the_lock_one_wins() {
    let srv = server(|_| {});
    block_on(async {
        let t = srv.operator_token.clone();
        let mut a = Ui::connect(&srv.ui_url(), Some(&t), "alice").await;
        let mut b = Ui::connect(&srv.ui_url(), Some(&t), "bob").await;
        for round in 0..5 {
            let (ra, rb) = tokio::join!(
                a.cmd(json!({"type":"acquire"})),
                b.cmd(json!({"type":"acquire"}))
            );
            let wins = [&ra, &rb].iter().filter(|r| r["type"] == "ack").count();
            assert_eq!(wins, 1, "round {round}: {ra} {rb}");
            let loser = if ra["type"] == "ack" { &rb } else { &ra };
            assert_eq!(loser["code"], "forbidden");
            let holder = status(&srv).control.holder.unwrap().id;
            let w = if holder == a.id { &mut a } else { &mut b };
            w.ok(json!({"type":"release"})).await;
        }
        a.ok(json!({"type":"acquire"})).await;
        let r = b.cmd(json!({"type":"arm"})).await;
        assert_eq!(r["code"], "forbidden", "only the holder commands");
        let bid = b.id;
        a.ok(json!({"type":"handover","to":bid})).await;
        assert_eq!(status(&srv).control.holder.unwrap().id, bid);
    });
    let idle = server(|c| c.operator_idle = Duration::from_millis(300));
    block_on(async {
        let mut b = Ui::connect(&idle.ui_url(), Some(&idle.operator_token), "bob").await;
        b.ok(json!({"type":"acquire"})).await;
        // Idle: bob sends nothing; he loses control.
        wait_for("idle timeout", 20, || {
            status(&idle).control.holder.is_none()
        });
        let _ = &mut b;
    });
}

/// 50 viewers read telemetry, one more never reads: the run's recording has every sample, in
/// order, the readers got telemetry, and the server dropped the one that never reads.
#[test]
fn load_many_viewers_one_never_reads_recording_complete() {
    let _s = serial();
    let srv = server(|c| c.viewer_send_timeout = Duration::from_millis(500));
    let e = short_fig4();
    let gw = gateway(&srv, &e, CommandWait::Lockstep);
    let (id, frames) = block_on(async {
        // The one that never reads: a tiny receive buffer, never polled.
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        sock.set_recv_buffer_size(4096).unwrap();
        let stream = sock.connect(srv.addr).await.unwrap();
        let (mut stuck, _) = tokio_tungstenite::client_async(srv.ui_url(), stream)
            .await
            .unwrap();
        stuck
            .send(Message::Text(
                json!({"type":"hello","protocol":1}).to_string().into(),
            ))
            .await
            .unwrap();
        let mut readers = Vec::new();
        for i in 0..50 {
            let mut ws = Ui::raw(&srv.ui_url()).await;
            ws.send(Message::Text(
                json!({"type":"hello","protocol":1,"name":format!("v{i}")})
                    .to_string()
                    .into(),
            ))
            .await
            .unwrap();
            readers.push(tokio::spawn(async move {
                let mut telemetry = 0u64;
                while let Some(Ok(m)) = ws.next().await {
                    if let Message::Text(t) = m {
                        let t = t.as_str();
                        if t.starts_with(r#"{"type":"telemetry""#) {
                            telemetry += 1;
                        } else if t.starts_with(r#"{"type":"run_ended""#)
                            || t.starts_with(r#"{"type":"lagged""#)
                        {
                            break;
                        }
                    }
                }
                telemetry
            }));
        }
        wait_for("51 viewers", 30, || status(&srv).viewers >= 51);
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = start(&mut op, &e).await;
        let end = op.until(|m| m["type"] == "run_ended", 90).await;
        assert_eq!(
            end["samples"],
            json!(e.samples()),
            "{end} {:?}",
            status(&srv).fault
        );
        let mut frames = Vec::new();
        for r in readers {
            frames.push(
                tokio::time::timeout(Duration::from_secs(30), r)
                    .await
                    .unwrap()
                    .unwrap(),
            );
        }
        // The readers are gone; the operator is connected; the one that never read has been
        // dropped by the server (send timeout) although its socket is still open.
        let t0 = Instant::now();
        while status(&srv).viewers > 1 {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "stuck viewer never dropped: {}",
                status(&srv).viewers
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        drop(stuck);
        (id, frames)
    });
    let (h, rows) = block_on(fetch_csv(&srv, &id));
    assert_eq!(
        rows.len() as u64,
        e.samples(),
        "no sample lost from the recording"
    );
    let cs = col(&h, "seq");
    assert!(
        rows.windows(2).all(|w| w[1][cs] == w[0][cs] + 1.0),
        "in order, no gaps"
    );
    let got = frames.iter().filter(|&&n| n > 0).count();
    eprintln!(
        "load: telemetry frames per reader {frames:?}; gateway missed {}",
        gw.stats().missed.load(Relaxed)
    );
    assert!(got >= 45, "{got} of 50 readers got telemetry");
    gw.shutdown();
}

/// REST endpoints, run-file names that try to escape, the static page with gzip and cache
/// headers, and the placeholder page when the page is not built.
#[test]
fn rest_and_static_page() {
    let web = std::env::temp_dir().join(format!("sea-server-web-{}", std::process::id()));
    std::fs::create_dir_all(&web).unwrap();
    std::fs::write(
        web.join("index.html"),
        "<!doctype html><title>sea-lab</title>hello page",
    )
    .unwrap();
    std::fs::write(web.join("app.js"), "console.log('x');\n".repeat(100)).unwrap();
    let dir = web.clone();
    let srv = server(move |c| c.web_dir = dir);
    block_on(async {
        let h = http_get(&srv, "/api/health").await;
        assert!(
            h.starts_with("HTTP/1.1 200") && h.contains("\"protocol\":1"),
            "{h}"
        );
        let s = http_get(&srv, "/api/status").await;
        assert!(s.contains("\"drive\":\"disabled\""), "{s}");
        assert!(http_get(&srv, "/api/runs").await.ends_with("[]"));
        assert!(http_get(&srv, "/api/experiments")
            .await
            .contains("\"fig4\""));
        for bad in [
            "/api/runs/..%2F..%2Fetc%2Fpasswd.csv",
            "/api/runs/x.txt",
            "/api/runs/nope.csv",
        ] {
            assert!(
                http_get(&srv, bad).await.starts_with("HTTP/1.1 404"),
                "{bad}"
            );
        }
        let page = http_get(&srv, "/").await;
        assert!(
            page.contains("hello page")
                && page
                    .to_ascii_lowercase()
                    .contains("cache-control: no-cache"),
            "{page}"
        );
        let js = http_get_with(&srv, "/app.js", "Accept-Encoding: gzip\r\n")
            .await
            .to_ascii_lowercase();
        assert!(
            js.contains("content-encoding: gzip") && js.contains("max-age=3600"),
            "{js:.400}"
        );
    });
    let bare = server(|_| {});
    block_on(async {
        let page = http_get(&bare, "/").await;
        assert!(
            page.starts_with("HTTP/1.1 200") && page.contains("not built"),
            "{page}"
        );
    });
    let _ = std::fs::remove_dir_all(web);
}

/// With a viewer token configured, watching needs it; the operator token still works.
#[test]
fn viewer_token_when_configured() {
    let srv = server(|c| c.viewer_token = Some("viewer-secret".into()));
    block_on(async {
        for (token, want) in [
            (None, Some("unauthorized")),
            (Some("nope"), Some("unauthorized")),
        ] {
            let mut c = Ui {
                ws: Ui::raw(&srv.ui_url()).await,
                id: 0,
                next_cmd: 0,
            };
            c.send_text(json!({"type":"hello","protocol":1,"token":token}).to_string())
                .await;
            assert_eq!(c.until(|_| true, 10).await["code"].as_str(), want);
        }
        let mut v = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 0,
        };
        v.send_text(json!({"type":"hello","protocol":1,"token":"viewer-secret"}).to_string())
            .await;
        assert_eq!(
            v.until(|m| m["type"] == "welcome", 10).await["role"],
            "viewer"
        );
        let mut o = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        o.ok(json!({"type":"acquire"})).await;
    });
}
