//! Reference generators. Each supplies the value and its first four time derivatives, which the
//! flatness references (eq. 31-38) need. Evaluation is a pure function of time and never allocates.

use crate::error::{CoreError, Field, Rule};
use alloc::vec::Vec;
use core::f64::consts::PI;

/// Most components a [`Reference::Multisine`] may have (bounds the work of one sample).
pub const MAX_MULTISINE_COMPONENTS: usize = 1000;

/// Value and derivatives `[r, r', r'', r''', r'''']` at one instant.
pub type Derivatives = [f64; 5];

/// A reference signal (rad in position mode, N m in force mode).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum Reference {
    /// A constant.
    Constant {
        /// Value (rad or N m).
        value: f64,
    },
    /// A step of `amplitude` at `t0_s` through the 4th-order prefilter `w^4/(s+w)^4`.
    Step {
        /// Step time, s.
        t0_s: f64,
        /// Step size (rad or N m).
        amplitude: f64,
        /// Prefilter bandwidth w, rad/s.
        prefilter_rad_s: f64,
    },
    /// A sequence of absolute levels, each reached through the 4th-order prefilter.
    Staircase {
        /// `[time_s, level]` pairs, times increasing; the level before the first time is 0.
        steps: Vec<[f64; 2]>,
        /// Prefilter bandwidth w, rad/s.
        prefilter_rad_s: f64,
    },
    /// `offset + amplitude sin(2 pi f (t - t0))` from `t0_s`, faded in with a C4-smooth envelope
    /// over `fade_in_s` so that all four derivatives stay continuous.
    Sine {
        /// Start time, s.
        t0_s: f64,
        /// Amplitude (rad or N m).
        amplitude: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Constant offset added from t = 0 (rad or N m).
        #[cfg_attr(feature = "serde", serde(default))]
        offset: f64,
        /// Fade-in duration, s (0 = start abruptly).
        #[cfg_attr(feature = "serde", serde(default))]
        fade_in_s: f64,
    },
    /// A linear chirp `amplitude sin(2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)))`, `tau = t - t0`,
    /// over `duration_s`, faded in and out like [`Reference::Sine`].
    Chirp {
        /// Start time, s.
        t0_s: f64,
        /// Amplitude (rad or N m).
        amplitude: f64,
        /// Start frequency, Hz.
        f0_hz: f64,
        /// End frequency, Hz.
        f1_hz: f64,
        /// Sweep duration, s.
        duration_s: f64,
        /// Fade-in duration, s.
        #[cfg_attr(feature = "serde", serde(default))]
        fade_in_s: f64,
    },
    /// A periodic multisine from `t0_s`, faded in like [`Reference::Sine`]:
    /// `sum_i a_i sin(2 pi h_i (t - t0) / period_s + phi_i)` with `components[i] = [h_i, a_i,
    /// phi_i]` (integer harmonic, amplitude, phase in rad). The identification experiment's
    /// excitation (`sea identify design`): every component repeats exactly each period, so the
    /// frequency response is read at the excited harmonics without leakage.
    Multisine {
        /// Start time, s.
        t0_s: f64,
        /// Period, s (the frequency resolution is 1 / period_s).
        period_s: f64,
        /// `[harmonic, amplitude, phase_rad]` per component; harmonics are positive integers.
        components: Vec<[f64; 3]>,
        /// Fade-in duration, s.
        #[cfg_attr(feature = "serde", serde(default))]
        fade_in_s: f64,
    },
    /// The sum of several references.
    Sum {
        /// The parts.
        parts: Vec<Reference>,
    },
}

/// Erlang-4 step response of `w^4/(s+w)^4` and its four derivatives at `tau` (tau >= 0).
#[inline]
fn filtered_step(tau: f64, w: f64) -> Derivatives {
    if tau <= 0.0 {
        return [0.0; 5];
    }
    let x = w * tau;
    let e = crate::math::exp(-x);
    let w4 = crate::math::powi(w, 4);
    let t2 = tau * tau;
    let t3 = t2 * tau;
    [
        1.0 - e * (1.0 + x + x * x / 2.0 + x * x * x / 6.0),
        w4 * t3 / 6.0 * e,
        w4 * e * (t2 / 2.0 - w * t3 / 6.0),
        w4 * e * (tau - w * t2 + w * w * t3 / 6.0),
        w4 * e * (1.0 - 3.0 * x + 1.5 * x * x - x * x * x / 6.0),
    ]
}

