//! The whole chain without hardware: server + gateway + serial rig + pseudo-terminal + emulated
//! device (`docs/device-protocol.md`). Bounded waits only; nothing asserts wall-clock time: the
//! host-clocked runs are lockstep (a stall of this machine stalls the simulated world), and the
//! only times are the configured thresholds (the link's measurement timeout, the device's
//! watchdog), tripped on purpose.

mod common;

use common::*;
use sea_core::Experiment;
use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
use sea_gateway::serial::SerialSpec;
use sea_gateway::CommandWait;
use sea_gateway::{Gateway, GatewayConfig, SerialRig, SerialRigConfig};
use sea_server::ServerHandle;
use serde_json::json;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::Duration;

static N: AtomicU64 = AtomicU64::new(0);

fn tty_path() -> std::path::PathBuf {
    std::env::temp_dir().join(format!(
        "sea-devtest-tty-{}-{}",
        std::process::id(),
        N.fetch_add(1, Relaxed)
    ))
}

fn serial_gateway(
    srv: &ServerHandle,
    dev: &EmulatedDevice,
    wait: CommandWait,
    on_device: bool,
    opts: &str,
) -> Gateway {
    let spec = SerialSpec::parse(&format!("serial:{}{opts}", dev.path().display())).unwrap();
    let mut rc = SerialRigConfig::new(spec);
    rc.meas_timeout = Duration::from_secs(1);
    rc.controller_on_device = on_device;
    gateway_for(srv, Box::new(SerialRig::open(rc).unwrap()), wait)
}

/// Every recorded sample against the offline simulation: consecutive, and the tracking error
/// and the torque equal bit for bit.
fn assert_matches_offline(e: &Experiment, h: &[String], rows: &[Vec<f64>]) {
    assert_matches_offline_as_sent(e, h, rows, |x| x);
}

/// [`assert_matches_offline`] with the device's values as the link carried them (`sent`: the
/// identity for full telemetry, rounding to f32 for compact telemetry).
fn assert_matches_offline_as_sent(
    e: &Experiment,
    h: &[String],
    rows: &[Vec<f64>],
    sent: impl Fn(f64) -> f64,
) {
    sea_test_support::assert_rows_match_offline(e, h, rows, sent);
    // The same columns with the same values in both run modes: the device's record carries the
    // references too.
    assert!(
        rows.iter().any(|r| r[col(h, "q2_ref")].abs() > 1e-3),
        "the references are recorded"
    );
}

/// The operator starts `e` (acquire, arm, enable, start_run) and waits for it to complete;
/// its run id.
async fn run_to_completion(
    op: &mut Ui,
    srv: &ServerHandle,
    dev: &EmulatedDevice,
    e: &Experiment,
    what: &str,
) -> String {
    let id = start(op, e).await;
    let end = op
        .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 90)
        .await;
    assert_eq!(
        end["reason"],
        "completed",
        "{what} {:?} emu {:?}",
        status(srv).fault,
        dev.stats()
    );
    id
}

/// Runs `e` through server + gateway + pty + emulated device in lockstep (the simulated world
/// waits for the loop) and checks the record against the offline simulation.
fn fig4_over_a_pty(on_device: bool) {
    fig4_over_a_pty_as_sent(on_device, "", |x| x);
}

/// [`fig4_over_a_pty`] with serial options `opts` (e.g. `,telemetry=compact`) and the device's
/// values compared as the link carried them (`sent`).
fn fig4_over_a_pty_as_sent(on_device: bool, opts: &str, sent: impl Fn(f64) -> f64) {
    let _s = serial();
    // Lockstep: only a stall longer than the stale bound could fault the run; this VM stalls
    // for hundreds of ms under load.
    let srv = server(|c| c.stale = Duration::from_secs(10));
    let e = short_fig4();
    // The longest watchdog a rig may announce: a stall of this VM must not trip it.
    let emu = EmuConfig {
        watchdog: Duration::from_secs(1),
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&e, emu, &tty_path()).unwrap();
    let gw = serial_gateway(&srv, &dev, CommandWait::Lockstep, on_device, opts);
    // The device's firmware version, from its hello over the pty, in the gateway's hello and
    // so in the status every viewer gets (the Rig tab's identity line).
    let fw = sea_gateway::emulated::emulated_firmware_version().map(|v| v.to_string());
    assert_eq!(
        status(&srv).gateway.rig.and_then(|r| r.firmware),
        Some(fw.join("."))
    );
    // The rig's link counters reach the status, with the link's timeout (`serial_gateway`'s).
    let link = status(&srv).gateway.link.expect("status.gateway.link");
    assert_eq!(link.timeout_ms, 1000);
    assert_eq!(link.dropped.total(), 0, "{link}");
    let id = block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        run_to_completion(&mut op, &srv, &dev, &e, "").await
    });
    let (h, rows) = block_on(fetch_csv(&srv, &id));
    assert_matches_offline_as_sent(&e, &h, &rows, sent);
    assert_eq!(gw.stats().missed.load(Relaxed), 0);
    // Who stepped the controller: the device streamed every sample, or none.
    let streamed = dev.stats().telemetry.load(Relaxed);
    if on_device {
        assert_eq!(streamed, e.samples(), "the device stepped every sample");
        assert_eq!(dev.stats().runs.load(Relaxed), 1);
    } else {
        assert_eq!(streamed, 0);
    }
    gw.shutdown();
}

