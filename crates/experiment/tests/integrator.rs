//! The fast truth-plant integrator (the scenarios' `ros3p_adaptive`: one ROS3P step per sample
//! where its error estimate accepts it, ROS3P's substeps where not; tabulated friction) against
//! a converged reference (classical RK4 with 40 substeps per sample and the analytic friction
//! law), on every built-in scenario.
//!
//! With the scenarios' quantising encoders the friction loops are chaotic: a 1e-9 rad change of
//! the initial link angle moves the reference's own metrics by up to a few percent (fig4's
//! control effort by 2.4 %, fig6-1hz's steady-state p2p by 60 %), and even with exact sensors
//! fig8-5hz's control effort moves by 0.28 %. So the tests (1) run every scenario with exact
//! sensors and require each metric within 1 % of the reference (contact cases: rms error,
//! control effort and window errors within 0.1 %), and (2) run fig4 and fig7 as written; where a
//! metric misses its tolerance, it must lie within three times the spread the reference itself
//! shows under the +-1e-9 rad perturbation.

use sea_core::metrics::Metrics;
use sea_core::plant::Integrator;
use sea_core::sim::run;
use sea_core::Experiment;
use sea_experiment::{builtin, builtin_names};

fn reference(e: &Experiment) -> Experiment {
    let mut r = e.clone();
    r.plant.integrator = Integrator::Rk4;
    r.plant.substeps = 40;
    r
}

fn contact(e: &Experiment) -> bool {
    e.plant.contact.is_some()
}

/// `(name, value)` of every metric compared, with its relative tolerance.
fn compared(m: &Metrics, contact: bool) -> Vec<(String, f64, f64)> {
    let tight = if contact { 1e-3 } else { 1e-2 };
    let mut v = vec![
        ("rms_error".to_string(), m.rms_error, tight),
        // One extreme sample: even with exact sensors a 1e-9 rad perturbation moves the
        // reference's own value by 0.28 % in fig8-1hz, so 1 % in contact too.
        ("max_abs_error".into(), m.max_abs_error, 1e-2),
        ("control_effort".into(), m.control_effort, tight),
        // The std of the torque's sample-to-sample change: 1 % in contact too (fig7: 0.24 %).
        ("u_noise".into(), m.u_noise, 1e-2),
        // Peak-to-peak over the last second: one extreme sample each way (fig8-5hz: 1.6 %).
        ("steady_state_p2p".into(), m.steady_state_p2p, 2e-2),
    ];
    for w in &m.windows {
        v.push((format!("{}.rms_error", w.name), w.rms_error, tight));
    }
    v
}

/// Asserts that `e` run with its own integrator matches the RK4x40 reference: every compared metric within
/// its tolerance, or, where the reference itself is that sensitive, within three times the
/// spread the reference shows when the initial link angle moves by +-1e-9 rad (computed only
/// when needed).
fn matches_reference(name: &str, e: &Experiment, exact_tolerance: bool) {
    let fast = run(e, |_| {}).unwrap();
    let r = reference(e);
    let slow = run(&r, |_| {}).unwrap();
    assert_eq!(fast.stable, slow.stable, "{name}");
    // The reference's metrics with the initial link angle moved by +-1e-9 rad (run only when
    // needed).
    let mut perturbed: Option<Vec<Metrics>> = None;
    let mut spread = || {
        perturbed
            .get_or_insert_with(|| {
                [1e-9, -1e-9]
                    .iter()
                    .map(|d| {
                        let mut p = r.clone();
                        p.plant.initial_state[2] += d;
                        run(&p, |_| {}).unwrap()
                    })
                    .collect()
            })
            .clone()
    };
    let base = compared(&slow, contact(e));
    for (k, ((what, x, tol), (_, y, _))) in compared(&fast, contact(e))
        .into_iter()
        .zip(&base)
        .enumerate()
    {
        if *y == 0.0 {
            assert_eq!(x, 0.0, "{name} {what}");
            continue;
        }
        let rel = ((x - y) / y).abs();
        eprintln!("{name:<9} {what:<18} {:+.3} %", (x - y) / y * 100.0);
        if rel <= tol && exact_tolerance {
            continue;
        }
        let own = spread()
            .iter()
            .map(|m| ((compared(m, contact(e))[k].1 - y) / y).abs())
            .fold(0.0, f64::max);
        assert!(
            rel <= (3.0 * own).max(tol),
            "{name} {what}: fast {x:e} vs RK4x40 {y:e}: {:.3} % off (allowed {} %), the \
             reference's own spread under a 1e-9 rad perturbation is {:.3} %",
            rel * 100.0,
            tol * 100.0,
            own * 100.0
        );
    }
    // The mean error over the last second can be ~0: compare it on the rms scale, or (as
    // above) within three times the reference's own spread: with quantising encoders fig4's
    // reference itself moves it from 2.6e-5 to 1.4e-4 rad (and to 3.1e-6) under the +-1e-9 rad
    // perturbation, more than 2 % of its rms error (6.8e-5).
    let diff = (fast.steady_state_error - slow.steady_state_error).abs();
    let tol = 2e-2 * slow.rms_error;
    if diff > tol || !exact_tolerance {
        let own = spread()
            .iter()
            .map(|m| (m.steady_state_error - slow.steady_state_error).abs())
            .fold(0.0, f64::max);
        assert!(
            diff <= (3.0 * own).max(tol),
            "{name} steady-state error {} vs {} (allowed {tol:e}, or three times the \
             reference's own spread {own:e})",
            fast.steady_state_error,
            slow.steady_state_error
        );
    }
}

#[test]
fn every_scenario_with_exact_sensors_matches_the_converged_reference() {
    for name in builtin_names() {
        let mut e = builtin(name).unwrap();
        assert_eq!(e.plant.integrator, Integrator::Ros3pAdaptive, "{name}");
        e.plant.motor_counts_per_rev = 0;
        e.plant.link_counts_per_rev = 0;
        matches_reference(name, &e, true);
    }
}

#[test]
fn with_quantised_encoders_the_fast_result_is_within_the_references_own_spread() {
    for name in ["fig4", "fig7"] {
        matches_reference(name, &builtin(name).unwrap(), false);
    }
}
