//! The page's design view (controller design: poles, g): the gain, the sampled loop's
//! eigenvalues, its Bode curves, the DOb root locus and the response to a link-side disturbance
//! step of an experiment's controller, as JSON (sea-core's `analysis`, `frequency`, `locus` and
//! `sim`; nothing is computed here). Pure functions plus their wasm-bindgen wrappers.

use crate::lab::parse_config;
use sea_core::analysis::{closed_loop_poles, sampled_loop, sampled_state_feedback_poles};
use sea_core::controller::{Law, Mode};
use sea_core::experiment::{Disturbance, Profile, Side};
use sea_core::frequency::{self, Response};
use sea_core::locus::dob_locus;
use sea_core::reference::Reference;
use sea_core::Experiment;
use sea_experiment::design_json::{self as shared, with_law};
use serde_json::{json, Map, Value};
use wasm_bindgen::prelude::*;

/// Most frequency points per call.
pub const MAX_POINTS: usize = 2000;
/// Most locus points per call.
pub const MAX_LOCUS_POINTS: usize = 400;

fn poles(v: &[sea_core::gains::Pole]) -> Value {
    Value::Array(v.iter().map(|p| json!({"re": p.re, "im": p.im})).collect())
}

/// The design view of `e`: `{K, sampled: {prc: {z, s, spectral_radius}, dfc: ..},
/// state_feedback_poles, frequencies_rad_s, responses: {name: {unit, prc: {magnitude,
/// phase_deg}, dfc: ..}}}` with `points` log-spaced frequencies from 1 rad/s to Nyquist (the grid
/// of `sea bode --points`).
pub fn view_json(e: &Experiment, points: usize) -> Result<String, String> {
    if !(2..=MAX_POINTS).contains(&points) {
        return Err(format!("points: must be in 2..={MAX_POINTS}, got {points}"));
    }
    let s = |x: sea_core::CoreError| x.to_string();
    let cfg = &e.controller;
    let k = sea_core::Controller::new(cfg, &e.nominal)
        .map_err(s)?
        .gain();
    let nyq = frequency::nyquist_rad_s(cfg.ts_s);
    let w = frequency::log_frequencies(1.0, nyq, points).map_err(s)?;
    let mut sampled = Map::new();
    let mut resp: Map<String, Value> = Response::ALL
        .iter()
        .map(|r| (r.name().to_string(), json!({"unit": r.unit()})))
        .collect();
    for law in [Law::Prc, Law::Dfc] {
        let el = with_law(e, law);
        let lp = sampled_loop(&el.controller, &el.nominal).map_err(s)?;
        let ev =
            sea_core::linalg::eigenvalues(&lp.transition).ok_or("eigenvalues did not converge")?;
        let rho = ev
            .iter()
            .map(|z| sea_core::math::hypot(z.re, z.im))
            .fold(0.0, f64::max);
        let sp = closed_loop_poles(&el.controller, &el.nominal).map_err(s)?;
        sampled.insert(
            law.name().into(),
            json!({
                "z": ev.iter().map(|z| json!([z.re, z.im])).collect::<Vec<_>>(),
                "s": poles(&sp), "spectral_radius": rho, "stable": rho < 1.0,
            }),
        );
        let b = frequency::bode_all(&lp, &Response::ALL, &w).map_err(s)?;
        for (r, bb) in Response::ALL.iter().zip(b) {
            resp[r.name()][law.name()] =
                json!({"magnitude": bb.magnitude, "phase_deg": bb.phase_deg});
        }
    }
    let sf = sampled_state_feedback_poles(cfg, &e.nominal).map_err(s)?;
    Ok(json!({
        "K": [k[0], k[1], k[2], k[3]], "poles": poles(&cfg.poles), "ts_s": cfg.ts_s,
        "dob_bandwidth_rad_s": cfg.dob_bandwidth_rad_s, "observer": cfg.observer.name(),
        "nyquist_rad_s": nyq, "sampled": Value::Object(sampled), "state_feedback_poles": poles(&sf),
        "frequencies_rad_s": w, "responses": Value::Object(resp),
    })
    .to_string())
}

/// The DOb root locus of `e`'s PRC loop: `{points: [{g_rad_s, spectral_radius, z: [[re, im],
/// ..]}], crossings: [{g_rad_s, loses_stability}]}`.
pub fn locus_json(e: &Experiment, from: f64, to: f64, points: usize) -> Result<String, String> {
    if !(2..=MAX_LOCUS_POINTS).contains(&points) {
        return Err(format!(
            "points: must be in 2..={MAX_LOCUS_POINTS}, got {points}"
        ));
    }
    let el = with_law(e, Law::Prc);
    let l = dob_locus(&el.controller, &el.nominal, from, to, points).map_err(|x| x.to_string())?;
    Ok(shared::locus(&l, "z").to_string())
}

