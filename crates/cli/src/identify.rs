//! `sea identify`: design the identification experiment, and fit the nominal model (m1, m2, k,
//! b1, b2, Coulomb friction) with 95 % intervals from a run's u, q1, q2 (crate sea-ident).

use crate::args::{IdentDesignArgs, IdentifyAction, IdentifyArgs};
use anyhow::{anyhow, bail, Context, Result};
use plotters::prelude::*;
use sea_core::Experiment;
use sea_ident::design::{design, DesignSpec};
use sea_ident::fit::{fit, Excitation, Fit, FitOptions, NAMES, UNITS};
use sea_ident::frf::{self, Frf};

/// Entry point of `sea identify ...`.
pub fn dispatch(a: &IdentifyArgs) -> Result<()> {
    match &a.action {
        Some(IdentifyAction::Design(d)) => design_cmd(d),
        None => fit_cmd(a),
    }
}

fn load(path: &str) -> Result<Experiment> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
    sea_experiment::from_json(&text).map_err(|e| anyhow!("{path}: {e}"))
}

fn design_cmd(a: &IdentDesignArgs) -> Result<()> {
    let mut s = DesignSpec::default();
    if let Some(path) = &a.from {
        let e = load(path)?;
        s.nominal = e.nominal;
        s.plant = e.plant;
        s.torque_limit_nm = e.controller.torque_limit_nm;
    }
    if let Some(v) = a.torque_limit {
        s.torque_limit_nm = v;
    }
    if let Some(v) = a.link_range {
        s.link_range_rad = v;
    }
    s.f_max_hz = a.f_max.or(s.f_max_hz);
    s.periods = a.periods.unwrap_or(s.periods);
    s.phase_seed = a.seed.unwrap_or(s.phase_seed);
    let d = design(&s).map_err(|e| anyhow!("{e}"))?;
    let text = sea_experiment::to_json(&d.experiment) + "\n";
    // What we write must load back through the same loader as every experiment file.
    sea_experiment::from_json(&text).map_err(|e| anyhow!("designed file does not load: {e}"))?;
    match &a.out {
        Some(path) => {
            std::fs::write(path, &text).with_context(|| format!("cannot write {path}"))?;
            eprintln!(
                "wrote {path}: {:.1} s, feed-forward peak {:.4} N m (limit {}), link peak {:.3} rad, crest factor {:.2}",
                d.experiment.duration_s,
                d.peak_torque_nm,
                d.experiment.controller.torque_limit_nm,
                d.peak_link_rad,
                d.crest_factor
            );
        }
        None => print!("{text}"),
    }
    Ok(())
}

fn fit_cmd(a: &IdentifyArgs) -> Result<()> {
    let Some(csv_path) = &a.run else {
        bail!("usage: sea identify RUN.csv [--experiment FILE] (or `sea identify design`)");
    };
    let text =
        std::fs::read_to_string(csv_path).with_context(|| format!("cannot read {csv_path}"))?;
    let run = sea_ident::csv::parse(&text).map_err(|e| anyhow!("{csv_path}: {e}"))?;
    let exp = a.experiment.as_deref().map(load).transpose()?;
    let mut opts = match &exp {
        Some(e) => FitOptions::for_experiment(e).map_err(|err| anyhow!("{err}"))?,
        None => FitOptions::default(),
    };
    if let Some(e) = &exp {
        if (e.controller.ts_s - run.ts_s).abs() > 1e-6 * run.ts_s {
            bail!(
                "{csv_path}: sample time {} s differs from the experiment's {} s",
                run.ts_s,
                e.controller.ts_s
            );
        }
    }
    if let Some(v) = a.friction_smoothing {
        opts.friction_smoothing_rad_s = v;
    }
    opts.fit_friction = !a.no_friction;
    let f = fit(&run, &opts).map_err(|e| anyhow!("{csv_path}: {e}"))?;
    let response = match &exp {
        Some(e) => Some(
            frf::measure(&run, &Excitation::of(e).map_err(|err| anyhow!("{err}"))?)
                .map_err(|err| anyhow!("{csv_path}: {err}"))?,
        ),
        None => None,
    };
    if let Some(path) = &a.write {
        let mut out = exp
            .clone()
            .unwrap_or_else(|| sea_experiment::builtin("nominal").expect("built-in nominal"));
        out.nominal = f.params;
        let text = sea_experiment::to_json(&out) + "\n";
        sea_experiment::from_json(&text).map_err(|e| anyhow!("fitted nominal refused: {e}"))?;
        std::fs::write(path, text).with_context(|| format!("cannot write {path}"))?;
    }
    if let Some(path) = &a.plot {
        let (Some(r), Some(e)) = (&response, &exp) else {
            bail!("--plot needs --experiment (the FRF is read at the multisine's harmonics)");
        };
        plot_frf(path, r, &f, &e.nominal, run.ts_s)?;
    }
    if a.json {
        println!("{}", to_json(&f, response.as_ref(), run.ts_s)?);
    } else {
        print_fit(&f, response.as_ref());
        if let Some(p) = &a.write {
            println!("  wrote {p} with the fitted nominal");
        }
        if let Some(p) = &a.plot {
            println!("  wrote {p}");
        }
    }
    Ok(())
}

