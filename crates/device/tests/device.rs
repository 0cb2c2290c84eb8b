//! The device against the truth plant: the same samples as the core's `Simulation`, and every
//! safety path (watchdog, limits, board failures, refused settings) ending in power off, torque
//! zero.

use sea_core::controller::ControllerConfig;
use sea_core::model::Params;
use sea_core::plant::PlantConfig;
use sea_core::reference::Reference;
use sea_core::velocity::VelocitySource;
use sea_core::{Experiment, Simulation};
use sea_device::sim::{SimBoard, SimFailure, SIM_FAILURE};
use sea_device::telemetry::flags;
use sea_device::{
    Board, BoardError, Counts, Device, DeviceConfig, DeviceError, Fault, Record, Setting, State,
};

type Dev = Device<SimBoard, 16>;

fn fig4() -> Experiment {
    sea_experiment::builtin("fig4").unwrap()
}

/// The device's settings for experiment `e`, with limits that a normal run never reaches.
fn cfg_for(e: &Experiment, heartbeat_timeout_s: f64) -> DeviceConfig {
    DeviceConfig {
        ts_s: e.controller.ts_s,
        motor_counts_per_rev: e.plant.motor_counts_per_rev,
        link_counts_per_rev: e.plant.link_counts_per_rev,
        torque_limit_nm: e.controller.torque_limit_nm,
        position_limit_rad: 10.0,
        velocity_limit_rad_s: 1000.0,
        heartbeat_timeout_s,
    }
}

fn device(e: &Experiment, heartbeat_timeout_s: f64) -> Dev {
    Device::new(
        SimBoard::from_experiment(e).unwrap(),
        cfg_for(e, heartbeat_timeout_s),
    )
    .unwrap()
}

fn drain(d: &mut Dev) -> Vec<Record> {
    let mut out = Vec::new();
    while let Some(r) = d.telemetry().pop() {
        out.push(r);
    }
    out
}

/// The device on the sim board is the core's closed loop, sample for sample, bit for bit: what
/// it measures, the torque it writes and the controller's estimates.
#[test]
fn controller_on_device_reproduces_the_simulation_bit_for_bit() {
    let e = fig4();
    let mut sim = Simulation::new(&e).unwrap();
    let mut dev = device(&e, 0.0);
    dev.start_on_device(&e.controller, &e.nominal, &e.reference)
        .unwrap();
    let n = 30_000; // 15 s: the step at 5 s, friction, the hand from 11 s
    let mut compared = 0;
    for k in 0..n {
        assert_eq!(dev.tick(), Ok(()));
        dev.board_mut().advance();
        let s = sim.step();
        let r = dev.telemetry().pop().unwrap();
        assert_eq!(r.seq, k);
        let pairs = [
            (r.q1, s.q1_meas),
            (r.q2, s.q2_meas),
            (r.u, s.u),
            (r.u_ref, s.u_ref),
            (r.dq1_est, s.dq1_est),
            (r.dq2_est, s.dq2_est),
            (r.tau_m_hat, s.tau_m_hat),
            (r.tau_mis_hat, s.tau_mis_hat),
        ];
        for (i, (a, b)) in pairs.iter().enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "sample {k} field {i}: {a} vs {b}");
        }
        assert_eq!(r.flags, flags::POWER | flags::ON_DEVICE);
        compared += 1;
    }
    assert_eq!(compared, n);
    // The run did something: the link followed the 0.32 rad step.
    assert!((dev.board().plant().state()[2] - 0.32).abs() < 0.01);
}

#[test]
fn watchdog_turns_the_power_off_without_host_frames_and_not_with_them() {
    let e = fig4();
    let timeout = 0.01; // 20 samples
    for with_heartbeat in [true, false] {
        let mut dev = device(&e, timeout);
        dev.start_on_device(&e.controller, &e.nominal, &e.reference)
            .unwrap();
        let mut tripped_at = None;
        for k in 0..100u32 {
            if with_heartbeat {
                dev.heartbeat();
            }
            if dev.tick().is_err() && tripped_at.is_none() {
                tripped_at = Some(k);
            }
            dev.board_mut().advance();
        }
        if with_heartbeat {
            assert_eq!(dev.state(), State::OnDevice);
            assert_eq!(tripped_at, None);
        } else {
            assert_eq!(dev.state(), State::Fault(Fault::Watchdog));
            // More than 10 ms after the start, at the first tick that sees it.
            assert_eq!(tripped_at, Some(21));
            assert_eq!(dev.board().output(), (0.0, false));
            let last = drain(&mut dev).pop().unwrap();
            assert_eq!(last.fault, Fault::Watchdog.code());
            assert_eq!(last.u, 0.0);
            assert!(last.flags & flags::FAULT != 0 && last.flags & flags::POWER == 0);
        }
    }
}

