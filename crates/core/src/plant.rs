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
use alloc::vec::Vec;
use nalgebra::Vector4;

/// Coulomb + Stribeck + viscous friction, smoothed with `tanh(v / smoothing_rad_s)`.
///
/// `f(v) = (fc + (fs - fc) exp(-(v/vs)^2)) tanh(v/v_eps) + bv v`. The smoothing is deliberate and
/// documented: its slope `fs / v_eps` at rest acts like a stiff damper, so the integrator substep
/// must resolve `m / (fs / v_eps)` (see [`TruthPlant::stiffest_time_constant_s`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct Friction {
    /// Coulomb level fc, N m.
    pub coulomb_nm: f64,
    /// Breakaway (static) level fs >= fc, N m.
    pub stiction_nm: f64,
    /// Stribeck velocity vs, rad/s.
    pub stribeck_rad_s: f64,
    /// Smoothing velocity v_eps, rad/s.
    pub smoothing_rad_s: f64,
    /// Extra viscous friction bv beyond the model's b, N m s/rad.
    pub viscous_nms: f64,
}

impl Friction {
    /// Friction torque at velocity `v` (opposes motion when subtracted).
    pub fn torque(&self, v: f64) -> f64 {
        if self.coulomb_nm == 0.0 && self.stiction_nm == 0.0 {
            return self.viscous_nms * v;
        }
        let s = if self.stribeck_rad_s > 0.0 {
            (self.stiction_nm - self.coulomb_nm)
                * crate::math::exp(-crate::math::powi(v / self.stribeck_rad_s, 2))
        } else {
            0.0
        };
        (self.coulomb_nm + s) * crate::math::tanh(v / self.smoothing_rad_s) + self.viscous_nms * v
    }

    /// Friction torque and its slope `df/dv` at `v`, for the implicit integrator: the same law as
    /// [`Friction::torque`] with two transcendental calls instead of three, and none where they
    /// cannot matter. `tanh` is computed from one `expm1` (exactly +-1 beyond |v/v_eps| = 19.1,
    /// where the f64 value of tanh is 1 anyway) and the Stribeck Gaussian is dropped beyond
    /// `(v/vs)^2 = 40` (there it is below 4.3e-18 of `fs - fc`). Agrees with `torque` to a few
    /// ulps (`plant::tests::fast_friction_matches_the_law`).
    pub fn torque_and_slope(&self, v: f64) -> (f64, f64) {
        if self.coulomb_nm == 0.0 && self.stiction_nm == 0.0 {
            return (self.viscous_nms * v, self.viscous_nms);
        }
        let (s, ds) = if self.stribeck_rad_s > 0.0 {
            let r = v / self.stribeck_rad_s;
            let z = r * r;
            if z < 40.0 {
                let s = (self.stiction_nm - self.coulomb_nm) * crate::math::exp(-z);
                (s, -2.0 * r / self.stribeck_rad_s * s)
            } else {
                (0.0, 0.0)
            }
        } else {
            (0.0, 0.0)
        };
        let x = v / self.smoothing_rad_s;
        let ax = crate::math::abs(x);
        let (t, sech2) = if ax < 19.1 {
            // tanh|x| = -expm1(-2|x|) / (2 + expm1(-2|x|)).
            let e = crate::math::expm1(-2.0 * ax);
            let t = -e / (2.0 + e);
            (if x < 0.0 { -t } else { t }, 1.0 - t * t)
        } else {
            (if x < 0.0 { -1.0 } else { 1.0 }, 0.0)
        };
        let level = self.coulomb_nm + s;
        (
            level * t + self.viscous_nms * v,
            ds * t + level * sech2 / self.smoothing_rad_s + self.viscous_nms,
        )
    }
    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<(), CoreError> {
        Field::new("friction", "coulomb_nm").non_negative(self.coulomb_nm)?;
        Field::new("friction", "stiction_nm").non_negative(self.stiction_nm)?;
        Field::new("friction", "stribeck_rad_s").non_negative(self.stribeck_rad_s)?;
        Field::new("friction", "viscous_nms").non_negative(self.viscous_nms)?;
        if self.coulomb_nm > 0.0 || self.stiction_nm > 0.0 {
            Field::new("friction", "smoothing_rad_s").positive(self.smoothing_rad_s)?;
        }
        Ok(())
    }
}

/// Most table nodes of a [`FrictionTable`]; laws that would need more are evaluated directly.
const FRICTION_TABLE_MAX_NODES: usize = 8192;

/// A [`Friction`] law tabulated for the integrator: value and slope at nodes `v_i = i dv`
/// (`dv = min(v_eps, vs) / 32`) up to where the law is constant (`|v| >= max(19.1 v_eps, 6.33
/// vs)`: tanh is 1 and the Gaussian below e^-40 there), cubic Hermite in between. No
/// transcendental call per evaluation; the interpolant agrees with the law to ~1e-8 of its
/// level (`plant::tests::friction_table_matches_the_law`), and the slope it returns is the
/// interpolant's own derivative, so the integrator's Jacobian is consistent with it.
#[derive(Debug, Clone, PartialEq)]
struct FrictionTable {
    law: Friction,
    /// `1 / dv`.
    inv_dv: f64,
    /// `cubics.len()` as f64: the bound checked before the index conversion.
    len_f64: f64,
    /// Level of the smooth part `g = f - bv v` beyond the table.
    level: f64,
    /// Per interval `[v_i, v_i+1]` the cubic `g = c0 + c1 t + c2 t^2 + c3 t^3`, `t = v/dv - i`
    /// (Hermite through value and slope at both ends); empty: no table (see `smooth`).
    cubics: Vec<[f64; 4]>,
}

