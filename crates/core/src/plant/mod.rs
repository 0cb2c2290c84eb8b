//! The truth plant: what the controller is tested against. It shares no state with the
//! controller and may differ from the nominal model (inertia, stiffness, friction, backlash,
//! contact). Integrated by a linearly implicit three-stage Rosenbrock method (ROS3P, order 3)
//! that treats the stiff friction slope and contact stiffness implicitly. By default
//! ([`Integrator::Ros3pAdaptive`]) one ROS3P step spans a whole control sample in free motion
//! wherever its embedded order-2 error estimate accepts it, and the sample is redone with
//! ROS3P's phase-bound substeps where it does not (and always in contact); [`Integrator::Ros3p`]
//! always takes those substeps, and classical RK4 with fixed substeps stays available as the
//! reference ([`Integrator::Rk4`]). Sensors quantise like encoders.

use crate::error::{CoreError, Field, Rule};
use crate::model::Params;
use crate::rng::Rng;
use nalgebra::Vector4;

mod contact;
mod encoder;
mod friction;
mod ros3p;
mod truth;

pub use contact::Contact;
pub use encoder::{counts_to_rad, quantise, rad_per_count, rad_to_counts};
pub use friction::Friction;
use friction::FrictionTable;

/// How the truth plant is integrated over one control sample (inputs held).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Integrator {
    /// Three-stage linearly implicit Rosenbrock method ROS3P (Lang & Verwer 2001; order 3,
    /// A-stable, two evaluations of the right-hand side per step) with the exact Jacobian of
    /// friction, spring and contact, so the stiff friction slope at rest and the wall do not
    /// limit the step. `substeps` is the minimum per sample; more are taken in a sample only
    /// where the state needs them: enough that the fastest linear mode there (the spring, or the
    /// spring plus the contact layer the link can reach within the sample) turns by at most
    /// [`MAX_PHASE_PER_SUBSTEP_RAD`] per substep.
    Ros3p,
    /// ROS3P ([`Integrator::Ros3p`]) with one step per sample where that step's embedded
    /// order-2 error estimate allows it. Per sample, without a contact environment: if the
    /// fastest linear mode turns by at most [`ADAPTIVE_MAX_PHASE_RAD`] over the whole sample
    /// (0.151 rad with the paper's parameters) and `substeps` is 1, one ROS3P step spans the
    /// sample; it is kept if in every component of the state its error estimate (the
    /// difference to Lang & Verwer's embedded order-2 solution) is within [`ADAPTIVE_ATOL`] +
    /// [`ADAPTIVE_RTOL`] |x|, `x` the state at the sample's start. Otherwise the sample is redone from its start with ROS3P's
    /// substeps, exactly as [`Integrator::Ros3p`] would ([`TruthPlant::fallbacks`] counts
    /// these). The estimate only sees the nonlinear part of the error (for a linear system the
    /// embedded solution equals the main one), so the phase limit guards the linear part. With
    /// a contact environment every sample is ROS3P's. Deterministic: the decision depends only
    /// on the state and the inputs.
    #[default]
    Ros3pAdaptive,
    /// Classical explicit RK4 with exactly `substeps` substeps (the former integrator, 10
    /// substeps; at 40 substeps it is the converged reference ROS3P is tested against).
    Rk4,
}

/// Largest phase, rad, that the fastest linear mode may turn per ROS3P substep (see
/// [`Integrator::Ros3p`]): 3 substeps per 0.5 ms sample in free motion with the paper's
/// parameters, 15 against the 20 N m/rad wall.
pub const MAX_PHASE_PER_SUBSTEP_RAD: f64 = 0.075;

/// Largest phase, rad, that the fastest linear mode may turn over a whole sample for
/// [`Integrator::Ros3pAdaptive`] to try one step per sample (0.151 rad in free motion with the
/// paper's parameters; beyond it every sample takes ROS3P's substeps).
pub const ADAPTIVE_MAX_PHASE_RAD: f64 = 0.16;

/// Absolute tolerance of [`Integrator::Ros3pAdaptive`]'s error estimate per state component
/// `[q1, q1', q2, q2']` (rad, rad/s).
pub const ADAPTIVE_ATOL: [f64; 4] = [1e-5, 1e-2, 1e-5, 1e-2];

/// Relative tolerance of [`Integrator::Ros3pAdaptive`]'s error estimate.
pub const ADAPTIVE_RTOL: f64 = 1e-3;

