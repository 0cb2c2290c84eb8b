//! Second-order disturbance observers (paper eq. 5-17) behind one trait.
//!
//! Both estimate the matched disturbance `tau_m` (motor side) and the mismatched disturbance
//! `tau_mis` (link side) in N m, with their first two time derivatives, from the state used by the
//! controller and the torque applied over the last sample.
//!
//! * [`PaperDob`]: the paper's continuous observer (eq. 11-13), discretised exactly per channel
//!   with a zero-order hold on its inputs. Faithful, but the sampled loop loses stability at a few
//!   hundred rad/s at 2 kHz (see [`crate::analysis`]).
//! * [`DigitalDob`]: measures the disturbance over the last sample from the exact discrete model,
//!   `d = Gamma_d^+ (x[k] - Phi x[k-1] - Gamma u[k-1])`, then tracks it and its two derivatives with a
//!   third-order observer whose three poles sit at `exp(-g Ts)`.
//! * [`EncoderDob`]: driven by encoder positions only. Per side, one extended-state observer on
//!   `[q, q', tau, tau', tau'']` measures its own position and takes the other side's position and
//!   the torque as inputs; it estimates the velocities together with the disturbances, so no
//!   differentiated encoder signal enters the loop. Its disturbance poles sit at `exp(-g Ts)`, its
//!   two kinematic poles at `exp(-max(g, w_v) Ts)` with `w_v` the configured velocity bandwidth.
//!
//! Bandwidth: both use a triple pole at `-g` (`L1 = 3g, L2 = 3g^2, L3 = g^3` in the paper's form).
//! The transfer from true to estimated disturbance is `(3g s^2 + 3g^2 s + g^3)/(s+g)^3`, whose
//! -3 dB point is about 3.9 g ([`estimate_bandwidth_3db`]).

use crate::error::{positive, CoreError};
use crate::gains::{observer_gain_discrete, Pole};
use crate::linalg::zoh;
use crate::model::{Discrete, Params};
use nalgebra::{
    DMatrix, DVector, Matrix2x4, Matrix3, Matrix3x2, Matrix4, SMatrix, SVector, Vector3, Vector4,
};

/// Which observer runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ObserverKind {
    /// The paper's continuous observer, eq. 11-13, ZOH-discretised ([`PaperDob`]).
    Paper,
    /// Discrete-time design stable at the paper's bandwidths ([`DigitalDob`]).
    #[default]
    Digital,
    /// Position-only extended-state observer that also estimates the velocities ([`EncoderDob`]).
    Encoder,
}

/// Disturbance estimates, torque units: `[value (N m), d/dt (N m/s), d2/dt2 (N m/s^2)]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Matched disturbance `tau_m` on the motor side and its derivatives.
    pub matched: [f64; 3],
    /// Mismatched disturbance `tau_mis` on the link side and its derivatives.
    pub mismatched: [f64; 3],
    /// Velocities `[q1', q2']` (rad/s) if the observer estimates them ([`EncoderDob`]); the
    /// controller then uses these instead of its velocity source.
    pub velocity: Option<[f64; 2]>,
}

/// The common interface of the disturbance observers.
pub trait DisturbanceObserver {
    /// Starts with zero estimates at state `x`.
    fn reset(&mut self, x: &Vector4<f64>);
    /// Feeds the state `x[k]` and the torque `u[k-1]` applied over the last sample; returns the
    /// estimates at sample k. Must not allocate.
    fn update(&mut self, x: &Vector4<f64>, u_prev: f64) -> Estimate;
    /// Number of internal states (for the sampled-loop analysis).
    fn state_len(&self) -> usize;
    /// Writes the internal state to `out[..state_len()]`.
    fn state(&self, out: &mut [f64]);
    /// Reads the internal state from `s[..state_len()]`.
    fn set_state(&mut self, s: &[f64]);
}