impl FrictionTable {
    /// No table: [`FrictionTable::eval`] evaluates the law.
    fn direct(law: &Friction) -> Self {
        FrictionTable {
            law: *law,
            inv_dv: 0.0,
            len_f64: 0.0,
            level: 0.0,
            cubics: Vec::new(),
        }
    }

    fn new(law: &Friction) -> Self {
        let mut t = Self::direct(law);
        if law.coulomb_nm == 0.0 && law.stiction_nm == 0.0 {
            return t;
        }
        let (ve, vs) = (law.smoothing_rad_s, law.stribeck_rad_s);
        let scale = if vs > 0.0 { ve.min(vs) } else { ve };
        let dv = scale / 32.0;
        let vmax = (19.1 * ve).max(6.33 * vs);
        let n = crate::math::ceil(vmax / dv);
        if !(n.is_finite() && (1.0..=FRICTION_TABLE_MAX_NODES as f64).contains(&n)) {
            return t;
        }
        let n = n as usize;
        let visc = law.viscous_nms;
        let node = |i: usize| {
            let v = i as f64 * dv;
            let (f, df) = law.torque_and_slope(v);
            (f - visc * v, (df - visc) * dv)
        };
        t.inv_dv = 1.0 / dv;
        // Each node once (the law's value and slope cost two transcendental calls).
        let nodes: Vec<(f64, f64)> = (0..=n).map(node).collect();
        t.level = nodes[n].0;
        t.cubics = nodes
            .windows(2)
            .map(|w| {
                let ((p0, m0), (p1, m1)) = (w[0], w[1]);
                [
                    p0,
                    m0,
                    3.0 * (p1 - p0) - 2.0 * m0 - m1,
                    2.0 * (p0 - p1) + m0 + m1,
                ]
            })
            .collect();
        t.len_f64 = n as f64;
        t
    }

    /// Torque and slope at `v` (the law of [`Friction::torque_and_slope`], interpolated):
    /// [`FrictionTable::smooth`] plus the viscous part.
    #[cfg(test)]
    fn eval(&self, v: f64) -> (f64, f64) {
        let visc = self.law.viscous_nms;
        let (g, dg) = self.smooth(v);
        (g + visc * v, dg + visc)
    }

    /// The smooth part `g = f - bv v` of the law and its slope at `v`, interpolated (the
    /// integrator adds the viscous part `bv` to the plant's damping). The cubic is evaluated in
    /// Estrin's form, `(c0 + c1 t) + t^2 (c2 + c3 t)`: two halves that do not wait for each
    /// other, a shorter chain of dependent operations than Horner's (this sits on the chain from
    /// one sample's state to the next).
    #[inline(always)]
    fn smooth(&self, v: f64) -> (f64, f64) {
        let a = crate::math::abs(v) * self.inv_dv;
        // `a < len` is false for NaN and beyond the table, so the conversion below never
        // saturates (a u32 conversion is cheaper than a saturating usize one) and the slice
        // index is in bounds.
        if a < self.len_f64 {
            let i = a as u32 as usize;
            if let Some(&[c0, c1, c2, c3]) = self.cubics.get(i) {
                let t = a - i as f64;
                let t2 = t * t;
                let g = (c0 + c1 * t) + t2 * (c2 + c3 * t);
                let dg = (c1 + (c2 + c2) * t) + t2 * (3.0 * c3);
                return (odd(g, v), dg * self.inv_dv);
            }
        }
        if self.cubics.is_empty() {
            return if self.law.coulomb_nm == 0.0 && self.law.stiction_nm == 0.0 {
                (0.0, 0.0)
            } else {
                let (f, df) = self.law.torque_and_slope(v);
                let visc = self.law.viscous_nms;
                (f - visc * v, df - visc)
            };
        }
        // Beyond the table: the constant level.
        (odd(self.level, v), 0.0)
    }
}

/// `g` for `v >= 0`, `-g` for `v < 0` (an odd function's value from its value at `|v|`).
#[inline(always)]
fn odd(g: f64, v: f64) -> f64 {
    if v < 0.0 {
        -g
    } else {
        g
    }
}

/// A contact environment on the link side: a soft layer (sponge) from `position_rad`, backed by a
/// stiff wall (metal) from `wall_rad`. Each acts only while penetrated and only pushes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Contact {
    /// Link angle where the soft layer starts, rad.
    pub position_rad: f64,
    /// Soft layer stiffness, N m/rad.
    pub soft_stiffness_nm_rad: f64,
    /// Soft layer damping, N m s/rad.
    pub soft_damping_nms: f64,
    /// Link angle where the stiff wall starts (>= position_rad), rad.
    pub wall_rad: f64,
    /// Wall stiffness, N m/rad.
    pub wall_stiffness_nm_rad: f64,
    /// Wall damping, N m s/rad.
    pub wall_damping_nms: f64,
}

impl Contact {
    /// Torque the environment exerts on the link (negative = pushes back), N m.
    pub fn torque(&self, q2: f64, dq2: f64) -> f64 {
        let layer = |from: f64, k: f64, d: f64| {
            let pen = q2 - from;
            if pen > 0.0 {
                (k * pen + d * dq2).max(0.0)
            } else {
                0.0
            }
        };
        -(layer(
            self.position_rad,
            self.soft_stiffness_nm_rad,
            self.soft_damping_nms,
        ) + layer(
            self.wall_rad,
            self.wall_stiffness_nm_rad,
            self.wall_damping_nms,
        ))
    }
    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<(), CoreError> {
        Field::new("contact", "position_rad").finite(self.position_rad)?;
        Field::new("contact", "soft_stiffness_nm_rad").non_negative(self.soft_stiffness_nm_rad)?;
        Field::new("contact", "soft_damping_nms").non_negative(self.soft_damping_nms)?;
        Field::new("contact", "wall_rad").finite(self.wall_rad)?;
        Field::new("contact", "wall_stiffness_nm_rad").non_negative(self.wall_stiffness_nm_rad)?;
        Field::new("contact", "wall_damping_nms").non_negative(self.wall_damping_nms)?;
        if self.wall_rad < self.position_rad {
            return Err(Field::new("contact", "wall_rad").refuse(
                Rule::Is("must be at or beyond contact.position_rad"),
                self.wall_rad,
            ));
        }
        Ok(())
    }
}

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

