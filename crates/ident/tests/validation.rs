//! Validation of the identification on simulated runs of truth plants chosen here (different
//! inertias, stiffness, friction, encoder resolutions 2048/1024 and 8192/4096, noise).
//!
//! Stated bounds (docs/identification.md gives the reasoning):
//! - m1, m2, k within 2 % of the truth;
//! - b1, b2 within 15 % (`B_REL`): viscous damping is a small torque next to the inertia and
//!   spring torques in the band, and it is told apart from Coulomb friction only by how the
//!   friction torque grows with speed;
//! - Coulomb levels within 10 % where the truth has them (with or without a Stribeck peak).
//! - The 95 % intervals contain the truth at their nominal rate over a seeded batch.

use sea_core::model::Params;
use sea_core::plant::{Friction, PlantConfig};
use sea_ident::design::{design, DesignSpec};
use sea_ident::fit::{fit, Excitation, FitOptions, NAMES};
use sea_ident::{frf, RunData};

const B_REL: f64 = 0.15;
const COULOMB_REL: f64 = 0.10;

fn coulomb(c: f64, stiction: f64) -> Friction {
    Friction {
        coulomb_nm: c,
        stiction_nm: stiction,
        stribeck_rad_s: if stiction > c { 0.5 } else { 0.0 },
        smoothing_rad_s: 0.05,
        viscous_nms: 0.0,
    }
}

fn truth(p: Params, fc: [f64; 2], counts: [u32; 2], noise: f64, seed: u64) -> PlantConfig {
    PlantConfig {
        params: p,
        motor_friction: coulomb(fc[0], fc[0]),
        link_friction: coulomb(fc[1], fc[1]),
        motor_counts_per_rev: counts[0],
        link_counts_per_rev: counts[1],
        noise_rad: noise,
        noise_seed: seed,
        // ROS3P with its substeps: the default's one step per sample damps the spring mode
        // numerically (~0.4 % of b1 / m1), which the exact-data fit below would read as a
        // 0.57 % larger b1 (docs/results.md section 7).
        integrator: sea_core::plant::Integrator::Ros3p,
        ..PlantConfig::default()
    }
}

fn simulate(e: &sea_core::Experiment) -> RunData {
    let mut run = RunData {
        ts_s: e.controller.ts_s,
        ..RunData::default()
    };
    let m = sea_core::sim::run(e, |s| run.push(s.u, s.q1_meas, s.q2_meas)).unwrap();
    assert!(m.stable, "{}: the identification run diverged", e.name);
    run
}

fn truth_vector(p: &PlantConfig) -> [f64; 8] {
    let q = p.params;
    [
        q.m1,
        q.m2,
        q.k,
        q.b1,
        q.b2,
        p.motor_friction.coulomb_nm,
        p.link_friction.coulomb_nm,
        0.0,
    ]
}

struct Case {
    name: &'static str,
    plant: PlantConfig,
}

fn cases() -> Vec<Case> {
    let paper = Params::paper();
    vec![
        Case {
            name: "paper-like, 2048/1024, Coulomb both sides",
            plant: truth(
                Params {
                    m1: 2.4e-6,
                    m2: 4.4e-6,
                    k: 0.133,
                    b1: 1.2e-4,
                    b2: 0.9e-4,
                },
                [1e-3, 1.5e-3],
                [2048, 1024],
                2e-4,
                1,
            ),
        },
        Case {
            name: "heavy link, stiff spring, 8192/4096",
            plant: truth(
                Params {
                    m1: 2.0e-6,
                    m2: 8.0e-6,
                    k: 0.2,
                    b1: 0.8e-4,
                    b2: 1.5e-4,
                },
                [2e-3, 1e-3],
                [8192, 4096],
                5e-5,
                2,
            ),
        },
        Case {
            name: "light motor, soft spring, 2048/1024, more noise",
            plant: truth(
                Params {
                    m1: 1.6e-6,
                    m2: 3.5e-6,
                    k: 0.1,
                    b1: 1.5e-4,
                    b2: 0.6e-4,
                },
                [0.5e-3, 2e-3],
                [2048, 1024],
                1e-3,
                3,
            ),
        },
        Case {
            name: "Stribeck friction (stiction 1.5 x Coulomb), 8192/4096",
            plant: PlantConfig {
                motor_friction: coulomb(1e-3, 1.5e-3),
                link_friction: coulomb(1.5e-3, 2.2e-3),
                ..truth(paper, [0.0, 0.0], [8192, 4096], 1e-4, 4)
            },
        },
        Case {
            name: "no friction, exact dampings, 8192/4096",
            plant: truth(paper, [0.0, 0.0], [8192, 4096], 1e-4, 5),
        },
    ]
}

