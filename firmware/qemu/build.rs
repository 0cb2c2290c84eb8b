//! Writes `$OUT_DIR/fig4.rs`: scenarios/fig4.json as `sea_experiment::builtin("fig4")` parses it,
//! as one Rust expression (the firmware carries no JSON parser). Every number is written with
//! `{:?}`, the shortest text that reads back as the same f64, so the firmware's values are the
//! parsed file's bit for bit. The writers destructure every struct and match every enum without a
//! wildcard: a field or a variant added to sea-core stops this build instead of being left out.

use sea_core::controller::{ControllerConfig, GainDesign, Law, Mode};
use sea_core::experiment::{Disturbance, Profile, Side};
use sea_core::gains::Pole;
use sea_core::model::Params;
use sea_core::observer::ObserverKind;
use sea_core::plant::{Contact, Friction, Integrator, PlantConfig};
use sea_core::reference::Reference;
use sea_core::velocity::VelocitySource;
use std::fmt::Write;

/// A value as Rust source.
trait Lit {
    fn lit(&self) -> String;
}

impl Lit for f64 {
    fn lit(&self) -> String {
        assert!(self.is_finite(), "fig4 holds a non-finite number: {self}");
        format!("{self:?}")
    }
}

impl Lit for u32 {
    fn lit(&self) -> String {
        self.to_string()
    }
}

impl Lit for u64 {
    fn lit(&self) -> String {
        self.to_string()
    }
}

impl<const N: usize> Lit for [f64; N] {
    fn lit(&self) -> String {
        let v: Vec<String> = self.iter().map(Lit::lit).collect();
        format!("[{}]", v.join(", "))
    }
}

impl<T: Lit> Lit for Vec<T> {
    fn lit(&self) -> String {
        let v: Vec<String> = self.iter().map(Lit::lit).collect();
        format!("alloc::vec![{}]", v.join(", "))
    }
}

impl Lit for String {
    fn lit(&self) -> String {
        format!("alloc::string::String::from({self:?})")
    }
}

/// `Path { field: value, .. }` of local bindings named like the fields.
macro_rules! record {
    ($path:literal $(, $f:ident)*) => {{
        let mut s = String::from(concat!($path, " {"));
        $(write!(s, " {}: {},", stringify!($f), $f.lit()).unwrap();)*
        s + " }"
    }};
}

impl Lit for Params {
    fn lit(&self) -> String {
        let Params { m1, m2, k, b1, b2 } = self;
        record!("Params", m1, m2, k, b1, b2)
    }
}

impl Lit for Friction {
    fn lit(&self) -> String {
        let Friction {
            coulomb_nm,
            stiction_nm,
            stribeck_rad_s,
            smoothing_rad_s,
            viscous_nms,
        } = self;
        record!(
            "Friction",
            coulomb_nm,
            stiction_nm,
            stribeck_rad_s,
            smoothing_rad_s,
            viscous_nms
        )
    }
}

impl Lit for Option<Contact> {
    fn lit(&self) -> String {
        match self {
            None => "None".into(),
            Some(c) => panic!("fig4 has a contact ({c:?}): teach build.rs to write it"),
        }
    }
}

impl Lit for Integrator {
    fn lit(&self) -> String {
        match self {
            Integrator::Ros3p => "Integrator::Ros3p",
            Integrator::Ros3pAdaptive => "Integrator::Ros3pAdaptive",
            Integrator::Rk4 => "Integrator::Rk4",
        }
        .into()
    }
}

impl Lit for PlantConfig {
    fn lit(&self) -> String {
        let PlantConfig {
            params,
            motor_friction,
            link_friction,
            backlash_rad,
            contact,
            motor_counts_per_rev,
            link_counts_per_rev,
            noise_rad,
            noise_seed,
            substeps,
            integrator,
            initial_state,
        } = self;
        record!(
            "PlantConfig",
            params,
            motor_friction,
            link_friction,
            backlash_rad,
            contact,
            motor_counts_per_rev,
            link_counts_per_rev,
            noise_rad,
            noise_seed,
            substeps,
            integrator,
            initial_state
        )
    }
}

impl Lit for Mode {
    fn lit(&self) -> String {
        match self {
            Mode::Position => "Mode::Position",
            Mode::Force => "Mode::Force",
        }
        .into()
    }
}

impl Lit for Law {
    fn lit(&self) -> String {
        match self {
            Law::Prc => "Law::Prc",
            Law::Dfc => "Law::Dfc",
        }
        .into()
    }
}

impl Lit for ObserverKind {
    fn lit(&self) -> String {
        match self {
            ObserverKind::Paper => "ObserverKind::Paper",
            ObserverKind::Digital => "ObserverKind::Digital",
            ObserverKind::Encoder => "ObserverKind::Encoder",
        }
        .into()
    }
}