/// ROS3P's `gamma` (Lang & Verwer 2001).
const ROS3P_GAMMA: f64 = 7.886751345948129e-1;

/// ROS3P's stage coefficients `c21`, `c31`, `c32` (Hairer-Wanner form, per unit step).
const ROS3P_C: [f64; 3] = [-1.607695154586736, -3.464101615137755, -1.732050807568877];

/// The constants of ROS3P's substeps over a sample of `ts_s` in `n` substeps (`h = ts_s / n`):
/// what [`TruthPlant::ros3p`] and [`Factored`] use. Formed per call (two divisions, off the
/// chain from one sample's state to the next: caching it per `(Ts, n)` measured no faster).
#[derive(Debug, Clone, Copy)]
struct StepSize {
    /// `gamma h`.
    a: f64,
    /// `(gamma h)^2`.
    a2: f64,
    /// `gamma h / m1`, `gamma h / m2`.
    a_inv_m: [f64; 2],
    /// `c21 / h`, `c31 / h`, `c32 / h`.
    c: [f64; 3],
}

impl StepSize {
    fn of(ts_s: f64, n: u32, inv_m: [f64; 2]) -> Self {
        let h = ts_s / n as f64;
        let a = ROS3P_GAMMA * h;
        let ih = n as f64 / ts_s;
        Self {
            a,
            a2: a * a,
            a_inv_m: inv_m.map(|im| a * im),
            c: ROS3P_C.map(|c| c * ih),
        }
    }
}

/// `I - a J` for the Jacobian of an [`Eval`], eliminated down to its 2x2 core. `J` has rows
/// `[0 1 0 0]`, `[j10 j11 -j10 0]`, `[0 0 0 1]`, `[j30 0 j32 j33]` with `j11 = -d1 / m1`,
/// `j33 = -d3 / m2` (the damping slopes of [`Eval`]); with `z0 = r0 + a z1` and
/// `z2 = r2 + a z3` two equations in `z1, z3` remain:
/// `m11 = 1 - a j11 - a^2 j10`, `m12 = a^2 j10`, `m21 = -a^2 j30`, `m22 = 1 - a j33 - a^2 j32`.
/// The products with `a` that [`Factored::solve`] needs are formed here, once per substep.
#[derive(Debug, Clone, Copy)]
struct Factored {
    a: f64,
    /// `a j10`, `a j30`, `a j32`.
    aj10: f64,
    aj30: f64,
    aj32: f64,
    /// `a m11`, `a m12`, `a m21`, `a m22`.
    am11: f64,
    am12: f64,
    am21: f64,
    am22: f64,
    inv_det: f64,
}

impl Factored {
    #[inline]
    fn new(e: &Eval, s: &StepSize) -> Self {
        let (a, a2) = (s.a, s.a2);
        let m11 = (1.0 - a2 * e.j10) + s.a_inv_m[0] * e.damp[0];
        let m12 = a2 * e.j10;
        let m21 = -a2 * e.j30;
        let m22 = (1.0 - a2 * e.j32) + s.a_inv_m[1] * e.damp[1];
        // With non-negative damping slopes m11 >= 1 + a^2 kd/m1 and m22 >= 1 + a^2 kd/m2, so
        // m11 m22 > a^4 kd^2 / (m1 m2) = m12 m21: not singular. A falling Stribeck branch has a
        // negative slope and lowers m11, m22 (fig4's motor: b1 + df/dv >= -7.5e-4 N m s/rad, so
        // by at most 0.13 with a/m1 = 179); a drop steep enough against a light enough inertia
        // could make `I - a J` singular, and the step's non-finite state is then reported as a
        // divergence by the simulation.
        Self {
            a,
            aj10: a * e.j10,
            aj30: a * e.j30,
            aj32: a * e.j32,
            am11: a * m11,
            am12: a * m12,
            am21: a * m21,
            am22: a * m22,
            inv_det: 1.0 / (m11 * m22 - m12 * m21),
        }
    }

    /// `a z` with `(I - a J) z = r` (ROS3P's stage `K = gamma h (I - gamma h J)^-1 r`).
    #[inline]
    fn solve(&self, r: [f64; 4]) -> [f64; 4] {
        let a = self.a;
        let r1 = r[1] + self.aj10 * (r[0] - r[2]);
        let r3 = r[3] + (self.aj30 * r[0] + self.aj32 * r[2]);
        let k1 = (r1 * self.am22 - self.am12 * r3) * self.inv_det;
        let k3 = (self.am11 * r3 - self.am21 * r1) * self.inv_det;
        [a * r[0] + a * k1, k1, a * r[2] + a * k3, k3]
    }
}

/// Right-hand side at a state with the entries of its Jacobian that are not constant.
#[derive(Debug, Clone, Copy)]
struct Eval {
    /// `[q1', q1'', q2', q2'']`.
    dx: [f64; 4],
    /// d q1''/d q1 (= -d q1''/d q2).
    j10: f64,
    /// d q2''/d q1.
    j30: f64,
    /// d q2''/d q2.
    j32: f64,
    /// The damping slopes, N m s/rad: `-m1 d q1''/d q1'` and `-m2 d q2''/d q2'`.
    damp: [f64; 2],
}

