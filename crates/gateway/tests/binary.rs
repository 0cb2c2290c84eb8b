//! The `sea-gateway --sim` binary against a minimal server on 127.0.0.1: it says hello with the
//! experiment's rig parameters and answers the loop. Bounded in time; the child is killed at the
//! end whatever happens.

use futures_util::{SinkExt, StreamExt};
use sea_test_support::KillOnDrop;
use std::process::{Command, Stdio};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

#[test]
fn sim_binary_says_hello_and_runs_the_loop() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("ws://{}/ws/gateway", listener.local_addr().unwrap());
        let _child = KillOnDrop(
            Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
                .args([
                    "--sim",
                    "--experiment",
                    "fig4",
                    "--server",
                    &url,
                    "--no-reconnect",
                    "--name",
                    "bin-test",
                ])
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
            assert_eq!(hello["protocol"], 1);
            let rig = &hello["rig"];
            assert_eq!(
                (rig["name"].as_str(), rig["kind"].as_str()),
                (Some("bin-test"), Some("sim"))
            );
            assert_eq!(
                (
                    rig["motor_counts_per_rev"].as_u64(),
                    rig["link_counts_per_rev"].as_u64()
                ),
                (Some(8192), Some(4096))
            );
            assert_eq!(
                (rig["ts_s"].as_f64(), rig["watchdog_s"].as_f64()),
                (Some(0.0005), Some(0.01))
            );
            let welcome = r#"{"type":"welcome","protocol":1,"session":"t","server":"test"}"#;
            ws.send(Message::Text(welcome.into())).await.unwrap();
            let mut last = None;
            for _ in 0..200 {
                let m: serde_json::Value = loop {
                    if let Message::Text(t) = ws.next().await.unwrap().unwrap() {
                        break serde_json::from_str(t.as_str()).unwrap();
                    }
                };
                assert_eq!(m["type"], "meas");
                let seq = m["seq"].as_u64().unwrap();
                assert!(last.is_none_or(|l| seq > l), "seq increases");
                last = Some(seq);
                let cmd = format!(r#"{{"type":"cmd","seq":{seq},"torque_nm":0.0,"enable":true}}"#);
                ws.send(Message::Text(cmd.into())).await.unwrap();
            }
        };
        tokio::time::timeout(Duration::from_secs(60), check)
            .await
            .expect("binary test timed out");
    });
}
