//! Encoders: quantisation and the one conversion between counts and radians.

#[cfg(doc)]
use super::TruthPlant;

/// Rounds an angle to the nearest whole encoder count (`counts_per_rev = 0`: exact).
pub fn quantise(q: f64, counts_per_rev: u32) -> f64 {
    quantise_to(q, resolution(counts_per_rev))
}

/// Radians per count (0 for `counts_per_rev = 0`, exact positions).
pub(super) fn resolution(counts_per_rev: u32) -> f64 {
    if counts_per_rev == 0 {
        0.0
    } else {
        rad_per_count(counts_per_rev)
    }
}

/// [`quantise`] with the resolution formed once ([`TruthPlant::sense`] per sample).
#[inline]
pub(super) fn quantise_to(q: f64, res: f64) -> f64 {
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
