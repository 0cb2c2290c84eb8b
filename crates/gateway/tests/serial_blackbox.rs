//! The device's fault black box over a real pseudo-terminal: the emulated device (the one
//! `sea_device::Firmware`) runs host-in-the-loop under the serial rig, the host goes silent,
//! the device's watchdog trips, and the black box reaches the rig whole: the last 1000 samples,
//! ending at the fault's tick, each equal to what the device measured and applied.

use sea_gateway::emulated::{EmuConfig, EmulatedDevice};
use sea_gateway::serial::SerialSpec;
use sea_gateway::{Rig, SerialRig, SerialRigConfig};
use sea_protocol::gateway::{BlackBox, BLACKBOX_ROWS};
use std::time::{Duration, Instant};

fn torque(seq: u64) -> f64 {
    0.02 * ((seq % 5) as f64 - 2.0)
}

#[test]
fn a_watchdog_fault_brings_the_last_samples_before_it() {
    let e = sea_experiment::builtin("fig4").unwrap();
    let path = std::env::temp_dir().join(format!("sea-emu-blackbox-{}", std::process::id()));
    let cfg = EmuConfig {
        watchdog: Duration::from_millis(100),
        ..EmuConfig::default()
    };
    let dev = EmulatedDevice::spawn(&e, cfg, &path).unwrap();
    let mut rc = SerialRigConfig::new(
        SerialSpec::parse(&format!("serial:{}", dev.path().display())).unwrap(),
    );
    rc.meas_timeout = Duration::from_secs(1);
    let mut rig = SerialRig::open(rc).unwrap();
    rig.enable().unwrap();
    let mut read = Vec::new();
    for seq in 0..1500u64 {
        let c = rig.read_counts(seq).unwrap();
        read.push((c.q1, c.q2));
        rig.write_torque(torque(seq)).unwrap();
    }
    assert!(rig.take_blackbox().is_none(), "no black box before a fault");
    // Silence: the device's watchdog (100 ms on its wall clock) trips.
    std::thread::sleep(Duration::from_millis(400));
    let mut parts: Vec<BlackBox> = Vec::new();
    let mut faulted = false;
    let t0 = Instant::now();
    let mut seq = 1500;
    while parts.last().is_none_or(|p| p.index + 1 < p.parts) {
        assert!(t0.elapsed() < Duration::from_secs(30), "no whole black box");
        faulted |= rig.read_counts(seq).is_err();
        seq += 1;
        while let Some(p) = rig.take_blackbox() {
            parts.push(p);
        }
    }
    assert!(faulted, "the rig reported the device's fault");
    let rows: Vec<_> = parts.iter().flat_map(|p| p.rows.iter().copied()).collect();
    assert_eq!(parts.len(), 1000usize.div_ceil(BLACKBOX_ROWS));
    assert_eq!(rows.len(), 1000);
    for (i, p) in parts.iter().enumerate() {
        assert_eq!((p.index as usize, p.records), (i, 1000));
        assert_eq!(p.fault, "Watchdog");
    }
    let last = rows.last().unwrap();
    assert_eq!(
        last.tick, parts[0].fault_tick,
        "it ends at the fault's tick"
    );
    assert_eq!(last.fault, sea_device::Fault::Watchdog.code());
    assert!(rows.windows(2).all(|w| w[1].tick == w[0].tick + 1));
    // The fault's sample is the device's own (the host was silent); the 999 before it are the
    // last samples the rig read, with the torques it sent (each applied over the next sample).
    let before = &rows[..999];
    let tail = &read[read.len() - 999..];
    let first_seq = 1500 - 999;
    for (j, (r, c)) in before.iter().zip(tail).enumerate() {
        assert_eq!((r.q1, r.q2), *c, "row {j}");
        let seq = first_seq + j as u64;
        assert_eq!(
            r.u.to_bits(),
            torque(seq - 1).to_bits(),
            "row {j}: the torque applied"
        );
        assert_eq!((r.u_ref, r.d_matched, r.d_mismatched), (0.0, 0.0, 0.0));
    }
    assert_eq!(last.u, 0.0, "power off at the fault");
    assert_eq!(
        rig.health()
            .blackboxes
            .load(std::sync::atomic::Ordering::Relaxed),
        1
    );
}
