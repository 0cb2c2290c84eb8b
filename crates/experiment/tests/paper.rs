//! The paper's claims, measured on the built-in scenarios, and golden numbers that make any
//! change to the simulation visible.

use sea_core::analysis::{max_stable_bandwidth, spectral_radius};
use sea_core::controller::{ControllerConfig, Law};
use sea_core::gains::Pole;
use sea_core::model::Params;
use sea_core::observer::ObserverKind;
use sea_core::sim::{run, with_law};
use sea_core::velocity::VelocitySource;
use sea_experiment::builtin;

#[test]
fn nominal_step_is_tracked_within_one_percent_by_both_laws() {
    let e = builtin("nominal").unwrap();
    for law in [Law::Prc, Law::Dfc] {
        let m = run(&with_law(&e, law), |_| {}).unwrap();
        assert!(
            m.max_abs_error < 0.01 * 0.32,
            "{law:?}: {}",
            m.max_abs_error
        );
    }
}

#[test]
fn fig4_and_fig6_prc_error_in_disturbance_windows_is_below_a_fifth_of_dfc() {
    for (name, windows) in [
        ("fig4", &["friction", "hand", "after"][..]),
        ("fig6-1hz", &["load"][..]),
        ("fig6-5hz", &["load"][..]),
    ] {
        let e = builtin(name).unwrap();
        let p = run(&with_law(&e, Law::Prc), |_| {}).unwrap();
        let d = run(&with_law(&e, Law::Dfc), |_| {}).unwrap();
        for w in windows {
            let (pw, dw) = (p.window(w).unwrap(), d.window(w).unwrap());
            assert!(
                pw.rms_error <= dw.rms_error / 5.0,
                "{name} {w}: PRC {} vs DFC {}",
                pw.rms_error,
                dw.rms_error
            );
        }
    }
    // DFC sits at a friction steady-state error in fig4 that PRC removes (window means).
    let e = builtin("fig4").unwrap();
    let d = run(&with_law(&e, Law::Dfc), |_| {}).unwrap();
    let p = run(&with_law(&e, Law::Prc), |_| {}).unwrap();
    let (dm, pm) = (
        d.window("friction").unwrap().mean_error,
        p.window("friction").unwrap().mean_error,
    );
    assert!(
        dm.abs() > 0.02 && pm.abs() < dm.abs() / 20.0,
        "DFC mean {dm}, PRC mean {pm}"
    );
}

#[test]
fn fig7_force_error_falls_and_noise_rises_with_bandwidth_up_to_500() {
    let e = builtin("fig7").unwrap();
    let mut last: Option<(f64, f64)> = None;
    for g in [100.0, 200.0, 350.0, 500.0] {
        let mut eg = e.clone();
        eg.controller.dob_bandwidth_rad_s = g;
        let m = run(&eg, |_| {}).unwrap();
        assert!(m.stable);
        if let Some((err, noise)) = last {
            assert!(
                m.rms_error < err,
                "g={g}: rms {} not below {err}",
                m.rms_error
            );
            assert!(
                m.u_noise > noise,
                "g={g}: u_noise {} not above {noise}",
                m.u_noise
            );
        }
        last = Some((m.rms_error, m.u_noise));
    }
}

fn cfg(observer: ObserverKind, velocity: VelocitySource, poles: [f64; 4]) -> ControllerConfig {
    ControllerConfig {
        observer,
        velocity,
        poles: poles.iter().map(|&p| Pole::real(p)).collect(),
        ..ControllerConfig::default()
    }
}

