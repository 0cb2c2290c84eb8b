//! Transcendental functions from the pure-Rust `libm`, so that native and WebAssembly builds give
//! the same bits: the standard library forwards `exp`, `sin`, `tanh`, ... to the platform's math
//! library, whose last-bit rounding differs between targets. Used by everything that shapes a
//! run's numbers (designs, references, plant, noise).

/// e^x.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}
/// Natural logarithm.
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}
/// Sine.
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}
/// Cosine.
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}
/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}
/// Hyperbolic tangent.
#[inline]
pub fn tanh(x: f64) -> f64 {
    libm::tanh(x)
}
/// e^x - 1, accurate near 0.
#[inline]
pub fn expm1(x: f64) -> f64 {
    libm::expm1(x)
}
/// `sqrt(x^2 + y^2)` without undue overflow (the modulus of `x + jy`).
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}
/// Four-quadrant arctangent of `y / x`, in `(-pi, pi]` (the argument of `x + jy`).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}
/// Base-2 logarithm.
#[inline]
pub fn log2(x: f64) -> f64 {
    libm::log2(x)
}
/// Square root (correctly rounded by IEEE 754 in `libm` and in `std`, so the same bits as
/// `f64::sqrt`).
#[inline]
pub fn sqrt(x: f64) -> f64 {
    libm::sqrt(x)
}
/// Absolute value.
#[inline]
pub fn abs(x: f64) -> f64 {
    libm::fabs(x)
}
/// x^y.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}
/// Rounds half away from zero (exact, same bits as `f64::round` and `libm::round`, which
/// costs ~48 instructions on x86-64 without SSE4.1; this is a truncating conversion and two
/// compares). Below 2^52 the truncation `t` is exact, `x - t` is exact (same sign, |x - t| < 1,
/// a multiple of x's ulp), and the sign of `x` is restored so that -0.4 gives -0.0 as libm
/// does; at or beyond 2^52 (and for infinities and NaN) `x` is already integral and is
/// returned as it is (`math::tests::round_and_ceil_match_libm_bit_for_bit`).
#[inline]
pub fn round(x: f64) -> f64 {
    if abs(x) < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        let d = x - t;
        let r = if d >= 0.5 {
            t + 1.0
        } else if d <= -0.5 {
            t - 1.0
        } else {
            t
        };
        r.copysign(x)
    } else {
        x
    }
}
/// Smallest integer not below `x` (exact, same bits as `f64::ceil` and `libm::ceil`, inline
/// instead of a call, so that a loop calling it does not spill its registers). Below 2^52 the
/// truncation `t` is exact and `ceil = t + 1` exactly when `t < x`; the sign of `x` is restored
/// so that -0.4 gives -0.0 as libm does; at or beyond 2^52 (and for infinities and NaN) `x` is
/// already integral and is returned as it is (`math::tests::round_and_ceil_match_libm_bit_for_bit`).
#[inline]
pub fn ceil(x: f64) -> f64 {
    if abs(x) < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        let r = if t < x { t + 1.0 } else { t };
        r.copysign(x)
    } else {
        x
    }
}
/// x^n by binary powering: the very multiplications, in the same order, that `f64::powi` does
/// (LLVM expands a constant exponent into this square-and-multiply chain and calls compiler-rt's
/// `__powidf2`, the same loop, for a variable one), so results keep their bits without `std`.
#[inline]
pub fn powi(x: f64, n: i32) -> f64 {
    let mut base = x;
    let mut e = n.unsigned_abs();
    let mut acc = 1.0;
    loop {
        if e & 1 != 0 {
            acc *= base;
        }
        e >>= 1;
        if e == 0 {
            break;
        }
        base *= base;
    }
    if n < 0 {
        1.0 / acc
    } else {
        acc
    }
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    extern crate std;

    /// `round` and `ceil` agree with libm's bit for bit on [`cases`].
    #[test]
    fn round_and_ceil_match_libm_bit_for_bit() {
        type F = fn(f64) -> f64;
        let pairs: [(&str, F, F); 2] = [
            ("round", super::round, libm::round),
            ("ceil", super::ceil, libm::ceil),
        ];
        for (name, ours, theirs) in pairs {
            for v in cases() {
                assert_eq!(ours(v).to_bits(), theirs(v).to_bits(), "{name}({v:e})");
            }
        }
    }

    /// Halves, near-halves, near-integers, signed zeros, large values around 2^52 and 2^53,
    /// infinities, NaN, and a sweep of encoder-like quotients and substep ratios.
    fn cases() -> std::vec::Vec<f64> {
        let mut cases = std::vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            9_007_199_254_740_993.0,
            f64::MAX,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            1e-320,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let mut x = 1e-3_f64;
        while x < 1e17 {
            for v in [x, -x, x + 0.5, -x - 0.5, x.next_up(), x.next_down()] {
                cases.push(v);
            }
            x *= 1.0173;
        }
        for i in -300..=300 {
            let v = i as f64;
            cases.extend([v, v.next_up(), v.next_down(), v + 0.25, v - 0.75]);
        }
        cases
    }

    /// `powi` and the standard library's agree bit for bit on a spread of bases and exponents.
    #[test]
    fn powi_matches_std_bit_for_bit() {
        let mut x = 0.1234567_f64;
        for _ in 0..200 {
            for n in -7..=9 {
                assert_eq!(
                    super::powi(x, n).to_bits(),
                    std::hint::black_box(x)
                        .powi(std::hint::black_box(n))
                        .to_bits(),
                    "{x}^{n}"
                );
            }
            x = x * 1.37 + 0.011;
            if x > 1e3 {
                x = -x * 1e-4;
            }
        }
    }
}