/// C4-smooth 0 -> 1 envelope over `[0, t]` (degree-9 smoothstep) and its derivatives.
fn envelope(tau: f64, t: f64) -> Derivatives {
    if t <= 0.0 || tau >= t {
        return if tau >= 0.0 {
            [1.0, 0.0, 0.0, 0.0, 0.0]
        } else {
            [0.0; 5]
        };
    }
    if tau <= 0.0 {
        return [0.0; 5];
    }
    // s(x) = x^5 (126 - 420 x + 540 x^2 - 315 x^3 + 70 x^4)
    let c = [0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0];
    let x = tau / t;
    let mut out = [0.0; 5];
    for (d, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for (n, &cn) in c.iter().enumerate().skip(d) {
            let mut f = 1.0;
            for j in 0..d {
                f *= (n - j) as f64;
            }
            acc += cn * f * crate::math::powi(x, (n - d) as i32);
        }
        *o = acc / crate::math::powi(t, d as i32);
    }
    out
}

/// Leibniz rule: derivatives of a product.
fn product(a: &Derivatives, b: &Derivatives) -> Derivatives {
    const BINOM: [[f64; 5]; 5] = [
        [1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0],
    ];
    let mut out = [0.0; 5];
    for n in 0..5 {
        for k in 0..=n {
            out[n] += BINOM[n][k] * a[k] * b[n - k];
        }
    }
    out
}

fn sine_derivs(amp: f64, w: f64, phase: f64) -> Derivatives {
    let (s, c) = crate::math::sin_cos(phase);
    [
        amp * s,
        amp * w * c,
        -amp * w * w * s,
        -amp * crate::math::powi(w, 3) * c,
        amp * crate::math::powi(w, 4) * s,
    ]
}

/// A field of a reference, as its errors name it.
const fn field(name: &'static str) -> Field {
    Field::new("reference", name)
}

impl Reference {
    /// Value and derivatives at time `t_s`.
    ///
    /// A step (most scenarios' reference) is evaluated here, inline in the caller's loop; the
    /// other kinds in `eval_other` (one large function, whose set-up a step would
    /// otherwise pay every sample).
    #[inline]
    pub fn eval(&self, t_s: f64) -> Derivatives {
        match self {
            Reference::Step {
                t0_s,
                amplitude,
                prefilter_rad_s,
            } => filtered_step(t_s - t0_s, *prefilter_rad_s).map(|v| v * amplitude),
            _ => self.eval_other(t_s),
        }
    }

