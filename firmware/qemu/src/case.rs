//! The golden case the firmware runs: scenarios/fig4.json, from the one definition. The firmware
//! carries no JSON parser, so its build script (firmware/qemu/build.rs) writes the file, as
//! `sea_experiment::builtin("fig4")` parses it, as Rust values ([`fig4`]); the native run
//! (`crates/device/examples/qemu_native.rs`, which includes this file) parses the file itself
//! and both go through [`Case::for_firmware`], so the bit-for-bit comparison of the two runs
//! (scripts/test-firmware.sh) also checks the written values.

use alloc::{vec, vec::Vec};
use sea_core::controller::ControllerConfig;
use sea_core::experiment::Disturbance;
use sea_core::gains::Pole;
use sea_core::model::Params;
use sea_core::plant::{Integrator, PlantConfig};
use sea_core::reference::Reference;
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

impl Case {
    /// The parts of an experiment the device and its board need (the native run's way to the
    /// case: it parses the file).
    #[cfg(not(target_os = "none"))]
    pub fn of(e: sea_core::Experiment) -> Case {
        Case {
            nominal: e.nominal,
            plant: e.plant,
            controller: e.controller,
            reference: e.reference,
            disturbances: e.disturbances,
        }
    }

    /// The case as the firmware runs it: the experiment's, but for the truth plant's
    /// integrator, RK4 x10 (ROS3P's friction tables, ~130 KB for these laws, do not fit the
    /// firmware's heap).
    pub fn for_firmware(mut self) -> Case {
        self.plant.integrator = Integrator::Rk4;
        self.plant.substeps = 10;
        self
    }
}

/// fig4 as the firmware runs it ([`Case::for_firmware`] of the file's values written by
/// build.rs); only in the firmware's own build, where build.rs runs.
#[cfg(target_os = "none")]
pub fn fig4() -> Case {
    use sea_core::controller::{GainDesign, Law, Mode};
    use sea_core::experiment::{Profile, Side};
    use sea_core::observer::ObserverKind;
    use sea_core::plant::Friction;
    use sea_core::velocity::VelocitySource;
    let parsed: Case = include!(concat!(env!("OUT_DIR"), "/fig4.rs"));
    parsed.for_firmware()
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
