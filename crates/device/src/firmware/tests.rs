//! The firmware driven by bytes, as a host would: the handshake, a controller-on-device run,
//! the watchdog and line noise. (Over a pty: the gateway's tests; over QEMU's UART:
//! scripts/test-firmware.sh.)

extern crate std;

use super::*;
use crate::device::DeviceConfig;
use crate::sim::SimWorld;
use alloc::vec::Vec;
use sea_device_protocol::{Decoder, Settings, BLACKBOX_BATCH};

type Fw = Firmware<SimWorld, 64>;

fn firmware(host_clocked: bool, heartbeat_s: f64) -> Fw {
    let e = sea_experiment::builtin("fig4").unwrap();
    let world = SimWorld::new(&e.plant, &e.disturbances, e.controller.ts_s).unwrap();
    let cfg = DeviceConfig {
        ts_s: e.controller.ts_s,
        torque_limit_nm: e.controller.torque_limit_nm,
        position_limit_rad: e.divergence_bound_rad,
        velocity_limit_rad_s: 1000.0,
        heartbeat_timeout_s: heartbeat_s,
        ..DeviceConfig::default()
    };
    let dev = Device::new(world, cfg).unwrap();
    let mut fc = FirmwareConfig::new("test", [1, 2, 3]);
    fc.host_clocked = host_clocked;
    Firmware::new(dev, fc)
}

fn frame(m: &HostToDevice<'_>) -> Vec<u8> {
    Encoder::new().encode(m).unwrap().to_vec()
}

/// What the device sent, as (variant name, a few fields) to compare.
fn replies(bytes: &[u8]) -> Vec<DeviceToHost<'static>> {
    let mut dec = Decoder::new();
    let mut v = Vec::new();
    for &b in bytes {
        if let Some(Ok(m)) = dec.push_msg::<DeviceToHost>(b) {
            let owned = match m {
                // The hello borrows its id: keep the rest.
                DeviceToHost::Hello(h) => DeviceToHost::Hello(DeviceHello { device_id: "", ..h }),
                DeviceToHost::State { state, tick } => DeviceToHost::State { state, tick },
                DeviceToHost::Refused { code, detail } => DeviceToHost::Refused { code, detail },
                DeviceToHost::Meas(m) => DeviceToHost::Meas(m),
                DeviceToHost::Telemetry(b) => DeviceToHost::Telemetry(b),
                DeviceToHost::TelemetryCompact(b) => DeviceToHost::TelemetryCompact(b),
                DeviceToHost::RunEnd {
                    samples,
                    dropped,
                    fault,
                } => DeviceToHost::RunEnd {
                    samples,
                    dropped,
                    fault,
                },
                DeviceToHost::Fault { code, tick } => DeviceToHost::Fault { code, tick },
                DeviceToHost::Heartbeat { host_us, rx_errors } => {
                    DeviceToHost::Heartbeat { host_us, rx_errors }
                }
                DeviceToHost::BlackBox(c) => DeviceToHost::BlackBox(c),
            };
            v.push(owned);
        }
    }
    v
}

#[test]
fn hello_states_and_refusals() {
    let mut fw = firmware(true, 0.5);
    let mut out = Vec::new();
    fw.receive(&frame(&HostToDevice::Hello { protocol: VERSION }), &mut out);
    let r = replies(&out);
    let DeviceToHost::Hello(h) = r[0] else {
        panic!("{r:?}")
    };
    assert_eq!(h.firmware, [1, 2, 3]);
    assert_eq!((h.ts_ns, h.watchdog_ms), (500_000, 500));
    assert!(h.capabilities & caps::HOST_CLOCKED != 0);
    out.clear();
    fw.receive(&frame(&HostToDevice::Command(Command::Arm)), &mut out);
    fw.receive(
        &frame(&HostToDevice::Settings(Settings {
            mode: RunMode::ControllerOnDevice,
            samples: 10,
            json: b"{}",
            telemetry: TelemetryEncoding::Full,
        })),
        &mut out,
    );
    fw.receive(&frame(&HostToDevice::Heartbeat { host_us: 77 }), &mut out);
    assert_eq!(
        replies(&out),
        [
            DeviceToHost::Refused {
                code: FaultCode::BadState,
                detail: Command::Arm as u32
            },
            DeviceToHost::Refused {
                code: FaultCode::BadSettings,
                detail: 0
            },
            DeviceToHost::Heartbeat {
                host_us: 77,
                rx_errors: 0
            },
        ]
    );
    assert_eq!(fw.state(), DeviceState::Idle);
}