/// What the page's python-control export needs: the nominal parameters, the design (poles, gain
/// design, K) and the sampled loop's matrices `{M, B, C, D}` for PRC and DFC
/// ([`sea_core::analysis::SampledLoop`]).
pub fn loop_json(e: &Experiment) -> Result<String, String> {
    let s = |x: sea_core::CoreError| x.to_string();
    let cfg = &e.controller;
    let k = sea_core::Controller::new(cfg, &e.nominal)
        .map_err(s)?
        .gain();
    let n = &e.nominal;
    let mut v = json!({
        "scenario": e.name, "observer": cfg.observer.name(), "dob_bandwidth_rad_s": cfg.dob_bandwidth_rad_s,
        "ts_s": cfg.ts_s, "poles": poles(&cfg.poles), "K": [k[0], k[1], k[2], k[3]],
        "gain_design": format!("{:?}", cfg.gain_design).to_lowercase(),
        "nominal": {"m1": n.m1, "m2": n.m2, "k": n.k, "b1": n.b1, "b2": n.b2},
    });
    for law in [Law::Prc, Law::Dfc] {
        let el = with_law(e, law);
        let lp = sampled_loop(&el.controller, &el.nominal).map_err(s)?;
        v[law.name()] = json!({
            "M": shared::matrix(&lp.transition), "B": shared::matrix(&lp.input), "C": shared::matrix(&lp.output),
            "D": shared::matrix(&lp.feedthrough),
        });
    }
    Ok(v.to_string())
}

/// When the disturbance step of [`disturbance_json`] starts, s.
pub const DISTURBANCE_T0_S: f64 = 0.05;
/// How long [`disturbance_json`] simulates, s.
pub const DISTURBANCE_S: f64 = 1.5;
/// The step's size when the experiment has no link-side disturbance: fig4's push/pull, N m.
pub const DEFAULT_DISTURBANCE_NM: f64 = 0.004;

/// The size of the disturbance step: the largest |torque| of the experiment's link-side
/// disturbances (what the experiment itself pushes with), else [`DEFAULT_DISTURBANCE_NM`].
pub fn disturbance_size(e: &Experiment) -> f64 {
    let peak = e
        .disturbances
        .iter()
        .filter(|d| d.side == Side::Link)
        .map(|d| match d.profile {
            Profile::Constant { torque_nm, .. }
            | Profile::Push { torque_nm, .. }
            | Profile::PushPull { torque_nm, .. }
            | Profile::Pulse { torque_nm, .. } => torque_nm.abs(),
        })
        .fold(0.0, f64::max);
    if peak > 0.0 {
        peak
    } else {
        DEFAULT_DISTURBANCE_NM
    }
}

/// The designed loop's response to a link-side disturbance step: `e` (its controller, nominal
/// and truth plant) holding a constant zero reference, its own disturbances replaced by one
/// step of [`disturbance_size`] on the link at [`DISTURBANCE_T0_S`], simulated by
/// `sea_core::sim::run` for PRC and DFC over [`DISTURBANCE_S`] (the same `Simulation` the lab
/// runs). `{t, torque_nm, unit, prc: [..], dfc: [..], figures: {prc: {peak, peak_t_s, final},
/// dfc: ..}}`: the link position q2 (position mode) or the spring force (force mode), and its
/// largest deviation, when (after the step) and its last value.
pub fn disturbance_json(e: &Experiment) -> Result<String, String> {
    let torque = disturbance_size(e);
    let mut x = e.clone();
    x.duration_s = DISTURBANCE_S;
    x.reference = Reference::Constant { value: 0.0 };
    x.disturbances = vec![Disturbance {
        side: Side::Link,
        profile: Profile::Constant {
            t0_s: DISTURBANCE_T0_S,
            t1_s: 2.0 * DISTURBANCE_S,
            torque_nm: torque,
            ramp_s: 0.0,
        },
        label: "disturbance step".into(),
    }];
    x.windows.clear();
    x.sweep = None;
    let force = x.controller.mode == Mode::Force;
    let mut t = Vec::new();
    let mut v = json!({"torque_nm": torque, "t0_s": DISTURBANCE_T0_S,
        "unit": if force { "spring force (N m)" } else { "q2 (rad)" }});
    for law in [Law::Prc, Law::Dfc] {
        let first = t.is_empty();
        let mut y = Vec::new();
        sea_core::sim::run(&with_law(&x, law), |s| {
            if first {
                t.push(s.t);
            }
            y.push(if force {
                s.spring_force_true
            } else {
                s.q2_true
            });
        })
        .map_err(|m| m.to_string())?;
        let (mut peak, mut peak_t) = (0.0_f64, DISTURBANCE_T0_S);
        for (ti, yi) in t.iter().zip(&y) {
            if yi.abs() > peak.abs() {
                (peak, peak_t) = (*yi, *ti);
            }
        }
        v["figures"][law.name()] = json!({"peak": peak, "peak_t_s": peak_t - DISTURBANCE_T0_S,
            "final": y.last().copied().unwrap_or(f64::NAN)});
        v[law.name()] = json!(y);
    }
    v["t"] = json!(t);
    Ok(v.to_string())
}

