//! Friction laws of the truth plant and their tables for the integrator.

#[cfg(doc)]
use super::TruthPlant;
use crate::error::{CoreError, Field};
use alloc::vec::Vec;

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
pub(super) const FRICTION_TABLE_MAX_NODES: usize = 8192;

/// A [`Friction`] law tabulated for the integrator: value and slope at nodes `v_i = i dv`
/// (`dv = min(v_eps, vs) / 32`) up to where the law is constant (`|v| >= max(19.1 v_eps, 6.33
/// vs)`: tanh is 1 and the Gaussian below e^-40 there), cubic Hermite in between. No
/// transcendental call per evaluation; the interpolant agrees with the law to ~1e-8 of its
/// level (`plant::tests::friction_table_matches_the_law`), and the slope it returns is the
/// interpolant's own derivative, so the integrator's Jacobian is consistent with it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct FrictionTable {
    pub(super) law: Friction,
    /// `1 / dv`.
    pub(super) inv_dv: f64,
    /// `cubics.len()` as f64: the bound checked before the index conversion.
    pub(super) len_f64: f64,
    /// Level of the smooth part `g = f - bv v` beyond the table.
    pub(super) level: f64,
    /// Per interval `[v_i, v_i+1]` the cubic `g = c0 + c1 t + c2 t^2 + c3 t^3`, `t = v/dv - i`
    /// (Hermite through value and slope at both ends); empty: no table (see `smooth`).
    pub(super) cubics: Vec<[f64; 4]>,
}

impl FrictionTable {
    /// No table: [`FrictionTable::eval`] evaluates the law.
    pub(super) fn direct(law: &Friction) -> Self {
        FrictionTable {
            law: *law,
            inv_dv: 0.0,
            len_f64: 0.0,
            level: 0.0,
            cubics: Vec::new(),
        }
    }

    pub(super) fn new(law: &Friction) -> Self {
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
    pub(super) fn eval(&self, v: f64) -> (f64, f64) {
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
    pub(super) fn smooth(&self, v: f64) -> (f64, f64) {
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
pub(super) fn odd(g: f64, v: f64) -> f64 {
    if v < 0.0 {
        -g
    } else {
        g
    }
}