#[test]
fn a_controller_on_device_run_equals_the_offline_simulation() {
    let mut e = sea_experiment::builtin("fig4").unwrap();
    e.duration_s = 0.3;
    if let sea_core::reference::Reference::Step { t0_s, .. } = &mut e.reference {
        *t0_s = 0.05;
    }
    let mut fw = firmware(false, 0.0);
    let json = RunSettings::of(&e).to_json().unwrap();
    let n = e.samples();
    let mut out = Vec::new();
    for m in [
        HostToDevice::Settings(Settings {
            mode: RunMode::ControllerOnDevice,
            samples: n,
            json: &json,
            telemetry: TelemetryEncoding::Full,
        }),
        HostToDevice::Command(Command::Arm),
        HostToDevice::Command(Command::Enable),
    ] {
        fw.receive(&frame(&m), &mut out);
    }
    for _ in 0..n + 5 {
        fw.timer_tick(&mut out);
    }
    let mut got = Vec::new();
    let mut ended = None;
    for r in replies(&out) {
        match r {
            DeviceToHost::Telemetry(b) => got.extend_from_slice(b.as_slice()),
            DeviceToHost::RunEnd { samples, fault, .. } => ended = Some((samples, fault)),
            _ => {}
        }
    }
    assert_eq!(ended, Some((n, None)));
    assert_eq!(got.len() as u64, n);
    let mut sim = sea_core::Simulation::new(&e).unwrap();
    for (k, s) in got.iter().enumerate() {
        let o = sim.step();
        assert_eq!(s.k, k as u64);
        assert_eq!(s.u.to_bits(), o.u.to_bits(), "u at {k}");
        assert_eq!(s.tau_mis_hat.to_bits(), o.tau_mis_hat.to_bits(), "{k}");
    }
    assert_eq!(fw.state(), DeviceState::Armed);
    assert_eq!(fw.counters().runs, 1);
}

#[test]
fn a_silent_host_trips_the_watchdog_on_the_device_clock() {
    // Free-running, watchdog 10 ms = 20 samples of the board's clock.
    let mut fw = firmware(false, 0.01);
    let mut out = Vec::new();
    for m in [
        HostToDevice::Settings(Settings {
            mode: RunMode::HostInTheLoop,
            samples: 0,
            json: &[],
            telemetry: TelemetryEncoding::Full,
        }),
        HostToDevice::Command(Command::Arm),
        HostToDevice::Command(Command::Enable),
    ] {
        fw.receive(&frame(&m), &mut out);
    }
    for _ in 0..40 {
        fw.timer_tick(&mut out);
    }
    let c = fw.counters();
    assert_eq!((fw.state(), c.watchdog_trips), (DeviceState::Fault, 1));
    let (at_us, _) = c.fault_at.unwrap();
    // Tripped on the first tick past 10 ms of silence.
    assert_eq!(at_us - c.last_frame_us, 10_500);
    assert_eq!(fw.device().board().sim().output(), (0.0, false));
    assert!(replies(&out).contains(&DeviceToHost::Fault {
        code: FaultCode::Watchdog,
        tick: 22
    }));
    // A reconnecting host hears the latched state after the hello; Reset clears it.
    out.clear();
    fw.receive(&frame(&HostToDevice::Hello { protocol: VERSION }), &mut out);
    assert!(matches!(
        replies(&out)[1],
        DeviceToHost::State {
            state: DeviceState::Fault,
            ..
        }
    ));
    fw.receive(&frame(&HostToDevice::Command(Command::Reset)), &mut out);
    assert_eq!(fw.state(), DeviceState::Idle);
}

#[test]
fn line_noise_is_counted_and_the_next_frame_decodes() {
    let mut fw = firmware(true, 0.5);
    let mut out = Vec::new();
    let good = frame(&HostToDevice::Heartbeat { host_us: 5 });
    let mut bad_crc = good.clone();
    bad_crc[3] ^= 0x10;
    let truncated = [&good[..good.len() - 4], &[0u8][..]].concat();
    let mut body = [0u8; 64];
    let b = postcard::to_slice(&HostToDevice::Heartbeat { host_us: 5 }, &mut body).unwrap();
    let (mut s, mut o) = ([0u8; 64], [0u8; 80]);
    let n = sea_device_protocol::frame_into(VERSION + 1, b, &mut s, &mut o).unwrap();
    let mut noise: Vec<u8> = (0..300u32).map(|i| (i * 37 % 251) as u8 + 1).collect();
    noise.push(0);
    for junk in [&noise[..], &[0][..], &bad_crc, &truncated, &o[..n]] {
        fw.receive(junk, &mut out);
        fw.receive(&good, &mut out);
    }
    let c = fw.counters();
    assert_eq!(c.rx_errors, 4, "noise, bad CRC, truncated, other version");
    assert_eq!(c.rx_frames, 5);
    let beats = replies(&out)
        .iter()
        .filter(|r| matches!(r, DeviceToHost::Heartbeat { host_us: 5, .. }))
        .count();
    assert_eq!(beats, 5);
    assert_eq!(fw.state(), DeviceState::Idle);
}