/// Measured positions (quantised, noisy) with the exact state and true forces for comparison.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sensed {
    /// Motor angle as the encoder reports it, rad.
    pub q1: f64,
    /// Link angle as the encoder reports it, rad.
    pub q2: f64,
}

impl TruthPlant {
    /// A plant at its initial state.
    pub fn new(cfg: &PlantConfig) -> Result<Self, CoreError> {
        cfg.validate()?;
        let p = &cfg.params;
        let spring = p.k * (1.0 / p.m1 + 1.0 / p.m2);
        let (soft, wall) = cfg.contact.map_or((0.0, 0.0), |c| {
            (
                c.soft_stiffness_nm_rad / p.m2,
                (c.soft_stiffness_nm_rad + c.wall_stiffness_nm_rad) / p.m2,
            )
        });
        Ok(Self {
            cfg: cfg.clone(),
            x: Vector4::from(cfg.initial_state),
            rng: Rng::new(cfg.noise_seed),
            w: [spring, spring + soft, spring + wall].map(crate::math::sqrt),
            // Tables only where they are used (RK4 evaluates the law directly).
            friction: if cfg.integrator != Integrator::Rk4 {
                [
                    FrictionTable::new(&cfg.motor_friction),
                    FrictionTable::new(&cfg.link_friction),
                ]
            } else {
                [
                    FrictionTable::direct(&cfg.motor_friction),
                    FrictionTable::direct(&cfg.link_friction),
                ]
            },
            inv_m: [1.0 / p.m1, 1.0 / p.m2],
            damping: [
                p.b1 + cfg.motor_friction.viscous_nms,
                p.b2 + cfg.link_friction.viscous_nms,
            ],
            last_accel: [0.0; 2],
            resolution: [cfg.motor_counts_per_rev, cfg.link_counts_per_rev].map(resolution),
            fallbacks: 0,
            single_ok: cfg.contact.is_none() && cfg.substeps == 1,
        })
    }

    /// Samples so far in which [`Integrator::Ros3pAdaptive`]'s error estimate rejected the
    /// single step and the sample was redone with ROS3P's substeps (0 for the other
    /// integrators).
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// The configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    /// Exact state `[q1, q1', q2, q2']`.
    pub fn state(&self) -> Vector4<f64> {
        self.x
    }

    /// Spring torque `k * deadzone(q1 - q2)`, N m.
    pub fn spring_torque(&self, x: &Vector4<f64>) -> f64 {
        let d = x[0] - x[2];
        let b = self.cfg.backlash_rad;
        let e = if d > b {
            d - b
        } else if d < -b {
            d + b
        } else {
            0.0
        };
        self.cfg.params.k * e
    }

    /// Environment torque on the link at state `x`, N m.
    pub fn contact_torque(&self, x: &Vector4<f64>) -> f64 {
        self.cfg.contact.map_or(0.0, |c| c.torque(x[2], x[3]))
    }

    fn deriv(&self, x: &Vector4<f64>, u: f64, ext: &ExternalTorque) -> Vector4<f64> {
        let p = &self.cfg.params;
        let fs = self.spring_torque(x);
        let f1 = self.cfg.motor_friction.torque(x[1]);
        let f2 = self.cfg.link_friction.torque(x[3]);
        let env = self.contact_torque(x);
        Vector4::new(
            x[1],
            (u - fs - p.b1 * x[1] - f1 + ext.motor_nm) / p.m1,
            x[3],
            (fs - p.b2 * x[3] - f2 + env + ext.link_nm) / p.m2,
        )
    }

    /// The true lumped disturbances `[tau_m, tau_mis]` (N m) relative to the nominal model at the
    /// current state: what the observers should estimate (eq. 2-3).
    pub fn true_disturbance(&self, nominal: &Params, u: f64, ext: &ExternalTorque) -> [f64; 2] {
        let x = self.x;
        let xd = self.deriv(&x, u, ext);
        let n = nominal;
        [
            u - n.k * (x[0] - x[2]) - n.b1 * x[1] - n.m1 * xd[1],
            n.k * (x[0] - x[2]) - n.b2 * x[3] - n.m2 * xd[3],
        ]
    }

    /// Advances by `ts_s` with torque `u` and external torques held.
    pub fn advance(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        match self.cfg.integrator {
            Integrator::Rk4 => self.advance_rk4(u, ext, ts_s),
            Integrator::Ros3p => self.advance_ros3p(u, ext, ts_s),
            Integrator::Ros3pAdaptive => self.advance_adaptive(u, ext, ts_s),
        }
    }

    /// [`TruthPlant::advance`] that also returns the true lumped disturbances at the start of
    /// the sample (what [`TruthPlant::true_disturbance`] gives before advancing), computed from
    /// the integrator's first evaluation instead of a second one.
    #[inline]
    pub fn advance_reporting(
        &mut self,
        nominal: &Params,
        u: f64,
        ext: &ExternalTorque,
        ts_s: f64,
    ) -> [f64; 2] {
        match self.cfg.integrator {
            Integrator::Rk4 => {
                let d = self.true_disturbance(nominal, u, ext);
                self.advance_rk4(u, ext, ts_s);
                d
            }
            Integrator::Ros3p | Integrator::Ros3pAdaptive => {
                let x = self.x;
                if self.cfg.integrator == Integrator::Ros3pAdaptive {
                    self.advance_adaptive(u, ext, ts_s);
                } else {
                    self.advance_ros3p(u, ext, ts_s);
                }
                let [a1, a2] = self.last_accel;
                let n = nominal;
                [
                    u - n.k * (x[0] - x[2]) - n.b1 * x[1] - n.m1 * a1,
                    n.k * (x[0] - x[2]) - n.b2 * x[3] - n.m2 * a2,
                ]
            }
        }
    }

