//! The serial rig against the emulated device over a real pseudo-terminal: handshake, host-in-
//! the-loop ticks, version refusal, a missing device, unplug/replug, line noise, a mute and a
//! flooding device. Bounded waits only; nothing asserts wall-clock time.

use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
use sea_gateway::serial::{DeviceLink, LinkStats, SerialSpec};
use sea_gateway::{Rig, SerialRig, SerialRigConfig};
use sea_test_support::{telemetry_vs_offline, wait_for};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

static N: AtomicU64 = AtomicU64::new(0);

fn link_path() -> PathBuf {
    std::env::temp_dir().join(format!(
        "sea-emu-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Relaxed)
    ))
}

fn fig4() -> sea_core::Experiment {
    sea_experiment::builtin("fig4").unwrap()
}

fn rig_cfg(dev: &EmulatedDevice) -> SerialRigConfig {
    let mut c = SerialRigConfig::new(
        SerialSpec::parse(&format!("serial:{}", dev.path().display())).unwrap(),
    );
    c.meas_timeout = Duration::from_secs(1);
    c
}

#[test]
fn handshake_and_host_in_the_loop_ticks() {
    let dev = EmulatedDevice::spawn(&fig4(), EmuConfig::default(), &link_path()).unwrap();
    let mut rig = SerialRig::open(rig_cfg(&dev)).unwrap();
    let info = rig.info();
    assert_eq!(info.name, "sea-emu");
    assert_eq!(
        (info.motor_counts_per_rev, info.link_counts_per_rev),
        (8192, 4096)
    );
    assert_eq!(info.ts_s, 5e-4);
    // The firmware version of the device's hello is the rig's (the emulated device's is the
    // gateway crate's version).
    assert_eq!(
        info.firmware.as_deref(),
        Some(env!("CARGO_PKG_VERSION")),
        "firmware from the device hello"
    );
    let c0 = rig.read_counts(0).unwrap();
    rig.enable().unwrap();
    for seq in 1..200 {
        rig.write_torque(0.05).unwrap();
        rig.read_counts(seq).unwrap();
    }
    rig.write_torque(0.05).unwrap();
    let c = rig.read_counts(200).unwrap();
    assert!(c.q1 > c0.q1 + 10, "the motor turned: {c0:?} -> {c:?}");
    assert_eq!(rig.health().meas_timeouts.load(Relaxed), 0);
    // Torque 199 is applied over [199, 200]; without torque 200 it is held over [200, 201]
    // (what the device applies after tick 200), then zero.
    assert_eq!(dev.stats().torque_nm(), 0.05);
    rig.read_counts(201).unwrap();
    assert_eq!(dev.stats().torque_nm(), 0.0);
    rig.write_torque(0.05).unwrap();
    rig.disable().unwrap();
    rig.read_counts(202).unwrap();
    wait_for("power off", 10, || !dev.stats().powered.load(Relaxed));
    assert_eq!(dev.stats().torque_nm(), 0.0);
}

#[test]
fn a_device_of_another_version_is_refused_with_a_clear_message() {
    let cfg = EmuConfig {
        protocol: sea_device_protocol::VERSION + 1,
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&fig4(), cfg, &link_path()).unwrap();
    let err = SerialRig::open(rig_cfg(&dev)).err().expect("refused");
    let msg = format!("{err:#}");
    let want = format!(
        "device protocol v{}, this gateway v{}",
        sea_device_protocol::VERSION + 1,
        sea_device_protocol::VERSION
    );
    assert!(msg.contains(&want), "{msg}");
}

#[test]
fn a_missing_device_is_an_error_not_a_panic() {
    let mut c = SerialRigConfig::new(SerialSpec::parse("serial:/nonexistent/ttyACM9").unwrap());
    c.reconnect = false;
    let err = SerialRig::open(c).err().expect("no device");
    assert!(
        format!("{err:#}").contains("/nonexistent/ttyACM9"),
        "{err:#}"
    );
}

