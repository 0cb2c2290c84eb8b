//! Step 1 of the paper: state-feedback gains by Ackermann pole placement, done in a scaled,
//! balanced coordinate system so that the badly scaled SEA model (entries from 1e-2 to 6e4) does
//! not lose digits; the controllability matrix is solved by LU, never inverted.

use crate::error::{CoreError, Field, Rule};
use alloc::{vec, vec::Vec};
use nalgebra::{Complex, DMatrix, DVector, SMatrix, SVector};

/// A closed-loop pole, rad/s in continuous time (or a point of the z-plane for discrete designs).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "serde", serde(from = "PoleRepr", into = "PoleRepr"))]
#[cfg_attr(feature = "schema", schemars(with = "PoleRepr"))]
pub struct Pole {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// Serialised form of a pole: a bare number for a real pole, `{"re": .., "im": ..}` otherwise.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(untagged)]
enum PoleRepr {
    Real(f64),
    Complex { re: f64, im: f64 },
}

#[cfg(feature = "serde")]
impl From<PoleRepr> for Pole {
    fn from(r: PoleRepr) -> Self {
        match r {
            PoleRepr::Real(re) => Pole::real(re),
            PoleRepr::Complex { re, im } => Pole { re, im },
        }
    }
}

#[cfg(feature = "serde")]
impl From<Pole> for PoleRepr {
    fn from(p: Pole) -> Self {
        if p.im == 0.0 {
            PoleRepr::Real(p.re)
        } else {
            PoleRepr::Complex { re: p.re, im: p.im }
        }
    }
}

impl Pole {
    /// A real pole.
    pub const fn real(re: f64) -> Self {
        Self { re, im: 0.0 }
    }
    /// The pole as a complex number.
    pub fn c(&self) -> Complex<f64> {
        Complex::new(self.re, self.im)
    }
    /// |p|, by `libm`'s `hypot` on every target (`Complex::norm` would use the platform's).
    pub fn magnitude(&self) -> f64 {
        crate::math::hypot(self.re, self.im)
    }
}

impl core::fmt::Display for Pole {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.im == 0.0 {
            write!(f, "{}", self.re)
        } else {
            write!(f, "{}{:+}j", self.re, self.im)
        }
    }
}

/// Checks a continuous-time pole set: finite, strictly negative real parts, conjugate-closed.
pub fn validate_continuous_poles(poles: &[Pole]) -> Result<(), CoreError> {
    for (i, p) in poles.iter().enumerate() {
        let pole = Field::top("").in_item("poles", i);
        pole.finite(p.re)?;
        pole.finite(p.im)?;
        if p.re >= 0.0 {
            return Err(pole.refuse(Rule::Is("must be negative"), p.re));
        }
    }
    monic_poly(poles).map(|_| ())
}

/// Coefficients `[c0, c1, .., c_{n-1}, 1]` of `prod (s - p_i)`; `Err` unless conjugate-closed.
pub fn monic_poly(poles: &[Pole]) -> Result<Vec<f64>, CoreError> {
    let mut c = vec![Complex::new(1.0, 0.0)];
    let scale = poles.iter().map(|p| p.magnitude()).fold(1.0, f64::max);
    for p in poles {
        let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i + 1] += *ci;
            next[i] -= *ci * p.c();
        }
        c = next;
    }
    let n = poles.len() as i32;
    let mut out = Vec::with_capacity(c.len());
    for (i, ci) in c.iter().enumerate() {
        let mag = crate::math::powi(scale, n - i as i32);
        if ci.im.abs() > 1e-9 * mag {
            return Err(CoreError::NotConjugate);
        }
        out.push(ci.re);
    }
    Ok(out)
}