/// The -3 dB bandwidth (rad/s) of the estimate for the triple-pole design at `g`: the frequency
/// where `|(3g s^2 + 3g^2 s + g^3)/(s+g)^3| = 1/sqrt(2)`, found by bisection.
pub fn estimate_bandwidth_3db(g: f64) -> f64 {
    let mag = |w: f64| {
        let s = nalgebra::Complex::new(0.0, w);
        let num = s * s * (3.0 * g) + s * (3.0 * g * g) + g * g * g;
        let den = (s + g).powi(3);
        (num / den).norm()
    };
    let (mut lo, mut hi) = (g * 0.1, g * 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mag(mid) > core::f64::consts::FRAC_1_SQRT_2 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// The paper's observer (eq. 11-13), per state channel, exactly discretised with ZOH inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperDob {
    l: Vector3<f64>,
    phi: Matrix3<f64>,
    gam: Matrix3x2<f64>,
    a: Matrix4<f64>,
    b: Vector4<f64>,
    m: [f64; 2],
    /// `z[channel]`, channel = state index 0..4.
    z: [Vector3<f64>; 4],
    x_prev: Vector4<f64>,
}

impl PaperDob {
    /// Observer with triple pole at `-g` (rad/s) for the nominal model at sample time `ts_s`.
    pub fn new(p: &Params, g: f64, ts_s: f64) -> Result<Self, CoreError> {
        positive("dob_bandwidth_rad_s", g)?;
        positive("ts_s", ts_s)?;
        let l = Vector3::new(3.0 * g, 3.0 * g * g, g * g * g);
        // z' = M z + N [f, x], f = (A x + b u)_i
        let m = Matrix3::new(-l[0], 1.0, 0.0, -l[1], 0.0, 1.0, -l[2], 0.0, 0.0);
        let n = Matrix3x2::new(
            l[0],
            l[0] * l[0] - l[1],
            l[1],
            l[1] * l[0] - l[2],
            l[2],
            l[2] * l[0],
        );
        let (phi, gam) = zoh::<3, 2, 5>(&m, &n, ts_s);
        Ok(Self {
            l,
            phi,
            gam,
            a: p.a(),
            b: p.b(),
            m: [p.m1, p.m2],
            z: [Vector3::zeros(); 4],
            x_prev: Vector4::zeros(),
        })
    }

    /// All four channels' estimates of `tau_dis` (acceleration units, eq. 4), for diagnostics:
    /// channels 0 and 2 carry no disturbance in the model and show measurement inconsistency.
    pub fn tau_dis_all(&self, x: &Vector4<f64>) -> Vector4<f64> {
        Vector4::from_fn(|i, _| self.z[i][0] - self.l[0] * x[i])
    }
}

impl DisturbanceObserver for PaperDob {
    fn reset(&mut self, x: &Vector4<f64>) {
        for i in 0..4 {
            self.z[i] = self.l * x[i];
        }
        self.x_prev = *x;
    }

    fn update(&mut self, x: &Vector4<f64>, u_prev: f64) -> Estimate {
        let f = self.a * self.x_prev + self.b * u_prev;
        for i in 0..4 {
            let w = nalgebra::Vector2::new(f[i], self.x_prev[i]);
            self.z[i] = self.phi * self.z[i] + self.gam * w;
        }
        self.x_prev = *x;
        let est = |ch: usize, m: f64| {
            [
                m * (self.z[ch][0] - self.l[0] * x[ch]),
                m * (self.z[ch][1] - self.l[1] * x[ch]),
                m * (self.z[ch][2] - self.l[2] * x[ch]),
            ]
        };
        Estimate {
            matched: est(1, self.m[0]),
            mismatched: est(3, self.m[1]),
            velocity: None,
        }
    }

    fn state_len(&self) -> usize {
        16
    }

    fn state(&self, out: &mut [f64]) {
        for i in 0..4 {
            out[3 * i..3 * i + 3].copy_from_slice(self.z[i].as_slice());
            out[12 + i] = self.x_prev[i];
        }
    }

    fn set_state(&mut self, s: &[f64]) {
        for i in 0..4 {
            self.z[i] = Vector3::new(s[3 * i], s[3 * i + 1], s[3 * i + 2]);
            self.x_prev[i] = s[12 + i];
        }
    }
}

/// Two lanes that take the same operation, element by element (what one SSE2 / wasm SIMD
/// register holds; each lane is an ordinary IEEE operation, so the bits are those of scalar code).
type P = [f64; 2];

#[inline(always)]
fn pmul(a: P, b: P) -> P {
    [a[0] * b[0], a[1] * b[1]]
}
#[inline(always)]
fn padd(a: P, b: P) -> P {
    [a[0] + b[0], a[1] + b[1]]
}
#[inline(always)]
fn psub(a: P, b: P) -> P {
    [a[0] - b[0], a[1] - b[1]]
}

/// [`DigitalDob`]'s update folded into one step, each coefficient in both lanes (lane 0 the
/// matched channel, lane 1 the mismatched one).
///
/// With `P = Gamma_d^+`, the measurement `d = P (x - Phi x_prev - Gamma u)` and the tracker
/// `xi = pred + l (d - h . pred)`, `pred = F xi_prev`, give
/// `xi = M xi_prev + l (P x - (P Phi) x_prev) - (l (P Gamma)) u` with `M = (I - l h^T) F`.
/// The torque `u`, which the controller computes from the previous estimates, enters last and
/// through one product, and the tracker's own recursion is one 3 x 3 product: the sample-to-sample
/// chain of dependent operations is short, and nothing is divided.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Folded {
    /// Columns of `P`: `[P[0][j], P[1][j]]`.
    p: [P; 4],
    /// Columns of `P Phi`.
    p_phi: [P; 4],
    /// `M[i][j]` in both lanes.
    m: [[P; 3]; 3],
    /// `l[i]` in both lanes.
    l: [P; 3],
    /// `l[i] (P Gamma)`: lane c is `l[i] (P Gamma)[c]`.
    lam: [P; 3],
}