fn to_json(f: &Fit, r: Option<&Frf>, ts_s: f64) -> Result<serde_json::Value> {
    let report = sea_ident::report::Report::new(f, r, ts_s).map_err(|e| anyhow!("{e}"))?;
    Ok(serde_json::to_value(report)?)
}

fn print_fit(f: &Fit, r: Option<&Frf>) {
    println!(
        "identify: {} samples, filter {:.0} Hz, residual rms {:.2e} / {:.2e} N m (motor / link), Newey-West lag {}",
        f.samples, f.options.filter_cutoff_hz, f.rms_motor_nm, f.rms_link_nm, f.hac_lag
    );
    for (i, n) in NAMES.iter().enumerate() {
        let e = &f.estimates[i];
        println!(
            "  {n:<17} {:>11.4e}  +/- {:>9.2e}  95% [{:>11.4e}, {:>11.4e}]  {}",
            e.value, e.std, e.ci95[0], e.ci95[1], UNITS[i]
        );
    }
    println!(
        "  nominal section: {}",
        serde_json::to_string(&f.params).expect("params serialise")
    );
    if let Some(r) = r {
        let worst = r
            .points
            .iter()
            .map(|p| p.q2_std / frf::abs(p.q2))
            .fold(0.0, f64::max);
        println!(
            "  FRF: {} harmonics {:.1} .. {:.1} Hz over {} periods, largest relative std of q2/u {:.1} %",
            r.points.len(),
            r.points.first().map(|p| p.f_hz).unwrap_or(0.0),
            r.points.last().map(|p| p.f_hz).unwrap_or(0.0),
            r.periods,
            100.0 * worst
        );
    }
}

fn db(x: f64) -> f64 {
    20.0 * x.max(1e-300).log10()
}

/// Bode magnitude of q1/u and q2/u: the measured FRF with +/- 2 std bars, the fitted model and the
/// prior model.
fn plot_frf(path: &str, r: &Frf, f: &Fit, prior: &sea_core::model::Params, ts: f64) -> Result<()> {
    if !path.ends_with(".svg") {
        bail!("--plot: only .svg output is supported, got {path:?}");
    }
    let err = |e: &dyn std::fmt::Display| anyhow!("{path}: {e}");
    let (flo, fhi) = (
        r.points.first().map(|p| p.f_hz).unwrap_or(1.0) * 0.8,
        r.points.last().map(|p| p.f_hz).unwrap_or(100.0) * 1.25,
    );
    let grid: Vec<f64> = (0..400)
        .map(|i| flo * (fhi / flo).powf(i as f64 / 399.0))
        .collect();
    let curve = |p: &sea_core::model::Params, which: usize| -> Vec<(f64, f64)> {
        grid.iter()
            .filter_map(|&fr| {
                frf::model(p, ts, fr)
                    .ok()
                    .map(|(a, b)| (fr, db(frf::abs(if which == 1 { a } else { b }))))
            })
            .collect()
    };
    let root = SVGBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let panels = root.split_evenly((2, 1));
    let blue = RGBColor(31, 119, 180);
    let grey = RGBColor(140, 140, 140);
    for (k, area) in panels.iter().enumerate() {
        let which = k + 1;
        let meas: Vec<(f64, f64, f64)> = r
            .points
            .iter()
            .map(|p| {
                let z = if which == 1 { p.q1 } else { p.q2 };
                let s = if which == 1 { p.q1_std } else { p.q2_std };
                (p.f_hz, frf::abs(z), s)
            })
            .collect();
        let fitted = curve(&f.params, which);
        let prior_c = curve(prior, which);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(_, m, _) in &meas {
            lo = lo.min(db(m));
            hi = hi.max(db(m));
        }
        for &(_, v) in fitted.iter() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let (lo, hi) = (lo - 10.0, hi + 5.0);
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("|q{which} / u| (dB rad/(N m)): measured +/- 2 std, fitted model, prior"),
                ("sans-serif", 16),
            )
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(60)
            .build_cartesian_2d((flo..fhi).log_scale(), lo..hi)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("f (Hz)")
            .draw()
            .map_err(|e| err(&e))?;
        let (prior_label, fitted_label) = ("prior (nominal of the experiment)", "fitted model");
        crate::plot::labelled_line(&mut chart, prior_c, grey, 1, prior_label)?;
        crate::plot::labelled_line(&mut chart, fitted, BLACK, 2, fitted_label)?;
        chart
            .draw_series(meas.iter().map(|&(fr, m, s)| {
                let top = db(m + 2.0 * s);
                let bot = if m > 2.0 * s { db(m - 2.0 * s) } else { lo };
                PathElement::new(vec![(fr, bot), (fr, top)], blue.stroke_width(1))
            }))
            .map_err(|e| err(&e))?;
        chart
            .draw_series(
                meas.iter()
                    .map(|&(fr, m, _)| Circle::new((fr, db(m)), 3, blue.filled())),
            )
            .map_err(|e| err(&e))?
            .label("measured FRF")
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, blue.filled()));
        crate::plot::legend(&mut chart)?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