/// Ackermann's formula for `eig(A - b K) = poles`, any order, careful scaling.
///
/// `time_scale` divides the system and the poles (eigenvalues scale linearly) so that the
/// characteristic polynomial's coefficients stay near 1; pass 1 for a discrete design.
pub fn acker_dyn(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    poles: &[Pole],
    time_scale: f64,
) -> Result<DVector<f64>, CoreError> {
    let n = a.nrows();
    if poles.len() != n {
        return Err(CoreError::PoleCount {
            expected: n,
            got: poles.len(),
        });
    }
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(CoreError::NotFinite {
            what: "model",
            value: f64::NAN,
        });
    }
    for p in poles {
        crate::error::finite("pole", p.re)?;
        crate::error::finite("pole", p.im)?;
    }
    let s = crate::error::positive("time_scale", time_scale)?;
    let scaled: Vec<Pole> = poles
        .iter()
        .map(|p| Pole {
            re: p.re / s,
            im: p.im / s,
        })
        .collect();
    let coeffs = monic_poly(&scaled)?;
    let d = crate::linalg::balance(&(a / s));
    let dinv = d.map(|v| 1.0 / v);
    let at = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[j] * dinv[i] / s);
    let bt = DVector::from_fn(n, |i, _| b[i] * dinv[i] / s);
    // Controllability matrix, column-normalised.
    let mut ctrb = DMatrix::zeros(n, n);
    let mut col = bt.clone();
    let mut colscale = DVector::zeros(n);
    for j in 0..n {
        let nrm = col.norm();
        if nrm == 0.0 || !nrm.is_finite() {
            return Err(CoreError::Uncontrollable { rcond: 0.0 });
        }
        colscale[j] = nrm;
        ctrb.set_column(j, &(&col / nrm));
        col = &at * col;
    }
    let sv = ctrb.clone().svd(false, false).singular_values;
    let rcond = sv.min() / sv.max();
    if rcond.is_nan() || rcond <= 1e-12 {
        return Err(CoreError::Uncontrollable { rcond });
    }
    // w^T = e_n^T Ct^-1, with Ct = M S^-1  =>  w = s_n * (M^T)^-1 e_n.
    let mut en = DVector::zeros(n);
    en[n - 1] = 1.0;
    let lu = ctrb.transpose().full_piv_lu();
    let w = lu
        .solve(&en)
        .ok_or(CoreError::Numerical("controllability LU"))?
        / colscale[n - 1];
    // phi(At) by Horner.
    let mut phi = DMatrix::identity(n, n) * coeffs[n];
    for c in coeffs[..n].iter().rev() {
        phi = &at * phi + DMatrix::identity(n, n) * *c;
    }
    let kt = phi.transpose() * w;
    let k = DVector::from_fn(n, |i, _| kt[i] * dinv[i]);
    if k.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::Numerical("gain is not finite"));
    }
    Ok(k)
}

fn to_dyn<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
) -> (DMatrix<f64>, DVector<f64>) {
    (
        DMatrix::from_fn(N, N, |i, j| a[(i, j)]),
        DVector::from_fn(N, |i, _| b[i]),
    )
}

/// The paper's design: continuous-time Ackermann, `eig(A - b K) = poles`; poles must be stable.
pub fn acker_continuous<const N: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SVector<f64, N>,
    poles: &[Pole],
) -> Result<SVector<f64, N>, CoreError> {
    validate_continuous_poles(poles)?;
    let (ad, bd) = to_dyn(a, b);
    let scale = poles.iter().map(|p| p.magnitude()).fold(0.0, f64::max);
    let k = acker_dyn(&ad, &bd, poles, scale)?;
    Ok(SVector::from_fn(|i, _| k[i]))
}

/// Discrete design: places `exp(p ts)` as eigenvalues of `Phi - Gamma K` on the ZOH model, so the
/// sampled loop has exactly the requested continuous-time poles.
pub fn acker_discrete<const N: usize>(
    phi: &SMatrix<f64, N, N>,
    gamma: &SVector<f64, N>,
    poles: &[Pole],
    ts_s: f64,
) -> Result<SVector<f64, N>, CoreError> {
    validate_continuous_poles(poles)?;
    let z: Vec<Pole> = poles
        .iter()
        .map(|p| {
            let r = crate::math::exp(p.re * ts_s);
            let (s, c) = crate::math::sin_cos(p.im * ts_s);
            Pole {
                re: r * c,
                im: r * s,
            }
        })
        .collect();
    let (ad, bd) = to_dyn(phi, gamma);
    let k = acker_dyn(&ad, &bd, &z, 1.0)?;
    Ok(SVector::from_fn(|i, _| k[i]))
}

