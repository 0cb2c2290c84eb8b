//! Root locus of the DOb bandwidth g: the eigenvalues of the sampled closed loop
//! ([`crate::analysis::sampled_closed_loop`]) as g sweeps a logarithmic grid, and every g at
//! which the spectral radius crosses 1 (found by bisection between grid points).

use crate::analysis::sampled_closed_loop;
use crate::controller::ControllerConfig;
use crate::error::{positive, CoreError};
use crate::linalg::eigenvalues;
use crate::math;
use crate::model::Params;
use alloc::vec::Vec;
use nalgebra::Complex;

/// The sampled loop at one g.
#[derive(Debug, Clone, PartialEq)]
pub struct LocusPoint {
    /// DOb bandwidth, rad/s.
    pub g_rad_s: f64,
    /// Eigenvalues of the one-sample transition matrix (z-plane), sorted by real part.
    pub eigenvalues: Vec<Complex<f64>>,
    /// Largest eigenvalue modulus (< 1: stable).
    pub spectral_radius: f64,
}

/// A g at which the spectral radius crosses 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Bandwidth of the crossing, rad/s (to a relative 1e-6).
    pub g_rad_s: f64,
    /// True if the loop is stable below and unstable above this g.
    pub loses_stability: bool,
}

/// The locus over a grid of g.
#[derive(Debug, Clone, PartialEq)]
pub struct Locus {
    /// One point per grid value, in increasing g.
    pub points: Vec<LocusPoint>,
    /// Unit-circle crossings between grid points, in increasing g.
    pub crossings: Vec<Crossing>,
}

/// The sampled loop of `cfg` with bandwidth `g`: eigenvalues and spectral radius.
pub fn locus_point(
    cfg: &ControllerConfig,
    nominal: &Params,
    g: f64,
) -> Result<LocusPoint, CoreError> {
    let mut c = cfg.clone();
    c.dob_bandwidth_rad_s = g;
    let m = sampled_closed_loop(&c, nominal)?;
    let ev = eigenvalues(&m).ok_or(CoreError::Numerical("eigenvalues did not converge"))?;
    let spectral_radius = ev
        .iter()
        .map(|z| math::hypot(z.re, z.im))
        .fold(0.0, f64::max);
    Ok(LocusPoint {
        g_rad_s: g,
        eigenvalues: ev,
        spectral_radius,
    })
}

/// The locus of `cfg`'s sampled loop for `n` logarithmically spaced g from `g_from` to `g_to`
/// (rad/s); all other settings as in `cfg`.
pub fn dob_locus(
    cfg: &ControllerConfig,
    nominal: &Params,
    g_from: f64,
    g_to: f64,
    n: usize,
) -> Result<Locus, CoreError> {
    positive("g_from", g_from)?;
    if !(2..=2000).contains(&n) {
        return Err(CoreError::OutOfRange {
            what: "points",
            rule: "must be in 2..=2000",
            value: n as f64,
        });
    }
    let grid = crate::frequency::log_frequencies(g_from, g_to, n).map_err(|e| match e {
        CoreError::OutOfRange { rule, value, .. } => CoreError::OutOfRange {
            what: "g_to",
            rule,
            value,
        },
        other => other,
    })?;
    let mut points = Vec::with_capacity(n);
    for &g in &grid {
        points.push(locus_point(cfg, nominal, g)?);
    }
    let mut crossings = Vec::new();
    for pair in points.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let (sa, sb) = (a.spectral_radius < 1.0, b.spectral_radius < 1.0);
        if sa == sb {
            continue;
        }
        let (mut lo, mut hi) = (a.g_rad_s, b.g_rad_s);
        while (hi - lo) > 1e-6 * lo {
            let mid = 0.5 * (lo + hi);
            if (locus_point(cfg, nominal, mid)?.spectral_radius < 1.0) == sa {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        crossings.push(Crossing {
            g_rad_s: 0.5 * (lo + hi),
            loses_stability: sa,
        });
    }
    Ok(Locus { points, crossings })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::max_stable_bandwidth;
    use crate::observer::ObserverKind;
    use crate::velocity::VelocitySource;

    #[test]
    fn the_crossing_agrees_with_the_stability_scan() {
        // The paper's observer behind a 300 rad/s velocity filter loses stability near 185 rad/s.
        let cfg = ControllerConfig {
            observer: ObserverKind::Paper,
            velocity: VelocitySource::FilteredDifference {
                bandwidth_rad_s: 300.0,
            },
            ..ControllerConfig::default()
        };
        let p = Params::paper();
        let l = dob_locus(&cfg, &p, 50.0, 1000.0, 40).unwrap();
        assert_eq!(l.points.len(), 40);
        let first = l.crossings.first().expect("a crossing");
        assert!(first.loses_stability);
        let scan = max_stable_bandwidth(&cfg, &p, 50.0, 1000.0).unwrap();
        let g = scan.max_stable.unwrap();
        assert!((first.g_rad_s - g).abs() < 2e-3 * g, "{first:?} vs {g}");
        // Just below and above the crossing.
        assert!(
            locus_point(&cfg, &p, first.g_rad_s * 0.999)
                .unwrap()
                .spectral_radius
                < 1.0
        );
        assert!(
            locus_point(&cfg, &p, first.g_rad_s * 1.001)
                .unwrap()
                .spectral_radius
                > 1.0
        );
    }

    #[test]
    fn a_stable_range_has_no_crossing_and_bad_grids_are_refused() {
        let p = Params::paper();
        let l = dob_locus(&ControllerConfig::default(), &p, 10.0, 300.0, 8).unwrap();
        assert!(l.crossings.is_empty());
        assert!(l.points.iter().all(|x| x.spectral_radius < 1.0));
        assert!(dob_locus(&ControllerConfig::default(), &p, 0.0, 300.0, 8).is_err());
        assert!(dob_locus(&ControllerConfig::default(), &p, 10.0, 5.0, 8).is_err());
        assert!(dob_locus(&ControllerConfig::default(), &p, 10.0, 300.0, 1).is_err());
    }
}