/// Everything about the truth plant.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct PlantConfig {
    /// True physical parameters (may differ from the controller's nominal model).
    pub params: Params,
    /// Motor-side friction.
    #[cfg_attr(feature = "serde", serde(default))]
    pub motor_friction: Friction,
    /// Link-side friction.
    #[cfg_attr(feature = "serde", serde(default))]
    pub link_friction: Friction,
    /// Half-width of the spring's dead zone (gear backlash), rad.
    #[cfg_attr(feature = "serde", serde(default))]
    pub backlash_rad: f64,
    /// Optional contact environment.
    #[cfg_attr(feature = "serde", serde(default))]
    pub contact: Option<Contact>,
    /// Motor encoder counts per revolution; 0 = exact positions.
    #[cfg_attr(feature = "serde", serde(default))]
    pub motor_counts_per_rev: u32,
    /// Link encoder counts per revolution; 0 = exact positions.
    #[cfg_attr(feature = "serde", serde(default))]
    pub link_counts_per_rev: u32,
    /// Standard deviation of additive position noise, rad (before quantisation).
    #[cfg_attr(feature = "serde", serde(default))]
    pub noise_rad: f64,
    /// Seed of the noise generator.
    #[cfg_attr(feature = "serde", serde(default))]
    pub noise_seed: u64,
    /// Substeps per control sample: exactly this many for [`Integrator::Rk4`], at least this
    /// many for [`Integrator::Ros3p`] (and for [`Integrator::Ros3pAdaptive`], which tries one
    /// step per sample only when this is 1).
    #[cfg_attr(feature = "serde", serde(default = "default_substeps"))]
    pub substeps: u32,
    /// Integration method.
    #[cfg_attr(feature = "serde", serde(default))]
    pub integrator: Integrator,
    /// Initial state `[q1, q1', q2, q2']`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub initial_state: [f64; 4],
}

fn default_substeps() -> u32 {
    1
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            params: Params::paper(),
            motor_friction: Friction::default(),
            link_friction: Friction::default(),
            backlash_rad: 0.0,
            contact: None,
            motor_counts_per_rev: 0,
            link_counts_per_rev: 0,
            noise_rad: 0.0,
            noise_seed: 0,
            substeps: default_substeps(),
            integrator: Integrator::default(),
            initial_state: [0.0; 4],
        }
    }
}

impl PlantConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), CoreError> {
        self.params.validate()?;
        self.motor_friction.validate()?;
        self.link_friction.validate()?;
        Field::new("plant", "backlash_rad").non_negative(self.backlash_rad)?;
        if let Some(c) = &self.contact {
            c.validate()?;
        }
        Field::new("plant", "noise_rad").non_negative(self.noise_rad)?;
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(Field::new("plant", "substeps")
                .refuse(Rule::Is("must be 1..=1000"), self.substeps as f64));
        }
        for v in self.initial_state {
            Field::new("plant", "initial_state").finite(v)?;
        }
        Ok(())
    }
}

/// External torques during one sample, N m (positive along q).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExternalTorque {
    /// On the motor side.
    pub motor_nm: f64,
    /// On the link side.
    pub link_nm: f64,
}

/// The simulated actuator.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthPlant {
    cfg: PlantConfig,
    x: Vector4<f64>,
    rng: Rng,
    /// Natural frequencies, rad/s, of the fastest linear mode: free, with the soft layer, with
    /// soft layer and wall (for the ROS3P substep choice).
    w: [f64; 3],
    /// Friction laws tabulated for ROS3P (motor, link).
    friction: [FrictionTable; 2],
    /// `1 / m1`, `1 / m2` of the truth.
    inv_m: [f64; 2],
    /// Linear damping, N m s/rad: `b1` plus the motor friction's viscous part, `b2` plus the
    /// link's (ROS3P's evaluation; the tables hold the rest of each law).
    damping: [f64; 2],
    /// Accelerations at the start of the last ROS3P sample (reused by
    /// [`TruthPlant::advance_reporting`]).
    last_accel: [f64; 2],
    /// Encoder resolutions (motor, link), rad per count, as [`quantise`] forms them; 0: exact.
    resolution: [f64; 2],
    /// Samples in which [`Integrator::Ros3pAdaptive`]'s error estimate rejected the single step.
    fallbacks: u64,
    /// No contact and one substep configured: [`Integrator::Ros3pAdaptive`] may try one step
    /// per sample (with a short enough sample; formed once from the configuration).
    single_ok: bool,
}

/// Measured positions (quantised, noisy) with the exact state and true forces for comparison.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sensed {
    /// Motor angle as the encoder reports it, rad.
    pub q1: f64,
    /// Link angle as the encoder reports it, rad.
    pub q2: f64,
}

#[cfg(test)]
mod tests;
