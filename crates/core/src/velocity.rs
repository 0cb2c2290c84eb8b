//! Velocity from encoder positions: a first-order filtered difference. It sits inside the
//! observer's loop, so the stability analysis (see [`crate::analysis`]) includes it.

use crate::error::{positive, CoreError, Field};

/// Where the controller's velocities come from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(
    feature = "serde",
    serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)
)]
pub enum VelocitySource {
    /// The measurement carries exact velocities (ideal sensors; simulation only).
    Measured,
    /// `v[k] = a v[k-1] + (1 - a) (q[k] - q[k-1]) / Ts`, `a = exp(-bandwidth Ts)`.
    FilteredDifference {
        /// Filter bandwidth, rad/s.
        bandwidth_rad_s: f64,
    },
}

impl Default for VelocitySource {
    fn default() -> Self {
        VelocitySource::FilteredDifference {
            bandwidth_rad_s: 1000.0,
        }
    }
}

impl VelocitySource {
    /// Checks the bandwidth.
    pub fn validate(&self) -> Result<(), CoreError> {
        if let VelocitySource::FilteredDifference { bandwidth_rad_s } = self {
            Field::new("velocity", "bandwidth_rad_s").positive(*bandwidth_rad_s)?;
        }
        Ok(())
    }
}

/// Filtered-difference velocity estimator for one position channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilteredDifference {
    a: f64,
    /// `(1 - a) / Ts`, formed once.
    gain: f64,
    q_prev: f64,
    v: f64,
}

impl FilteredDifference {
    /// A filter with the given bandwidth (rad/s) at sample time `ts_s`.
    pub fn new(bandwidth_rad_s: f64, ts_s: f64) -> Result<Self, CoreError> {
        positive("velocity bandwidth", bandwidth_rad_s)?;
        positive("ts_s", ts_s)?;
        let a = crate::math::exp(-bandwidth_rad_s * ts_s);
        Ok(Self {
            a,
            gain: (1.0 - a) / ts_s,
            q_prev: 0.0,
            v: 0.0,
        })
    }
    /// Starts from rest at position `q`.
    pub fn reset(&mut self, q: f64) {
        self.q_prev = q;
        self.v = 0.0;
    }
    /// Feeds position `q[k]`, returns the velocity estimate `v[k]`.
    #[inline]
    pub fn update(&mut self, q: f64) -> f64 {
        self.v = self.a * self.v + self.gain * (q - self.q_prev);
        self.q_prev = q;
        self.v
    }
    /// Internal state `[q_prev, v]` (for the sampled-loop analysis).
    pub fn state(&self) -> [f64; 2] {
        [self.q_prev, self.v]
    }
    /// Sets the internal state `[q_prev, v]`.
    pub fn set_state(&mut self, s: [f64; 2]) {
        self.q_prev = s[0];
        self.v = s[1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_gives_its_slope() {
        let mut f = FilteredDifference::new(1000.0, 5e-4).unwrap();
        f.reset(0.0);
        let mut v = 0.0;
        for k in 1..200 {
            v = f.update(2.5 * k as f64 * 5e-4);
        }
        assert!((v - 2.5).abs() < 1e-9);
        assert!(FilteredDifference::new(-1.0, 5e-4).is_err());
    }
}