/// [`DigitalDob`]'s design in the paper's structure: the exact discrete model, `P = Gamma_d^+`,
/// the tracker's `F`, `h` and gain `l`. The observer keeps only what [`Folded`] makes of it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Design {
    model: Discrete,
    pinv: Matrix2x4<f64>,
    f: Matrix3<f64>,
    h: Vector3<f64>,
    gain: Vector3<f64>,
}

impl Design {
    /// Tracker poles at `exp(-g Ts)` for the nominal model.
    fn new(p: &Params, g: f64, ts_s: f64) -> Result<Self, CoreError> {
        positive("dob_bandwidth_rad_s", g)?;
        let model = p.discretize(ts_s)?;
        let gd = model.gamma_d;
        let pinv = (gd.transpose() * gd)
            .try_inverse()
            .ok_or(CoreError::Numerical("Gamma_d has no left inverse"))?
            * gd.transpose();
        let t = ts_s;
        let f = Matrix3::new(1.0, t, t * t / 2.0, 0.0, 1.0, t, 0.0, 0.0, 1.0);
        // The measurement is the mean of d over the last sample: d - d' T/2 + d'' T^2/6 at t_k.
        let h = Vector3::new(1.0, -t / 2.0, t * t / 6.0);
        let z = crate::math::exp(-g * t);
        let fd = DMatrix::from_fn(3, 3, |i, j| f[(i, j)]);
        let hd = DVector::from_fn(3, |i, _| h[i]);
        let l = observer_gain_discrete(&fd, &hd, &[Pole::real(z); 3])?;
        Ok(Self {
            model,
            pinv,
            f,
            h,
            gain: Vector3::new(l[0], l[1], l[2]),
        })
    }
}