    /// Right-hand side and Jacobian entries for ROS3P (the law of `deriv`, friction from its
    /// table).
    #[inline(always)]
    fn eval(&self, x: &[f64; 4], u: f64, ext: &ExternalTorque) -> Eval {
        let p = &self.cfg.params;
        let d = x[0] - x[2];
        let b = self.cfg.backlash_rad;
        let (e, kd) = if d > b {
            (d - b, p.k)
        } else if d < -b {
            (d + b, p.k)
        } else {
            (0.0, 0.0)
        };
        let fs = p.k * e;
        let (g1, dg1) = self.friction[0].smooth(x[1]);
        let (g2, dg2) = self.friction[1].smooth(x[3]);
        let (mut env, mut kc, mut dc) = (0.0, 0.0, 0.0);
        if let Some(c) = &self.cfg.contact {
            let mut layer = |from: f64, k: f64, dmp: f64| {
                let pen = x[2] - from;
                if pen > 0.0 {
                    let push = k * pen + dmp * x[3];
                    if push > 0.0 {
                        env -= push;
                        kc += k;
                        dc += dmp;
                    }
                }
            };
            layer(c.position_rad, c.soft_stiffness_nm_rad, c.soft_damping_nms);
            layer(c.wall_rad, c.wall_stiffness_nm_rad, c.wall_damping_nms);
        }
        let [im1, im2] = self.inv_m;
        let [b1, b2] = self.damping;
        // The friction's smooth part, the last to be ready, enters last.
        Eval {
            dx: [
                x[1],
                (((u + ext.motor_nm) - fs) - b1 * x[1] - g1) * im1,
                x[3],
                (((fs + ext.link_nm) + env) - b2 * x[3] - g2) * im2,
            ],
            j10: -kd * im1,
            j30: kd * im2,
            j32: -(kd + kc) * im2,
            damp: [b1 + dg1, (b2 + dc) + dg2],
        }
    }

    /// Substeps ROS3P takes for the coming sample of length `ts_s` (see [`Integrator::Ros3p`]).
    pub fn substeps_for(&self, ts_s: f64) -> u32 {
        self.substeps_with(ts_s, MAX_PHASE_PER_SUBSTEP_RAD)
    }

    fn substeps_with(&self, ts_s: f64, phase: f64) -> u32 {
        self.substeps_in(self.region(ts_s), ts_s, phase)
    }

    /// Which linear mode bounds the substep this sample: 0 free, 1 the soft layer within
    /// reach, 2 the wall within reach.
    fn region(&self, ts_s: f64) -> usize {
        let x = &self.x;
        match &self.cfg.contact {
            None => 0,
            Some(c) => {
                // Farthest the link can get this sample at its current speed (with margin).
                let reach = x[2] + 2.0 * crate::math::abs(x[3]) * ts_s;
                if reach > c.wall_rad && c.wall_stiffness_nm_rad > 0.0 {
                    2
                } else if reach > c.position_rad {
                    1
                } else {
                    0
                }
            }
        }
    }

    fn substeps_in(&self, region: usize, ts_s: f64, phase: f64) -> u32 {
        let n = crate::math::ceil(ts_s * self.w[region] / phase);
        // Bounded: the validated parameters keep this finite; never more than 1000.
        let n = if n.is_finite() {
            n.clamp(1.0, 1000.0) as u32
        } else {
            1000
        };
        n.max(self.cfg.substeps)
    }

    /// ROS3P over one sample with its own substeps (see [`Integrator::Ros3p`]).
    fn advance_ros3p(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        let n = self.substeps_for(ts_s);
        let x0 = [self.x[0], self.x[1], self.x[2], self.x[3]];
        let e = self.eval(&x0, u, ext);
        if let Some(x) = self.ros3p::<false>(&x0, e, u, ext, ts_s, n) {
            self.x = Vector4::new(x[0], x[1], x[2], x[3]);
        }
    }

    /// One sample of [`Integrator::Ros3pAdaptive`].
    #[inline(always)]
    fn advance_adaptive(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        let x0 = [self.x[0], self.x[1], self.x[2], self.x[3]];
        // The first evaluation is the same for the single step and the substeps.
        let e = self.eval(&x0, u, ext);
        let single = self.single_ok && ts_s * self.w[0] <= ADAPTIVE_MAX_PHASE_RAD;
        let x = if single {
            match self.ros3p::<true>(&x0, e, u, ext, ts_s, 1) {
                Some(x) => Some(x),
                None => {
                    // The substep count only where it is used (the state is still `x0`).
                    self.fallbacks += 1;
                    let n = self.substeps_for(ts_s);
                    self.ros3p::<false>(&x0, e, u, ext, ts_s, n)
                }
            }
        } else {
            let n = self.substeps_for(ts_s);
            self.ros3p::<false>(&x0, e, u, ext, ts_s, n)
        };
        if let Some(x) = x {
            self.x = Vector4::new(x[0], x[1], x[2], x[3]);
        }
    }