/// Host-in-the-loop: the server steps the controller, the gateway ticks the emulated device
/// over the pty; the record equals the offline simulation bit for bit.
#[test]
fn fig4_host_in_the_loop_over_a_pty_matches_offline_simulation() {
    fig4_over_a_pty(false);
}

/// Controller-on-device: the server sends the settings, the device steps the controller, the
/// server records every sample the device computed; equal to the offline simulation bit for bit.
#[test]
fn fig4_controller_on_device_over_a_pty_matches_offline_simulation() {
    fig4_over_a_pty(true);
}

/// Unplug mid-run: the device's watchdog zeroes its torque, the gateway faults, the server
/// faults the run and keeps its recording; the gateway finds the device again when it is
/// plugged back in, and the operator must `reset` before running again.
#[test]
fn unplug_mid_run_faults_keeps_the_recording_and_reconnects() {
    let _s = serial();
    // The unplug is seen as a port failure at once. Lockstep: a stall of this machine stalls
    // the simulated world instead of making the gateway skip samples (which the server would
    // fault as stale); the device's watchdog is the longest a rig may announce, so that only
    // the unplug trips it.
    let srv = server(|_| {});
    let e = short_fig4();
    let emu = EmuConfig {
        watchdog: Duration::from_secs(1),
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&e, emu, &tty_path()).unwrap();
    let spec = SerialSpec::parse(&format!("serial:{}", dev.path().display())).unwrap();
    let mut rc = SerialRigConfig::new(spec);
    rc.meas_timeout = Duration::from_secs(2);
    rc.controller_on_device = false;
    let rig = SerialRig::open(rc).unwrap();
    let health = rig.health().clone();
    let mut cfg = GatewayConfig::new(&srv.gateway_url());
    cfg.token = srv.gateway_token.clone();
    cfg.reconnect = false;
    cfg.command_wait = CommandWait::Lockstep;
    let gw = sea_gateway::spawn(cfg, Box::new(rig)).unwrap();
    wait_for("gateway connected", 20, || {
        status(&srv).gateway.samples > 10
    });
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = start(&mut op, &e).await;
        wait_for("run samples", 60, || {
            let st = status(&srv);
            assert!(
                st.fault.is_none(),
                "fault before the unplug: {:?}",
                st.fault
            );
            st.run.is_some_and(|r| r.samples > 500)
        });
        assert!(dev.stats().powered.load(Relaxed));
        dev.unplug();
        let end = op
            .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 30)
            .await;
        assert_ne!(end["reason"], "completed");
        let n = end["samples"].as_u64().unwrap();
        assert!(n > 500);
        wait_for("drive fault", 20, || {
            status(&srv).drive == sea_protocol::ui::DriveState::Fault
        });
        wait_for("device watchdog", 20, || {
            dev.stats().watchdog_trips.load(Relaxed) == 1
        });
        assert!(!dev.stats().powered.load(Relaxed));
        assert_eq!(dev.stats().torque_nm(), 0.0);
        let (_, rows) = fetch_csv(&srv, &id).await;
        assert_eq!(rows.len() as u64, n, "recording kept every sample");

        dev.replug();
        wait_for("device back", 30, || health.connected.load(Relaxed));
        // A fault needs an explicit reset; then the same chain runs again.
        let r = op.cmd(json!({"type":"arm"})).await;
        assert_eq!(r["code"], "invalid_state", "{r}");
        wait_for("gateway reports the rig healthy", 30, || {
            let g = gw.stats();
            !g.faulted.load(Relaxed)
        });
        op.ok(json!({"type":"reset"})).await;
        op.ok(json!({"type":"arm"})).await;
        op.ok(json!({"type":"enable"})).await;
        wait_for("device powered again", 20, || {
            dev.stats().powered.load(Relaxed)
        });
    });
    gw.shutdown();
}

