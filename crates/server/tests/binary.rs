//! The `sea-server` binary with a closed stderr (its reader gone: every write fails with EPIPE):
//! operator and viewer commands are answered and the process lives on. Bounded in time; the
//! child is killed at the end whatever happens.

mod common;

use common::Ui;
use serde_json::json;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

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