#[test]
fn line_noise_both_ways_is_counted_and_the_link_goes_on() {
    // Host -> device: garbage, a truncated frame, an oversized run, then the handshake works.
    let dev = EmulatedDevice::spawn(&fig4(), EmuConfig::default(), &link_path()).unwrap();
    let spec = SerialSpec::parse(&format!("serial:{}", dev.path().display())).unwrap();
    let mut link = DeviceLink::open(&spec, Arc::new(LinkStats::default())).unwrap();
    let mut rng = 0x1234_5678_9abc_def0u64;
    let mut noise = Vec::new();
    for _ in 0..2000 {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        noise.push(rng as u8);
    }
    noise.push(0);
    noise.extend(std::iter::repeat_n(
        0x55,
        sea_device_protocol::MAX_ENCODED + 100,
    ));
    noise.push(0);
    link.send_raw(&noise).unwrap();
    let info = link.handshake(Duration::from_secs(5)).unwrap();
    assert_eq!(info.device_id, "sea-emu");
    wait_for("device counted the noise", 10, || {
        dev.stats().rx_errors.load(Relaxed) > 2
    });

    // Device -> host: a fake device on a raw pty writes noise, a flipped-bit hello, a hello of a
    // future version... then a good hello; the gateway's link counts and drops each.
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let stats = Arc::new(LinkStats::default());
    let link = DeviceLink::over(Box::new(slave), stats.clone()).unwrap();
    let hello = sea_device_protocol::DeviceToHost::Hello(sea_device_protocol::DeviceHello {
        protocol: 1,
        device_id: "fake",
        firmware: [1, 0, 0],
        capabilities: sea_device_protocol::caps::HOST_IN_THE_LOOP,
        ts_ns: 500_000,
        motor_counts_per_rev: 8192,
        link_counts_per_rev: 4096,
        torque_limit_nm: 0.2,
        watchdog_ms: 10,
    });
    let mut enc = sea_device_protocol::Encoder::new();
    let good = enc.encode(&hello).unwrap().to_vec();
    let mut bad = good.clone();
    bad[5] ^= 0x10;
    use std::io::Write;
    master.write_all(&noise[..500]).unwrap();
    master.write_all(&[0]).unwrap();
    master.write_all(&bad).unwrap();
    master.write_all(&good[..good.len() / 2]).unwrap();
    master.write_all(&[0]).unwrap();
    master.write_all(&good).unwrap();
    wait_for("the good hello", 10, || {
        matches!(
            link.recv(Duration::from_millis(50)),
            Some(sea_gateway::serial::DeviceEvent::Hello(1, _))
        )
    });
    assert!(stats.rx_errors.load(Relaxed) >= 3, "{stats:?}");
}

#[test]
fn unplug_faults_the_device_and_the_rig_reconnects_when_it_comes_back() {
    let dev = EmulatedDevice::spawn(&fig4(), EmuConfig::default(), &link_path()).unwrap();
    let mut rig = SerialRig::open(rig_cfg(&dev)).unwrap();
    rig.read_counts(0).unwrap();
    rig.enable().unwrap();
    let mut seq = 1;
    for _ in 0..100 {
        rig.write_torque(0.05).unwrap();
        rig.read_counts(seq).unwrap();
        seq += 1;
    }
    assert!(dev.stats().powered.load(Relaxed));
    dev.unplug();
    // The device: no host frames -> its watchdog switches the power stage off.
    wait_for("device watchdog", 10, || {
        dev.stats().watchdog_trips.load(Relaxed) == 1
    });
    assert!(!dev.stats().powered.load(Relaxed));
    assert_eq!(dev.stats().torque_nm(), 0.0);
    // The rig notices (bounded by the ticks it keeps running).
    wait_for("rig notices", 10, || {
        let r = rig.read_counts(seq);
        seq += 1;
        r.is_err() && !rig.health().connected.load(Relaxed)
    });
    assert_eq!(rig.health().lost.load(Relaxed), 1);
    dev.replug();
    // Every tick fails (the gateway faults) until the device is back.
    wait_for("reconnected", 20, || {
        let r = rig.read_counts(seq);
        seq += 1;
        r.is_ok()
    });
    assert!(rig.health().connected.load(Relaxed));
    // Back, but not powered: the device was reset to idle; the server must enable again.
    assert!(!dev.stats().powered.load(Relaxed));
    rig.enable().unwrap();
    rig.write_torque(0.05).unwrap();
    rig.read_counts(seq).unwrap();
    wait_for("powered again", 10, || dev.stats().powered.load(Relaxed));
}

