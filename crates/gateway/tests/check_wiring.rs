//! `sea-gateway --rig serial:PATH --check` and `--require-check` against the emulated device
//! behind a pseudo-terminal: a correct device passes, a reversed motor encoder and a reversed
//! torque fail naming what is wrong, and the gateway refuses a device without a passed check.
//! Bounded waits only (failure guards); nothing asserts wall-clock time.

use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
use sea_test_support::{wait_for, KillOnDrop};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

static N: AtomicU64 = AtomicU64::new(0);

fn tmp(what: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "sea-check-{what}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Relaxed)
    ))
}

fn device(cfg: EmuConfig) -> EmulatedDevice {
    let e = sea_experiment::builtin("fig4").unwrap();
    EmulatedDevice::spawn(&e, cfg, &tmp("tty")).unwrap()
}

fn rig(dev: &EmulatedDevice) -> String {
    // The emulated device runs on this machine's scheduler: a generous measurement timeout.
    format!("serial:{},timeout_ms=1000", dev.path().display())
}

/// Runs the binary to its end (a 120 s guard kills a hung one); exit code, stdout + stderr.
fn run(args: &[&str]) -> (Option<i32>, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut child = KillOnDrop(child);
    let (mut out, mut err) = (
        child.0.stdout.take().unwrap(),
        child.0.stderr.take().unwrap(),
    );
    // Both pipes read on their own threads, so that the guard below bounds a hung child.
    let outs = std::thread::spawn(move || {
        let mut s = String::new();
        out.read_to_string(&mut s).unwrap();
        s
    });
    let errs = std::thread::spawn(move || {
        let mut s = String::new();
        err.read_to_string(&mut s).unwrap();
        s
    });
    let mut status = None;
    wait_for("the gateway to exit", 120, || {
        status = child.0.try_wait().unwrap();
        status.is_some()
    });
    let mut text = outs.join().unwrap();
    text.push_str(&errs.join().unwrap());
    (status.unwrap().code(), text)
}

fn check(dev: &EmulatedDevice, state: &Path) -> (Option<i32>, String) {
    run(&[
        "--rig",
        &rig(dev),
        "--check",
        "--state-dir",
        &state.display().to_string(),
    ])
}

fn state_file(state: &Path) -> serde_json::Value {
    let p = state.join("check-sea-emu.json");
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

#[test]
fn a_correct_device_passes_and_the_result_is_stored() {
    let dev = device(EmuConfig::default());
    let state = tmp("state");
    let (code, text) = check(&dev, &state);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("PASS"), "{text}");
    let v = state_file(&state);
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["device_id"], "sea-emu");
    assert_eq!(
        v["firmware"],
        format!(
            "{}.{}.{}",
            env!("CARGO_PKG_VERSION_MAJOR"),
            env!("CARGO_PKG_VERSION_MINOR"),
            env!("CARGO_PKG_VERSION_PATCH")
        )
    );
    // Positive torque: both counters up; negative: both down.
    for (pulse, sign) in [("plus", 1), ("minus", -1)] {
        for c in ["motor_counts", "link_counts"] {
            let n = v[pulse][c].as_i64().unwrap();
            assert!(
                n * sign >= sea_gateway::check::MIN_COUNTS,
                "{pulse} {c}: {v}"
            );
        }
    }
    assert!(v["time_unix_s"].as_u64().unwrap() > 0);
    // The device ended with its power stage off.
    wait_for("the power stage off", 10, || {
        !dev.stats().powered.load(Relaxed)
    });
    std::fs::remove_dir_all(&state).unwrap();
}

fn fails_naming(cfg: EmuConfig, what: &str, not: &str) {
    let dev = device(cfg);
    let state = tmp("state");
    let (code, text) = check(&dev, &state);
    assert_eq!(code, Some(1), "{text}");
    let verdict = text
        .lines()
        .find(|l| l.contains("check: FAIL"))
        .unwrap_or_else(|| panic!("no verdict: {text}"));
    assert!(verdict.contains(what), "{verdict}");
    assert!(!verdict.contains(not), "{verdict}");
    let v = state_file(&state);
    assert_eq!(v["pass"], false, "{v}");
    assert!(v["verdict"].as_str().unwrap().contains(what), "{v}");
    wait_for("the power stage off", 10, || {
        !dev.stats().powered.load(Relaxed)
    });
    std::fs::remove_dir_all(&state).unwrap();
}

#[test]
fn a_reversed_motor_encoder_fails_naming_it() {
    let cfg = EmuConfig {
        flip_motor_encoder: true,
        ..EmuConfig::default()
    };
    fails_naming(cfg, "motor encoder", "torque sign");
}

#[test]
fn a_reversed_torque_fails_naming_the_torque_sign() {
    let cfg = EmuConfig {
        flip_torque: true,
        ..EmuConfig::default()
    };
    fails_naming(cfg, "torque sign", "motor encoder");
}

#[test]
fn require_check_refuses_without_a_passed_check_and_connects_with_one() {
    let dev = device(EmuConfig::default());
    let state = tmp("state");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let server = format!(
        "ws://127.0.0.1:{}/ws/gateway",
        listener.local_addr().unwrap().port()
    );
    let state_s = state.display().to_string();
    let args = [
        "--rig",
        &rig(&dev),
        "--require-check",
        "--state-dir",
        &state_s,
        "--server",
        &server,
        "--no-reconnect",
    ];
    // No state file: refused before any connection.
    listener.set_nonblocking(true).unwrap();
    let (code, text) = run(&args);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("no passed wiring check for device sea-emu: run sea-gateway --rig serial:PATH --check first"),
        "{text}"
    );
    assert!(listener.accept().is_err(), "it connected: {text}");
    // A failed check is no pass either.
    let bad = device(EmuConfig {
        flip_torque: true,
        ..EmuConfig::default()
    });
    assert_eq!(check(&bad, &state).0, Some(1));
    drop(bad);
    let (code, text) = run(&args);
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("no passed wiring check"), "{text}");
    // A passed check: the gateway goes on to the server.
    assert_eq!(check(&dev, &state).0, Some(0));
    let child = Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _child = KillOnDrop(child);
    wait_for("the gateway to connect to the server", 60, || {
        listener.accept().is_ok()
    });
    std::fs::remove_dir_all(&state).unwrap();
}