#[test]
fn host_mode_applies_the_hosts_torque_for_its_sample_only() {
    let e = fig4();
    let mut dev = device(&e, 0.01);
    assert_eq!(
        dev.host_torque(0, 0.01),
        Err(DeviceError::WrongState),
        "not started"
    );
    dev.start_host().unwrap();
    assert_eq!(
        dev.host_torque(0, 0.01),
        Err(DeviceError::StaleSample),
        "no sample yet"
    );
    dev.tick().unwrap();
    assert_eq!(dev.host_torque(0, 0.01), Ok(0.01));
    assert_eq!(dev.board().output(), (0.01, true));
    assert_eq!(
        dev.host_torque(0, 0.02),
        Err(DeviceError::StaleSample),
        "twice"
    );
    dev.board_mut().advance();
    dev.tick().unwrap(); // sample 1
    assert_eq!(dev.host_torque(0, 0.02), Err(DeviceError::StaleSample));
    assert_eq!(dev.host_torque(1, f64::NAN), Err(DeviceError::NotFinite));
    assert_eq!(
        dev.host_torque(1, 5.0),
        Ok(0.2),
        "clipped to the device's limit"
    );
    dev.board_mut().advance();
    dev.tick().unwrap(); // sample 2: no command for it
    dev.board_mut().advance();
    assert_eq!(dev.board().output(), (0.2, true), "held over sample 2");
    dev.heartbeat();
    dev.tick().unwrap(); // sample 3: the one for 2 never came -> zero
    assert_eq!(dev.board().output(), (0.0, true));
    let recs = drain(&mut dev);
    assert_eq!(recs.iter().map(|r| r.seq).collect::<Vec<_>>(), [0, 1, 2, 3]);
    assert_eq!(recs[3].flags & flags::HOST_MISSED, flags::HOST_MISSED);
    assert_eq!(recs[3].u, 0.0);
    assert!(recs[..3].iter().all(|r| r.flags & flags::HOST_MISSED == 0));
    assert_eq!(dev.stats().host_missed, 1);
    assert_eq!(dev.stats().clipped, 1);
    // Host mode needs the watchdog.
    let mut no_wd = device(&e, 0.0);
    assert_eq!(
        no_wd.start_host(),
        Err(DeviceError::Setting(Setting::Heartbeat))
    );
}

#[test]
fn position_and_velocity_limits_trip_to_power_off() {
    let e = fig4();
    for (limit, fault) in [
        (
            DeviceConfig {
                position_limit_rad: 0.05,
                ..cfg_for(&e, 0.0)
            },
            Fault::PositionLimit,
        ),
        (
            DeviceConfig {
                velocity_limit_rad_s: 2.0,
                ..cfg_for(&e, 0.0)
            },
            Fault::VelocityLimit,
        ),
    ] {
        let mut dev: Dev = Device::new(SimBoard::from_experiment(&e).unwrap(), limit).unwrap();
        // Hold position 0 while a hand throws the link far and fast.
        let hold = Reference::Constant { value: 0.0 };
        dev.start_on_device(&e.controller, &e.nominal, &hold)
            .unwrap();
        dev.board_mut().push_link(0.05, 2000).unwrap();
        let mut result = Ok(());
        for _ in 0..2000 {
            result = dev.tick();
            dev.board_mut().advance();
            if result.is_err() {
                break;
            }
        }
        assert_eq!(result, Err(fault));
        assert_eq!(dev.board().output(), (0.0, false));
        // Latched: further ticks keep it off; clearing goes idle, not back on.
        assert_eq!(dev.tick(), Err(fault));
        dev.clear_fault();
        assert_eq!(dev.state(), State::Idle);
        assert_eq!(dev.tick(), Ok(()));
        assert_eq!(dev.board().output(), (0.0, false));
    }
}

