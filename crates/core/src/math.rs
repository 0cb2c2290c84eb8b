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
/// Square root.
#[inline]
pub fn sqrt(x: f64) -> f64 {
    libm::sqrt(x)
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
