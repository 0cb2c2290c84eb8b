//! The lab against the QEMU firmware: server + gateway (serial rig) + QEMU's pty + the firmware's
//! CMSDK UART + `sea_device::Firmware` on the emulated Cortex-M7. Run by scripts/test-firmware.sh,
//! which starts the firmware host-clocked (`scripts/qemu-rig.sh --host-clocked`) and sets
//! `SEA_QEMU_RIG_PTY` and runs it with `--ignored` (a plain `cargo test` has no QEMU and lists it as
//! ignored).
//! Lockstep: the firmware samples when the gateway ticks, so a stall of this machine stalls the
//! run instead of changing it.

mod common;

use common::*;
use sea_core::Experiment;
use sea_gateway::serial::{DeviceEvent, DeviceLink, DeviceToHost as D, LinkStats, SerialSpec};
use sea_gateway::CommandWait;
use sea_gateway::{SerialRig, SerialRigConfig};
use serde_json::json;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The run: fig4 with the step at 0.2 s, for `seconds`.
fn run_of(seconds: f64) -> Experiment {
    let mut e = short_fig4();
    e.duration_s = seconds;
    e
}

/// What the firmware's world is: the run's plant integrated as the firmware integrates it (RK4 x10,
/// `crates/device/tests/qemu_case.rs`), with fig4's link disturbances as the firmware's world has.
fn offline(e: &Experiment) -> Experiment {
    let mut o = e.clone();
    o.plant.integrator = sea_core::plant::Integrator::Rk4;
    o.plant.substeps = 10;
    o.disturbances = sea_experiment::builtin("fig4").unwrap().disturbances;
    o
}

#[test]
#[ignore = "needs the firmware in QEMU: scripts/test-firmware.sh runs it with --ignored"]
fn fig4_on_the_qemu_firmware_is_recorded_bit_for_bit_and_a_killed_gateway_faults_it() {
    let pty = std::env::var_os("SEA_QEMU_RIG_PTY")
        .expect("SEA_QEMU_RIG_PTY: the firmware's pty (scripts/test-firmware.sh sets it)");
    let pty = pty.to_string_lossy().to_string();
    let srv = server(|c| c.stale = Duration::from_secs(10));
    let spec = SerialSpec::parse(&format!("serial:{pty},timeout_ms=2000")).unwrap();
    let mut rc = SerialRigConfig::new(spec);
    rc.reconnect = false;
    let rig = SerialRig::open(rc).unwrap();
    assert!(
        rig.device().device_id.starts_with("sea-qemu"),
        "{:?}",
        rig.device()
    );
    let gw = gateway_for(&srv, Box::new(rig), CommandWait::Lockstep);
    let e = run_of(1.0);
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let t0 = Instant::now();
        let id = start(&mut op, &e).await;
        let end = op
            .until(
                |m| m["type"] == "run_ended" && m["run_id"] == json!(id),
                240,
            )
            .await;
        assert_eq!(end["reason"], "completed", "{end} {:?}", status(&srv).fault);
        eprintln!(
            "fig4 on-device through the server: {} samples in {:.1} s",
            e.samples(),
            t0.elapsed().as_secs_f64()
        );
        let (h, rows) = fetch_csv(&srv, &id).await;
        sea_test_support::assert_rows_match_offline(&offline(&e), &h, &rows, |x| x);
    });
    // The in-process gateway stops cleanly (it disables the device); a killed one does not.
    gw.shutdown();
    let bin = std::env::var("SEA_GATEWAY_BIN").expect("SEA_GATEWAY_BIN: the sea-gateway binary");
    let mut child = std::process::Command::new(bin)
        .args([
            "--rig",
            &format!("serial:{pty},timeout_ms=2000"),
            "--lockstep",
            "--no-reconnect",
            "--server",
            &srv.gateway_url(),
        ])
        .env(
            "SEA_GATEWAY_TOKEN",
            srv.gateway_token.as_deref().unwrap_or_default(),
        )
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_for("the gateway process connected", 30, || {
        let g = status(&srv).gateway;
        g.connected && g.samples > 10
    });
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op2").await;
        // The first gateway's departure left the drive faulted or disabled: whatever it needs.
        op.ok(json!({"type":"acquire"})).await;
        for c in ["reset", "arm", "enable"] {
            op.cmd(json!({ "type": c })).await;
        }
        let exp = serde_json::to_value(run_of(30.0)).unwrap();
        let r = op.ok(json!({"type":"start_run","experiment":exp})).await;
        let id = r["message"].as_str().unwrap().to_string();
        wait_for("run samples", 120, || {
            status(&srv).run.is_some_and(|r| r.samples > 300)
        });
        child.kill().unwrap();
        child.wait().unwrap();
        let end = op
            .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 30)
            .await;
        assert_ne!(end["reason"], "completed", "{end}");
        let n = end["samples"].as_u64().unwrap();
        assert!(n > 300, "{end}");
        let (_, rows) = fetch_csv(&srv, &id).await;
        assert_eq!(rows.len() as u64, n, "the recording is kept: every sample");
        eprintln!(
            "gateway killed mid-run: run ended {}, {n} samples kept",
            end["reason"]
        );
    });
    // The firmware's own watchdog switched it off: a host that connects now hears it is latched.
    // (Its 100 ms run on QEMU's clock, which a loaded machine slows. A hello can be lost as the
    // pty is reopened: under four busy loops two full runs of the test command never got an
    // answer to the first one within 5 s, nor within 30 s; a gateway tries again, and so does
    // this test, up to six times. The waits are bounds, not measurements.)
    std::thread::sleep(Duration::from_secs(2));
    let spec = SerialSpec::parse(&format!("serial:{pty}")).unwrap();
    let mut link = DeviceLink::open(&spec, Arc::new(LinkStats::default())).unwrap();
    let mut tries = Vec::new();
    while tries.len() < 6 {
        match link.handshake(Duration::from_secs(5)) {
            Ok(_) => break,
            Err(e) => tries.push(e.to_string()),
        }
    }
    assert!(tries.len() < 6, "no hello from the device: {tries:?}");
    if !tries.is_empty() {
        eprintln!("hello after the kill answered at try {}", tries.len() + 1);
    }
    let end = Instant::now() + Duration::from_secs(30);
    let mut state = None;
    while Instant::now() < end && state.is_none() {
        if let Some(DeviceEvent::Msg(D::State { state: s, .. })) =
            link.recv(Duration::from_millis(50))
        {
            // (The protocol crate is not a dependency of the server's tests: by its name.)
            state = Some(format!("{s:?}"));
        }
    }
    assert_eq!(
        state.as_deref(),
        Some("Fault"),
        "the device after the gateway went"
    );
}