#[test]
fn without_reconnect_a_vanished_device_is_reported_gone() {
    let dev = EmulatedDevice::spawn(&fig4(), EmuConfig::default(), &link_path()).unwrap();
    let mut c = rig_cfg(&dev);
    c.reconnect = false;
    let mut rig = SerialRig::open(c).unwrap();
    rig.read_counts(0).unwrap();
    dev.unplug();
    let mut seq = 1;
    wait_for("gone", 10, || {
        let _ = rig.read_counts(seq);
        seq += 1;
        rig.health().gone.load(Relaxed)
    });
}

#[test]
fn a_mute_device_times_out_each_tick_and_a_flooding_one_is_survived() {
    let dev = EmulatedDevice::spawn(&fig4(), EmuConfig::default(), &link_path()).unwrap();
    // The link's timeout, tripped on purpose below; long enough that an answering device on a
    // loaded machine does not trip it.
    let mut c = rig_cfg(&dev);
    c.meas_timeout = Duration::from_millis(500);
    let mut rig = SerialRig::open(c).unwrap();
    for seq in 0..10 {
        rig.read_counts(seq).unwrap();
    }
    assert_eq!(rig.health().meas_timeouts.load(Relaxed), 0);
    dev.set_mute(true);
    for seq in 10..14 {
        assert!(rig.read_counts(seq).is_err());
    }
    assert_eq!(
        rig.health().meas_timeouts.load(Relaxed),
        4,
        "every tick without an answer"
    );
    dev.set_mute(false);
    rig.read_counts(20).unwrap();
    assert_eq!(rig.health().meas_timeouts.load(Relaxed), 4, "answers again");

    // Flood: ~50 telemetry frames (40 KB) per device loop. The rig keeps ticking; afterwards
    // every tick gets its measurement again.
    dev.set_flood(50);
    let stats = rig.link_stats().clone();
    let before = stats.rx_bytes.load(Relaxed);
    let mut seq = 21;
    wait_for("flood arrives", 20, || {
        let _ = rig.read_counts(seq);
        seq += 1;
        stats.rx_bytes.load(Relaxed) > before + 2_000_000
    });
    dev.set_flood(0);
    // Drain what is queued, then ticks are answered.

    let mut ok_in_a_row = 0;
    wait_for("answers after the flood", 30, || {
        let r = rig.read_counts(seq);
        seq += 1;
        if r.is_ok() {
            ok_in_a_row += 1;
        } else {
            ok_in_a_row = 0;
        }
        ok_in_a_row >= 20
    });
}

/// Controller-on-device over the pty: the device steps fig4's controller itself; every
/// telemetry sample arrives, numbered consecutively, and equals the offline simulation bit for
/// bit (torque, estimates, measured angles, references).
#[test]
fn fig4_controller_on_device_over_a_pty_matches_offline_simulation() {
    fig4_on_device_over_a_pty(sea_device_protocol::TelemetryEncoding::Full);
}

/// The same with compact telemetry (what a 1 Mbaud UART needs at 2 kHz): the counts, hence the
/// measured angles, bit for bit; every other value equal to the offline simulation's rounded to
/// f32, and no more.
#[test]
fn fig4_with_compact_telemetry_is_the_offline_simulation_rounded_to_f32() {
    fig4_on_device_over_a_pty(sea_device_protocol::TelemetryEncoding::Compact);
}