/// Observer gain by duality: `eig(F - L H F) = z_poles` for the predictor-corrector
/// `x+ = F x + L (y - H F x)`. Poles are z-plane points.
pub fn observer_gain_discrete(
    f: &DMatrix<f64>,
    h: &DVector<f64>,
    z_poles: &[Pole],
) -> Result<DVector<f64>, CoreError> {
    let hf = f.transpose() * h;
    acker_dyn(&f.transpose(), &hf, z_poles, 1.0)
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;
    use crate::linalg::eigenvalues;
    use crate::model::Params;
    use alloc::string::ToString;

    fn placed(
        a: &nalgebra::Matrix4<f64>,
        b: &nalgebra::Vector4<f64>,
        k: &nalgebra::Vector4<f64>,
    ) -> Vec<Complex<f64>> {
        let cl = a - b * k.transpose();
        eigenvalues(&DMatrix::from_fn(4, 4, |i, j| cl[(i, j)])).unwrap()
    }

    const PAPER: [([f64; 4], [f64; 4]); 4] = [
        (
            [-100.0, -100.0, -100.0, -100.0],
            [-0.1056, 0.0007, 0.1119, -0.0006],
        ),
        (
            [-50.0, -50.0, -50.0, -50.0],
            [-0.1936, 0.0003, 0.1940, -0.0003],
        ),
        (
            [-75.0, -75.0, -100.0, -100.0],
            [-0.1345, 0.0006, 0.1380, -0.0006],
        ),
        (
            [-120.0, -120.0, -125.0, -125.0],
            [-0.0445, 0.0009, 0.0587, -0.0006],
        ),
    ];

    #[test]
    fn reproduces_the_papers_four_gain_vectors_to_four_decimals() {
        let p = Params::paper();
        for (poles, printed) in PAPER {
            let poles: Vec<Pole> = poles.iter().map(|&r| Pole::real(r)).collect();
            let k = acker_continuous(&p.a(), &p.b(), &poles).unwrap();
            for i in 0..4 {
                let rounded = (k[i] * 1e4).round() / 1e4;
                assert_eq!(rounded, printed[i], "poles {poles:?}: K[{i}] = {}", k[i]);
            }
        }
    }

    #[test]
    fn closed_loop_eigenvalues_come_back() {
        let p = Params::paper();
        let cases: Vec<Vec<Pole>> = vec![
            vec![Pole::real(-100.0); 4],
            vec![
                Pole::real(-75.0),
                Pole::real(-75.0),
                Pole::real(-100.0),
                Pole::real(-100.0),
            ],
            vec![
                Pole {
                    re: -80.0,
                    im: 60.0,
                },
                Pole {
                    re: -80.0,
                    im: -60.0,
                },
                Pole::real(-300.0),
                Pole::real(-40.0),
            ],
        ];
        for poles in cases {
            let k = acker_continuous(&p.a(), &p.b(), &poles).unwrap();
            let ev = placed(&p.a(), &p.b(), &k);
            let mut want: Vec<Complex<f64>> = poles.iter().map(|p| p.c()).collect();
            want.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
            // Repeated poles are sensitive (error ~ eps^(1/m)); distinct ones must be tight.
            let tol = if poles.windows(2).all(|w| w[0] != w[1]) {
                1e-6
            } else {
                1e-2
            };
            for (e, w) in ev.iter().zip(&want) {
                assert!((e - w).norm() / w.norm() < tol, "{ev:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn discrete_design_places_the_sampled_poles() {
        let p = Params::paper();
        let d = p.discretize(5e-4).unwrap();
        let poles = [
            Pole::real(-75.0),
            Pole::real(-80.0),
            Pole::real(-100.0),
            Pole::real(-120.0),
        ];
        let k = acker_discrete(&d.phi, &d.gamma, &poles, 5e-4).unwrap();
        let ev = placed(&d.phi, &d.gamma, &k);
        let mut want: Vec<f64> = poles.iter().map(|p| (p.re * 5e-4).exp()).collect();
        want.sort_by(f64::total_cmp);
        for (e, w) in ev.iter().zip(&want) {
            assert!(
                (e.re - w).abs() < 1e-8 && e.im.abs() < 1e-8,
                "{ev:?} vs {want:?}"
            );
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let p = Params::paper();
        let (a, b) = (p.a(), p.b());
        let bad: Vec<(Vec<Pole>, &str)> = vec![
            (vec![Pole::real(50.0); 4], "negative"),
            (vec![Pole::real(0.0); 4], "negative"),
            (vec![Pole::real(f64::NAN); 4], "finite"),
            (vec![Pole::real(-1.0); 3], "expected 4"),
            (
                vec![
                    Pole { re: -1.0, im: 1.0 },
                    Pole::real(-1.0),
                    Pole::real(-2.0),
                    Pole::real(-3.0),
                ],
                "conjugate",
            ),
        ];
        for (poles, msg) in bad {
            let e = acker_continuous(&a, &b, &poles).unwrap_err();
            assert!(e.to_string().contains(msg), "{e}");
        }
        // Uncontrollable: input that does not reach the link side.
        let a2 = nalgebra::Matrix4::<f64>::identity() * -1.0;
        let e = acker_continuous(&a2, &b, &[Pole::real(-1.0); 4]).unwrap_err();
        assert!(matches!(e, CoreError::Uncontrollable { .. }), "{e}");
    }
}
