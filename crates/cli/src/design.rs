//! `sea bode` and `sea locus`: the frequency responses and the DOb root locus of the sampled
//! closed loop that runs (sea-core's `frequency` and `locus`), as text, JSON or SVG.

use crate::args::{BodeArgs, LocusArgs};
use anyhow::{anyhow, bail, Result};
use plotters::prelude::*;
use sea_core::analysis::{sampled_loop, SampledLoop};
use sea_core::controller::Law;
use sea_core::frequency::{self, Bode, Response};
use sea_core::locus::{dob_locus, Locus};
use sea_core::Experiment;
use sea_experiment::design_json::{locus as locus_json, matrix, with_law};
use serde_json::{json, Map, Value};

/// The laws of `--law`, each at most once.
fn laws(given: &[Law]) -> Result<Vec<Law>> {
    let mut v = Vec::new();
    for &l in given {
        if v.contains(&l) {
            bail!("--law: {} given twice", l.name());
        }
        v.push(l);
    }
    Ok(v)
}

/// `--points`, `default` when absent, within 2..=max.
fn points(given: Option<usize>, default: usize, max: usize) -> Result<usize> {
    let n = given.unwrap_or(default);
    if !(2..=max).contains(&n) {
        bail!("--points: must be in 2..={max}, got {n}");
    }
    Ok(n)
}

fn loop_json(lp: &SampledLoop) -> Value {
    json!({
        "M": matrix(&lp.transition), "B": matrix(&lp.input),
        "C": matrix(&lp.output), "D": matrix(&lp.feedthrough), "ts_s": lp.ts_s,
        "inputs": ["motor_disturbance_nm", "link_disturbance_nm", "q2_des", "q2_des'", "q2_des''",
                   "q2_des'''", "q2_des''''"],
        "outputs": ["q2", "error", "motor_estimate_nm", "link_estimate_nm", "u_nm"],
    })
}

fn settings_json(e: &Experiment) -> Value {
    let c = &e.controller;
    json!({
        "scenario": e.name, "observer": c.observer.name(), "dob_bandwidth_rad_s": c.dob_bandwidth_rad_s,
        "poles": super::poles_json(&c.poles), "ts_s": c.ts_s,
        "gain_design": c.gain_design.name(),
    })
}

/// `sea bode`.
pub fn bode(a: &BodeArgs) -> Result<()> {
    let e = super::experiment(&a.source, None, &a.overrides)?;
    let laws = laws(&a.law)?;
    let which = if a.responses.is_empty() {
        Response::ALL.to_vec()
    } else {
        a.responses.clone()
    };
    let ts = e.controller.ts_s;
    let nyq = frequency::nyquist_rad_s(ts);
    let from = a.from.unwrap_or(1.0);
    let to = a.to.unwrap_or(nyq);
    if to > nyq {
        bail!("--to: must not exceed the Nyquist frequency pi/Ts = {nyq} rad/s, got {to}");
    }
    let w = frequency::log_frequencies(from, to, points(a.points, 300, 20_000)?)
        .map_err(|err| anyhow!("{err}"))?;
    let mut curves: Vec<(Law, Vec<Bode>, SampledLoop)> = Vec::new();
    for &law in &laws {
        let el = with_law(&e, law);
        let lp = sampled_loop(&el.controller, &el.nominal).map_err(|err| anyhow!("{err}"))?;
        let b = frequency::bode_all(&lp, &which, &w).map_err(|err| anyhow!("{err}"))?;
        curves.push((law, b, lp));
    }
    if let Some(path) = &a.plot {
        bode_svg(path, &e, &w, &which, &curves)?;
    }
    if a.json {
        let mut resp = Map::new();
        for (ri, r) in which.iter().enumerate() {
            let mut per = Map::new();
            per.insert("unit".into(), r.unit().into());
            for (law, b, _) in &curves {
                per.insert(
                    law.name().into(),
                    json!({"magnitude": b[ri].magnitude, "phase_deg": b[ri].phase_deg}),
                );
            }
            resp.insert(r.name().into(), Value::Object(per));
        }
        let mut j = json!({
            "settings": settings_json(&e), "nyquist_rad_s": nyq, "frequencies_rad_s": w,
            "responses": Value::Object(resp),
        });
        if a.matrices {
            let m: Map<String, Value> = curves
                .iter()
                .map(|(law, _, lp)| (law.name().to_string(), loop_json(lp)))
                .collect();
            j["matrices"] = Value::Object(m);
        }
        println!("{j}");
        return Ok(());
    }
    println!(
        "{}: sampled closed loop, {} observer, g = {} rad/s, Ts = {ts} s (Nyquist {nyq:.1} rad/s)",
        e.name,
        e.controller.observer.name(),
        e.controller.dob_bandwidth_rad_s
    );
    // A short table: magnitudes at about one frequency per decade.
    let picks: Vec<usize> = {
        let mut v: Vec<usize> = Vec::new();
        let mut next = from;
        for (i, wi) in w.iter().enumerate() {
            if *wi >= next {
                v.push(i);
                next = wi * 10.0;
            }
        }
        if v.last() != Some(&(w.len() - 1)) {
            v.push(w.len() - 1);
        }
        v
    };
    for (ri, r) in which.iter().enumerate() {
        println!("{} ({}), |H| and phase:", r.name(), r.unit());
        for &i in &picks {
            print!("  w = {:>8.1} rad/s", w[i]);
            for (law, b, _) in &curves {
                print!(
                    "   {} {:>11.4e} {:>8.1} deg",
                    law.name(),
                    b[ri].magnitude[i],
                    b[ri].phase_deg[i]
                );
            }
            println!();
        }
    }
    if let Some(path) = &a.plot {
        println!("wrote {path}");
    }
    Ok(())
}

