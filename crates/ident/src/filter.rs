//! Zero-phase low-pass filtering (a second-order Butterworth section run forwards and backwards).
//!
//! The fit applies the same linear filter to every term of the equations of motion, so the
//! filter removes encoder-quantisation noise above the excitation band without biasing the
//! equations; running it both ways cancels its phase, so no term is delayed against another.

use crate::IdentError;

/// A second-order Butterworth low-pass section (bilinear transform, pre-warped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    /// Low-pass with -3 dB at `cutoff_hz` (single pass) for sample time `ts_s`.
    pub fn lowpass(cutoff_hz: f64, ts_s: f64) -> Result<Self, IdentError> {
        let nyquist = 0.5 / ts_s;
        if !(ts_s.is_finite() && ts_s > 0.0) {
            return Err(IdentError::OutOfRange {
                what: "ts_s",
                rule: "must be positive",
                value: ts_s,
            });
        }
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < 0.45 * 2.0 * nyquist) {
            return Err(IdentError::OutOfRange {
                what: "filter cutoff_hz",
                rule: "must be positive and below 0.45 of the sample rate",
                value: cutoff_hz,
            });
        }
        let w0 = 2.0 * core::f64::consts::PI * cutoff_hz * ts_s;
        let (s, c) = libm::sincos(w0);
        let alpha = s / core::f64::consts::SQRT_2;
        let a0 = 1.0 + alpha;
        Ok(Self {
            b: [(1.0 - c) / 2.0 / a0, (1.0 - c) / a0, (1.0 - c) / 2.0 / a0],
            a: [-2.0 * c / a0, (1.0 - alpha) / a0],
        })
    }

    /// Filters `x` in place in one direction, starting from the steady state at the first value.
    fn pass(&self, x: &mut [f64], forward: bool) {
        let n = x.len();
        if n == 0 {
            return;
        }
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        let first = if forward { x[0] } else { x[n - 1] };
        let mut z2 = (b2 - a2) * first;
        let mut z1 = (b1 - a1) * first + z2;
        for i in 0..n {
            let j = if forward { i } else { n - 1 - i };
            let xi = x[j];
            let y = b0 * xi + z1;
            z1 = b1 * xi - a1 * y + z2;
            z2 = b2 * xi - a2 * y;
            x[j] = y;
        }
    }

    /// Zero-phase filtering: forwards, then backwards.
    pub fn filtfilt(&self, x: &[f64]) -> Vec<f64> {
        let mut y = x.to_vec();
        self.pass(&mut y, true);
        self.pass(&mut y, false);
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_dc_and_low_frequencies_without_phase_and_removes_high_ones() {
        let ts = 5e-4;
        let f = Biquad::lowpass(100.0, ts).unwrap();
        assert!(f
            .filtfilt(&[2.5; 50])
            .iter()
            .all(|v| (v - 2.5).abs() < 1e-12));
        let n = 4000;
        let sig = |fr: f64| -> Vec<f64> {
            (0..n)
                .map(|i| libm::sin(2.0 * core::f64::consts::PI * fr * i as f64 * ts))
                .collect()
        };
        let low = sig(5.0);
        let y = f.filtfilt(&low);
        for i in 500..3500 {
            assert!((y[i] - low[i]).abs() < 2e-3, "{i}: {} vs {}", y[i], low[i]);
        }
        let y = f.filtfilt(&sig(600.0));
        assert!(y[500..3500].iter().all(|v| v.abs() < 0.03));
        assert!(Biquad::lowpass(0.0, ts).is_err());
        assert!(Biquad::lowpass(1000.0, ts).is_err());
    }
}
