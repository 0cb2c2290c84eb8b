//! `sea`: the paper's experiments offline. Every bad input gives a one-line error and exit code 2.

mod args;
mod design;
mod identify;
mod map;
mod map_plot;
mod mcap_out;
mod plot;

use anyhow::{anyhow, bail, Context, Result};
use args::{
    Cli, Command, CompareArgs, GainsArgs, Overrides, RunArgs, Source, StabilityArgs, SweepArgs,
};
use clap::{CommandFactory, Parser};
use sea_core::analysis;
use sea_core::controller::{ControllerConfig, Law};
use sea_core::gains::Pole;
use sea_core::metrics::Metrics;
use sea_core::sim;
use sea_core::velocity::VelocitySource;
use sea_core::Experiment;
use sea_core::Row;
use std::io::Write;

fn main() {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help, --version: clap's own output, exit code 0.
            e.exit();
        }
        Err(e) => fail(&args::one_line(&e)),
    };
    let Some(command) = cli.command else {
        Cli::command().print_help().ok();
        return;
    };
    if let Err(e) = dispatch(command) {
        fail(&format!("{e:#}"));
    }
}

fn fail(msg: &str) -> ! {
    eprintln!("sea: error: {}", msg.replace('\n', " "));
    std::process::exit(2);
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Gains(a) => gains(&a),
        Command::Scenarios => {
            for (n, d) in sea_experiment::builtin_list() {
                println!("{n:<10} {d}");
            }
            Ok(())
        }
        Command::Show { scenario } => {
            let src = sea_experiment::builtin_source(&scenario)
                .ok_or_else(|| unknown_scenario(&scenario))?;
            print!("{src}");
            Ok(())
        }
        Command::Schema => {
            print!("{}", sea_experiment::schema());
            Ok(())
        }
        Command::Check { file } => {
            let e = load_file(&file)?;
            println!(
                "{file}: ok ({}, {} s, {} mode, {} samples)",
                e.name,
                e.duration_s,
                mode_name(&e),
                e.samples()
            );
            Ok(())
        }
        Command::Run(a) => run(&a),
        Command::Compare(a) => compare(&a),
        Command::Sweep(a) => sweep(&a),
        Command::Identify(a) => identify::dispatch(&a),
        Command::Stability(a) => stability(&a),
        Command::Bode(a) => design::bode(&a),
        Command::Locus(a) => design::locus(&a),
        Command::Map(a) => map::command(&a),
    }
}

/// The nominal model of `--file FILE` (e.g. written by `sea identify --write`), else the paper's.
fn nominal_of(file: Option<&str>) -> Result<sea_core::model::Params> {
    Ok(match file {
        Some(path) => load_file(path)?.nominal,
        None => sea_core::model::Params::paper(),
    })
}

fn unknown_scenario(name: &str) -> anyhow::Error {
    anyhow!(
        "unknown scenario {name:?}; known: {}",
        sea_experiment::builtin_names().join(", ")
    )
}

fn load_file(path: &str) -> Result<Experiment> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
    sea_experiment::from_json(&text).map_err(|e| anyhow!("{path}: {e}"))
}

fn mode_name(e: &Experiment) -> &'static str {
    e.controller.mode.name()
}

/// The experiment named by SCENARIO or `--file`, with the command line's overrides.
fn experiment(source: &Source, law: Option<Law>, o: &Overrides) -> Result<Experiment> {
    let mut e = match (&source.file, &source.scenario) {
        (Some(f), None) => load_file(f)?,
        (None, Some(name)) => {
            sea_experiment::builtin(name).ok_or_else(|| unknown_scenario(name))?
        }
        (Some(_), Some(_)) => bail!("give either SCENARIO or --file, not both"),
        (None, None) => bail!("missing SCENARIO (or --file FILE); see `sea scenarios`"),
    };
    if let Some(law) = law {
        e.controller.law = law;
    }
    if let Some(observer) = o.observer {
        e.controller.observer = observer;
    }
    if let Some(g) = o.dob_bandwidth {
        e.controller.dob_bandwidth_rad_s = g;
    }
    if let Some(p) = &o.poles {
        e.controller.poles = p.0.clone();
    }
    // Re-validate after overrides, with field paths.
    sea_experiment::from_json(&sea_experiment::to_json(&e)).map_err(|err| anyhow!("{err}"))
}