#[test]
fn board_failures_fault_the_device() {
    let e = fig4();
    for (failure, fault) in [
        (SimFailure::Read, Fault::EncoderRead),
        (SimFailure::Write, Fault::TorqueWrite),
    ] {
        let mut dev = device(&e, 0.0);
        dev.start_on_device(&e.controller, &e.nominal, &e.reference)
            .unwrap();
        dev.tick().unwrap();
        dev.board_mut().advance();
        dev.board_mut().inject(Some(failure));
        assert_eq!(dev.tick(), Err(fault));
        assert_eq!(dev.state(), State::Fault(fault));
        assert!(!dev.board().output().1, "power off");
    }
    // A start that cannot read the encoders does not start.
    let mut dev = device(&e, 0.0);
    dev.board_mut().inject(Some(SimFailure::Read));
    assert_eq!(
        dev.start_on_device(&e.controller, &e.nominal, &e.reference),
        Err(DeviceError::Board(SIM_FAILURE))
    );
    assert_eq!(dev.state(), State::Idle);
    assert!(!dev.board().output().1);
}

/// Bad settings are refused by the core's validation (as codes) before anything runs.
#[test]
fn bad_settings_are_refused_with_codes_and_nothing_starts() {
    let e = fig4();
    let base = cfg_for(&e, 0.0);
    let bad_device = [
        (
            DeviceConfig {
                ts_s: f64::NAN,
                ..base
            },
            0x101,
        ),
        (
            DeviceConfig {
                ts_s: 5.0e-4 + 1e-9,
                ..base
            },
            0x101,
        ),
        (
            DeviceConfig {
                torque_limit_nm: -1.0,
                ..base
            },
            0x102,
        ),
        (
            DeviceConfig {
                position_limit_rad: f64::INFINITY,
                ..base
            },
            0x103,
        ),
        (
            DeviceConfig {
                velocity_limit_rad_s: 0.0,
                ..base
            },
            0x104,
        ),
        (
            DeviceConfig {
                link_counts_per_rev: 0,
                ..base
            },
            0x105,
        ),
        (
            DeviceConfig {
                heartbeat_timeout_s: 1e-5,
                ..base
            },
            0x106,
        ),
    ];
    for (cfg, code) in bad_device {
        let err = Dev::new(SimBoard::from_experiment(&e).unwrap(), cfg).unwrap_err();
        assert_eq!(err.code(), code, "{cfg:?}");
    }

    let mut dev = device(&e, 0.0);
    let c = &e.controller;
    let bad_controller: [(ControllerConfig, u16); 5] = [
        (
            ControllerConfig {
                dob_bandwidth_rad_s: f64::NAN,
                ..c.clone()
            },
            0x201,
        ),
        (
            ControllerConfig {
                poles: vec![sea_core::gains::Pole::real(50.0); 4],
                ..c.clone()
            },
            0x202,
        ),
        (
            ControllerConfig {
                poles: vec![sea_core::gains::Pole::real(-100.0); 3],
                ..c.clone()
            },
            0x205,
        ),
        (
            ControllerConfig {
                ts_s: 1e-3,
                ..c.clone()
            },
            0x107,
        ),
        (
            ControllerConfig {
                velocity: VelocitySource::Measured,
                ..c.clone()
            },
            0x108,
        ),
    ];
    for (cfg, code) in bad_controller {
        let err = dev
            .start_on_device(&cfg, &e.nominal, &e.reference)
            .unwrap_err();
        assert_eq!(err.code(), code, "{cfg:?}");
        assert_eq!(dev.state(), State::Idle);
        assert_eq!(dev.board().output(), (0.0, false));
    }
    let nan_ref = Reference::Constant { value: f64::NAN };
    let err = dev.start_on_device(c, &e.nominal, &nan_ref).unwrap_err();
    assert_eq!(err.code(), 0x201);
    let bad_nominal = Params {
        m1: -1.0,
        ..e.nominal
    };
    assert_eq!(
        dev.start_on_device(c, &bad_nominal, &e.reference)
            .unwrap_err()
            .code(),
        0x202
    );
    // The field is named without formatting anything.
    let err = dev
        .start_on_device(
            &ControllerConfig {
                dob_bandwidth_rad_s: f64::NAN,
                ..c.clone()
            },
            &e.nominal,
            &e.reference,
        )
        .unwrap_err();
    assert_eq!(
        err,
        DeviceError::Core {
            code: 1,
            what: "dob_bandwidth_rad_s"
        }
    );
    // And then a good start works, once.
    dev.start_on_device(c, &e.nominal, &e.reference).unwrap();
    assert_eq!(
        dev.start_on_device(c, &e.nominal, &e.reference),
        Err(DeviceError::WrongState)
    );
    dev.stop().unwrap();
    assert_eq!(dev.state(), State::Idle);
    assert_eq!(dev.board().output(), (0.0, false));
}

