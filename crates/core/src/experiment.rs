//! An experiment as data: nominal model, truth plant, controller, reference, disturbances over
//! time, duration and named metric windows. The paper's scenarios are instances of this type,
//! kept as files in `scenarios/` and parsed by the same code as user files (crate
//! `sea-experiment`); this module only defines and validates the data (no parsing, no IO).

use crate::controller::ControllerConfig;
use crate::error::{CoreError, Field, Rule};
use crate::model::Params;
use crate::plant::{ExternalTorque, PlantConfig};
use crate::reference::Reference;
use alloc::{string::String, vec::Vec};

/// Which side of the spring a disturbance torque acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Side {
    /// Motor side (matched disturbance).
    Motor,
    /// Link side (mismatched disturbance).
    #[default]
    Link,
}

/// A torque profile over time, N m.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum Profile {
    /// A constant torque from `t0_s` to `t1_s` (e.g. a hung weight), with raised-cosine ramps.
    Constant {
        /// Start, s.
        t0_s: f64,
        /// End, s.
        t1_s: f64,
        /// Torque, N m.
        torque_nm: f64,
        /// Ramp-on and ramp-off duration, s.
        #[cfg_attr(feature = "serde", serde(default))]
        ramp_s: f64,
    },
    /// A hand push: a half-sine bump from `t0_s` to `t1_s` peaking at `torque_nm`.
    Push {
        /// Start, s.
        t0_s: f64,
        /// End, s.
        t1_s: f64,
        /// Peak torque, N m (sign gives the direction).
        torque_nm: f64,
    },
    /// Hand push and pull: `torque_nm sin(2 pi f (t - t0))` from `t0_s` to `t1_s`.
    PushPull {
        /// Start, s.
        t0_s: f64,
        /// End, s.
        t1_s: f64,
        /// Amplitude, N m.
        torque_nm: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
    },
    /// A short rectangular impulse of `torque_nm` lasting `duration_s` from `t0_s`.
    Pulse {
        /// Start, s.
        t0_s: f64,
        /// Duration, s.
        duration_s: f64,
        /// Torque, N m.
        torque_nm: f64,
    },
}

impl Profile {
    /// Torque at time `t_s`, N m.
    #[inline]
    pub fn torque(&self, t: f64) -> f64 {
        use core::f64::consts::PI;
        match *self {
            Profile::Constant {
                t0_s,
                t1_s,
                torque_nm,
                ramp_s,
            } => {
                if t < t0_s || t >= t1_s {
                    return 0.0;
                }
                let r = ramp_s.min((t1_s - t0_s) / 2.0);
                let edge = (t - t0_s).min(t1_s - t);
                if r > 0.0 && edge < r {
                    torque_nm * 0.5 * (1.0 - crate::math::cos(PI * edge / r))
                } else {
                    torque_nm
                }
            }
            Profile::Push {
                t0_s,
                t1_s,
                torque_nm,
            } => {
                if t < t0_s || t >= t1_s {
                    0.0
                } else {
                    torque_nm * crate::math::sin(PI * (t - t0_s) / (t1_s - t0_s))
                }
            }
            Profile::PushPull {
                t0_s,
                t1_s,
                torque_nm,
                frequency_hz,
            } => {
                if t < t0_s || t >= t1_s {
                    0.0
                } else {
                    torque_nm * crate::math::sin(2.0 * PI * frequency_hz * (t - t0_s))
                }
            }
            Profile::Pulse {
                t0_s,
                duration_s,
                torque_nm,
            } => {
                if t >= t0_s && t < t0_s + duration_s {
                    torque_nm
                } else {
                    0.0
                }
            }
        }
    }

    /// Checks every field; errors name the field (`disturbances[]` stands for the list index).
    pub fn validate(&self) -> Result<(), CoreError> {
        let span = |t0: f64, t1: f64| -> Result<(), CoreError> {
            Field::new("disturbances[]", "t0_s").non_negative(t0)?;
            Field::new("disturbances[]", "t1_s").finite(t1)?;
            if t1 <= t0 {
                return Err(
                    Field::new("disturbances[]", "t1_s").refuse(Rule::Is("must be after t0_s"), t1)
                );
            }
            Ok(())
        };
        match *self {
            Profile::Constant {
                t0_s,
                t1_s,
                torque_nm,
                ramp_s,
            } => {
                span(t0_s, t1_s)?;
                Field::new("disturbances[]", "torque_nm").finite(torque_nm)?;
                Field::new("disturbances[]", "ramp_s").non_negative(ramp_s)?;
            }
            Profile::Push {
                t0_s,
                t1_s,
                torque_nm,
            } => {
                span(t0_s, t1_s)?;
                Field::new("disturbances[]", "torque_nm").finite(torque_nm)?;
            }
            Profile::PushPull {
                t0_s,
                t1_s,
                torque_nm,
                frequency_hz,
            } => {
                span(t0_s, t1_s)?;
                Field::new("disturbances[]", "torque_nm").finite(torque_nm)?;
                Field::new("disturbances[]", "frequency_hz").positive(frequency_hz)?;
            }
            Profile::Pulse {
                t0_s,
                duration_s,
                torque_nm,
            } => {
                Field::new("disturbances[]", "t0_s").non_negative(t0_s)?;
                Field::new("disturbances[]", "duration_s").positive(duration_s)?;
                Field::new("disturbances[]", "torque_nm").finite(torque_nm)?;
            }
        }
        Ok(())
    }
}