/// The run mode is chosen per run: one gateway and one emulated device run fig4 host-in-the-loop
/// (chosen by the run), then in the gateway's default mode (controller-on-device), without a
/// restart. Each run's mode is in `run_started`, the status and the recorded meta, and both
/// records equal the offline simulation bit for bit (the device re-homes its simulated world
/// when disabled, so the second run starts at rest as the offline simulation does).
#[test]
fn fig4_in_each_mode_chosen_per_run_on_one_gateway() {
    use sea_protocol::gateway::RunMode;
    let _s = serial();
    let srv = server(|c| c.stale = Duration::from_secs(10));
    let e = short_fig4();
    let emu = EmuConfig {
        watchdog: Duration::from_secs(1),
        home_when_disabled: true,
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&e, emu, &tty_path()).unwrap();
    let gw = serial_gateway(&srv, &dev, CommandWait::Lockstep, true, "");
    wait_for("gateway connected", 20, || status(&srv).gateway.connected);
    let g = status(&srv).gateway;
    assert_eq!(g.run_modes, vec![RunMode::HostInTheLoop, RunMode::OnDevice]);
    assert_eq!(g.default_run_mode, Some(RunMode::OnDevice));
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        let exp = serde_json::to_value(&e).unwrap();
        for (asked, ran, streamed) in [
            (Some("host_in_the_loop"), "host_in_the_loop", 0),
            (None, "on_device", e.samples()),
        ] {
            op.ok(json!({"type":"disable"})).await;
            op.ok(json!({"type":"arm"})).await;
            op.ok(json!({"type":"enable"})).await;
            let before = dev.stats().telemetry.load(Relaxed);
            let mut msg = json!({"type":"start_run","experiment":exp});
            if let Some(m) = asked {
                msg["run_mode"] = json!(m);
            }
            let r = op.ok(msg).await;
            let id = r["message"].as_str().unwrap().to_string();
            let started = op
                .until(
                    |m| m["type"] == "run_started" && m["run_id"] == json!(id),
                    30,
                )
                .await;
            assert_eq!(started["run_mode"], ran, "{started}");
            let end = op
                .until(|m| m["type"] == "run_ended" && m["run_id"] == json!(id), 90)
                .await;
            assert_eq!(end["reason"], "completed", "{:?}", status(&srv).fault);
            let (h, rows) = fetch_csv(&srv, &id).await;
            assert_matches_offline(&e, &h, &rows);
            let after = dev.stats().telemetry.load(Relaxed);
            assert_eq!(after - before, streamed, "who stepped the controller");
            let list = http_get(&srv, "/api/runs").await;
            let body = list.split("\r\n\r\n").nth(1).unwrap();
            let runs: serde_json::Value = serde_json::from_str(body).unwrap();
            let meta = runs
                .as_array()
                .unwrap()
                .iter()
                .find(|m| m["id"] == json!(id))
                .expect("the run is listed");
            assert_eq!(meta["run_mode"], ran, "{meta}");
        }
    });
    assert_eq!(gw.stats().missed.load(Relaxed), 0);
    gw.shutdown();
}