#[test]
fn fitted_parameters_are_within_the_stated_bounds() {
    for c in cases() {
        let d = design(&DesignSpec {
            plant: c.plant.clone(),
            periods: 6,
            ..DesignSpec::default()
        })
        .unwrap();
        let run = simulate(&d.experiment);
        let opts = FitOptions::for_experiment(&d.experiment).unwrap();
        let f = fit(&run, &opts).unwrap();
        let t = truth_vector(&c.plant);
        let v: Vec<f64> = f.estimates.iter().map(|e| e.value).collect();
        println!("{}:", c.name);
        for i in 0..8 {
            println!(
                "  {:<17} fit {:>11.4e} +/- {:>9.2e}  truth {:>11.4e}  err {:>+8.3} %  covered {}",
                NAMES[i],
                v[i],
                f.estimates[i].std,
                t[i],
                if t[i] != 0.0 {
                    100.0 * (v[i] / t[i] - 1.0)
                } else {
                    f64::NAN
                },
                f.estimates[i].covers(t[i])
            );
        }
        for i in 0..3 {
            assert!(
                (v[i] / t[i] - 1.0).abs() < 0.02,
                "{}: {} = {:e}, truth {:e}",
                c.name,
                NAMES[i],
                v[i],
                t[i]
            );
        }
        for i in 3..5 {
            assert!(
                (v[i] / t[i] - 1.0).abs() < B_REL,
                "{}: {} = {:e}, truth {:e}",
                c.name,
                NAMES[i],
                v[i],
                t[i]
            );
        }
        for i in 5..7 {
            if t[i] > 0.0 {
                assert!(
                    (v[i] / t[i] - 1.0).abs() < COULOMB_REL,
                    "{}: {} = {:e}, truth {:e}",
                    c.name,
                    NAMES[i],
                    v[i],
                    t[i]
                );
            } else {
                assert!(
                    v[i].abs() < 5e-5,
                    "{}: {} = {:e}, truth 0",
                    c.name,
                    NAMES[i],
                    v[i]
                );
            }
        }
    }
}

/// Over a seeded batch of 20 independent runs (random multisine phases, noise seeds) of the
/// default truth (2048/1024 encoders), the 95 % intervals of all 8 parameters must contain the
/// truth at about their nominal rate: at least 140 of 160 (for a true 95 % rate the mean is 152
/// with standard deviation 2.8, so 139 or fewer has probability below 1e-4), and the standardised
/// errors `z = (fit - truth) / std` must have a mean square near 1 (0.6 .. 1.6; its standard
/// deviation is 0.11 for 160 independent normal z), so intervals that are too wide fail too.
#[test]
fn confidence_intervals_cover_the_truth_at_their_nominal_rate() {
    let base = cases()[0].plant.clone();
    let t = truth_vector(&base);
    let runs = 20;
    let mut covered = [0usize; 8];
    let mut z = vec![];
    for seed in 1..=runs {
        let d = design(&DesignSpec {
            plant: PlantConfig {
                noise_seed: 100 + seed,
                ..base.clone()
            },
            periods: 4,
            phase_seed: seed,
            ..DesignSpec::default()
        })
        .unwrap();
        let run = simulate(&d.experiment);
        let f = fit(&run, &FitOptions::for_experiment(&d.experiment).unwrap()).unwrap();
        for i in 0..8 {
            if f.estimates[i].covers(t[i]) {
                covered[i] += 1;
            }
        }
        z.push(
            (0..8)
                .map(|i| (f.estimates[i].value - t[i]) / f.estimates[i].std)
                .collect::<Vec<_>>(),
        );
    }
    for (i, n) in NAMES.iter().enumerate() {
        println!("  {n:<17} covered {}/{runs}", covered[i]);
    }
    for zi in &z {
        println!(
            "  z {:?}",
            zi.iter().map(|v| format!("{v:+.2}")).collect::<Vec<_>>()
        );
    }
    let total: usize = covered.iter().sum();
    let msq = z.iter().flatten().map(|v| v * v).sum::<f64>() / (8 * runs) as f64;
    println!("  covered {total}/{}, mean z^2 {msq:.3}", 8 * runs);
    assert!(
        total >= 140,
        "only {total}/160 intervals cover the truth: {covered:?}"
    );
    assert!((0.6..1.6).contains(&msq), "mean square z {msq}");
}