impl Folded {
    fn new(d: &Design) -> Self {
        let Design {
            model,
            pinv,
            f,
            h,
            gain: l,
        } = d;
        let p_phi = pinv * model.phi;
        let p_gam = pinv * model.gamma;
        let m = (Matrix3::identity() - l * h.transpose()) * f;
        let col = |a: &Matrix2x4<f64>, j: usize| [a[(0, j)], a[(1, j)]];
        Self {
            p: core::array::from_fn(|j| col(pinv, j)),
            p_phi: core::array::from_fn(|j| col(&p_phi, j)),
            m: core::array::from_fn(|i| core::array::from_fn(|j| [m[(i, j)]; 2])),
            l: core::array::from_fn(|i| [l[i]; 2]),
            lam: core::array::from_fn(|i| [l[i] * p_gam[0], l[i] * p_gam[1]]),
        }
    }
}

/// `(a0 b0 + a1 b1) + (a2 b2 + a3 b3)` in both lanes, the four `b` scalars broadcast.
#[inline(always)]
fn dot4(a: &[P; 4], b: &Vector4<f64>) -> P {
    padd(
        padd(pmul(a[0], [b[0]; 2]), pmul(a[1], [b[1]; 2])),
        padd(pmul(a[2], [b[2]; 2]), pmul(a[3], [b[3]; 2])),
    )
}

/// Discrete-time observer: exact one-sample disturbance measurement, then a third-order tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DigitalDob {
    /// The update's coefficients, folded into one step from the design ([`Design`]).
    folded: Folded,
    /// Tracker states `[d, d', d'']`, each `[matched, mismatched]`: the two channels side by
    /// side, so that their identical arithmetic pairs up in SIMD lanes.
    xi: [[f64; 2]; 3],
    x_prev: Vector4<f64>,
}

impl DigitalDob {
    /// Observer with its three tracker poles at `exp(-g Ts)` for the nominal model.
    pub fn new(p: &Params, g: f64, ts_s: f64) -> Result<Self, CoreError> {
        Ok(Self {
            folded: Folded::new(&Design::new(p, g, ts_s)?),
            xi: [[0.0; 2]; 3],
            x_prev: Vector4::zeros(),
        })
    }
}

impl DisturbanceObserver for DigitalDob {
    fn reset(&mut self, x: &Vector4<f64>) {
        self.xi = [[0.0; 2]; 3];
        self.x_prev = *x;
    }

    /// Measurement and tracker folded into one step,
    /// `xi = M xi_prev + l (P x - (P Phi) x_prev) - (l P Gamma) u` with `P = Gamma_d^+` and
    /// `M = (I - l h^T) F`, both channels at a time. It equals the matrix form
    /// `r = x - Phi x_prev - Gamma u`, `d = Gamma_d^+ r`, `pred = F xi`,
    /// `innov = d - h . pred`, `xi = pred + l innov` up to rounding
    /// (`tests::digital_update_is_the_matrix_form`).
    #[inline]
    fn update(&mut self, x: &Vector4<f64>, u_prev: f64) -> Estimate {
        let c = &self.folded;
        let d = psub(dot4(&c.p, x), dot4(&c.p_phi, &self.x_prev));
        let [a, b, e] = self.xi;
        let row = |i: usize| {
            let m = &c.m[i];
            psub(
                padd(
                    padd(pmul(m[0], a), pmul(m[1], b)),
                    padd(pmul(m[2], e), pmul(c.l[i], d)),
                ),
                pmul(c.lam[i], [u_prev; 2]),
            )
        };
        let xi = [row(0), row(1), row(2)];
        self.xi = xi;
        self.x_prev = *x;
        Estimate {
            matched: [xi[0][0], xi[1][0], xi[2][0]],
            mismatched: [xi[0][1], xi[1][1], xi[2][1]],
            velocity: None,
        }
    }

    fn state_len(&self) -> usize {
        10
    }

    fn state(&self, out: &mut [f64]) {
        for i in 0..3 {
            out[i] = self.xi[i][0];
            out[3 + i] = self.xi[i][1];
        }
        out[6..10].copy_from_slice(self.x_prev.as_slice());
    }