fn fig4_on_device_over_a_pty(enc: sea_device_protocol::TelemetryEncoding) {
    let compact = enc == sea_device_protocol::TelemetryEncoding::Compact;
    // What the link carries of an f64 the device computed.
    let sent = |x: f64| if compact { x as f32 as f64 } else { x };
    use sea_device_protocol::settings::RunSettings;
    use sea_device_protocol::{Command, DeviceToHost as D, HostToDevice, RunMode, Settings};
    use sea_gateway::serial::DeviceEvent;
    let mut e = fig4();
    e.duration_s = 1.5;
    if let sea_core::reference::Reference::Step { t0_s, .. } = &mut e.reference {
        *t0_s = 0.2;
    }
    for d in &mut e.disturbances {
        if let sea_core::experiment::Profile::PushPull { t0_s, t1_s, .. } = &mut d.profile {
            (*t0_s, *t1_s) = (1.0, 1.5);
        }
    }
    let dev = EmulatedDevice::spawn(&e, EmuConfig::default(), &link_path()).unwrap();
    let spec = SerialSpec::parse(&format!("serial:{}", dev.path().display())).unwrap();
    let mut link = DeviceLink::open(&spec, Arc::new(LinkStats::default())).unwrap();
    link.handshake(Duration::from_secs(5)).unwrap();
    let json = RunSettings::of(&e).to_json().unwrap();
    let n = e.samples();
    link.send(&HostToDevice::Settings(Settings {
        mode: RunMode::ControllerOnDevice,
        samples: n,
        json: &json,
        telemetry: enc,
    }))
    .unwrap();
    link.send(&HostToDevice::Command(Command::Arm)).unwrap();
    link.send(&HostToDevice::Command(Command::Enable)).unwrap();
    let mut got = Vec::new();
    let mut seq = 0u64;
    let mut ended = None;
    let t0 = Instant::now();
    while ended.is_none() {
        assert!(t0.elapsed() < Duration::from_secs(120), "run did not end");
        // Host-clocked: a few ticks in flight, then read what came back.
        for _ in 0..4 {
            link.send(&HostToDevice::Tick { seq }).unwrap();
            seq += 1;
        }
        while let Some(ev) = link.recv(Duration::from_millis(1)) {
            match ev {
                DeviceEvent::Msg(D::Telemetry(b)) => got.extend_from_slice(b.as_slice()),
                DeviceEvent::Msg(D::RunEnd {
                    samples,
                    dropped,
                    fault,
                }) => ended = Some((samples, dropped, fault)),
                DeviceEvent::Msg(D::Refused { code: c, detail: d }) => panic!("refused {c:?} {d}"),
                DeviceEvent::Msg(D::Fault { code: c, .. }) => panic!("fault {c:?}"),
                _ => {}
            }
        }
    }
    // Late frames of the run (a batch flushed just before the end) are already in `got`: the
    // device flushes its batch before `RunEnd`.
    assert_eq!(ended, Some((n, 0, None)));
    assert_eq!(got.len() as u64, n, "every sample");
    let rounded = telemetry_vs_offline(&e, &got, sent).unwrap();
    // Compact telemetry did round (and full telemetry did not).
    assert_eq!(rounded > 0, compact, "{rounded} values rounded");
    assert!(
        got.iter()
            .any(|s| s.q2_ref.abs() > 1e-3 && s.flat.abs() > 1e-3),
        "the references are carried"
    );
    assert!(
        got.iter().any(|s| s.u.abs() > 1e-3),
        "the run did something"
    );
}

#[test]
fn the_binary_exits_with_a_clear_error_for_a_missing_device() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sea-gateway"))
        .args(["--rig", "serial:/nonexistent/ttyACM7", "--no-reconnect"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert_ne!(out.status.code(), Some(101), "not a panic");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/ttyACM7"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