    /// `n` ROS3P substeps over a sample from `x0`, whose evaluation is `e0` (Hairer-Wanner
    /// form): `G K_i = f(Y_i) + sum_j c_ij / h K_j`, `Y_2 = Y_3 = x + a21 K_1`,
    /// `x+ = x + sum m_i K_i`, `G = I / (gamma h) - J(x)`. With `CHECK`, `None` as soon as a
    /// substep's error estimate `sum (m_i - m^_i) K_i` (Lang & Verwer's embedded order-2
    /// weights `m^`, so the third stage does not enter) exceeds [`ADAPTIVE_ATOL`] +
    /// [`ADAPTIVE_RTOL`] |x| in a component, `x` the substep's start; without it, always `Some`.
    #[inline(always)]
    fn ros3p<const CHECK: bool>(
        &mut self,
        x0: &[f64; 4],
        e0: Eval,
        u: f64,
        ext: &ExternalTorque,
        ts_s: f64,
        n: u32,
    ) -> Option<[f64; 4]> {
        const A21: f64 = 1.267949192431123;
        const M: [f64; 3] = [2.0, 5.773502691896258e-1, 4.226497308103742e-1];
        // m - m^ with m^ = [2.113248654051871, 1, 0.4226497308103742] (the third weights
        // agree).
        const E: [f64; 2] = [2.0 - 2.113248654051871, 5.773502691896258e-1 - 1.0];
        let size = StepSize::of(ts_s, n, self.inv_m);
        let [c21, c31, c32] = size.c;
        let mut x = *x0;
        self.last_accel = [e0.dx[1], e0.dx[3]];
        for i in 0..n {
            let e = if i == 0 { e0 } else { self.eval(&x, u, ext) };
            let w = Factored::new(&e, &size);
            let k1 = w.solve(e.dx);
            let y2 = [
                x[0] + A21 * k1[0],
                x[1] + A21 * k1[1],
                x[2] + A21 * k1[2],
                x[3] + A21 * k1[3],
            ];
            let f2 = self.eval(&y2, u, ext).dx;
            let k2 = w.solve(core::array::from_fn(|j| f2[j] + c21 * k1[j]));
            if CHECK {
                // The estimate needs only the first two stages: checked before the third, so a
                // rejected step ends (and the substeps start) as early as possible.
                for j in 0..4 {
                    let est = E[0] * k1[j] + E[1] * k2[j];
                    let tol = ADAPTIVE_ATOL[j] + ADAPTIVE_RTOL * crate::math::abs(x[j]);
                    // A NaN is never within.
                    let within = crate::math::abs(est) <= tol;
                    if !within {
                        return None;
                    }
                }
            }
            let k3 = w.solve(core::array::from_fn(|j| {
                (f2[j] + c31 * k1[j]) + c32 * k2[j]
            }));
            // The last stage enters last.
            for j in 0..4 {
                x[j] = (x[j] + (M[0] * k1[j] + M[1] * k2[j])) + M[2] * k3[j];
            }
        }
        Some(x)
    }

