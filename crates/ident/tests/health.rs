//! The health check on simulated rigs whose truth plant differs from the reference: a nominal
//! rig re-checked over seeds stays healthy, a softened spring is degraded (8 %) or quarantined
//! (20 %), doubled friction is flagged, a faulted run is unhealthy. The runs are recorded as a
//! gateway sends them (encoder counts at the rig's resolution, turned back into radians as the
//! server does).

use sea_core::plant::{counts_to_rad, rad_to_counts, PlantConfig};
use sea_core::Experiment;
use sea_ident::health::{
    assess, assess_fault, check_experiment, fit_check, fit_json, sim_reference, Fit, Limits,
    RigShape, Verdict,
};
use sea_ident::RunData;

/// The simulated rig's shape (`sea-gateway --sim`: fig4's 8192/4096 encoders).
const SIM_RIG: RigShape = RigShape {
    ts_s: 5e-4,
    torque_limit_nm: 0.2,
    motor_counts_per_rev: 8192,
    link_counts_per_rev: 4096,
};

/// The paper's encoders (2048/1024), the coarsest the check is designed for.
const COARSE_RIG: RigShape = RigShape {
    motor_counts_per_rev: 2048,
    link_counts_per_rev: 1024,
    ..SIM_RIG
};

/// Position noise of the re-checks, rad (before quantisation; about a third of a count of the
/// 1024-count encoder).
const NOISE_RAD: f64 = 2e-4;

/// Runs `e` with truth `plant`, recording what the gateway sends: counts at the rig's
/// resolution, back in radians.
fn record(e: &Experiment, plant: &PlantConfig, rig: &RigShape) -> RunData {
    let mut e = e.clone();
    e.plant = plant.clone();
    let mut run = RunData {
        ts_s: e.controller.ts_s,
        ..RunData::default()
    };
    let (n1, n2) = (rig.motor_counts_per_rev, rig.link_counts_per_rev);
    let m = sea_core::sim::run(&e, |s| {
        let q1 = counts_to_rad(rad_to_counts(s.q1_meas, n1), n1);
        let q2 = counts_to_rad(rad_to_counts(s.q2_meas, n2), n2);
        run.push(s.u, q1, q2);
    })
    .unwrap();
    assert!(m.stable, "the check run diverged");
    run
}

/// A nominal re-check: the experiment's truth plant with noise draw `seed` and the positions a
/// previous session left (a few tenths of a radian, the spring at rest).
fn nominal(e: &Experiment, seed: u64) -> PlantConfig {
    let q0 = 0.3 * ((seed as f64 * 0.618).fract() - 0.5);
    PlantConfig {
        noise_rad: NOISE_RAD,
        noise_seed: 1000 + seed,
        initial_state: [q0, 0.0, q0, 0.0],
        ..e.plant.clone()
    }
}

fn check(e: &Experiment, plant: &PlantConfig, rig: &RigShape) -> Fit {
    fit_check(e, &record(e, plant, rig)).unwrap()
}

fn print(what: &str, a: &sea_ident::health::Assessment) {
    println!("{what}: {:?}: {}", a.verdict, a.reason);
    for (name, r, n, rel, z) in &a.params {
        println!(
            "    {name:<12} ref {r:.4e} now {n:.4e} change {:+.2} % z {z:+.2}",
            100.0 * rel
        );
    }
}

#[test]
fn a_nominal_rig_rechecked_over_seeds_stays_healthy() {
    for rig in [SIM_RIG, COARSE_RIG] {
        let e = check_experiment(&rig).unwrap();
        let reference = check(&e, &nominal(&e, 0), &rig);
        let mut worst = 0.0f64;
        for seed in 1..=20 {
            let a = assess(
                &reference,
                &check(&e, &nominal(&e, seed), &rig),
                &Limits::default(),
            );
            worst = a
                .params
                .iter()
                .filter(|p| p.0 == "k")
                .fold(worst, |w, p| w.max(p.3.abs()));
            if a.verdict != Verdict::Healthy {
                print(&format!("seed {seed}"), &a);
            }
            assert_eq!(
                a.verdict,
                Verdict::Healthy,
                "{}/{} seed {seed}: {}",
                rig.motor_counts_per_rev,
                rig.link_counts_per_rev,
                a.reason
            );
        }
        println!(
            "{}/{}: 20 nominal re-checks healthy, largest k change {:.2} %",
            rig.motor_counts_per_rev,
            rig.link_counts_per_rev,
            100.0 * worst
        );
    }
}

/// The nominal simulated rig's reference is the fit of the experiment's own truth plant, and a
/// check of that plant recorded as the gateway sends it is healthy against it.
#[test]
fn the_sim_reference_is_the_nominal_sim_rigs_fit() {
    let e = check_experiment(&SIM_RIG).unwrap();
    let reference = sim_reference(&e).unwrap();
    let truth = e.plant.params;
    for (fit, t) in [
        (reference.m1, truth.m1),
        (reference.m2, truth.m2),
        (reference.k, truth.k),
    ] {
        assert!((fit.value / t - 1.0).abs() < 0.02, "{fit:?} vs {t}");
    }
    // The rig as a previous session left it: both encoders away from zero.
    let left = PlantConfig {
        initial_state: [0.12, 0.0, 0.12, 0.0],
        ..e.plant.clone()
    };
    let now = check(&e, &left, &SIM_RIG);
    assert_ne!(now, reference, "a different run");
    let a = assess(&reference, &now, &Limits::default());
    print("sim rig", &a);
    assert_eq!(a.verdict, Verdict::Healthy, "{}", a.reason);
}