#[test]
fn digital_observer_is_stable_at_the_papers_bandwidths_and_the_papers_form_has_a_limit() {
    let p = Params::paper();
    let f1000 = VelocitySource::FilteredDifference {
        bandwidth_rad_s: 1000.0,
    };
    for (poles, g) in [
        ([-100.0; 4], 700.0),
        ([-75.0, -75.0, -100.0, -100.0], 750.0),
    ] {
        for vel in [VelocitySource::Measured, f1000] {
            let mut c = cfg(ObserverKind::Digital, vel, poles);
            c.dob_bandwidth_rad_s = g;
            let rho = spectral_radius(&c, &p).unwrap();
            assert!(rho < 1.0, "{poles:?} g={g} {vel:?}: rho {rho}");
        }
    }
    // Velocity filter inside the loop limits both designs (the numbers in docs/results.md).
    let f300 = VelocitySource::FilteredDifference {
        bandwidth_rad_s: 300.0,
    };
    let lim = |o, v| max_stable_bandwidth(&cfg(o, v, [-100.0; 4]), &p, 1.0, 5000.0).unwrap();
    let paper_exact = lim(ObserverKind::Paper, VelocitySource::Measured);
    assert!(!paper_exact.beyond_range);
    let g = paper_exact.max_stable.unwrap();
    assert!((g - 1570.7).abs() < 5.0, "{g}");
    let g = lim(ObserverKind::Paper, f300).max_stable.unwrap();
    assert!((g - 184.6).abs() < 1.0, "{g}");
    let g = lim(ObserverKind::Digital, f1000).max_stable.unwrap();
    assert!((g - 1093.1).abs() < 2.0, "{g}");
    assert!(lim(ObserverKind::Digital, VelocitySource::Measured).beyond_range);
}

/// Golden numbers: fixed-seed runs pinned to 1e-12 relative. A change here must be explained.
#[test]
fn golden_metrics_are_pinned() {
    let close = |a: f64, b: f64| ((a - b) / b).abs() < 1e-12;
    let m = run(&builtin("fig4").unwrap(), |_| {}).unwrap();
    assert!(
        close(m.rms_error, 0.0034049100084512078),
        "{:?}",
        m.rms_error
    );
    assert!(close(m.u_noise, 0.01713886859930329), "{:?}", m.u_noise);
    assert!(
        close(m.windows[0].rms_error, 0.003848800491863127),
        "{:?}",
        m.windows[0].rms_error
    );
    let m = run(&builtin("fig7").unwrap(), |_| {}).unwrap();
    assert!(
        close(m.rms_error, 0.00039222410637209206),
        "{:?}",
        m.rms_error
    );
    assert!(close(m.u_noise, 0.001118860861439175), "{:?}", m.u_noise);
}

/// Determinism: two runs of the same experiment are identical bit for bit.
#[test]
fn runs_are_deterministic() {
    let e = builtin("fig8-5hz").unwrap();
    let mut a = Vec::new();
    let mut b = Vec::new();
    run(&e, |s| a.push(s.values())).unwrap();
    run(&e, |s| b.push(s.values())).unwrap();
    assert!(a
        .iter()
        .zip(&b)
        .all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())));
}

/// With the paper's literal 2048/1024-count encoders the digital observer at 700 rad/s chatters
/// on quantisation noise; the position-only encoder observer keeps PRC working there.
#[test]
fn encoder_observer_copes_with_2048_1024_counts_at_700_rad_s() {
    let mut e = builtin("fig4").unwrap();
    e.plant.motor_counts_per_rev = 2048;
    e.plant.link_counts_per_rev = 1024;
    let digital = run(&e, |_| {}).unwrap();
    let mut enc = e.clone();
    enc.controller.observer = ObserverKind::Encoder;
    let prc = run(&enc, |_| {}).unwrap();
    let dfc = run(&with_law(&enc, Law::Dfc), |_| {}).unwrap();
    let (p, d) = (
        prc.window("friction").unwrap().rms_error,
        dfc.window("friction").unwrap().rms_error,
    );
    assert!(p < d / 5.0, "friction window: PRC {p} vs DFC {d}");
    assert!(
        prc.u_noise < digital.u_noise / 4.0,
        "u_noise encoder {} vs digital {}",
        prc.u_noise,
        digital.u_noise
    );
    assert!(
        prc.rms_error < digital.rms_error / 5.0,
        "rms encoder {} vs digital {}",
        prc.rms_error,
        digital.rms_error
    );
    let c = cfg(
        ObserverKind::Encoder,
        VelocitySource::default(),
        [-100.0; 4],
    );
    assert!(
        max_stable_bandwidth(&c, &Params::paper(), 1.0, 5000.0)
            .unwrap()
            .beyond_range
    );
}