/// A device on its own clock (`clock=free`), 300 ppm faster and 300 ppm slower than the
/// gateway's: the gateway forwards its samples as they come (no gateway tick schedule, no `Tick`
/// frames, samples read ahead sent back to back), and a controller-on-device fig4 run records
/// every sample, consecutive and equal to the offline simulation bit for bit, with no sample
/// skipped and no sequence gap. Then the device stops answering (a stalled stream, on purpose):
/// the link's measurement timeout (configured: 1 s, under the server's 2 s gateway silence)
/// faults the rig and the server faults the drive; the trip is in the status once the device
/// talks again.
///
/// The device's clock is the wall clock, so whether this machine keeps up is not the test's to
/// decide; what the chain does either way is. Between `enable` and the run's first sample the
/// server's loop holds host-in-the-loop: a gateway that cannot answer within 4 samples passes
/// over samples to act on the newest, the server sees the gap and faults the drive
/// (`stale_measurement`, "skipped"), and the gateway's `skipped` and the status's `seq_gaps`
/// say so. And if this machine keeps the gateway's reader from the pty for longer than the
/// device's output queue holds (~250 ms), the device drops output (`tx_dropped`, as a USB
/// device does when the host stops polling) and the run cannot end `completed`.
#[test]
fn a_free_running_device_clock_is_followed_both_ways_and_a_stall_faults() {
    use sea_gateway::Overrun;
    use sea_protocol::ui::DriveState;
    let _s = serial();
    for ppm in [300.0, -300.0] {
        let srv = server(|_| {});
        let e = short_fig4();
        let emu = EmuConfig {
            watchdog: Duration::from_secs(1),
            free_clock_ppm: Some(ppm),
            ..EmuConfig::default()
        };
        let dev = EmulatedDevice::spawn(&e, emu, &tty_path()).unwrap();
        let spec =
            SerialSpec::parse(&format!("serial:{},timeout_ms=1000", dev.path().display())).unwrap();
        let rig = SerialRig::open(SerialRigConfig::new(spec)).unwrap();
        assert_eq!(sea_gateway::Rig::overrun(&rig), Overrun::RigClock);
        let health = rig.health().clone();
        let gw = gateway_for(&srv, Box::new(rig), CommandWait::OneSample);
        block_on(async {
            let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
            op.ok(json!({"type":"acquire"})).await;
            let exp = serde_json::to_value(&e).unwrap();
            let mut ended = None;
            for msg in [
                json!({"type":"arm"}),
                json!({"type":"enable"}),
                json!({"type":"start_run","experiment":exp}),
            ] {
                let run = msg["type"] == "start_run";
                let r = op.cmd(msg).await;
                if r["type"] != "ack" {
                    break;
                }
                if let Some(id) = r["message"].as_str() {
                    if run {
                        let id = id.to_string();
                        // Its end, or a fault before it started (a pending run just goes).
                        let end = op
                            .until(
                                |m| {
                                    (m["type"] == "run_ended" && m["run_id"] == json!(id))
                                        || (m["type"] == "status" && m["drive"] == "fault")
                                },
                                90,
                            )
                            .await;
                        let reason = end.get("reason").cloned().unwrap_or(json!("fault"));
                        ended = Some((id, reason));
                    }
                }
            }
            let lost = dev.stats().tx_dropped.load(Relaxed);
            let st = status(&srv);
            let skipped = gw.stats().skipped.load(Relaxed);
            match &ended {
                Some((id, reason)) if reason == "completed" => {
                    let (h, rows) = fetch_csv(&srv, id).await;
                    assert_matches_offline(&e, &h, &rows);
                    assert_eq!(dev.stats().telemetry.load(Relaxed), e.samples());
                    assert_eq!(lost, 0);
                }
                _ if lost > 0 => eprintln!("{ppm} ppm: the device dropped {lost} writes"),
                _ => {
                    // The host could not keep up: the newest measurement, the gap, the fault.
                    let f = st.fault.clone().expect("a fault ended it");
                    assert_eq!(f.code, "stale_measurement", "{ppm} ppm {f:?} {ended:?}");
                    assert!(f.message.contains("skipped"), "{f:?}");
                    assert!(skipped > 0 && st.gateway.seq_gaps > 0, "{skipped} {st:?}");
                    eprintln!("{ppm} ppm: the gateway could not keep up: {}", f.message);
                }
            }
            // What the gateway passed over is what the server saw missing and the status says.
            let link = st.gateway.link.expect("status.gateway.link");
            assert_eq!(link.timeout_ms, 1000);
            assert!(link.skipped <= skipped, "{link} vs {skipped}");
            // Disabled first, so that only the rig's own fault can fault the drive
            // (`reset` is refused unless the drive faulted).
            let _ = op.cmd(json!({"type":"reset"})).await;
            let _ = op.cmd(json!({"type":"disable"})).await;
            assert_eq!(status(&srv).drive, DriveState::Disabled);
            let before = health.meas_timeouts.load(Relaxed);
            // A stalled stream: the device computes but sends nothing.
            dev.set_mute(true);
            wait_for("the stall faults the drive", 60, || {
                status(&srv).drive == DriveState::Fault
            });
            let f = status(&srv).fault.expect("fault");
            assert_eq!(f.code, "rig_fault", "{f:?}");
            assert!(f.message.contains("1000 ms"), "{f:?}");
            assert!(health.meas_timeouts.load(Relaxed) > before);
            dev.set_mute(false);
            wait_for("the trip in the status", 60, || {
                status(&srv)
                    .gateway
                    .link
                    .is_some_and(|l| l.meas_timeouts > before)
            });
        });
        gw.shutdown();
    }
}

/// `serial:PATH,telemetry=compact` (what `baud=1000000` picks): a controller-on-device fig4 run
/// records the counts exactly and every device value as the offline simulation's rounded to f32
/// (and no more: `assert_matches_offline_as_sent` compares the bits).
#[test]
fn fig4_with_compact_telemetry_records_the_offline_values_rounded_to_f32() {
    fig4_over_a_pty_as_sent(true, ",telemetry=compact", |x| x as f32 as f64);
}
