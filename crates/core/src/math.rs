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
/// Square root.
#[inline]
pub fn sqrt(x: f64) -> f64 {
    libm::sqrt(x)
}
/// Absolute value.
#[inline]
pub fn abs(x: f64) -> f64 {
    libm::fabs(x)
}
/// Rounds half away from zero.
#[inline]
pub fn round(x: f64) -> f64 {
    libm::round(x)
}
/// Smallest integer >= x.
#[inline]
pub fn ceil(x: f64) -> f64 {
    libm::ceil(x)
}