#[test]
fn telemetry_ring_drops_the_oldest_and_counts() {
    let e = fig4();
    let mut dev = device(&e, 0.0);
    for _ in 0..40 {
        dev.tick().unwrap();
        dev.board_mut().advance();
    }
    assert_eq!(dev.telemetry().len(), 16);
    assert_eq!(dev.telemetry().dropped(), 24);
    let mut out = [Record::default(); 10];
    assert_eq!(dev.telemetry().drain_into(&mut out), 10);
    assert_eq!(out[0].seq, 24);
    assert_eq!(out[9].seq, 33);
    assert_eq!(drain(&mut dev).len(), 6);
}

/// A board whose 32-bit counters wrap: positions continue across the wrap.
struct WrappingBoard {
    counts: Counts,
    t: u64,
}

impl Board for WrappingBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        Ok(self.counts)
    }
    fn write_torque(&mut self, _: f64) -> Result<(), BoardError> {
        Ok(())
    }
    fn set_power(&mut self, _: bool) -> Result<(), BoardError> {
        Ok(())
    }
    fn now_us(&mut self) -> u64 {
        self.t
    }
}

#[test]
fn counters_that_wrap_give_continuous_positions() {
    let board = WrappingBoard {
        counts: Counts {
            motor: i32::MAX - 1,
            link: i32::MIN + 1,
        },
        t: 0,
    };
    let cfg = DeviceConfig {
        position_limit_rad: 1e12,
        ..DeviceConfig::default()
    };
    let mut dev: Device<WrappingBoard, 4> = Device::new(board, cfg).unwrap();
    dev.tick().unwrap();
    let b = dev.board_mut();
    b.counts.motor = b.counts.motor.wrapping_add(3);
    b.counts.link = b.counts.link.wrapping_sub(3);
    dev.tick().unwrap();
    let r = drain_any(&mut dev);
    let res = [
        sea_device::rad_per_count(8192),
        sea_device::rad_per_count(4096),
    ];
    assert_eq!(r[1].q1, (i32::MAX as i64 + 2) as f64 * res[0]);
    assert_eq!(r[1].q2, (i32::MIN as i64 - 2) as f64 * res[1]);
    assert_eq!(r[1].dq1, (r[1].q1 - r[0].q1) / 5e-4);
}

fn drain_any<B: Board, const N: usize>(d: &mut Device<B, N>) -> Vec<Record> {
    let mut out = Vec::new();
    while let Some(r) = d.telemetry().pop() {
        out.push(r);
    }
    out
}

/// The plant's encoder sample is latched per sample: reading twice changes nothing.
#[test]
fn sim_board_reads_are_stable_within_a_sample() {
    let plant = PlantConfig {
        motor_counts_per_rev: 8192,
        link_counts_per_rev: 4096,
        noise_rad: 1e-3,
        noise_seed: 7,
        ..PlantConfig::default()
    };
    let mut b = SimBoard::new(&plant, &[], 5e-4).unwrap();
    let a = b.read_encoders().unwrap();
    assert_eq!(b.read_encoders().unwrap(), a);
    b.advance();
    assert_eq!(b.now_us(), 500);
    let exact = PlantConfig {
        motor_counts_per_rev: 0,
        ..plant
    };
    assert!(SimBoard::new(&exact, &[], 5e-4).is_err());
}
