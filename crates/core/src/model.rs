//! The nominal two-mass SEA model (paper eq. 1 and 4) and its exact zero-order-hold discretisation.

use crate::error::{positive, CoreError, Field};
use crate::linalg::zoh;
use nalgebra::{Matrix4, Matrix4x2, Vector4};

/// Physical parameters of the two-mass SEA (SI units).
///
/// State `x = [q1, q1', q2, q2']` (motor angle, motor velocity, link angle, link velocity).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Params {
    /// Motor-side inertia m1, kg m^2.
    pub m1: f64,
    /// Link-side inertia m2, kg m^2.
    pub m2: f64,
    /// Spring stiffness k, N m/rad.
    pub k: f64,
    /// Motor-side viscous damping b1, N m s/rad.
    pub b1: f64,
    /// Link-side viscous damping b2, N m s/rad.
    pub b2: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self::paper()
    }
}

impl Params {
    /// The paper's Table I values with the two fitted dampings that reproduce its printed gains.
    pub const fn paper() -> Self {
        Self {
            m1: 2.2e-6,
            m2: 4.0e-6,
            k: 0.14,
            b1: 1.12e-4,
            b2: 1.0e-4,
        }
    }

    /// Checks that inertias and stiffness are positive and dampings not negative.
    pub fn validate(&self) -> Result<(), CoreError> {
        Field::top("m1").positive(self.m1)?;
        Field::top("m2").positive(self.m2)?;
        Field::top("k").positive(self.k)?;
        Field::top("b1").non_negative(self.b1)?;
        Field::top("b2").non_negative(self.b2)?;
        Ok(())
    }

    /// System matrix A of eq. 4.
    pub fn a(&self) -> Matrix4<f64> {
        let Self { m1, m2, k, b1, b2 } = *self;
        Matrix4::new(
            0.0,
            1.0,
            0.0,
            0.0, //
            -k / m1,
            -b1 / m1,
            k / m1,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0, //
            k / m2,
            0.0,
            -k / m2,
            -b2 / m2,
        )
    }

    /// Input vector b of eq. 4 (motor torque u).
    pub fn b(&self) -> Vector4<f64> {
        Vector4::new(0.0, 1.0 / self.m1, 0.0, 0.0)
    }

    /// Disturbance input matrix: `x' = A x + b u + E [tau_m, tau_mis]`, torques in N m.
    pub fn e(&self) -> Matrix4x2<f64> {
        let mut e = Matrix4x2::zeros();
        e[(1, 0)] = -1.0 / self.m1;
        e[(3, 1)] = -1.0 / self.m2;
        e
    }

    /// Exact ZOH discretisation with sample time `ts_s`.
    pub fn discretize(&self, ts_s: f64) -> Result<Discrete, CoreError> {
        self.validate()?;
        positive("ts_s", ts_s)?;
        let mut g = nalgebra::Matrix4x3::zeros();
        g.set_column(0, &self.b());
        g.fixed_view_mut::<4, 2>(0, 1).copy_from(&self.e());
        let (phi, gam) = zoh::<4, 3, 7>(&self.a(), &g, ts_s);
        Ok(Discrete {
            phi,
            gamma: gam.column(0).into_owned(),
            gamma_d: gam.fixed_view::<4, 2>(0, 1).into_owned(),
            ts_s,
        })
    }
}

/// The sampled model `x[k+1] = Phi x[k] + Gamma u[k] + Gamma_d d[k]` (ZOH on u and d).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discrete {
    /// State transition over one sample.
    pub phi: Matrix4<f64>,
    /// Input vector for the motor torque.
    pub gamma: Vector4<f64>,
    /// Input matrix for the torques `[tau_m, tau_mis]`.
    pub gamma_d: Matrix4x2<f64>,
    /// Sample time, s.
    pub ts_s: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discretisation_is_consistent_with_small_step_integration() {
        let p = Params::paper();
        let d = p.discretize(5e-4).unwrap();
        // Integrate x' = A x + b with u = 1 from x0 by many tiny Euler-Heun steps.
        let (a, b) = (p.a(), p.b());
        let mut x = Vector4::new(0.01, 0.0, -0.02, 0.0);
        let x0 = x;
        let n = 20000;
        let h = 5e-4 / n as f64;
        for _ in 0..n {
            let k1 = a * x + b;
            let k2 = a * (x + k1 * h) + b;
            x += (k1 + k2) * (h / 2.0);
        }
        let xd = d.phi * x0 + d.gamma;
        assert!((x - xd).norm() / xd.norm() < 1e-6, "{x} vs {xd}");
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let mut p = Params::paper();
        p.m1 = -1.0;
        assert!(p.discretize(5e-4).is_err());
        p = Params::paper();
        p.b1 = f64::NAN;
        assert!(p.validate().is_err());
        assert!(Params::paper().discretize(0.0).is_err());
    }
}