    /// RK4 with `substeps` fixed substeps (the former integrator, unchanged bit for bit).
    fn advance_rk4(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
        let n = self.cfg.substeps;
        let h = ts_s / n as f64;
        for _ in 0..n {
            let x = self.x;
            let k1 = self.deriv(&x, u, ext);
            let k2 = self.deriv(&(x + k1 * (h / 2.0)), u, ext);
            let k3 = self.deriv(&(x + k2 * (h / 2.0)), u, ext);
            let k4 = self.deriv(&(x + k3 * h), u, ext);
            self.x = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
    }

    /// What the encoders report now: position plus noise, rounded to whole counts.
    #[inline]
    pub fn sense(&mut self) -> Sensed {
        let mut q1 = self.x[0];
        let mut q2 = self.x[2];
        if self.cfg.noise_rad > 0.0 {
            q1 += self.cfg.noise_rad * self.rng.normal();
            q2 += self.cfg.noise_rad * self.rng.normal();
        }
        Sensed {
            q1: quantise_to(q1, self.resolution[0]),
            q2: quantise_to(q2, self.resolution[1]),
        }
    }

    /// Slowest-to-resolve time constant of the friction smoothing, s (m / (fs / v_eps)).
    pub fn stiffest_time_constant_s(&self) -> f64 {
        let tc = |f: &Friction, m: f64| {
            let slope = f.coulomb_nm.max(f.stiction_nm) / f.smoothing_rad_s.max(1e-300);
            if slope > 0.0 {
                m / slope
            } else {
                f64::INFINITY
            }
        };
        tc(&self.cfg.motor_friction, self.cfg.params.m1)
            .min(tc(&self.cfg.link_friction, self.cfg.params.m2))
    }
}

/// Rounds an angle to the nearest whole encoder count (`counts_per_rev = 0`: exact).
pub fn quantise(q: f64, counts_per_rev: u32) -> f64 {
    quantise_to(q, resolution(counts_per_rev))
}

/// Radians per count (0 for `counts_per_rev = 0`, exact positions).
fn resolution(counts_per_rev: u32) -> f64 {
    if counts_per_rev == 0 {
        0.0
    } else {
        rad_per_count(counts_per_rev)
    }
}

/// [`quantise`] with the resolution formed once ([`TruthPlant::sense`] per sample).
#[inline]
fn quantise_to(q: f64, res: f64) -> f64 {
    if res == 0.0 {
        q
    } else {
        crate::math::round(q / res) * res
    }
}

/// Radians per encoder count, `2π / counts_per_rev` (`counts_per_rev = 0` reads as 1, so the
/// result is always finite). The one expression every conversion between counts and radians
/// uses: [`quantise`], [`counts_to_rad`], [`rad_to_counts`], the device and the gateway.
pub fn rad_per_count(counts_per_rev: u32) -> f64 {
    2.0 * core::f64::consts::PI / counts_per_rev.max(1) as f64
}

/// Encoder counts to radians: `counts * rad_per_count`, the very bits [`quantise`] gives for
/// the angle the counts came from, whatever the resolution (one rounding, the same one).
pub fn counts_to_rad(counts: i64, counts_per_rev: u32) -> f64 {
    counts as f64 * rad_per_count(counts_per_rev)
}

/// Radians to the nearest whole encoder count (ties away from zero), the inverse of
/// [`counts_to_rad`]: `counts_to_rad(rad_to_counts(q, n), n) == quantise(q, n)` for `n > 0`.
/// Angles beyond `i64`'s range saturate, NaN gives 0 (Rust's float-to-int cast).
pub fn rad_to_counts(q: f64, counts_per_rev: u32) -> i64 {
    crate::math::round(q / rad_per_count(counts_per_rev)) as i64
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;

    /// Undamped, frictionless plant: RK4 conserves energy to high accuracy; ROS3P damps the
    /// 48 Hz spring mode numerically by less than 1 % of its energy per second; with one step
    /// per sample (the adaptive variant: nothing nonlinear here rejects the step) by ~21 % per
    /// second (88 % over these 10 s, an energy decay rate of ~0.21 1/s), against a physical
    /// decay of the paper's plant of ~50 1/s (b1 / m1).
    #[test]
    fn energy_is_conserved_without_damping() {
        for (integrator, substeps, tol) in [
            (Integrator::Rk4, 10, 1e-6),
            (Integrator::Ros3p, 1, 0.1),
            (Integrator::Ros3pAdaptive, 1, 0.9),
        ] {
            let mut cfg = PlantConfig {
                integrator,
                substeps,
                ..PlantConfig::default()
            };
            cfg.params.b1 = 0.0;
            cfg.params.b2 = 0.0;
            cfg.initial_state = [0.05, 0.0, -0.02, 0.0];
            let mut p = TruthPlant::new(&cfg).unwrap();
            let energy = |p: &TruthPlant| {
                let x = p.state();
                let q = &cfg.params;
                0.5 * q.m1 * x[1] * x[1]
                    + 0.5 * q.m2 * x[3] * x[3]
                    + 0.5 * q.k * (x[0] - x[2]).powi(2)
            };
            let e0 = energy(&p);
            for _ in 0..20_000 {
                p.advance(0.0, &ExternalTorque::default(), 5e-4);
            }
            let rel = (energy(&p) - e0) / e0;
            assert!(rel.abs() < tol, "{integrator:?}: {} vs {e0}", energy(&p));
            assert!(rel <= 1e-6, "{integrator:?} never adds energy: {rel}");
        }
    }

    /// The scenarios' motor-side friction.
    fn fig4_motor_friction() -> Friction {
        Friction {
            coulomb_nm: 1e-3,
            stiction_nm: 1.5e-3,
            stribeck_rad_s: 0.5,
            smoothing_rad_s: 0.05,
            viscous_nms: 0.0,
        }
    }

    fn stiff_contact_with_friction(integrator: Integrator, substeps: u32) -> Vector4<f64> {
        let cfg = PlantConfig {
            substeps,
            integrator,
            motor_friction: fig4_motor_friction(),
            contact: Some(Contact {
                position_rad: 0.01,
                soft_stiffness_nm_rad: 0.5,
                soft_damping_nms: 1e-3,
                wall_rad: 0.03,
                wall_stiffness_nm_rad: 50.0,
                wall_damping_nms: 5e-3,
            }),
            ..PlantConfig::default()
        };
        let mut p = TruthPlant::new(&cfg).unwrap();
        for _ in 0..2000 {
            p.advance(0.02, &ExternalTorque::default(), 5e-4);
        }
        p.state()
    }

    /// The stiff contact is resolved: RK4 at 10 and 40 substeps agree, and ROS3P with its
    /// adaptive substeps lands on the same state (to 1e-6 of it).
    #[test]
    fn substeps_converge_in_stiff_contact_with_friction() {
        let b = stiff_contact_with_friction(Integrator::Rk4, 40);
        let a = stiff_contact_with_friction(Integrator::Rk4, 10);
        assert!((a - b).norm() < 1e-6 * b.norm().max(1.0), "{a} vs {b}");
        assert!(b[2] > 0.03, "link reached the wall: {b}");
        for integrator in [Integrator::Ros3p, Integrator::Ros3pAdaptive] {
            let f = stiff_contact_with_friction(integrator, 1);
            assert!(
                (f - b).norm() < 1e-6 * b.norm().max(1.0),
                "{integrator:?}: {f} vs {b}"
            );
        }
    }

    /// Stick-slip from rest under a slow torque ramp (the friction slope at rest is 5x stiffer
    /// than one substep): ROS3P and its adaptive variant (one step per sample, falling back to
    /// substeps) follow RK4x40 through breakaway.
    #[test]
    fn ros3p_follows_rk4_through_stick_slip() {
        let run = |integrator, substeps| {
            let cfg = PlantConfig {
                integrator,
                substeps,
                motor_friction: fig4_motor_friction(),
                link_friction: Friction {
                    coulomb_nm: 1.5e-3,
                    stiction_nm: 2e-3,
                    stribeck_rad_s: 0.5,
                    smoothing_rad_s: 0.05,
                    viscous_nms: 0.0,
                },
                ..PlantConfig::default()
            };
            let mut p = TruthPlant::new(&cfg).unwrap();
            let mut path = alloc::vec::Vec::new();
            for k in 0..4000 {
                if integrator == Integrator::Ros3pAdaptive && k == 4000 - 1 {
                    // Most samples take the single step; some around breakaway do not.
                    assert!(
                        p.fallbacks() > 0 && p.fallbacks() < 4000 / 4,
                        "{}",
                        p.fallbacks()
                    );
                }
                // 0 -> 6 mN m -> 0 -> -6 mN m over 2 s.
                let u = 6e-3 * crate::math::sin(core::f64::consts::PI * k as f64 / 2000.0);
                p.advance(u, &ExternalTorque::default(), 5e-4);
                path.push(p.state());
            }
            path
        };
        let slow = run(Integrator::Rk4, 40);
        let peak = slow.iter().map(|x| x[2].abs()).fold(0.0, f64::max);
        assert!(peak > 0.01, "the link broke away: {peak}");
        for integrator in [Integrator::Ros3p, Integrator::Ros3pAdaptive] {
            let fast = run(integrator, 1);
            for (k, (a, b)) in fast.iter().zip(&slow).enumerate() {
                assert!(
                    (a[2] - b[2]).abs() < 1e-4 * peak,
                    "{integrator:?} sample {k}: {} vs {}",
                    a[2],
                    b[2]
                );
            }
        }
    }

    #[test]
    fn friction_table_and_fast_law_match_the_law() {
        for f in [
            Friction {
                coulomb_nm: 1e-3,
                stiction_nm: 1.5e-3,
                stribeck_rad_s: 0.5,
                smoothing_rad_s: 0.05,
                viscous_nms: 2e-5,
            },
            Friction {
                coulomb_nm: 2e-3,
                stiction_nm: 2e-3,
                stribeck_rad_s: 0.0,
                smoothing_rad_s: 0.01,
                viscous_nms: 0.0,
            },
        ] {
            let t = FrictionTable::new(&f);
            assert!(!t.cubics.is_empty());
            let level = f.stiction_nm;
            let slope_scale = level / f.smoothing_rad_s;
            for i in -40_000..=40_000 {
                let v = i as f64 * 1.3e-4;
                let exact = f.torque(v);
                let (fast, dfast) = f.torque_and_slope(v);
                assert!(
                    (fast - exact).abs() <= 1e-15 * level,
                    "{v}: {fast} vs {exact}"
                );
                let (tab, dtab) = t.eval(v);
                assert!((tab - exact).abs() <= 5e-8 * level, "{v}: {tab} vs {exact}");
                assert!(
                    (dtab - dfast).abs() <= 1e-4 * slope_scale,
                    "{v}: {dtab} vs {dfast}"
                );
                // The slope is the derivative of the law.
                let dv = 1e-7;
                let num = (f.torque(v + dv) - f.torque(v - dv)) / (2.0 * dv);
                assert!(
                    (num - dfast).abs() <= 1e-6 * slope_scale,
                    "{v}: {num} vs {dfast}"
                );
            }
            assert!(t.eval(f64::NAN).0.is_nan());
            // The table's edges: its last node, just inside, and far beyond:
            // the bounds check before the index conversion sends each to the right branch.
            let end = t.len_f64 / t.inv_dv;
            for v in [end, end.next_down(), -end, -end.next_down(), 1e300, -1e300] {
                let (tab, _) = t.eval(v);
                let exact = f.torque(v);
                assert!(
                    (tab - exact).abs() <= 5e-8 * level.max(exact.abs()),
                    "{v}: {tab} vs {exact}"
                );
            }
            // No table: the law itself.
            let direct = FrictionTable::direct(&f);
            assert_eq!(direct.eval(0.3), f.torque_and_slope(0.3));
        }
        // Without Coulomb/stiction: plain viscous, no table.
        let visc = Friction {
            viscous_nms: 3e-5,
            ..Friction::default()
        };
        assert_eq!(FrictionTable::new(&visc).eval(2.0), (6e-5, 3e-5));
    }

    #[test]
    fn true_disturbance_is_zero_on_the_nominal_plant() {
        let cfg = PlantConfig {
            initial_state: [0.1, 1.0, 0.05, -2.0],
            ..PlantConfig::default()
        };
        let p = TruthPlant::new(&cfg).unwrap();
        let d = p.true_disturbance(&Params::paper(), 0.03, &ExternalTorque::default());
        assert!(d[0].abs() < 1e-15 && d[1].abs() < 1e-15, "{d:?}");
        let d = p.true_disturbance(
            &Params::paper(),
            0.03,
            &ExternalTorque {
                motor_nm: 0.0,
                link_nm: 2e-3,
            },
        );
        assert!(
            (d[1] + 2e-3).abs() < 1e-12,
            "external link torque is -tau_mis: {d:?}"
        );
    }

    #[test]
    fn quantisation_rounds_to_counts() {
        let res = 2.0 * std::f64::consts::PI / 1024.0;
        assert_eq!(quantise(res * 3.4, 1024), res * 3.0);
        assert_eq!(quantise(0.123, 0), 0.123);
        assert_eq!(counts_to_rad(512, 1024), std::f64::consts::PI);
    }

    /// Counts and radians round-trip through the quantiser's very bits, at power-of-two
    /// resolutions and others (where `c * 2π / n` and `c * (2π / n)` can differ by an ulp).
    #[test]
    fn counts_conversion_is_the_quantiser() {
        for n in [1024u32, 4096, 8192, 1000, 2500, 10_000, 65_535] {
            for q in [0.0, 0.123, -0.7, 3.0, -12.345_678_9, 1e3] {
                let c = rad_to_counts(q, n);
                assert_eq!(
                    counts_to_rad(c, n).to_bits(),
                    quantise(q, n).to_bits(),
                    "q {q} n {n}"
                );
            }
        }
        assert_eq!(rad_to_counts(-0.5 * rad_per_count(4096), 4096), -1);
        assert_eq!(rad_to_counts(f64::NAN, 4096), 0);
        assert!(rad_per_count(0).is_finite());
    }
}
