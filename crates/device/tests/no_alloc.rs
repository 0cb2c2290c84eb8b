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

/// The protocol firmware allocates only where a run starts (the settings' JSON, the controller):
/// its timer ticks, the telemetry frames they send, and every host frame it receives during the
/// run (heartbeats, a refused command) allocate nothing.
#[test]
fn the_protocol_firmware_allocates_only_at_a_run_start() {
    use sea_device::sim::SimWorld;
    use sea_device::{Firmware, FirmwareConfig};
    use sea_device_protocol::settings::RunSettings;
    use sea_device_protocol::{
        Command, Encoder, HostToDevice, RunMode, Settings, TelemetryEncoding,
    };
    let e = sea_experiment::builtin("fig4").unwrap();
    let world = SimWorld::new(&e.plant, &e.disturbances, e.controller.ts_s).unwrap();
    let cfg = DeviceConfig {
        heartbeat_timeout_s: 0.1,
        torque_limit_nm: e.controller.torque_limit_nm,
        ..DeviceConfig::default()
    };
    let dev: Device<SimWorld, 32> = Device::new(world, cfg).unwrap();
    let mut fw = Box::new(Firmware::new(dev, FirmwareConfig::new("t", [0, 0, 1])));
    let mut sink: Box<heapless::Deque<u8, 16384>> = Box::new(heapless::Deque::new());
    let mut enc = Box::new(Encoder::new());
    let json = RunSettings::of(&e).to_json().unwrap();
    for m in [
        HostToDevice::Settings(Settings {
            mode: RunMode::ControllerOnDevice,
            samples: 4000,
            json: &json,
            telemetry: TelemetryEncoding::Full,
        }),
        HostToDevice::Command(Command::Arm),
        HostToDevice::Command(Command::Enable),
    ] {
        let f = enc.encode(&m).unwrap().to_vec();
        fw.receive(&f, &mut *sink);
    }
    let beat = enc
        .encode(&HostToDevice::Heartbeat { host_us: 1 })
        .unwrap()
        .to_vec();
    let refused = enc
        .encode(&HostToDevice::Command(Command::Arm))
        .unwrap()
        .to_vec();
    let n = counted(|| {
        for k in 0..4000 {
            fw.timer_tick(&mut *sink);
            if k % 10 == 0 {
                fw.receive(&beat, &mut *sink);
            }
            if k == 100 {
                fw.receive(&refused, &mut *sink);
            }
            sink.clear();
        }
    });
    assert_eq!(n, 0, "the firmware allocated during the run");
    let c = fw.counters();
    assert_eq!(
        (c.telemetry, c.runs, c.tx_dropped, c.faults),
        (4000, 1, 0, 0)
    );
}