    fn set_state(&mut self, s: &[f64]) {
        self.xi = [[s[0], s[3]], [s[1], s[4]], [s[2], s[5]]];
        self.x_prev = Vector4::new(s[6], s[7], s[8], s[9]);
    }
}

/// One side of [`EncoderDob`]: states `[q, q', tau, tau', tau'']`, inputs `[u, q_other]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Eso {
    phi: SMatrix<f64, 5, 5>,
    gam: SMatrix<f64, 5, 2>,
    gain: SVector<f64, 5>,
    s: SVector<f64, 5>,
}

impl Eso {
    /// `m q'' = -b q' - k q + k q_other + c u - tau`, `c` = 1 on the motor side, 0 on the link.
    fn new(m: f64, b: f64, k: f64, c: f64, g: f64, gv: f64, ts: f64) -> Result<Self, CoreError> {
        let mut a = SMatrix::<f64, 5, 5>::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -k / m;
        a[(1, 1)] = -b / m;
        a[(1, 2)] = -1.0 / m;
        a[(2, 3)] = 1.0;
        a[(3, 4)] = 1.0;
        let mut bm = SMatrix::<f64, 5, 2>::zeros();
        bm[(1, 0)] = c / m;
        bm[(1, 1)] = k / m;
        let (phi, gam) = zoh::<5, 2, 7>(&a, &bm, ts);
        let zg = crate::math::exp(-g * ts);
        let zv = crate::math::exp(-g.max(gv) * ts);
        // Place the poles in sample-scaled coordinates (q, q' Ts, tau Ts^2/m, ...: every state in
        // rad moved per sample), where the observability matrix is well conditioned; scale back.
        let scale = SVector::<f64, 5>::from([
            1.0,
            1.0 / ts,
            m / crate::math::powi(ts, 2),
            m / crate::math::powi(ts, 3),
            m / crate::math::powi(ts, 4),
        ]);
        let phis = DMatrix::from_fn(5, 5, |i, j| phi[(i, j)] * scale[j] / scale[i]);
        let h = DVector::from_fn(5, |i, _| if i == 0 { 1.0 } else { 0.0 });
        let poles = [
            Pole::real(zv),
            Pole::real(zv),
            Pole::real(zg),
            Pole::real(zg),
            Pole::real(zg),
        ];
        let l = observer_gain_discrete(&phis, &h, &poles)?;
        let gain = SVector::<f64, 5>::from_fn(|i, _| l[i] * scale[i]);
        Ok(Self {
            phi,
            gam,
            gain,
            s: SVector::zeros(),
        })
    }

    fn update(&mut self, q: f64, w_prev: nalgebra::Vector2<f64>) {
        let pred = self.phi * self.s + self.gam * w_prev;
        self.s = pred + self.gain * (q - pred[0]);
    }
}

/// Position-only observer: two extended-state observers, one per side of the spring.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderDob {
    motor: Eso,
    link: Eso,
    q_prev: [f64; 2],
}

impl EncoderDob {
    /// Disturbance poles at `exp(-g Ts)`, kinematic poles at `exp(-max(g, velocity_rad_s) Ts)`.
    pub fn new(p: &Params, g: f64, velocity_rad_s: f64, ts_s: f64) -> Result<Self, CoreError> {
        positive("dob_bandwidth_rad_s", g)?;
        positive("velocity bandwidth", velocity_rad_s)?;
        positive("ts_s", ts_s)?;
        p.validate()?;
        Ok(Self {
            motor: Eso::new(p.m1, p.b1, p.k, 1.0, g, velocity_rad_s, ts_s)?,
            link: Eso::new(p.m2, p.b2, p.k, 0.0, g, velocity_rad_s, ts_s)?,
            q_prev: [0.0; 2],
        })
    }
}