#[test]
fn measured_frf_matches_the_true_model_within_its_uncertainty() {
    let plant = cases()[4].plant.clone();
    let d = design(&DesignSpec {
        plant: plant.clone(),
        periods: 6,
        ..DesignSpec::default()
    })
    .unwrap();
    let run = simulate(&d.experiment);
    let x = Excitation::of(&d.experiment).unwrap();
    let r = frf::measure(&run, &x).unwrap();
    assert_eq!(r.points.len(), x.harmonics.len());
    let mut worst = 0.0f64;
    for p in &r.points {
        let (m1, m2) = frf::model(&plant.params, run.ts_s, p.f_hz).unwrap();
        for (meas, model, std) in [(p.q1, m1, p.q1_std), (p.q2, m2, p.q2_std)] {
            let dev = frf::abs([meas[0] - model[0], meas[1] - model[1]]);
            let rel = dev / frf::abs(model);
            println!(
                "  f {:>6.1} Hz  |meas| {:.4e}  |model| {:.4e}  rel dev {:.4}  std/|model| {:.4}",
                p.f_hz,
                frf::abs(meas),
                frf::abs(model),
                rel,
                std / frf::abs(model)
            );
            worst = worst.max(rel);
            assert!(
                dev < 4.0 * std + 0.01 * frf::abs(model),
                "{} Hz: measured {meas:?}, model {model:?}, std {std}",
                p.f_hz
            );
        }
    }
    println!("worst relative deviation {worst:.4}");
}

/// Exact positions, no friction: the discretisation is exact for the held torque, so the fit
/// returns the truth to 1e-3 relative. With 2048/1024-count encoders ordinary least squares is
/// biased by the quantisation in the regressors; the periodic instruments remove that bias.
#[test]
fn exact_data_are_fitted_exactly_and_instruments_remove_the_quantisation_bias() {
    let paper = Params::paper();
    let exact = truth(paper, [0.0, 0.0], [0, 0], 0.0, 1);
    let d = design(&DesignSpec {
        plant: exact.clone(),
        periods: 4,
        ..DesignSpec::default()
    })
    .unwrap();
    let mut o = FitOptions::for_experiment(&d.experiment).unwrap();
    o.fit_friction = false;
    let f = fit(&simulate(&d.experiment), &o).unwrap();
    let t = truth_vector(&exact);
    for i in 0..5 {
        let rel = f.estimates[i].value / t[i] - 1.0;
        println!("  exact: {:<3} {:+.2e}", NAMES[i], rel);
        assert!(rel.abs() < 1e-3, "{}: {rel:e}", NAMES[i]);
    }
    let quantised = truth(paper, [0.0, 0.0], [2048, 1024], 2e-4, 1);
    let d = design(&DesignSpec {
        plant: quantised,
        periods: 6,
        ..DesignSpec::default()
    })
    .unwrap();
    let run = simulate(&d.experiment);
    let iv_opts = FitOptions {
        fit_friction: false,
        ..FitOptions::for_experiment(&d.experiment).unwrap()
    };
    let ls_opts = FitOptions {
        period_samples: None,
        ..iv_opts.clone()
    };
    let (iv, ls) = (fit(&run, &iv_opts).unwrap(), fit(&run, &ls_opts).unwrap());
    let err = |f: &sea_ident::fit::Fit, i: usize| f.estimates[i].value / t[i] - 1.0;
    println!(
        "  2048/1024, m2 error: least squares {:+.3} %, instruments {:+.3} %",
        100.0 * err(&ls, 1),
        100.0 * err(&iv, 1)
    );
    assert!(err(&ls, 1) < -0.005, "least squares should be biased low");
    assert!(err(&iv, 1).abs() < 0.4 * err(&ls, 1).abs());
    assert!(iv.estimates[1].covers(t[1]));
}
