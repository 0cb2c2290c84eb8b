//! Tests of the truth plant.
#![allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)

use super::*;

/// Undamped, frictionless plant: RK4 conserves energy to high accuracy; ROS3P damps the
/// 48 Hz spring mode numerically by less than 1 % of its energy per second; with one step
/// per sample (the adaptive variant: nothing nonlinear here rejects the step) by ~21 % per
/// second (88 % over these 10 s, an energy decay rate of ~0.21 1/s), against a physical
/// decay of the paper's plant of ~50 1/s (b1 / m1).
#[test]
fn energy_is_conserved_without_damping() {
    for (integrator, substeps, tol) in [
        (Integrator::Rk4, 10, 1e-6),
        (Integrator::Ros3p, 1, 0.1),
        (Integrator::Ros3pAdaptive, 1, 0.9),
    ] {
        let mut cfg = PlantConfig {
            integrator,
            substeps,
            ..PlantConfig::default()
        };
        cfg.params.b1 = 0.0;
        cfg.params.b2 = 0.0;
        cfg.initial_state = [0.05, 0.0, -0.02, 0.0];
        let mut p = TruthPlant::new(&cfg).unwrap();
        let energy = |p: &TruthPlant| {
            let x = p.state();
            let q = &cfg.params;
            0.5 * q.m1 * x[1] * x[1] + 0.5 * q.m2 * x[3] * x[3] + 0.5 * q.k * (x[0] - x[2]).powi(2)
        };
        let e0 = energy(&p);
        for _ in 0..20_000 {
            p.advance(0.0, &ExternalTorque::default(), 5e-4);
        }
        let rel = (energy(&p) - e0) / e0;
        assert!(rel.abs() < tol, "{integrator:?}: {} vs {e0}", energy(&p));
        assert!(rel <= 1e-6, "{integrator:?} never adds energy: {rel}");
    }
}

/// The scenarios' motor-side friction.
fn fig4_motor_friction() -> Friction {
    Friction {
        coulomb_nm: 1e-3,
        stiction_nm: 1.5e-3,
        stribeck_rad_s: 0.5,
        smoothing_rad_s: 0.05,
        viscous_nms: 0.0,
    }
}

fn stiff_contact_with_friction(integrator: Integrator, substeps: u32) -> Vector4<f64> {
    let cfg = PlantConfig {
        substeps,
        integrator,
        motor_friction: fig4_motor_friction(),
        contact: Some(Contact {
            position_rad: 0.01,
            soft_stiffness_nm_rad: 0.5,
            soft_damping_nms: 1e-3,
            wall_rad: 0.03,
            wall_stiffness_nm_rad: 50.0,
            wall_damping_nms: 5e-3,
        }),
        ..PlantConfig::default()
    };
    let mut p = TruthPlant::new(&cfg).unwrap();
    for _ in 0..2000 {
        p.advance(0.02, &ExternalTorque::default(), 5e-4);
    }
    p.state()
}

/// The stiff contact is resolved: RK4 at 10 and 40 substeps agree, and ROS3P with its
/// adaptive substeps lands on the same state (to 1e-6 of it).
#[test]
fn substeps_converge_in_stiff_contact_with_friction() {
    let b = stiff_contact_with_friction(Integrator::Rk4, 40);
    let a = stiff_contact_with_friction(Integrator::Rk4, 10);
    assert!((a - b).norm() < 1e-6 * b.norm().max(1.0), "{a} vs {b}");
    assert!(b[2] > 0.03, "link reached the wall: {b}");
    for integrator in [Integrator::Ros3p, Integrator::Ros3pAdaptive] {
        let f = stiff_contact_with_friction(integrator, 1);
        assert!(
            (f - b).norm() < 1e-6 * b.norm().max(1.0),
            "{integrator:?}: {f} vs {b}"
        );
    }
}

/// Stick-slip from rest under a slow torque ramp (the friction slope at rest is 5x stiffer
/// than one substep): ROS3P and its adaptive variant (one step per sample, falling back to
/// substeps) follow RK4x40 through breakaway.
#[test]
fn ros3p_follows_rk4_through_stick_slip() {
    let run = |integrator, substeps| {
        let cfg = PlantConfig {
            integrator,
            substeps,
            motor_friction: fig4_motor_friction(),
            link_friction: Friction {
                coulomb_nm: 1.5e-3,
                stiction_nm: 2e-3,
                stribeck_rad_s: 0.5,
                smoothing_rad_s: 0.05,
                viscous_nms: 0.0,
            },
            ..PlantConfig::default()
        };
        let mut p = TruthPlant::new(&cfg).unwrap();
        let mut path = alloc::vec::Vec::new();
        for k in 0..4000 {
            if integrator == Integrator::Ros3pAdaptive && k == 4000 - 1 {
                // Most samples take the single step; some around breakaway do not.
                assert!(
                    p.fallbacks() > 0 && p.fallbacks() < 4000 / 4,
                    "{}",
                    p.fallbacks()
                );
            }
            // 0 -> 6 mN m -> 0 -> -6 mN m over 2 s.
            let u = 6e-3 * crate::math::sin(core::f64::consts::PI * k as f64 / 2000.0);
            p.advance(u, &ExternalTorque::default(), 5e-4);
            path.push(p.state());
        }
        path
    };
    let slow = run(Integrator::Rk4, 40);
    let peak = slow.iter().map(|x| x[2].abs()).fold(0.0, f64::max);
    assert!(peak > 0.01, "the link broke away: {peak}");
    for integrator in [Integrator::Ros3p, Integrator::Ros3pAdaptive] {
        let fast = run(integrator, 1);
        for (k, (a, b)) in fast.iter().zip(&slow).enumerate() {
            assert!(
                (a[2] - b[2]).abs() < 1e-4 * peak,
                "{integrator:?} sample {k}: {} vs {}",
                a[2],
                b[2]
            );
        }
    }
}