    /// [`Reference::eval`] of every kind but a step.
    fn eval_other(&self, t_s: f64) -> Derivatives {
        match self {
            Reference::Constant { value } => [*value, 0.0, 0.0, 0.0, 0.0],
            Reference::Step { .. } => self.eval(t_s),
            Reference::Staircase {
                steps,
                prefilter_rad_s,
            } => {
                let mut out = [0.0; 5];
                let mut prev = 0.0;
                for [t0, level] in steps {
                    if t_s <= *t0 {
                        break;
                    }
                    let f = filtered_step(t_s - t0, *prefilter_rad_s);
                    for i in 0..5 {
                        out[i] += (level - prev) * f[i];
                    }
                    prev = *level;
                }
                out
            }
            Reference::Sine {
                t0_s,
                amplitude,
                frequency_hz,
                offset,
                fade_in_s,
            } => {
                let tau = t_s - t0_s;
                let mut out = if tau <= 0.0 {
                    [0.0; 5]
                } else {
                    let w = 2.0 * PI * frequency_hz;
                    product(
                        &envelope(tau, *fade_in_s),
                        &sine_derivs(*amplitude, w, w * tau),
                    )
                };
                out[0] += offset;
                out
            }
            Reference::Chirp {
                t0_s,
                amplitude,
                f0_hz,
                f1_hz,
                duration_s,
                fade_in_s,
            } => {
                let tau = t_s - t0_s;
                if tau <= 0.0 || tau >= *duration_s {
                    return [0.0; 5];
                }
                // phase(tau) = 2 pi (f0 tau + c tau^2 / 2), c = (f1 - f0)/T
                let c = (f1_hz - f0_hz) / duration_s;
                let ph = [
                    2.0 * PI * (f0_hz * tau + c * tau * tau / 2.0),
                    2.0 * PI * (f0_hz + c * tau),
                    2.0 * PI * c,
                ];
                // Faa di Bruno for sin(phase) up to the 4th derivative (phase''' = 0).
                let (s, co) = crate::math::sin_cos(ph[0]);
                let (p1, p2) = (ph[1], ph[2]);
                let sin_d = [
                    s,
                    co * p1,
                    -s * p1 * p1 + co * p2,
                    -co * crate::math::powi(p1, 3) - 3.0 * s * p1 * p2,
                    s * crate::math::powi(p1, 4) - 6.0 * co * p1 * p1 * p2 - 3.0 * s * p2 * p2,
                ];
                let fade_in = envelope(tau, *fade_in_s);
                let fade_out = envelope(duration_s - tau, *fade_in_s);
                // d/dt of fade_out(T - tau) flips the sign of odd derivatives.
                let fade_out = [
                    fade_out[0],
                    -fade_out[1],
                    fade_out[2],
                    -fade_out[3],
                    fade_out[4],
                ];
                let env = product(&fade_in, &fade_out);
                product(&env, &sin_d.map(|v| v * amplitude))
            }
            Reference::Multisine {
                t0_s,
                period_s,
                components,
                fade_in_s,
            } => {
                let tau = t_s - t0_s;
                if tau <= 0.0 {
                    return [0.0; 5];
                }
                let mut sum = [0.0; 5];
                for [h, a, phi] in components {
                    let w = 2.0 * PI * h / period_s;
                    let v = sine_derivs(*a, w, w * tau + phi);
                    for i in 0..5 {
                        sum[i] += v[i];
                    }
                }
                product(&envelope(tau, *fade_in_s), &sum)
            }
            Reference::Sum { parts } => {
                let mut out = [0.0; 5];
                for p in parts {
                    let v = p.eval(t_s);
                    for i in 0..5 {
                        out[i] += v[i];
                    }
                }
                out
            }
        }
    }

