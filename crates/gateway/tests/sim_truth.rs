//! `sea-gateway --sim --truth ...`: a simulated rig whose truth plant drifted. Bad names and
//! values are clap errors (exit 2, nothing started); a good one says so in the hello's firmware.
//! Bounded in time; the child is killed at the end whatever happens.

use futures_util::StreamExt;
use sea_test_support::KillOnDrop;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// Runs the binary with `args` (against a port nobody listens on, not reconnecting) and returns
/// its exit code and stderr; killed after 60 s.
fn refused(args: &[&str]) -> (Option<i32>, String) {
    let mut child = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
            .args(args)
            .args(["--server", "ws://127.0.0.1:9/ws/gateway", "--no-reconnect"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let t0 = Instant::now();
    while child.0.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{args:?}: the gateway started instead of refusing"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut err = String::new();
    use std::io::Read;
    child
        .0
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (child.0.wait().unwrap().code(), err)
}

#[test]
fn bad_truth_names_and_values_are_clap_errors() {
    for (truth, why) in [
        ("q=2", "not a truth plant parameter"),
        ("k=soft", "not a number"),
        ("k=0", "above 0"),
        ("k=-0.8", "above 0"),
        ("k=0.8,k=0.9", "twice"),
        ("k0.8", "expected NAME=FACTOR"),
    ] {
        let (code, err) = refused(&["--sim", "--truth", truth]);
        assert_eq!(code, Some(2), "--truth {truth}: {err}");
        assert!(
            err.contains("invalid value") && err.contains(why),
            "--truth {truth}: {err}"
        );
    }
    // Only the simulated rig has a truth plant.
    let (code, err) = refused(&["--rig", "emulated", "--truth", "k=0.8"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("cannot be used with"), "{err}");
}

#[test]
fn a_truth_scaled_sim_rig_says_so_in_its_hello() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("ws://{}/ws/gateway", listener.local_addr().unwrap());
        let _child = KillOnDrop(
            Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
                .args(["--sim", "--truth", "k=0.8,m2=1.1", "--server", &url])
                .args(["--no-reconnect", "--name", "soft-1"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        let check = async {
            let (stream, _) = listener.accept().await.unwrap();
            let mut ws = tokio_tungstenite::accept_async(stream).await.unwrap();
            let hello: serde_json::Value = match ws.next().await.unwrap().unwrap() {
                Message::Text(t) => serde_json::from_str(t.as_str()).unwrap(),
                m => panic!("{m:?}"),
            };
            assert_eq!(hello["type"], "hello");
            let rig = &hello["rig"];
            assert_eq!(rig["name"], "soft-1");
            let fw = rig["firmware"].as_str().unwrap();
            assert!(
                fw.starts_with("sea-gateway ") && fw.ends_with(", truth m2=1.1,k=0.8"),
                "{fw}"
            );
        };
        tokio::time::timeout(Duration::from_secs(60), check)
            .await
            .expect("the gateway never said hello");
    });
}