fn fmt_poles(p: &[Pole]) -> String {
    p.iter()
        .map(|p| {
            if p.im == 0.0 {
                format!("{:.2}", p.re)
            } else {
                format!("{:.2}{:+.2}j", p.re, p.im)
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn poles_json(p: &[Pole]) -> serde_json::Value {
    serde_json::Value::Array(
        p.iter()
            .map(|p| serde_json::json!({"re": p.re, "im": p.im}))
            .collect(),
    )
}

fn gains(a: &GainsArgs) -> Result<()> {
    let poles = a.poles.0.clone();
    let cfg = ControllerConfig {
        poles: poles.clone(),
        gain_design: a.design,
        ..ControllerConfig::default()
    };
    let nominal = nominal_of(a.file.as_deref())?;
    let c = sea_core::Controller::new(&cfg, &nominal).map_err(|e| anyhow!("{e}"))?;
    let k = c.gain();
    let cl = nominal.a() - nominal.b() * k.transpose();
    let ev = sea_core::linalg::eigenvalues(&nalgebra_dyn(&cl))
        .ok_or_else(|| anyhow!("eigenvalues failed"))?;
    let cont: Vec<Pole> = ev.iter().map(|z| Pole { re: z.re, im: z.im }).collect();
    let sampled =
        analysis::sampled_state_feedback_poles(&cfg, &nominal).map_err(|e| anyhow!("{e}"))?;
    if a.json {
        let j = serde_json::json!({
            "poles": poles_json(&poles), "design": cfg.gain_design.name(),
            "K": [k[0], k[1], k[2], k[3]], "continuous_closed_loop": poles_json(&cont),
            "sampled_closed_loop": poles_json(&sampled), "ts_s": cfg.ts_s,
        });
        println!("{j}");
    } else {
        println!("K = [{:.4} {:.4} {:.4} {:.4}]", k[0], k[1], k[2], k[3]);
        println!(
            "K (full precision) = [{:e}, {:e}, {:e}, {:e}]",
            k[0], k[1], k[2], k[3]
        );
        println!("eig(A - bK)                     = {}", fmt_poles(&cont));
        println!(
            "sampled at Ts = {} s, ln(eig)/Ts = {}",
            cfg.ts_s,
            fmt_poles(&sampled)
        );
    }
    Ok(())
}

fn nalgebra_dyn(m: &sea_core::nalgebra::Matrix4<f64>) -> sea_core::nalgebra::DMatrix<f64> {
    sea_core::nalgebra::DMatrix::from_fn(4, 4, |i, j| m[(i, j)])
}

/// Runs with a progress bar on stderr (hidden when stderr is not a terminal).
fn run_with_progress(e: &Experiment, label: &str, mut f: impl FnMut(&Row)) -> Result<Metrics> {
    let n = e.samples();
    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {percent:>3}%")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(label.to_string());
    let mut i = 0u64;
    let m = sim::run(e, |s| {
        f(s);
        i += 1;
        if i.is_multiple_of(2000) {
            bar.set_position(i);
        }
    })
    .map_err(|err| anyhow!("{err}"))?;
    bar.finish_and_clear();
    Ok(m)
}

fn write_csv(path: &str, rows: &[Row]) -> Result<()> {
    use sea_core::telemetry::{write_csv_header, write_csv_row};
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {path}"))?;
    let mut w = std::io::BufWriter::new(f);
    let mut line = String::with_capacity(1024);
    write_csv_header(&mut line).expect("write to a String");
    w.write_all(line.as_bytes())?;
    for s in rows {
        line.clear();
        write_csv_row(&s.values(), &mut line).expect("write to a String");
        w.write_all(line.as_bytes())?;
    }
    w.flush().with_context(|| format!("cannot write {path}"))?;
    Ok(())
}

fn metrics_json(e: &Experiment, m: &Metrics) -> serde_json::Value {
    let mut j = serde_json::to_value(m).expect("metrics serialise");
    let obj = j.as_object_mut().expect("object");
    obj.insert("scenario".into(), e.name.clone().into());
    obj.insert("controller".into(), e.controller.law.name().into());
    obj.insert("observer".into(), e.controller.observer.name().into());
    obj.insert(
        "dob_bandwidth_rad_s".into(),
        e.controller.dob_bandwidth_rad_s.into(),
    );
    obj.insert("mode".into(), mode_name(e).into());
    j
}

fn print_metrics(e: &Experiment, m: &Metrics) {
    let unit = if mode_name(e) == "force" {
        "N m"
    } else {
        "rad"
    };
    println!(
        "{} ({}, {} observer, g = {} rad/s, {} mode, errors in {unit})",
        e.name,
        e.controller.law.name(),
        e.controller.observer.name(),
        e.controller.dob_bandwidth_rad_s,
        mode_name(e)
    );
    println!("  stable              {}", m.stable);
    println!("  rms error           {:.4e}", m.rms_error);
    println!("  max |error|         {:.4e}", m.max_abs_error);
    println!(
        "  steady-state error  {:.4e} (mean, last 1 s), p2p {:.4e}",
        m.steady_state_error, m.steady_state_p2p
    );
    println!("  control effort      {:.4e} N m rms", m.control_effort);
    println!("  u_noise             {:.4e} N m (std of du)", m.u_noise);
    println!(
        "  estimate error      matched {:.4e}, mismatched {:.4e} N m rms",
        m.estimate_error_matched, m.estimate_error_mismatched
    );
    for w in &m.windows {
        println!(
            "  window {:<10} [{:>5.1}, {:>5.1}) s  rms {:.4e}  max {:.4e}  mean {:.4e}  p2p {:.4e}",
            w.name, w.t0_s, w.t1_s, w.rms_error, w.max_abs_error, w.mean_error, w.p2p_error
        );
    }
}

fn run(a: &RunArgs) -> Result<()> {
    let e = experiment(&a.source, a.controller, &a.overrides)?;
    let out = a.out.as_deref();
    let mut rows = Vec::new();
    let m = run_with_progress(&e, &e.name, |s| {
        if out.is_some() {
            rows.push(*s);
        }
    })?;
    if let Some(path) = out {
        if path.ends_with(".mcap") {
            mcap_out::write(path, &e, &m, &rows)?;
        } else {
            write_csv(path, &rows)?;
        }
    }
    if a.json {
        println!("{}", metrics_json(&e, &m));
    } else {
        print_metrics(&e, &m);
        if let Some(path) = out {
            println!("  wrote {} rows to {path}", rows.len());
        }
    }
    Ok(())
}

fn ratio(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        f64::NAN
    } else {
        a / b
    }
}

fn compare(a: &CompareArgs) -> Result<()> {
    let e = experiment(&a.source, a.controller, &a.overrides)?;
    let (ep, ed) = (sim::with_law(&e, Law::Prc), sim::with_law(&e, Law::Dfc));
    let keep = a.plot.is_some();
    let (mut rp, mut rd) = (Vec::new(), Vec::new());
    let mp = run_with_progress(&ep, "prc", |s| {
        if keep {
            rp.push(*s)
        }
    })?;
    let md = run_with_progress(&ed, "dfc", |s| {
        if keep {
            rd.push(*s)
        }
    })?;
    if let Some(path) = &a.plot {
        plot::compare_svg(path, &e, &rp, &rd)?;
    }
    if a.json {
        let j = serde_json::json!({"prc": metrics_json(&ep, &mp), "dfc": metrics_json(&ed, &md)});
        println!("{j}");
        return Ok(());
    }
    println!("{} — {}", e.name, e.description);
    println!(
        "{:<28} {:>12} {:>12} {:>10}",
        "metric", "PRC", "DFC", "PRC/DFC"
    );
    let row = |name: &str, p: f64, d: f64| {
        println!("{name:<28} {p:>12.4e} {d:>12.4e} {:>10.3}", ratio(p, d))
    };
    row("rms error", mp.rms_error, md.rms_error);
    row("max |error|", mp.max_abs_error, md.max_abs_error);
    row(
        "steady-state error",
        mp.steady_state_error,
        md.steady_state_error,
    );
    row("steady-state p2p", mp.steady_state_p2p, md.steady_state_p2p);
    row("control effort (N m)", mp.control_effort, md.control_effort);
    row("u_noise (N m)", mp.u_noise, md.u_noise);
    for (wp, wd) in mp.windows.iter().zip(&md.windows) {
        row(
            &format!("window {} rms", wp.name),
            wp.rms_error,
            wd.rms_error,
        );
        row(
            &format!("window {} mean", wp.name),
            wp.mean_error,
            wd.mean_error,
        );
    }
    println!("{:<28} {:>12} {:>12}", "stable", mp.stable, md.stable);
    if let Some(path) = &a.plot {
        println!("wrote {path}");
    }
    Ok(())
}

fn sweep(a: &SweepArgs) -> Result<()> {
    let e = experiment(&a.source, a.controller, &a.overrides)?;
    let gs: Vec<f64> = match a.bandwidths.as_slice() {
        [_, ..] => a.bandwidths.clone(),
        [] => e
            .sweep
            .as_ref()
            .map(|s| s.dob_bandwidths_rad_s.clone())
            .ok_or_else(|| anyhow!("{} has no sweep; give --bandwidths=G1,G2,..", e.name))?,
    };
    let mut rows = Vec::new();
    for g in gs {
        if !(g.is_finite() && g > 0.0) {
            bail!("--bandwidths: must be positive, got {g}");
        }
        let mut eg = e.clone();
        eg.controller.dob_bandwidth_rad_s = g;
        let rho = analysis::spectral_radius(&eg.controller, &eg.nominal)
            .map_err(|err| anyhow!("{err}"))?;
        let m = run_with_progress(&eg, &format!("g={g}"), |_| {})?;
        rows.push((g, rho, m));
    }
    if a.json {
        let j: Vec<_> = rows
            .iter()
            .map(|(g, rho, m)| {
                let mut v = metrics_json(&e, m);
                v["dob_bandwidth_rad_s"] = (*g).into();
                v["spectral_radius"] = (*rho).into();
                v
            })
            .collect();
        println!("{}", serde_json::Value::Array(j));
        return Ok(());
    }
    println!(
        "{} ({}, {} observer) — DOb bandwidth sweep",
        e.name,
        e.controller.law.name(),
        e.controller.observer.name()
    );
    let wnames: Vec<String> = rows
        .first()
        .map(|r| r.2.windows.iter().map(|w| w.name.clone()).collect())
        .unwrap_or_default();
    print!(
        "{:>8} {:>8} {:>7} {:>11} {:>11} {:>11}",
        "g rad/s", "rho", "stable", "rms err", "ss p2p", "u_noise"
    );
    for w in &wnames {
        print!(" {:>11}", format!("rms {w}"));
    }
    println!(" {:>11}", "est err mis");
    for (g, rho, m) in &rows {
        print!(
            "{g:>8} {rho:>8.5} {:>7} {:>11.4e} {:>11.4e} {:>11.4e}",
            m.stable, m.rms_error, m.steady_state_p2p, m.u_noise
        );
        for w in &m.windows {
            print!(" {:>11.4e}", w.rms_error);
        }
        println!(" {:>11.4e}", m.estimate_error_mismatched);
    }
    Ok(())
}

fn stability(a: &StabilityArgs) -> Result<()> {
    let poles = match &a.poles {
        Some(p) => p.0.clone(),
        None => vec![Pole::real(-100.0); 4],
    };
    let velocity = match (a.exact_velocity, a.velocity_bandwidth) {
        (true, Some(_)) => bail!("give --exact-velocity or --velocity-bandwidth, not both"),
        (true, None) => VelocitySource::Measured,
        (false, Some(w)) => VelocitySource::FilteredDifference { bandwidth_rad_s: w },
        (false, None) => VelocitySource::default(),
    };
    let cfg = ControllerConfig {
        poles,
        observer: a.observer,
        velocity,
        gain_design: a.design,
        ..ControllerConfig::default()
    };
    let max = a.max;
    let nominal = nominal_of(a.file.as_deref())?;
    let r = analysis::max_stable_bandwidth(&cfg, &nominal, 1.0, max).map_err(|e| anyhow!("{e}"))?;
    let vel = match cfg.velocity {
        VelocitySource::Measured => "exact velocities".to_string(),
        VelocitySource::FilteredDifference { bandwidth_rad_s } => {
            format!("filtered-difference velocity, {bandwidth_rad_s} rad/s")
        }
    };
    if a.json {
        let j = serde_json::json!({
            "observer": cfg.observer.name(), "poles": poles_json(&cfg.poles), "velocity": vel,
            "ts_s": cfg.ts_s, "scanned_from": r.scanned_from, "scanned_to": r.scanned_to,
            "max_stable_rad_s": r.max_stable, "beyond_range": r.beyond_range,
        });
        println!("{j}");
        return Ok(());
    }
    println!(
        "{} observer, poles [{}], {vel}, Ts = {} s:",
        cfg.observer.name(),
        fmt_poles(&cfg.poles),
        cfg.ts_s
    );
    match (r.max_stable, r.beyond_range) {
        (None, _) => println!("  unstable already at g = {} rad/s", r.scanned_from),
        (Some(g), true) => println!(
            "  stable for every g in [{}, {g}] rad/s (the limit lies beyond)",
            r.scanned_from
        ),
        (Some(g), false) => println!(
            "  largest stable DOb bandwidth: {g:.1} rad/s (sampled-loop spectral radius crosses 1)"
        ),
    }
    Ok(())
}