impl DisturbanceObserver for EncoderDob {
    fn reset(&mut self, x: &Vector4<f64>) {
        self.motor.s = SVector::from([x[0], x[1], 0.0, 0.0, 0.0]);
        self.link.s = SVector::from([x[2], x[3], 0.0, 0.0, 0.0]);
        self.q_prev = [x[0], x[2]];
    }

    fn update(&mut self, x: &Vector4<f64>, u_prev: f64) -> Estimate {
        // The other side's position over the last sample: the mean of its two ends (both measured).
        let q1m = 0.5 * (self.q_prev[0] + x[0]);
        let q2m = 0.5 * (self.q_prev[1] + x[2]);
        self.motor.update(x[0], nalgebra::Vector2::new(u_prev, q2m));
        self.link.update(x[2], nalgebra::Vector2::new(0.0, q1m));
        self.q_prev = [x[0], x[2]];
        let (m, l) = (&self.motor.s, &self.link.s);
        Estimate {
            matched: [m[2], m[3], m[4]],
            mismatched: [l[2], l[3], l[4]],
            velocity: Some([m[1], l[1]]),
        }
    }

    fn state_len(&self) -> usize {
        12
    }

    fn state(&self, out: &mut [f64]) {
        out[0..5].copy_from_slice(self.motor.s.as_slice());
        out[5..10].copy_from_slice(self.link.s.as_slice());
        out[10] = self.q_prev[0];
        out[11] = self.q_prev[1];
    }

    fn set_state(&mut self, s: &[f64]) {
        self.motor.s = SVector::from_column_slice(&s[0..5]);
        self.link.s = SVector::from_column_slice(&s[5..10]);
        self.q_prev = [s[10], s[11]];
    }
}

/// One of the observers, chosen at run time without boxing.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // one per controller; boxing would allocate
pub enum AnyObserver {
    /// See [`PaperDob`].
    Paper(PaperDob),
    /// See [`DigitalDob`].
    Digital(DigitalDob),
    /// See [`EncoderDob`].
    Encoder(EncoderDob),
}

impl AnyObserver {
    /// Builds the observer of the given kind; `velocity_rad_s` sets the kinematic poles of
    /// [`EncoderDob`] and is ignored by the others.
    pub fn new(
        kind: ObserverKind,
        p: &Params,
        g: f64,
        velocity_rad_s: f64,
        ts_s: f64,
    ) -> Result<Self, CoreError> {
        Ok(match kind {
            ObserverKind::Paper => AnyObserver::Paper(PaperDob::new(p, g, ts_s)?),
            ObserverKind::Digital => AnyObserver::Digital(DigitalDob::new(p, g, ts_s)?),
            ObserverKind::Encoder => {
                AnyObserver::Encoder(EncoderDob::new(p, g, velocity_rad_s, ts_s)?)
            }
        })
    }
    fn inner(&mut self) -> &mut dyn DisturbanceObserver {
        match self {
            AnyObserver::Paper(o) => o,
            AnyObserver::Digital(o) => o,
            AnyObserver::Encoder(o) => o,
        }
    }
    fn inner_ref(&self) -> &dyn DisturbanceObserver {
        match self {
            AnyObserver::Paper(o) => o,
            AnyObserver::Digital(o) => o,
            AnyObserver::Encoder(o) => o,
        }
    }
}

impl DisturbanceObserver for AnyObserver {
    fn reset(&mut self, x: &Vector4<f64>) {
        self.inner().reset(x)
    }
    /// A direct call per variant (not through `dyn`), so that the update inlines into the
    /// control step.
    #[inline]
    fn update(&mut self, x: &Vector4<f64>, u_prev: f64) -> Estimate {
        match self {
            AnyObserver::Paper(o) => o.update(x, u_prev),
            AnyObserver::Digital(o) => o.update(x, u_prev),
            AnyObserver::Encoder(o) => o.update(x, u_prev),
        }
    }
    fn state_len(&self) -> usize {
        self.inner_ref().state_len()
    }
    fn state(&self, out: &mut [f64]) {
        self.inner_ref().state(out)
    }
    fn set_state(&mut self, s: &[f64]) {
        self.inner().set_state(s)
    }
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;
    use alloc::vec;