    /// Checks every number; errors name the field in scope `reference` (the experiment loader
    /// places it in the file, e.g. `reference.parts[1].t0_s`; a part of a sum is not numbered).
    pub fn validate(&self) -> Result<(), CoreError> {
        match self {
            Reference::Constant { value } => {
                field("value").finite(*value)?;
            }
            Reference::Step {
                t0_s,
                amplitude,
                prefilter_rad_s,
            } => {
                field("t0_s").non_negative(*t0_s)?;
                field("amplitude").finite(*amplitude)?;
                field("prefilter_rad_s").positive(*prefilter_rad_s)?;
            }
            Reference::Staircase {
                steps,
                prefilter_rad_s,
            } => {
                field("prefilter_rad_s").positive(*prefilter_rad_s)?;
                let mut last = f64::NEG_INFINITY;
                for (i, [t, level]) in steps.iter().enumerate() {
                    let step = |name| field(name).in_item("steps", i);
                    step("time_s").non_negative(*t)?;
                    step("level").finite(*level)?;
                    if *t <= last {
                        return Err(step("time_s").refuse(Rule::Is("must increase"), *t));
                    }
                    last = *t;
                }
            }
            Reference::Sine {
                t0_s,
                amplitude,
                frequency_hz,
                offset,
                fade_in_s,
            } => {
                field("t0_s").non_negative(*t0_s)?;
                field("amplitude").finite(*amplitude)?;
                field("frequency_hz").positive(*frequency_hz)?;
                field("offset").finite(*offset)?;
                field("fade_in_s").non_negative(*fade_in_s)?;
            }
            Reference::Chirp {
                t0_s,
                amplitude,
                f0_hz,
                f1_hz,
                duration_s,
                fade_in_s,
            } => {
                field("t0_s").non_negative(*t0_s)?;
                field("amplitude").finite(*amplitude)?;
                field("f0_hz").positive(*f0_hz)?;
                field("f1_hz").positive(*f1_hz)?;
                field("duration_s").positive(*duration_s)?;
                field("fade_in_s").non_negative(*fade_in_s)?;
                if 2.0 * fade_in_s > *duration_s {
                    return Err(field("fade_in_s")
                        .refuse(Rule::Is("must be at most half of duration_s"), *fade_in_s));
                }
            }
            Reference::Multisine {
                t0_s,
                period_s,
                components,
                fade_in_s,
            } => {
                field("t0_s").non_negative(*t0_s)?;
                field("period_s").positive(*period_s)?;
                field("fade_in_s").non_negative(*fade_in_s)?;
                if components.is_empty() || components.len() > MAX_MULTISINE_COMPONENTS {
                    return Err(field("components").refuse(
                        Rule::Is("must have 1..=1000 components"),
                        components.len() as f64,
                    ));
                }
                for (i, [h, a, phi]) in components.iter().enumerate() {
                    let component = |name| field(name).in_item("components", i);
                    component("harmonic").positive(*h)?;
                    if *h != libm::round(*h) || *h > 1e6 {
                        return Err(component("harmonic")
                            .refuse(Rule::Is("must be a whole number at most 1e6"), *h));
                    }
                    component("amplitude").finite(*a)?;
                    component("phase_rad").finite(*phi)?;
                }
            }
            Reference::Sum { parts } => {
                for p in parts {
                    p.validate()?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    /// Every derivative must be the numerical derivative of the one below it.
    fn check_derivatives(r: &Reference, times: &[f64]) {
        let h = 1e-6;
        for &t in times {
            let a = r.eval(t - h);
            let b = r.eval(t + h);
            let c = r.eval(t);
            for d in 0..4 {
                let num = (b[d] - a[d]) / (2.0 * h);
                let scale = c[d + 1].abs().max(1e-3 * r.eval(t)[0].abs().max(1.0));
                assert!(
                    (num - c[d + 1]).abs() <= 1e-4 * scale.max(1.0),
                    "{r:?} t={t} d={d}: {num} vs {}",
                    c[d + 1]
                );
            }
        }
    }

    #[test]
    fn derivatives_are_consistent() {
        let cases = vec![
            Reference::Step {
                t0_s: 1.0,
                amplitude: 0.32,
                prefilter_rad_s: 40.0,
            },
            Reference::Staircase {
                steps: vec![[1.0, 0.5], [2.0, -0.25]],
                prefilter_rad_s: 30.0,
            },
            Reference::Sine {
                t0_s: 0.5,
                amplitude: 0.16,
                frequency_hz: 1.0,
                offset: 0.1,
                fade_in_s: 0.3,
            },
            Reference::Chirp {
                t0_s: 0.2,
                amplitude: 0.1,
                f0_hz: 0.5,
                f1_hz: 3.0,
                duration_s: 2.0,
                fade_in_s: 0.2,
            },
            Reference::Multisine {
                t0_s: 0.1,
                period_s: 2.0,
                components: vec![[1.0, 0.1, 0.3], [3.0, 0.05, -1.0], [7.0, 0.01, 2.0]],
                fade_in_s: 0.5,
            },
        ];
        for r in &cases {
            check_derivatives(r, &[0.3, 0.6, 1.05, 1.3, 1.7, 2.05, 2.1, 2.5]);
        }
        let sum = Reference::Sum { parts: cases };
        check_derivatives(&sum, &[0.6, 1.3]);
    }

    #[test]
    fn step_settles_and_envelope_is_smooth_at_its_ends() {
        let r = Reference::Step {
            t0_s: 0.0,
            amplitude: 2.0,
            prefilter_rad_s: 50.0,
        };
        let v = r.eval(2.0);
        assert!((v[0] - 2.0).abs() < 1e-12 && v[1].abs() < 1e-12);
        assert_eq!(r.eval(-1.0), [0.0; 5]);
        let e0 = envelope(1e-9, 1.0);
        let e1 = envelope(1.0 - 1e-9, 1.0);
        for d in 1..5 {
            assert!(e0[d].abs() < 1e-4 && e1[d].abs() < 1e-4, "{e0:?} {e1:?}");
        }
        assert!(Reference::Sine {
            t0_s: 0.0,
            amplitude: 1.0,
            frequency_hz: -1.0,
            offset: 0.0,
            fade_in_s: 0.0
        }
        .validate()
        .is_err());
    }
}
