//! The software limits of one enabled sample, as a pure check ([`check_limits`]): what makes the
//! loop fault and zero the torque. It must never hold state or read a clock.

/// Largest gap in the gateway's sequence numbers tolerated while enabled (samples).
pub const MAX_SEQ_GAP: u64 = 4;

/// Consecutive samples with |u_unsat| over 10x the limit before a torque-limit fault.
pub const OVER_TORQUE_SAMPLES: u32 = 20;

/// What the limit checks look at in one enabled sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitInput {
    /// The controller flagged a fault (non-finite internals).
    pub controller_fault: bool,
    /// Unsaturated torque, N m.
    pub u_unsat: f64,
    /// Every telemetry value of the sample is finite.
    pub values_finite: bool,
    /// Link angle, rad.
    pub q2: f64,
    /// Velocity estimates (motor, link), rad/s.
    pub velocities: (f64, f64),
    /// Consecutive samples so far with |u_unsat| over 10x the limit (this one included).
    pub over_torque: u32,
}

/// The software limits of one enabled sample, in order: non-finite values, link angle,
/// velocity, sustained over-torque. `Some((fault code, message))` for the first violated. Pure:
/// no state, no clock.
pub fn check_limits(
    i: &LimitInput,
    limits: &sea_protocol::ui::Limits,
) -> Option<(&'static str, String)> {
    let vlim = limits.velocity_rad_s;
    if i.controller_fault || !i.u_unsat.is_finite() || !i.values_finite {
        Some((
            "not_finite",
            "a non-finite value appeared in the controller".to_string(),
        ))
    } else if i.q2.abs() > limits.link_rad {
        Some((
            "link_limit",
            format!(
                "|q2| = {:.4} rad over the limit {}",
                i.q2.abs(),
                limits.link_rad
            ),
        ))
    } else if i.velocities.0.abs() > vlim || i.velocities.1.abs() > vlim {
        Some((
            "velocity_limit",
            format!(
                "velocity {:.1}/{:.1} rad/s over the limit {vlim}",
                i.velocities.0, i.velocities.1
            ),
        ))
    } else if i.over_torque >= OVER_TORQUE_SAMPLES {
        Some((
            "torque_limit",
            format!(
                "unsaturated torque {:.3} N m over 10x the limit for {OVER_TORQUE_SAMPLES} samples",
                i.u_unsat
            ),
        ))
    } else {
        None
    }
}
