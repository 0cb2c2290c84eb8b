//! The golden case the firmware runs: scenarios/fig4.json, written out as Rust values because
//! the firmware carries no JSON parser. `crates/device/tests/qemu_case.rs` checks that these are
//! exactly the values `sea_experiment::builtin("fig4")` parses, and `examples/qemu_native.rs`
//! includes this same file to run the case natively for the bit-for-bit comparison.

use alloc::{string::String, vec, vec::Vec};
use sea_core::controller::{ControllerConfig, GainDesign, Law, Mode};
use sea_core::experiment::{Disturbance, Profile, Side};
use sea_core::gains::Pole;
use sea_core::model::Params;
use sea_core::observer::ObserverKind;
use sea_core::plant::{Friction, Integrator, PlantConfig};
use sea_core::reference::Reference;
use sea_core::velocity::VelocitySource;
use sea_device::DeviceConfig;

/// Seconds of fig4 to run: the 0.32 rad step at 5 s, the friction window and the first second of
/// the hand pushing and pulling (11-19 s).
pub const SECONDS: f64 = 12.0;
/// Every this many samples the run prints one sample's link angle and torque.
pub const PRINT_EVERY: u32 = 2000;

/// Everything the device and its simulated board need from the experiment.
pub struct Case {
    /// The controller's nominal model.
    pub nominal: Params,
    /// The truth plant (the board).
    pub plant: PlantConfig,
    /// The controller.
    pub controller: ControllerConfig,
    /// The reference.
    pub reference: Reference,
    /// External torques (the board's).
    pub disturbances: Vec<Disturbance>,
}

fn friction(coulomb_nm: f64, stiction_nm: f64) -> Friction {
    Friction {
        coulomb_nm,
        stiction_nm,
        stribeck_rad_s: 0.5,
        smoothing_rad_s: 0.05,
        viscous_nms: 0.0,
    }
}

/// fig4, as in scenarios/fig4.json.
pub fn fig4() -> Case {
    Case {
        nominal: Params {
            m1: 2.2e-06,
            m2: 4e-06,
            k: 0.14,
            b1: 0.000112,
            b2: 0.0001,
        },
        plant: PlantConfig {
            params: Params {
                m1: 2.2e-06,
                m2: 4.4e-06,
                k: 0.133,
                b1: 0.000112,
                b2: 0.0001,
            },
            motor_friction: friction(0.001, 0.0015),
            link_friction: friction(0.0015, 0.002),
            backlash_rad: 0.0,
            contact: None,
            motor_counts_per_rev: 8192,
            link_counts_per_rev: 4096,
            noise_rad: 0.0,
            noise_seed: 1,
            substeps: 10,
            // RK4 as before: ROS3P's friction tables (~130 KB for these laws) do not fit the
            // firmware's 16 KB heap.
            integrator: Integrator::Rk4,
            initial_state: [0.0; 4],
        },
        controller: ControllerConfig {
            mode: Mode::Position,
            law: Law::Prc,
            observer: ObserverKind::Digital,
            poles: vec![Pole::real(-100.0); 4],
            gain_design: GainDesign::Continuous,
            dob_bandwidth_rad_s: 700.0,
            torque_limit_nm: 0.2,
            ts_s: 0.0005,
            velocity: VelocitySource::FilteredDifference {
                bandwidth_rad_s: 1000.0,
            },
        },
        reference: Reference::Step {
            t0_s: 5.0,
            amplitude: 0.32,
            prefilter_rad_s: 20.0,
        },
        disturbances: vec![Disturbance {
            side: Side::Link,
            profile: Profile::PushPull {
                t0_s: 11.0,
                t1_s: 19.0,
                torque_nm: 0.004,
                frequency_hz: 0.25,
            },
            label: String::from("hand push/pull"),
        }],
    }
}

/// The device's own settings for the case: its torque limit is the controller's, the position
/// and velocity limits are a rig's (one revolution, 100 rad/s); a standalone run, no host, so no
/// heartbeat.
pub fn device_config(c: &Case) -> DeviceConfig {
    DeviceConfig {
        ts_s: c.controller.ts_s,
        motor_counts_per_rev: c.plant.motor_counts_per_rev,
        link_counts_per_rev: c.plant.link_counts_per_rev,
        torque_limit_nm: c.controller.torque_limit_nm,
        heartbeat_timeout_s: 0.0,
        ..DeviceConfig::default()
    }
}

/// Settings the device must refuse before it starts (each with its code printed): a NaN
/// observer bandwidth, a positive pole, an infinite torque limit, a sample time that is not the
/// device's.
pub fn bad_controllers(c: &ControllerConfig) -> [ControllerConfig; 4] {
    [
        ControllerConfig {
            dob_bandwidth_rad_s: f64::NAN,
            ..c.clone()
        },
        ControllerConfig {
            poles: vec![Pole::real(50.0); 4],
            ..c.clone()
        },
        ControllerConfig {
            torque_limit_nm: f64::INFINITY,
            ..c.clone()
        },
        ControllerConfig {
            ts_s: 1e-3,
            ..c.clone()
        },
    ]
}