/// An external torque acting on one side.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Disturbance {
    /// Motor or link side.
    #[cfg_attr(feature = "serde", serde(default))]
    pub side: Side,
    /// What it does over time.
    pub profile: Profile,
    /// Free-text label shown in plots (e.g. "hand push").
    #[cfg_attr(feature = "serde", serde(default))]
    pub label: String,
}

/// Sum of all disturbances at time `t`.
#[inline]
pub fn external_torque(ds: &[Disturbance], t: f64) -> ExternalTorque {
    let mut e = ExternalTorque::default();
    for d in ds {
        let v = d.profile.torque(t);
        match d.side {
            Side::Motor => e.motor_nm += v,
            Side::Link => e.link_nm += v,
        }
    }
    e
}

/// A named time window over which metrics are reported separately.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Window {
    /// Name, e.g. "friction" or "load".
    pub name: String,
    /// Start, s.
    pub t0_s: f64,
    /// End, s.
    pub t1_s: f64,
}

/// A sweep over observer bandwidths (paper fig. 5 and 7).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Sweep {
    /// DOb bandwidths to run, rad/s.
    pub dob_bandwidths_rad_s: Vec<f64>,
}

/// A complete experiment.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Experiment {
    /// Optional address of the JSON Schema, for editors (ignored by the loader).
    #[cfg_attr(
        feature = "serde",
        serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")
    )]
    pub schema: Option<String>,
    /// Short identifier, e.g. `fig4`.
    pub name: String,
    /// One line: what it shows.
    pub description: String,
    /// Longer notes: what the paper shows, and unit decisions.
    #[cfg_attr(feature = "serde", serde(default))]
    pub notes: String,
    /// Run length, s.
    pub duration_s: f64,
    /// The controller's nominal model.
    #[cfg_attr(feature = "serde", serde(default))]
    pub nominal: Params,
    /// The truth plant.
    #[cfg_attr(feature = "serde", serde(default))]
    pub plant: PlantConfig,
    /// The controller.
    pub controller: ControllerConfig,
    /// The reference (rad for position mode, N m for force mode).
    pub reference: Reference,
    /// External torques over time.
    #[cfg_attr(feature = "serde", serde(default))]
    pub disturbances: Vec<Disturbance>,
    /// Named metric windows.
    #[cfg_attr(feature = "serde", serde(default))]
    pub windows: Vec<Window>,
    /// Optional DOb bandwidth sweep.
    #[cfg_attr(feature = "serde", serde(default))]
    pub sweep: Option<Sweep>,
    /// The run counts as unstable if |q1| or |q2| exceeds this, rad.
    #[cfg_attr(feature = "serde", serde(default = "default_bound"))]
    pub divergence_bound_rad: f64,
}

#[cfg(feature = "serde")]
fn default_bound() -> f64 {
    20.0
}

/// Upper bound on a run's length, s (keeps memory and time of one run bounded).
pub const MAX_DURATION_S: f64 = 3600.0;

impl Experiment {
    /// Checks the whole experiment; the error names the offending field.
    pub fn validate(&self) -> Result<(), CoreError> {
        Field::top("duration_s").positive(self.duration_s)?;
        if self.duration_s > MAX_DURATION_S {
            return Err(
                Field::top("duration_s").refuse(Rule::Is("must be at most 3600"), self.duration_s)
            );
        }
        self.nominal.validate()?;
        self.plant.validate()?;
        self.controller.validate()?;
        self.reference.validate()?;
        for d in &self.disturbances {
            d.profile.validate()?;
        }
        for (i, w) in self.windows.iter().enumerate() {
            let window = |name| Field::top(name).in_item("windows", i);
            window("t0_s").non_negative(w.t0_s)?;
            window("t1_s").finite(w.t1_s)?;
            if w.t1_s <= w.t0_s {
                return Err(window("t1_s").refuse(Rule::Is("must be after t0_s"), w.t1_s));
            }
        }
        if let Some(s) = &self.sweep {
            for (i, g) in s.dob_bandwidths_rad_s.iter().enumerate() {
                Field::new("sweep", "")
                    .in_item("dob_bandwidths_rad_s", i)
                    .positive(*g)?;
            }
        }
        Field::top("divergence_bound_rad").positive(self.divergence_bound_rad)?;
        Ok(())
    }

    /// Number of samples in the run.
    pub fn samples(&self) -> u64 {
        crate::math::round(self.duration_s / self.controller.ts_s) as u64
    }
}
