//! The truth plant: what the controller is tested against. It shares no state with the
//! controller and may differ from the nominal model (inertia, stiffness, friction, backlash,
//! contact). Integrated by fixed-step RK4 with substeps; sensors quantise like encoders.

use crate::error::{finite, non_negative, positive, CoreError};
use crate::model::Params;
use crate::rng::Rng;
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
    /// Checks every field; errors name the field.
    pub fn validate(&self) -> Result<(), CoreError> {
        non_negative("friction.coulomb_nm", self.coulomb_nm)?;
        non_negative("friction.stiction_nm", self.stiction_nm)?;
        non_negative("friction.stribeck_rad_s", self.stribeck_rad_s)?;
        non_negative("friction.viscous_nms", self.viscous_nms)?;
        if self.coulomb_nm > 0.0 || self.stiction_nm > 0.0 {
            positive("friction.smoothing_rad_s", self.smoothing_rad_s)?;
        }
        Ok(())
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
        finite("contact.position_rad", self.position_rad)?;
        non_negative("contact.soft_stiffness_nm_rad", self.soft_stiffness_nm_rad)?;
        non_negative("contact.soft_damping_nms", self.soft_damping_nms)?;
        finite("contact.wall_rad", self.wall_rad)?;
        non_negative("contact.wall_stiffness_nm_rad", self.wall_stiffness_nm_rad)?;
        non_negative("contact.wall_damping_nms", self.wall_damping_nms)?;
        if self.wall_rad < self.position_rad {
            return Err(CoreError::OutOfRange {
                what: "contact.wall_rad",
                rule: "must be at or beyond contact.position_rad",
                value: self.wall_rad,
            });
        }
        Ok(())
    }
}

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
    /// RK4 substeps per control sample.
    #[cfg_attr(feature = "serde", serde(default = "default_substeps"))]
    pub substeps: u32,
    /// Initial state `[q1, q1', q2, q2']`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub initial_state: [f64; 4],
}

fn default_substeps() -> u32 {
    10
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
        non_negative("plant.backlash_rad", self.backlash_rad)?;
        if let Some(c) = &self.contact {
            c.validate()?;
        }
        non_negative("plant.noise_rad", self.noise_rad)?;
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(CoreError::OutOfRange {
                what: "plant.substeps",
                rule: "must be 1..=1000",
                value: self.substeps as f64,
            });
        }
        for v in self.initial_state {
            finite("plant.initial_state", v)?;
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
        Ok(Self {
            cfg: cfg.clone(),
            x: Vector4::from(cfg.initial_state),
            rng: Rng::new(cfg.noise_seed),
        })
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

    /// Advances by `ts_s` with torque `u` and external torques held (RK4, `substeps` steps).
    pub fn advance(&mut self, u: f64, ext: &ExternalTorque, ts_s: f64) {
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
    pub fn sense(&mut self) -> Sensed {
        let mut q1 = self.x[0];
        let mut q2 = self.x[2];
        if self.cfg.noise_rad > 0.0 {
            q1 += self.cfg.noise_rad * self.rng.normal();
            q2 += self.cfg.noise_rad * self.rng.normal();
        }
        Sensed {
            q1: quantise(q1, self.cfg.motor_counts_per_rev),
            q2: quantise(q2, self.cfg.link_counts_per_rev),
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
    if counts_per_rev == 0 {
        return q;
    }
    let res = 2.0 * core::f64::consts::PI / counts_per_rev as f64;
    crate::math::round(q / res) * res
}

/// Encoder counts to radians.
pub fn counts_to_rad(counts: i64, counts_per_rev: u32) -> f64 {
    counts as f64 * 2.0 * core::f64::consts::PI / counts_per_rev.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Undamped, frictionless plant: RK4 conserves energy to high accuracy.
    #[test]
    fn energy_is_conserved_without_damping() {
        let mut cfg = PlantConfig::default();
        cfg.params.b1 = 0.0;
        cfg.params.b2 = 0.0;
        cfg.initial_state = [0.05, 0.0, -0.02, 0.0];
        let mut p = TruthPlant::new(&cfg).unwrap();
        let energy = |p: &TruthPlant| {
            let x = p.state();
            let q = &cfg.params;
            0.5 * q.m1 * x[1] * x[1] + 0.5 * q.m2 * x[3] * x[3] + 0.5 * q.k * (x[0] - x[2]).powi(2)
        };
        let e0 = energy(&p);
        for _ in 0..20_000 {
            p.advance(0.0, &ExternalTorque::default(), 5e-4);
        }
        assert!(
            ((energy(&p) - e0) / e0).abs() < 1e-6,
            "{} vs {e0}",
            energy(&p)
        );
    }

    /// The stiff contact is resolved: halving the substep changes the trajectory very little.
    #[test]
    fn substeps_converge_in_stiff_contact_with_friction() {
        let run = |substeps: u32| {
            let cfg = PlantConfig {
                substeps,
                motor_friction: Friction {
                    coulomb_nm: 1e-3,
                    stiction_nm: 1.5e-3,
                    stribeck_rad_s: 0.5,
                    smoothing_rad_s: 0.05,
                    viscous_nms: 0.0,
                },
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
        };
        let (a, b) = (run(10), run(40));
        assert!((a - b).norm() < 1e-6 * b.norm().max(1.0), "{a} vs {b}");
        assert!(b[2] > 0.03, "link reached the wall: {b}");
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
}