fn scaled_k(e: &Experiment, factor: f64, seed: u64) -> PlantConfig {
    let mut p = nominal(e, seed);
    p.params.k *= factor;
    p
}

#[test]
fn a_spring_20_percent_softer_is_unhealthy() {
    for rig in [SIM_RIG, COARSE_RIG] {
        let e = check_experiment(&rig).unwrap();
        let reference = check(&e, &nominal(&e, 0), &rig);
        for seed in 1..=5 {
            let a = assess(
                &reference,
                &check(&e, &scaled_k(&e, 0.8, seed), &rig),
                &Limits::default(),
            );
            print("k x 0.8", &a);
            assert_eq!(a.verdict, Verdict::Unhealthy, "{}", a.reason);
            assert!(a.reason.contains("k -"), "{}", a.reason);
        }
    }
}

#[test]
fn a_spring_8_percent_softer_is_degraded() {
    for rig in [SIM_RIG, COARSE_RIG] {
        let e = check_experiment(&rig).unwrap();
        let reference = check(&e, &nominal(&e, 0), &rig);
        for seed in 1..=5 {
            let a = assess(
                &reference,
                &check(&e, &scaled_k(&e, 0.92, seed), &rig),
                &Limits::default(),
            );
            print("k x 0.92", &a);
            assert_eq!(a.verdict, Verdict::Degraded, "{}", a.reason);
            assert!(a.reason.contains("k -"), "{}", a.reason);
        }
    }
}

#[test]
fn doubled_friction_is_flagged() {
    for rig in [SIM_RIG, COARSE_RIG] {
        let e = check_experiment(&rig).unwrap();
        let reference = check(&e, &nominal(&e, 0), &rig);
        for (side, seed) in [(0, 1), (1, 2)] {
            let mut p = nominal(&e, seed);
            let f = if side == 0 {
                &mut p.motor_friction
            } else {
                &mut p.link_friction
            };
            f.coulomb_nm *= 2.0;
            f.stiction_nm *= 2.0;
            let a = assess(&reference, &check(&e, &p, &rig), &Limits::default());
            print(&format!("friction side {side} x 2"), &a);
            assert_ne!(a.verdict, Verdict::Healthy, "{}", a.reason);
            assert!(
                a.reason.contains(&format!("coulomb{}_nm", side + 1)),
                "{}",
                a.reason
            );
        }
    }
}

#[test]
fn a_faulted_or_cut_run_is_unhealthy() {
    let a = assess_fault("watchdog tripped");
    assert_eq!(a.verdict, Verdict::Unhealthy);
    assert!(a.reason.contains("watchdog tripped"));
    let e = check_experiment(&SIM_RIG).unwrap();
    let mut run = record(&e, &e.plant, &SIM_RIG);
    run.u.truncate(run.len() / 2);
    run.q1.truncate(run.u.len());
    run.q2.truncate(run.u.len());
    let err = fit_check(&e, &run).unwrap_err();
    assert!(err.to_string().contains("cut short"), "{err}");
}

#[test]
fn the_fit_serialises_as_a_health_record_keeps_it() {
    let e = check_experiment(&SIM_RIG).unwrap();
    let f = sim_reference(&e).unwrap();
    let v = fit_json(&f);
    assert_eq!(v["k"]["value"].as_f64(), Some(f.k.value));
    assert_eq!(v["k"]["half_width"].as_f64(), Some(f.k.half_width));
    assert!(v["m1"]["half_width"].as_f64().unwrap() > 0.0);
    assert_eq!(serde_json::to_value(f).unwrap(), v);
    assert_eq!(Fit::from_json(&v).unwrap(), f);
    let a = serde_json::to_value(assess(&f, &f, &Limits::default())).unwrap();
    assert_eq!(a["verdict"], "healthy");
    assert_eq!(a["params"][2][0], "k");
}

#[test]
fn the_check_follows_the_rig() {
    let e = check_experiment(&RigShape {
        ts_s: 1e-3,
        torque_limit_nm: 0.5,
        ..COARSE_RIG
    })
    .unwrap();
    assert_eq!(e.controller.ts_s, 1e-3);
    assert_eq!(e.controller.torque_limit_nm, 0.5);
    assert_eq!(
        (e.plant.motor_counts_per_rev, e.plant.link_counts_per_rev),
        (2048, 1024)
    );
    // Half the samples per period at 1 ms: twice the periods of the 0.5 ms check.
    let fast = check_experiment(&COARSE_RIG).unwrap();
    let periods = |e: &Experiment| (e.duration_s - 1.0) / 0.5 - 1.0;
    assert_eq!(periods(&fast), 3.0);
    assert_eq!(periods(&e), 6.0);
    // Encoders coarser than the length study covers are refused.
    let coarse = RigShape {
        motor_counts_per_rev: 512,
        link_counts_per_rev: 256,
        ..SIM_RIG
    };
    assert!(check_experiment(&coarse).is_err());
    // 100 Hz is not a fifth of the sample rate: the check cannot excite the resonance.
    let slow = RigShape {
        ts_s: 1e-2,
        ..SIM_RIG
    };
    assert!(check_experiment(&slow).is_err());
    let zero = RigShape {
        link_counts_per_rev: 0,
        ..SIM_RIG
    };
    assert!(check_experiment(&zero).is_err());
}