#[test]
fn a_host_clocked_device_takes_a_new_sessions_ticks_from_any_number() {
    let mut fw = firmware(true, 0.5);
    let mut out = Vec::new();
    for seq in 0..50 {
        fw.receive(&frame(&HostToDevice::Tick { seq }), &mut out);
    }
    // An old tick of the same session is not a sample.
    fw.receive(&frame(&HostToDevice::Tick { seq: 3 }), &mut out);
    assert_eq!(fw.device().stats().ticks, 50);
    // A restarted host says hello and counts from 0 again.
    fw.receive(&frame(&HostToDevice::Hello { protocol: VERSION }), &mut out);
    out.clear();
    fw.receive(&frame(&HostToDevice::Tick { seq: 0 }), &mut out);
    assert_eq!(fw.device().stats().ticks, 51);
    assert!(matches!(
        replies(&out)[..],
        [DeviceToHost::Meas(Meas { seq: 0, .. })]
    ));
}

/// The black box's chunks in `r`, in order.
fn blackbox(r: &[DeviceToHost<'_>]) -> Vec<sea_device_protocol::BlackBoxChunk> {
    r.iter()
        .filter_map(|m| match m {
            DeviceToHost::BlackBox(c) => Some(*c),
            _ => None,
        })
        .collect()
}

#[test]
fn the_black_box_holds_the_last_records_before_a_watchdog_fault() {
    // Host-in-the-loop, free-running, watchdog 10 ms; the host answers 1500 samples with
    // torques, then goes silent. The TX queue holds 4 KiB: the black box leaves over ticks.
    let mut fw = firmware(false, 0.01);
    let mut out = heapless::Deque::<u8, 4096>::new();
    let mut sent = Vec::new();
    let take = |out: &mut heapless::Deque<u8, 4096>, sent: &mut Vec<u8>| {
        while let Some(b) = out.pop_front() {
            sent.push(b);
        }
    };
    for m in [
        HostToDevice::Settings(Settings {
            mode: RunMode::HostInTheLoop,
            samples: 0,
            json: &[],
            telemetry: TelemetryEncoding::Full,
        }),
        HostToDevice::Command(Command::Arm),
        HostToDevice::Command(Command::Enable),
    ] {
        fw.receive(&frame(&m), &mut out);
    }
    for i in 0..1500u64 {
        fw.timer_tick(&mut out);
        take(&mut out, &mut sent);
        let seq = replies(&sent)
            .iter()
            .rev()
            .find_map(|m| match m {
                DeviceToHost::Meas(m) => Some(m.seq),
                _ => None,
            })
            .unwrap();
        let t = HostToDevice::Torque {
            seq,
            torque_nm: 0.01 * ((i % 7) as f64 - 3.0),
            enable: true,
        };
        fw.receive(&frame(&t), &mut out);
    }
    for _ in 0..200 {
        fw.timer_tick(&mut out);
        // The UART drains 1 KiB per tick at most.
        for _ in 0..1024 {
            match out.pop_front() {
                Some(b) => sent.push(b),
                None => break,
            }
        }
    }
    take(&mut out, &mut sent);
    assert!(!fw.blackbox_pending());
    let r = replies(&sent);
    let tick = r
        .iter()
        .find_map(|m| match m {
            DeviceToHost::Fault {
                code: FaultCode::Watchdog,
                tick,
            } => Some(*tick),
            _ => None,
        })
        .expect("a watchdog fault");
    let chunks = blackbox(&r);
    assert_eq!(chunks.len(), BLACKBOX_RECORDS.div_ceil(BLACKBOX_BATCH));
    let recs: Vec<_> = chunks
        .iter()
        .flat_map(|c| c.batch.as_slice().iter().copied())
        .collect();
    assert_eq!(recs.len(), BLACKBOX_RECORDS);
    assert_eq!(
        recs.last().unwrap().tick,
        tick,
        "it ends at the fault's tick"
    );
    assert!(recs.windows(2).all(|w| w[1].tick == w[0].tick + 1));
    assert_eq!(recs.last().unwrap().fault, crate::Fault::Watchdog.code());
    // Every record equals the measurement the device sent for that tick (ticks count from 1,
    // the device's own sample numbers from 0): counts, and the torque on the board.
    let meas: std::collections::HashMap<u64, Meas> = r
        .iter()
        .filter_map(|m| match m {
            DeviceToHost::Meas(m) => Some((m.seq + 1, *m)),
            _ => None,
        })
        .collect();
    let mut moved = 0;
    for b in &recs {
        let m = meas[&b.tick];
        assert_eq!((b.q1, b.q2), (m.q1, m.q2), "tick {}", b.tick);
        assert_eq!(b.u.to_bits(), m.applied_bits, "tick {}", b.tick);
        moved += (b.u != 0.0) as usize;
    }
    assert!(moved > 500, "the host's torques are in it");
    // A host that says hello to the latched device gets the same black box again; Reset
    // forgets it.
    let mut again = Vec::new();
    fw.receive(
        &frame(&HostToDevice::Hello { protocol: VERSION }),
        &mut again,
    );
    assert_eq!(blackbox(&replies(&again)), chunks);
    let mut after = Vec::new();
    fw.receive(&frame(&HostToDevice::Command(Command::Reset)), &mut after);
    fw.receive(
        &frame(&HostToDevice::Hello { protocol: VERSION }),
        &mut after,
    );
    assert!(blackbox(&replies(&after)).is_empty());
    assert_eq!(fw.blackbox_len(), 0);
}
