//! The verdict of a health check: each judged parameter's change from the reference fit against
//! its limits (docs/health.md gives the rule and the measured spread the numbers come from).

use super::{Fit, Param};
use crate::fit::Z95;

/// The outcome of one health check (sea-class maps it to its own `Verdict`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Every judged parameter within limits of the reference.
    Healthy,
    /// Drifted beyond a `degraded` limit: still usable, flagged.
    Degraded,
    /// Drifted beyond an `unhealthy` limit, the check could not tell, or the run faulted.
    Unhealthy,
}

/// The limits of one parameter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ParamLimits {
    /// A change smaller than this is within limits whatever the intervals say, in the
    /// parameter's unit (0: none).
    pub tolerance: f64,
    /// Relative change beyond which (and outside the combined intervals) the rig is degraded.
    pub degraded: f64,
    /// Relative change beyond which (and outside the combined intervals) the rig is unhealthy.
    pub unhealthy: f64,
}

/// The limits of every judged parameter. The dampings `b1`, `b2` are not judged: the check is
/// too short to pin them (docs/health.md).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Limits {
    /// `m1` and `m2`.
    pub inertia: ParamLimits,
    /// `k`.
    pub stiffness: ParamLimits,
    /// `coulomb1_nm` and `coulomb2_nm`.
    pub friction: ParamLimits,
}

impl Default for Limits {
    /// The limits docs/health.md justifies from the spread of nominal re-checks.
    fn default() -> Self {
        Self {
            inertia: ParamLimits {
                tolerance: 0.0,
                degraded: 0.05,
                unhealthy: 0.12,
            },
            stiffness: ParamLimits {
                tolerance: 0.0,
                degraded: 0.05,
                unhealthy: 0.12,
            },
            friction: ParamLimits {
                tolerance: 2e-4,
                degraded: 0.25,
                unhealthy: 0.6,
            },
        }
    }
}

/// A health check's verdict, why, and every judged parameter's comparison.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Assessment {
    /// The worst verdict over the parameters.
    pub verdict: Verdict,
    /// Why, in a sentence (the parameters that drifted, the fault).
    pub reason: String,
    /// `(name, reference, now, relative_change, z)` per judged parameter: the values, the
    /// relative change `now / reference - 1`, and the change in standard errors of the
    /// difference (`z`, from both fits' intervals). Empty for a faulted run.
    pub params: Vec<(String, f64, f64, f64, f64)>,
}

/// Judges one parameter: its verdict and, if not healthy, why.
fn judge(name: &str, r: Param, n: Param, l: &ParamLimits) -> (Verdict, f64, f64, Option<String>) {
    let delta = n.value - r.value;
    let rel = if r.value != 0.0 {
        delta / r.value.abs()
    } else if delta == 0.0 {
        0.0
    } else {
        f64::INFINITY.copysign(delta)
    };
    // The standard error of the difference of two independent estimates.
    let se = (r.half_width * r.half_width + n.half_width * n.half_width).sqrt() / Z95;
    let z = if se > 0.0 {
        delta / se
    } else if delta == 0.0 {
        0.0
    } else {
        f64::INFINITY.copysign(delta)
    };
    let finite = [r.value, n.value, r.half_width, n.half_width]
        .iter()
        .all(|v| v.is_finite());
    if !finite {
        return (
            Verdict::Unhealthy,
            rel,
            z,
            Some(format!("{name}: not a finite fit")),
        );
    }
    // The check's own interval wider than a limit: it cannot tell that the rig is within it.
    let width = n.half_width / r.value.abs().max(f64::MIN_POSITIVE);
    let uncertain = n.half_width > l.tolerance;
    if uncertain && width > l.unhealthy {
        return (
            Verdict::Unhealthy,
            rel,
            z,
            Some(format!(
                "{name}: the check's interval is +/- {:.1} %, wider than the unhealthy limit {:.0} %",
                100.0 * width,
                100.0 * l.unhealthy
            )),
        );
    }
    let inside = z.abs() <= Z95 || delta.abs() <= l.tolerance;
    if inside || rel.abs() <= l.degraded {
        if uncertain && width > l.degraded {
            return (
                Verdict::Degraded,
                rel,
                z,
                Some(format!(
                    "{name}: the check's interval is +/- {:.1} %, wider than the degraded limit {:.0} %",
                    100.0 * width,
                    100.0 * l.degraded
                )),
            );
        }
        return (Verdict::Healthy, rel, z, None);
    }
    let (v, limit, word) = if rel.abs() > l.unhealthy {
        (Verdict::Unhealthy, l.unhealthy, "unhealthy")
    } else {
        (Verdict::Degraded, l.degraded, "degraded")
    };
    (
        v,
        rel,
        z,
        Some(format!(
            "{name} {:+.1} % ({z:+.1} standard errors) beyond the {word} limit {:.0} %",
            100.0 * rel,
            100.0 * limit
        )),
    )
}

/// Compares the check `now` with the rig's `reference` fit: each of `m1`, `m2`, `k`,
/// `coulomb1_nm`, `coulomb2_nm` is within limits when its change is inside the combined 95 %
/// intervals (`|z| <= 1.96`) or below its tolerance or its `degraded` limit; otherwise it is
/// degraded, or unhealthy beyond its `unhealthy` limit. A check whose own interval is wider than
/// a limit cannot vouch for it and is degraded or unhealthy too. The verdict is the worst.
pub fn assess(reference: &Fit, now: &Fit, limits: &Limits) -> Assessment {
    let judged = [
        ("m1", reference.m1, now.m1, &limits.inertia),
        ("m2", reference.m2, now.m2, &limits.inertia),
        ("k", reference.k, now.k, &limits.stiffness),
        (
            "coulomb1_nm",
            reference.coulomb1_nm,
            now.coulomb1_nm,
            &limits.friction,
        ),
        (
            "coulomb2_nm",
            reference.coulomb2_nm,
            now.coulomb2_nm,
            &limits.friction,
        ),
    ];
    let mut verdict = Verdict::Healthy;
    let mut why = vec![];
    let mut params = vec![];
    let mut largest: Option<(&str, f64)> = None;
    for (name, r, n, l) in judged {
        let (v, rel, z, reason) = judge(name, r, n, l);
        verdict = verdict.max(v);
        if let Some(reason) = reason {
            why.push((v, reason));
        }
        if largest.is_none_or(|(_, x)| rel.abs() > x.abs()) {
            largest = Some((name, rel));
        }
        params.push((name.to_string(), r.value, n.value, rel, z));
    }
    // The worst reasons first.
    why.sort_by_key(|w| std::cmp::Reverse(w.0));
    let reason = if why.is_empty() {
        let (name, rel) = largest.unwrap_or(("k", 0.0));
        format!(
            "m1, m2, k and friction within limits (largest change {name} {:+.1} %)",
            100.0 * rel
        )
    } else {
        why.into_iter()
            .map(|(_, s)| s)
            .collect::<Vec<_>>()
            .join("; ")
    };
    Assessment {
        verdict,
        reason,
        params,
    }
}

/// The verdict of a check run that faulted, was cut short or could not be fitted: unhealthy.
pub fn assess_fault(reason: &str) -> Assessment {
    Assessment {
        verdict: Verdict::Unhealthy,
        reason: format!("the check run failed: {reason}"),
        params: vec![],
    }
}
