//! `Device::tick` and the host calls must not allocate: counted with a global allocator wrapper.
// The counting allocator (shared with sea-core's test) needs `unsafe`: it only forwards to System.
#![allow(unsafe_code)]

use sea_device::sim::SimBoard;
use sea_device::{Device, DeviceConfig, Record};
#[path = "../../core/tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::counted;

#[test]
fn ticks_host_frames_and_draining_do_not_allocate() {
    let e = sea_experiment::builtin("fig4").unwrap();
    let cfg = DeviceConfig {
        heartbeat_timeout_s: 0.01,
        ..DeviceConfig::default()
    };
    let mut dev: Device<SimBoard, 64> =
        Device::new(SimBoard::from_experiment(&e).unwrap(), cfg).unwrap();
    let mut out = [Record::default(); 32];

    dev.start_on_device(&e.controller, &e.nominal, &e.reference)
        .unwrap();
    let n = counted(|| {
        for _ in 0..12_000 {
            dev.heartbeat();
            dev.tick().unwrap();
            dev.board_mut().advance();
            dev.telemetry().drain_into(&mut out);
        }
        // Into a fault (no heartbeat) and on.
        for _ in 0..100 {
            let _ = dev.tick();
            dev.board_mut().advance();
        }
    });
    assert_eq!(n, 0, "controller-on-device allocated");

    dev.clear_fault();
    dev.start_host().unwrap();
    let n = counted(|| {
        for k in 0..5_000u32 {
            dev.tick().unwrap();
            dev.host_torque(k, 0.001).unwrap();
            dev.board_mut().advance();
            dev.telemetry().drain_into(&mut out);
        }
    });
    assert_eq!(n, 0, "host mode allocated");
}
