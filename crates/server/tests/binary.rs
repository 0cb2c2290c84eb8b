//! The `sea-server` binary with a closed stderr (its reader gone: every write fails with EPIPE):
//! operator and viewer commands are answered and the process lives on. Bounded in time; the
//! child is killed at the end whatever happens.

mod common;

use common::Ui;
use sea_test_support::KillOnDrop;
use serde_json::json;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

#[test]
fn closed_stderr_kills_nothing() {
    let runs = std::env::temp_dir().join(format!("sea-server-bin-{}", std::process::id()));
    let mut child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_sea-server"))
            .args(["--addr", "127.0.0.1:0", "--runs-dir"])
            .arg(&runs)
            .env("SEA_OPERATOR_TOKEN", "operator-secret-1")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    drop(child.0.stderr.take());
    let out = BufReader::new(child.0.stdout.take().unwrap());
    let mut addr = None;
    for line in out.lines() {
        let line = line.unwrap();
        if let Some(rest) = line.strip_prefix("sea-server listening on http://") {
            addr = Some(rest.trim_end_matches('/').to_string());
            break;
        }
    }
    let addr = addr.expect("listening line");
    let url = format!("ws://{addr}/ws/ui");
    common::block_on(async {
        let mut op = Ui::connect(&url, Some("operator-secret-1"), "op").await;
        let mut v = Ui::connect(&url, None, "viewer").await;
        for _ in 0..20 {
            op.ok(json!({"type":"acquire"})).await;
            assert_eq!(v.cmd(json!({"type":"arm"})).await["code"], "forbidden");
        }
        op.ok(json!({"type":"release"})).await;
        drop(op);
        drop(v);
        // The next client sees a server that is still there.
        let mut again = Ui::connect(&url, Some("operator-secret-1"), "op2").await;
        again.ok(json!({"type":"acquire"})).await;
    });
    assert!(
        child.0.try_wait().unwrap().is_none(),
        "sea-server died with a closed stderr"
    );
    let _ = std::fs::remove_dir_all(runs);
}

/// Starts the server binary on `runs`; returns it and its address.
fn start_server(runs: &std::path::Path) -> (KillOnDrop, String) {
    let mut child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_sea-server"))
            // A stalled machine must not fault the run (stale measurement) before the kill.
            .args([
                "--addr",
                "127.0.0.1:0",
                "--quiet",
                "--stale-ms",
                "10000",
                "--runs-dir",
            ])
            .arg(runs)
            .env("SEA_OPERATOR_TOKEN", "operator-secret-1")
            .env("SEA_GATEWAY_TOKEN", "gateway-secret-1")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let out = BufReader::new(child.0.stdout.take().unwrap());
    for line in out.lines() {
        let line = line.unwrap();
        if let Some(rest) = line.strip_prefix("sea-server listening on http://") {
            return (child, rest.trim_end_matches('/').to_string());
        }
    }
    panic!("no listening line");
}

/// kill -9 of the server mid-run: on restart the run is listed with the samples of its CSV
/// (`end_reason: server_crashed`), completed from the crash journal, and at most the one
/// measurement in flight is lost.
#[test]
fn kill_9_mid_run_loses_little_and_the_run_is_repaired() {
    let runs = std::env::temp_dir().join(format!("sea-server-kill9-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    let (mut srv, addr) = start_server(&runs);
    let e = common::short_fig4();
    let rig = sea_gateway::SimRig::from_experiment(&e, 0.01).unwrap();
    let mut cfg = sea_gateway::GatewayConfig::new(&format!("ws://{addr}/ws/gateway"));
    cfg.token = Some("gateway-secret-1".into());
    cfg.reconnect = false;
    cfg.command_wait = sea_gateway::CommandWait::Lockstep;
    let gw = sea_gateway::spawn(cfg, Box::new(rig)).unwrap();
    let st = gw.stats().clone();
    use std::sync::atomic::Ordering::Relaxed;
    common::wait_for("gateway connected", 30, || st.cmds.load(Relaxed) > 10);
    let id = common::block_on(async {
        let mut op = Ui::connect(
            &format!("ws://{addr}/ws/ui"),
            Some("operator-secret-1"),
            "op",
        )
        .await;
        let id = common::start(&mut op, &e).await;
        let c0 = st.cmds.load(Relaxed);
        common::wait_for("run samples", 60, || st.cmds.load(Relaxed) > c0 + 3000);
        id
    });
    srv.0.kill().unwrap();
    let _ = srv.0.wait();
    // The last sample the server answered (the gateway ticks on after the kill: its last_seq
    // says nothing about the server).
    let answered = st.last_cmd_seq.load(Relaxed);
    gw.kill();
    let (_srv2, addr2) = start_server(&runs);
    let meta: serde_json::Value = common::block_on(async {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let mut s = tokio::net::TcpStream::connect(&addr2).await.unwrap();
        let req = format!(
            "GET /api/runs/{id}.json HTTP/1.1\r\nHost: {addr2}\r\nConnection: close\r\n\r\n"
        );
        s.write_all(req.as_bytes()).await.unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).await.unwrap();
        serde_json::from_str(out.split("\r\n\r\n").nth(1).unwrap()).unwrap()
    });
    assert_eq!(meta["end_reason"], "server_crashed", "{meta}");
    let samples = meta["samples"].as_u64().unwrap();
    let seq0 = meta["seq0"].as_u64().unwrap();
    // The rig's recordings are in its own directory; the audit log is the server's.
    let rig_dir = runs.join("sim-fig4");
    let csv = std::fs::read_to_string(rig_dir.join(format!("{id}.csv"))).unwrap();
    assert_eq!(csv.lines().count() as u64, samples + 1, "header + samples");
    let lost = (answered + 1 - seq0).saturating_sub(samples);
    let audit = std::fs::read_to_string(runs.join("audit.log")).unwrap_or_default();
    let repair = audit.lines().find(|l| l.contains("crash journal"));
    eprintln!(
        "kill -9 mid-run: {samples} samples kept, {lost} of the {} answered lost; {repair:?}",
        answered + 1 - seq0
    );
    // Every sample the server answered was journaled before its answer went out, and the loop
    // stops a run rather than overwrite a journal slot the CSV lacks
    // (crates/server/src/recorder_ring.rs): after the repair the CSV holds all of them, however
    // the recorder thread was scheduled. (A measurement in flight, sent but not yet answered,
    // may be in the CSV or not.)
    assert_eq!(lost, 0, "{lost} answered samples lost");
    assert!(
        samples <= answered + 2 - seq0,
        "at most the one in flight beyond"
    );
    // The MCAP file beside the CSV is readable up to its last complete chunk (docs/telemetry.md).
    let (h, rows) = common::parse_csv(&csv);
    let mcap = rig_dir.join(format!("{id}.mcap"));
    let in_mcap = common::assert_mcap_matches_csv(&mcap, &h, &rows, false);
    let chunk_rows = sea_telemetry::CHUNK_BYTES as usize / 200; // a sample's JSON is > 200 bytes
    eprintln!("kill -9 mid-run: the MCAP file has {in_mcap} of the CSV's {samples} samples");
    assert!(
        in_mcap + chunk_rows >= samples as usize,
        "{in_mcap} of {samples}"
    );
    let _ = std::fs::remove_dir_all(runs);
}