/// The designed loop's response to a link-side disturbance step ([`disturbance_json`]).
#[wasm_bindgen(js_name = designDisturbance)]
pub fn design_disturbance(config_json: &str) -> Result<String, JsError> {
    crate::install_panic_hook();
    let (e, _) = parse_config(config_json).map_err(|m| JsError::new(&m))?;
    disturbance_json(&e).map_err(|m| JsError::new(&m))
}

/// The sampled loop's matrices and the design of a config as JSON ([`loop_json`]).
#[wasm_bindgen(js_name = designLoop)]
pub fn design_loop(config_json: &str) -> Result<String, JsError> {
    crate::install_panic_hook();
    let (e, _) = parse_config(config_json).map_err(|m| JsError::new(&m))?;
    loop_json(&e).map_err(|m| JsError::new(&m))
}

/// Design view of a config (experiment JSON plus lab keys) as JSON ([`view_json`]); throws
/// with a message naming the field.
#[wasm_bindgen(js_name = designView)]
pub fn design_view(config_json: &str, points: usize) -> Result<String, JsError> {
    crate::install_panic_hook();
    let (e, _) = parse_config(config_json).map_err(|m| JsError::new(&m))?;
    view_json(&e, points).map_err(|m| JsError::new(&m))
}

/// DOb root locus of a config's PRC loop as JSON ([`locus_json`]), `points` log-spaced g from
/// `from` to `to` rad/s.
#[wasm_bindgen(js_name = designLocus)]
pub fn design_locus(
    config_json: &str,
    from: f64,
    to: f64,
    points: usize,
) -> Result<String, JsError> {
    crate::install_panic_hook();
    let (e, _) = parse_config(config_json).map_err(|m| JsError::new(&m))?;
    locus_json(&e, from, to, points).map_err(|m| JsError::new(&m))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig4() -> Experiment {
        parse_config(crate::load::builtin_source("fig4").unwrap())
            .unwrap()
            .0
    }

    #[test]
    fn design_view_has_both_laws_and_the_cli_grid() {
        let v: Value = serde_json::from_str(&view_json(&fig4(), 50).unwrap()).unwrap();
        let w = v["frequencies_rad_s"].as_array().unwrap();
        assert_eq!(w.len(), 50);
        assert_eq!(w[0].as_f64(), Some(1.0));
        assert_eq!(w[49].as_f64(), Some(std::f64::consts::PI / 5e-4));
        let r = &v["responses"]["link_disturbance_to_error"];
        assert_eq!(r["prc"]["magnitude"].as_array().unwrap().len(), 50);
        assert!(
            r["prc"]["magnitude"][0].as_f64().unwrap()
                < 0.01 * r["dfc"]["magnitude"][0].as_f64().unwrap()
        );
        assert_eq!(v["sampled"]["prc"]["stable"], Value::Bool(true));
        assert!((v["K"][0].as_f64().unwrap() + 0.1056).abs() < 5e-5);
        assert!(view_json(&fig4(), 1).is_err());
        assert!(view_json(&fig4(), MAX_POINTS + 1).is_err());
    }

    #[test]
    fn locus_reports_points_and_refuses_bad_grids() {
        let v: Value =
            serde_json::from_str(&locus_json(&fig4(), 10.0, 5000.0, 12).unwrap()).unwrap();
        assert_eq!(v["points"].as_array().unwrap().len(), 12);
        assert!(locus_json(&fig4(), 10.0, 5.0, 12).is_err());
        assert!(locus_json(&fig4(), 10.0, 50.0, MAX_LOCUS_POINTS + 1).is_err());
    }

    #[test]
    fn loop_export_has_the_matrices_of_both_laws() {
        let v: Value = serde_json::from_str(&loop_json(&fig4()).unwrap()).unwrap();
        let m = v["prc"]["M"].as_array().unwrap();
        assert_eq!(m.len(), m[0].as_array().unwrap().len());
        assert_eq!(v["dfc"]["B"][0].as_array().unwrap().len(), 7);
        assert_eq!(v["nominal"]["k"].as_f64(), Some(0.14));
    }

    #[test]
    fn disturbance_step_is_rejected_by_prc_and_not_by_dfc() {
        let e = fig4();
        // fig4 pushes its link with 4 mN m: the step has that size.
        assert_eq!(disturbance_size(&e), 0.004);
        let v: Value = serde_json::from_str(&disturbance_json(&e).unwrap()).unwrap();
        let n = v["t"].as_array().unwrap().len();
        assert_eq!(n as f64, (DISTURBANCE_S / e.controller.ts_s).round());
        let last = |law: &str| v[law][n - 1].as_f64().unwrap();
        let peak = |law: &str| v["figures"][law]["peak"].as_f64().unwrap();
        // Nothing moves before the step (constant zero reference, plant at rest).
        assert_eq!(v["prc"][0].as_f64(), Some(0.0));
        // PRC's DOb takes the link torque out; DFC holds the link with the spring alone.
        assert!(
            last("prc").abs() < 0.2 * last("dfc").abs(),
            "{} vs {}",
            last("prc"),
            last("dfc")
        );
        assert!(peak("dfc").abs() > peak("prc").abs());
        assert!(
            last("dfc") > 0.0,
            "a positive link torque pushes q2 forward"
        );
    }
}