    /// Drive the nominal discrete plant open loop with a known smooth disturbance and check that
    /// both observers converge to it (value and derivatives).
    fn converges(kind: ObserverKind, g: f64, tol: f64, dtol: f64) {
        let p = Params::paper();
        let ts = 5e-4;
        let d = p.discretize(ts).unwrap();
        let mut obs = AnyObserver::new(kind, &p, g, 1000.0, ts).unwrap();
        let mut x = Vector4::zeros();
        obs.reset(&x);
        // A slow ramp + sine on both sides (torques, N m).
        let dist = |t: f64| [1e-3 * (1.0 + t), 2e-3 * (2.0 * t).sin()];
        let ddist = |t: f64| [1e-3, 4e-3 * (2.0 * t).cos()];
        let mut est = Estimate::default();
        let n = 4000;
        for k in 0..n {
            let t = k as f64 * ts;
            let u = 0.01 * (5.0 * t).sin();
            // ZOH on d at the interval midpoint (the disturbance the exact model sees).
            let dm = dist(t + ts / 2.0);
            x = d.phi * x + d.gamma * u + d.gamma_d * nalgebra::Vector2::new(dm[0], dm[1]);
            est = obs.update(&x, u);
        }
        let t = n as f64 * ts;
        let want = dist(t);
        let dwant = ddist(t);
        assert!(
            (est.matched[0] - want[0]).abs() < tol,
            "{kind:?} matched {:?} vs {want:?}",
            est.matched
        );
        assert!(
            (est.mismatched[0] - want[1]).abs() < tol,
            "{kind:?} mis {:?} vs {want:?}",
            est.mismatched
        );
        assert!(
            (est.mismatched[1] - dwant[1]).abs() < dtol,
            "{kind:?} mis' {:?} vs {dwant:?}",
            est.mismatched
        );
    }

    /// The digital observer's update written with nalgebra's operators, as the paper's
    /// structure reads: measurement, then prediction and correction (the reference the folded
    /// [`DigitalDob::update`] must equal up to rounding).
    fn digital_update_matrix_form(
        design: &Design,
        o: &mut DigitalDob,
        x: &Vector4<f64>,
        u_prev: f64,
    ) -> Estimate {
        let Design {
            model,
            pinv,
            f,
            h,
            gain,
        } = design;
        let r = x - model.phi * o.x_prev - model.gamma * u_prev;
        let d = pinv * r;
        let mut est = [[0.0; 3]; 2];
        for (c, e) in est.iter_mut().enumerate() {
            let xi = Vector3::new(o.xi[0][c], o.xi[1][c], o.xi[2][c]);
            let pred = f * xi;
            let innov = d[c] - h.dot(&pred);
            let xi = pred + gain * innov;
            for i in 0..3 {
                o.xi[i][c] = xi[i];
                e[i] = xi[i];
            }
        }
        o.x_prev = *x;
        Estimate {
            matched: est[0],
            mismatched: est[1],
            velocity: None,
        }
    }