fn svg_path(path: &str) -> Result<()> {
    if !path.ends_with(".svg") {
        bail!("--plot: only .svg output is supported, got {path:?}");
    }
    Ok(())
}

fn color(law: Law, k: usize) -> RGBColor {
    let prc = [
        RGBColor(31, 119, 180),
        RGBColor(23, 190, 207),
        RGBColor(44, 160, 44),
    ];
    let dfc = [
        RGBColor(214, 39, 40),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
    ];
    match law {
        Law::Prc => prc[k % 3],
        Law::Dfc => dfc[k % 3],
    }
}

type Curves = [(Law, Vec<Bode>, SampledLoop)];

fn bode_svg(
    path: &str,
    e: &Experiment,
    w: &[f64],
    which: &[Response],
    curves: &Curves,
) -> Result<()> {
    svg_path(path)?;
    let root = SVGBackend::new(path, (1000, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|err| anyhow!("{err}"))?;
    let panels = root.split_evenly((2, 1));
    let (w0, w1) = (w[0], w[w.len() - 1]);
    let db = |m: f64| 20.0 * m.max(1e-300).log10();
    let range = |f: &dyn Fn(&Bode, usize) -> f64| {
        crate::plot::padded_range(
            curves
                .iter()
                .flat_map(|(_, b, _)| b.iter())
                .flat_map(|bb| (0..w.len()).map(move |i| f(bb, i))),
        )
    };
    let panel = |area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
                 title: &str,
                 ylabel: &str,
                 f: &dyn Fn(&Bode, usize) -> f64|
     -> Result<()> {
        let (lo, hi) = range(f);
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d((w0..w1).log_scale(), lo..hi)
            .map_err(|err| anyhow!("{err}"))?;
        chart
            .configure_mesh()
            .x_desc("w (rad/s)")
            .y_desc(ylabel)
            .draw()
            .map_err(|err| anyhow!("{err}"))?;
        for (law, b, _) in curves {
            for (ri, r) in which.iter().enumerate() {
                let points = (0..w.len()).map(|i| (w[i], f(&b[ri], i)));
                let label = format!("{} {}", law.name().to_uppercase(), r.name());
                crate::plot::labelled_line(&mut chart, points, color(*law, ri), 2, label)?;
            }
        }
        crate::plot::legend(&mut chart)
    };
    panel(
        &panels[0],
        &format!(
            "{}: sampled closed loop, g = {} rad/s: magnitude",
            e.name, e.controller.dob_bandwidth_rad_s
        ),
        "dB",
        &|b, i| db(b.magnitude[i]),
    )?;
    panel(&panels[1], "phase", "deg", &|b, i| b.phase_deg[i])?;
    root.present()
        .map_err(|err| anyhow!("cannot write {path}: {err}"))?;
    Ok(())
}

/// `sea locus`.
pub fn locus(a: &LocusArgs) -> Result<()> {
    let e = super::experiment(&a.source, None, &a.overrides)?;
    let laws = laws(&a.law)?;
    let from = a.from.unwrap_or(1.0);
    let to = a.to.unwrap_or(5000.0);
    let n = points(a.points, 200, 2000)?;
    let mut all: Vec<(Law, Locus)> = Vec::new();
    for &law in &laws {
        let el = with_law(&e, law);
        let l =
            dob_locus(&el.controller, &el.nominal, from, to, n).map_err(|err| anyhow!("{err}"))?;
        all.push((law, l));
    }
    if let Some(path) = &a.plot {
        locus_svg(path, &e, &all)?;
    }
    if a.json {
        let mut j = Map::new();
        j.insert("settings".into(), settings_json(&e));
        for (law, l) in &all {
            j.insert(law.name().into(), locus_json(l, "eigenvalues"));
        }
        println!("{}", Value::Object(j));
        return Ok(());
    }
    println!(
        "{}: DOb root locus, g from {from} to {to} rad/s ({n} points), {} observer, poles [{}]",
        e.name,
        e.controller.observer.name(),
        super::fmt_poles(&e.controller.poles)
    );
    for (law, l) in &all {
        let rho_min = l
            .points
            .iter()
            .min_by(|a, b| a.spectral_radius.total_cmp(&b.spectral_radius));
        print!("  {}: ", law.name());
        if l.crossings.is_empty() {
            let stable = l.points.first().is_some_and(|p| p.spectral_radius < 1.0);
            print!(
                "no unit-circle crossing ({} over the whole range)",
                if stable { "stable" } else { "unstable" }
            );
        } else {
            let s: Vec<String> = l
                .crossings
                .iter()
                .map(|c| {
                    format!(
                        "{} at g = {:.2} rad/s",
                        if c.loses_stability {
                            "loses stability"
                        } else {
                            "regains stability"
                        },
                        c.g_rad_s
                    )
                })
                .collect();
            print!("{}", s.join(", "));
        }
        if let Some(p) = rho_min {
            print!(
                "; smallest spectral radius {:.5} at g = {:.1}",
                p.spectral_radius, p.g_rad_s
            );
        }
        println!();
    }
    if let Some(path) = &a.plot {
        println!("wrote {path}");
    }
    Ok(())
}

fn locus_svg(path: &str, e: &Experiment, all: &[(Law, Locus)]) -> Result<()> {
    svg_path(path)?;
    let root = SVGBackend::new(path, (900 * all.len() as u32 / 2 + 450, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|err| anyhow!("{err}"))?;
    let panels = root.split_evenly((1, all.len()));
    for ((law, l), area) in all.iter().zip(panels.iter()) {
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{} {}: z-plane eigenvalues vs g",
                    e.name,
                    law.name().to_uppercase()
                ),
                ("sans-serif", 16),
            )
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(40)
            .build_cartesian_2d(-1.2..1.2, -1.2..1.2)
            .map_err(|err| anyhow!("{err}"))?;
        chart
            .configure_mesh()
            .x_desc("Re z")
            .y_desc("Im z")
            .draw()
            .map_err(|err| anyhow!("{err}"))?;
        chart
            .draw_series(LineSeries::new(
                (0..=200).map(|i| {
                    let t = i as f64 / 200.0 * std::f64::consts::TAU;
                    (t.cos(), t.sin())
                }),
                BLACK.stroke_width(1),
            ))
            .map_err(|err| anyhow!("{err}"))?;
        let n = l.points.len().max(2) as f64;
        for (k, p) in l.points.iter().enumerate() {
            // Colour runs from blue (small g) to red (large g).
            let t = k as f64 / (n - 1.0);
            let c = RGBColor((40.0 + 200.0 * t) as u8, 60, (240.0 - 200.0 * t) as u8);
            chart
                .draw_series(
                    p.eigenvalues
                        .iter()
                        .filter(|z| z.norm() < 1.2)
                        .map(|z| Circle::new((z.re, z.im), 2, c.filled())),
                )
                .map_err(|err| anyhow!("{err}"))?;
        }
    }
    root.present()
        .map_err(|err| anyhow!("cannot write {path}: {err}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laws_and_points_are_checked() {
        assert_eq!(laws(&[Law::Dfc]).unwrap(), vec![Law::Dfc]);
        let twice = laws(&[Law::Prc, Law::Prc]).unwrap_err();
        assert!(twice.to_string().contains("prc given twice"), "{twice}");
        assert_eq!(points(None, 10, 100).unwrap(), 10);
        assert!(points(Some(1), 10, 100).is_err());
        assert!(points(Some(101), 10, 100).is_err());
        assert_eq!(points(Some(100), 10, 100).unwrap(), 100);
    }
}