#[test]
fn friction_table_and_fast_law_match_the_law() {
    for f in [
        Friction {
            coulomb_nm: 1e-3,
            stiction_nm: 1.5e-3,
            stribeck_rad_s: 0.5,
            smoothing_rad_s: 0.05,
            viscous_nms: 2e-5,
        },
        Friction {
            coulomb_nm: 2e-3,
            stiction_nm: 2e-3,
            stribeck_rad_s: 0.0,
            smoothing_rad_s: 0.01,
            viscous_nms: 0.0,
        },
    ] {
        let t = FrictionTable::new(&f);
        assert!(!t.cubics.is_empty());
        let level = f.stiction_nm;
        let slope_scale = level / f.smoothing_rad_s;
        for i in -40_000..=40_000 {
            let v = i as f64 * 1.3e-4;
            let exact = f.torque(v);
            let (fast, dfast) = f.torque_and_slope(v);
            assert!(
                (fast - exact).abs() <= 1e-15 * level,
                "{v}: {fast} vs {exact}"
            );
            let (tab, dtab) = t.eval(v);
            assert!((tab - exact).abs() <= 5e-8 * level, "{v}: {tab} vs {exact}");
            assert!(
                (dtab - dfast).abs() <= 1e-4 * slope_scale,
                "{v}: {dtab} vs {dfast}"
            );
            // The slope is the derivative of the law.
            let dv = 1e-7;
            let num = (f.torque(v + dv) - f.torque(v - dv)) / (2.0 * dv);
            assert!(
                (num - dfast).abs() <= 1e-6 * slope_scale,
                "{v}: {num} vs {dfast}"
            );
        }
        assert!(t.eval(f64::NAN).0.is_nan());
        // The table's edges: its last node, just inside, and far beyond:
        // the bounds check before the index conversion sends each to the right branch.
        let end = t.len_f64 / t.inv_dv;
        for v in [end, end.next_down(), -end, -end.next_down(), 1e300, -1e300] {
            let (tab, _) = t.eval(v);
            let exact = f.torque(v);
            assert!(
                (tab - exact).abs() <= 5e-8 * level.max(exact.abs()),
                "{v}: {tab} vs {exact}"
            );
        }
        // No table: the law itself.
        let direct = FrictionTable::direct(&f);
        assert_eq!(direct.eval(0.3), f.torque_and_slope(0.3));
    }
    // Without Coulomb/stiction: plain viscous, no table.
    let visc = Friction {
        viscous_nms: 3e-5,
        ..Friction::default()
    };
    assert_eq!(FrictionTable::new(&visc).eval(2.0), (6e-5, 3e-5));
}

#[test]
fn true_disturbance_is_zero_on_the_nominal_plant() {
    let cfg = PlantConfig {
        initial_state: [0.1, 1.0, 0.05, -2.0],
        ..PlantConfig::default()
    };
    let p = TruthPlant::new(&cfg).unwrap();
    let d = p.true_disturbance(&Params::paper(), 0.03, &ExternalTorque::default());
    assert!(d[0].abs() < 1e-15 && d[1].abs() < 1e-15, "{d:?}");
    let d = p.true_disturbance(
        &Params::paper(),
        0.03,
        &ExternalTorque {
            motor_nm: 0.0,
            link_nm: 2e-3,
        },
    );
    assert!(
        (d[1] + 2e-3).abs() < 1e-12,
        "external link torque is -tau_mis: {d:?}"
    );
}

#[test]
fn quantisation_rounds_to_counts() {
    let res = 2.0 * std::f64::consts::PI / 1024.0;
    assert_eq!(quantise(res * 3.4, 1024), res * 3.0);
    assert_eq!(quantise(0.123, 0), 0.123);
    assert_eq!(counts_to_rad(512, 1024), std::f64::consts::PI);
}

/// Counts and radians round-trip through the quantiser's very bits, at power-of-two
/// resolutions and others (where `c * 2π / n` and `c * (2π / n)` can differ by an ulp).
#[test]
fn counts_conversion_is_the_quantiser() {
    for n in [1024u32, 4096, 8192, 1000, 2500, 10_000, 65_535] {
        for q in [0.0, 0.123, -0.7, 3.0, -12.345_678_9, 1e3] {
            let c = rad_to_counts(q, n);
            assert_eq!(
                counts_to_rad(c, n).to_bits(),
                quantise(q, n).to_bits(),
                "q {q} n {n}"
            );
        }
    }
    assert_eq!(rad_to_counts(-0.5 * rad_per_count(4096), 4096), -1);
    assert_eq!(rad_to_counts(f64::NAN, 4096), 0);
    assert!(rad_per_count(0).is_finite());
}