    /// The folded update against the matrix form, both driven by the same inputs (each keeps
    /// its own state): over long random runs at three bandwidths every estimate agrees to a
    /// relative 1e-12 of the run's largest estimate of that kind, and non-finite or signed-zero
    /// inputs give non-finite estimates in the same places.
    #[test]
    fn digital_update_is_the_matrix_form() {
        let p = Params::paper();
        let specials = [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            3.0,
            -2.5e6,
            f64::INFINITY,
            f64::NAN,
        ];
        let mut rng = crate::rng::Rng::new(7);
        let flat = |e: &Estimate| {
            let mut v = [0.0; 6];
            v[..3].copy_from_slice(&e.matched);
            v[3..].copy_from_slice(&e.mismatched);
            v
        };
        for g in [200.0, 700.0, 1500.0] {
            let design = Design::new(&p, g, 5e-4).unwrap();
            let mut a = DigitalDob::new(&p, g, 5e-4).unwrap();
            let mut b = a;
            a.reset(&Vector4::zeros());
            b.reset(&Vector4::zeros());
            let mut pairs = vec![];
            for k in 0..9000 {
                let special = k % 500 < 3;
                let pick = |i: usize| specials[(k * 7 + i * 3) % specials.len()];
                let x = if special {
                    Vector4::new(pick(0), pick(1), pick(2), pick(3))
                } else {
                    Vector4::from_fn(|_, _| 1e-2 * rng.normal())
                };
                let u = if k % 500 == 1 {
                    pick(4)
                } else {
                    1e-3 * rng.normal()
                };
                let ea = flat(&a.update(&x, u));
                let eb = flat(&digital_update_matrix_form(&design, &mut b, &x, u));
                for i in 0..6 {
                    assert_eq!(
                        ea[i].is_finite(),
                        eb[i].is_finite(),
                        "g {g} step {k} estimate {i}: {} vs {}",
                        ea[i],
                        eb[i]
                    );
                }
                if !special && k % 500 > 10 {
                    pairs.push((ea, eb));
                }
                if k % 500 == 2 {
                    // Leave the excursion behind: both restart alike.
                    a.reset(&Vector4::zeros());
                    b.reset(&Vector4::zeros());
                }
            }
            for i in 0..6 {
                let scale = pairs.iter().map(|(_, b)| b[i].abs()).fold(0.0, f64::max);
                assert!(scale > 0.0);
                for (ea, eb) in &pairs {
                    let rel = (ea[i] - eb[i]).abs() / scale;
                    assert!(
                        rel <= 1e-12,
                        "g {g} estimate {i}: {} vs {} (scale {scale})",
                        ea[i],
                        eb[i]
                    );
                }
            }
        }
    }

    #[test]
    fn paper_observer_tracks_a_known_disturbance() {
        // The ZOH on A x + b u makes the paper's form less exact between samples.
        converges(ObserverKind::Paper, 200.0, 2e-4, f64::INFINITY);
    }

    #[test]
    fn digital_observer_tracks_a_known_disturbance() {
        converges(ObserverKind::Digital, 200.0, 2e-5, 5e-3);
        converges(ObserverKind::Digital, 750.0, 2e-5, 5e-3);
    }

    #[test]
    fn encoder_observer_tracks_a_known_disturbance_from_positions_only() {
        converges(ObserverKind::Encoder, 200.0, 2e-5, 5e-3);
        converges(ObserverKind::Encoder, 750.0, 2e-5, 5e-3);
    }

    #[test]
    fn state_round_trips() {
        let p = Params::paper();
        for kind in [
            ObserverKind::Paper,
            ObserverKind::Digital,
            ObserverKind::Encoder,
        ] {
            let mut o = AnyObserver::new(kind, &p, 300.0, 1000.0, 5e-4).unwrap();
            o.reset(&Vector4::new(0.1, 0.2, 0.3, 0.4));
            o.update(&Vector4::new(0.2, 0.1, 0.0, 0.5), 0.01);
            let mut s = vec![0.0; o.state_len()];
            o.state(&mut s);
            let mut o2 = AnyObserver::new(kind, &p, 300.0, 1000.0, 5e-4).unwrap();
            o2.set_state(&s);
            assert_eq!(o, o2);
        }
    }

    #[test]
    fn estimate_bandwidth_is_about_four_times_g() {
        let r = estimate_bandwidth_3db(700.0) / 700.0;
        assert!((r - 3.90).abs() < 0.01, "{r}");
        assert!(
            AnyObserver::new(ObserverKind::Paper, &Params::paper(), -1.0, 1000.0, 5e-4).is_err()
        );
    }
}