impl Lit for GainDesign {
    fn lit(&self) -> String {
        match self {
            GainDesign::Continuous => "GainDesign::Continuous",
            GainDesign::Discrete => "GainDesign::Discrete",
        }
        .into()
    }
}

impl Lit for Pole {
    fn lit(&self) -> String {
        let Pole { re, im } = self;
        record!("Pole", re, im)
    }
}

impl Lit for VelocitySource {
    fn lit(&self) -> String {
        match self {
            VelocitySource::Measured => "VelocitySource::Measured".into(),
            VelocitySource::FilteredDifference { bandwidth_rad_s } => {
                record!("VelocitySource::FilteredDifference", bandwidth_rad_s)
            }
        }
    }
}

impl Lit for ControllerConfig {
    fn lit(&self) -> String {
        let ControllerConfig {
            mode,
            law,
            observer,
            poles,
            gain_design,
            dob_bandwidth_rad_s,
            torque_limit_nm,
            ts_s,
            velocity,
        } = self;
        record!(
            "ControllerConfig",
            mode,
            law,
            observer,
            poles,
            gain_design,
            dob_bandwidth_rad_s,
            torque_limit_nm,
            ts_s,
            velocity
        )
    }
}

impl Lit for Reference {
    fn lit(&self) -> String {
        match self {
            Reference::Constant { value } => record!("Reference::Constant", value),
            Reference::Step {
                t0_s,
                amplitude,
                prefilter_rad_s,
            } => {
                record!("Reference::Step", t0_s, amplitude, prefilter_rad_s)
            }
            Reference::Staircase {
                steps,
                prefilter_rad_s,
            } => {
                record!("Reference::Staircase", steps, prefilter_rad_s)
            }
            Reference::Sine {
                t0_s,
                amplitude,
                frequency_hz,
                offset,
                fade_in_s,
            } => {
                record!(
                    "Reference::Sine",
                    t0_s,
                    amplitude,
                    frequency_hz,
                    offset,
                    fade_in_s
                )
            }
            Reference::Chirp {
                t0_s,
                amplitude,
                f0_hz,
                f1_hz,
                duration_s,
                fade_in_s,
            } => {
                record!(
                    "Reference::Chirp",
                    t0_s,
                    amplitude,
                    f0_hz,
                    f1_hz,
                    duration_s,
                    fade_in_s
                )
            }
            Reference::Multisine {
                t0_s,
                period_s,
                components,
                fade_in_s,
            } => record!(
                "Reference::Multisine",
                t0_s,
                period_s,
                components,
                fade_in_s
            ),
            Reference::Sum { parts } => record!("Reference::Sum", parts),
        }
    }
}

impl Lit for Side {
    fn lit(&self) -> String {
        match self {
            Side::Motor => "Side::Motor",
            Side::Link => "Side::Link",
        }
        .into()
    }
}

impl Lit for Profile {
    fn lit(&self) -> String {
        match self {
            Profile::Constant {
                t0_s,
                t1_s,
                torque_nm,
                ramp_s,
            } => {
                record!("Profile::Constant", t0_s, t1_s, torque_nm, ramp_s)
            }
            Profile::Push {
                t0_s,
                t1_s,
                torque_nm,
            } => {
                record!("Profile::Push", t0_s, t1_s, torque_nm)
            }
            Profile::PushPull {
                t0_s,
                t1_s,
                torque_nm,
                frequency_hz,
            } => {
                record!("Profile::PushPull", t0_s, t1_s, torque_nm, frequency_hz)
            }
            Profile::Pulse {
                t0_s,
                duration_s,
                torque_nm,
            } => {
                record!("Profile::Pulse", t0_s, duration_s, torque_nm)
            }
        }
    }
}

impl Lit for Disturbance {
    fn lit(&self) -> String {
        let Disturbance {
            side,
            profile,
            label,
        } = self;
        record!("Disturbance", side, profile, label)
    }
}

fn main() {
    println!("cargo::rerun-if-changed=../../scenarios/fig4.json");
    println!("cargo::rerun-if-changed=build.rs");
    let e = sea_experiment::load_builtin("fig4").unwrap_or_else(|err| panic!("{err}"));
    let (nominal, plant, controller, reference, disturbances) = (
        &e.nominal,
        &e.plant,
        &e.controller,
        &e.reference,
        &e.disturbances,
    );
    let case = record!("Case", nominal, plant, controller, reference, disturbances);
    let out = std::path::Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("fig4.rs");
    std::fs::write(&out, case + "\n").expect("write $OUT_DIR/fig4.rs");
}
