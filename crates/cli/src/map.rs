//! `sea map`: robustness maps over model mismatch on every core, in shards that merge.
//!
//! The cells come from `sea_core::map` (a pure function of experiment, spec and cell index); this
//! file only distributes them over threads, shows progress, handles Ctrl-C and writes files.
//!
//! File format (`sea-map/1`), one JSON object laid out in lines so that shards merge by copying
//! text: line 1 the format, line 2 the header (scenario, experiment, spec, cell count), line 3
//! the shard and completeness, then `"cells": [`, one cell per line in index order, `]}`. Every
//! line is a pure function of the inputs, so `sea map merge` of the shards is byte for byte the
//! unsharded file. The writer (and the CSV) is `sea_experiment::map_file`, shared with the page's
//! Robustness view (crates/wasm/src/map.rs), so a map from the page is the same bytes too.

use crate::args::{MapAction, MapArgs, MapOutputs, Source};
use crate::map_plot;
use anyhow::{anyhow, bail, Context, Result};
use sea_core::map::{self, Cell};
use sea_core::Experiment;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

use sea_experiment::map_file::{self, Parts, Study, FORMAT};
use sea_experiment::map_spec::{AxisSpec, DistSpec, MonteCarloSpecIn, StudySpec};

/// Parses `F=FROM:TO:N` into the numbers the page sends too.
fn parse_axis(s: &str) -> Result<AxisSpec> {
    let (f, range) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--axis: expected FACTOR=FROM:TO:N, got {s:?}"))?;
    let parts: Vec<&str> = range.split(':').collect();
    let [from, to, n] = parts.as_slice() else {
        bail!("--axis {f}: expected FROM:TO:N, got {range:?}");
    };
    let num = |t: &str| number(&format!("--axis {f}"), t);
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| anyhow!("--axis {f}: N must be a whole number, got {n:?}"))?;
    Ok(AxisSpec {
        factor: f.trim().to_string(),
        from: num(from)?,
        to: num(to)?,
        n,
    })
}

fn number(what: &str, t: &str) -> Result<f64> {
    t.trim()
        .parse::<f64>()
        .map_err(|_| anyhow!("{what}: not a number: {t:?}"))
}

/// Parses `F=uniform:LO:HI`, `F=normal:MEAN:SD` or `F=lognormal:MEDIAN:SIGMA`.
fn parse_dist(s: &str) -> Result<DistSpec> {
    let (f, d) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--dist: expected FACTOR=KIND:A:B, got {s:?}"))?;
    let parts: Vec<&str> = d.split(':').collect();
    let [kind, a, b] = parts.as_slice() else {
        bail!("--dist {f}: expected uniform:LO:HI, normal:MEAN:SD or lognormal:MEDIAN:SIGMA");
    };
    let num = |t: &str| number(&format!("--dist {f}"), t);
    Ok(DistSpec {
        factor: f.trim().to_string(),
        kind: kind.trim().to_string(),
        a: num(a)?,
        b: num(b)?,
    })
}

/// The study of `--axis`/`--monte-carlo`/`--dist`/`--law` through the page's conversion
/// (`map_spec::StudySpec::study`), its error paths turned back into the options given.
fn study(a: &MapArgs) -> Result<Study> {
    let monte_carlo = match a.monte_carlo {
        None => {
            if !a.dist.is_empty() || a.seed.is_some() {
                bail!("--dist and --seed belong to --monte-carlo N");
            }
            if a.axis.is_empty() {
                bail!("give at least one --axis FACTOR=FROM:TO:N (or --monte-carlo N)");
            }
            None
        }
        Some(samples) => {
            if !a.axis.is_empty() {
                bail!("--axis and --monte-carlo exclude each other (use --dist)");
            }
            if a.dist.is_empty() {
                bail!("--monte-carlo needs at least one --dist FACTOR=KIND:A:B");
            }
            let dists = a
                .dist
                .iter()
                .map(|s| parse_dist(s))
                .collect::<Result<_>>()?;
            Some(MonteCarloSpecIn {
                samples,
                seed: a.seed.unwrap_or(1),
                dists,
            })
        }
    };
    let spec = StudySpec {
        axes: a
            .axis
            .iter()
            .map(|s| parse_axis(s))
            .collect::<Result<_>>()?,
        laws: a.law.iter().map(|l| l.name().to_string()).collect(),
        monte_carlo,
    };
    spec.study().map_err(|e| {
        let path = e.path();
        let option = |list: &[String], prefix: &str| {
            let i: usize = path.strip_prefix(prefix)?.split(']').next()?.parse().ok()?;
            Some(list.get(i)?.clone())
        };
        let message = match &e {
            sea_experiment::LoadError::Format { message, .. }
            | sea_experiment::LoadError::Invalid { message, .. } => message,
        };
        if let Some(s) = option(&a.axis, "axes[") {
            anyhow!("--axis {s}: {message}")
        } else if let Some(s) = option(&a.dist, "monte_carlo.dists[") {
            anyhow!("--dist {s}: {message}")
        } else {
            anyhow!("{message}")
        }
    })
}

/// Threads: `--threads`, else `RAYON_NUM_THREADS`, else every core.
fn threads(given: Option<&str>) -> Result<usize> {
    let parse = |what: &str, s: &str| -> Result<usize> {
        match s.trim().parse::<usize>() {
            Ok(n) if (1..=1024).contains(&n) => Ok(n),
            _ => bail!("{what}: expected 1..=1024 threads, got {s:?}"),
        }
    };
    if let Some(t) = given {
        return parse("--threads", t);
    }
    if let Ok(t) = std::env::var("RAYON_NUM_THREADS") {
        if !t.trim().is_empty() && t.trim() != "0" {
            return parse("RAYON_NUM_THREADS", &t);
        }
    }
    Ok(std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Parses `i/n`.
fn shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| anyhow!("--shard: expected I/N (0-based I), got {s:?}"))?;
    let (i, n): (usize, usize) = (
        i.trim()
            .parse()
            .map_err(|_| anyhow!("--shard: bad index {i:?}"))?,
        n.trim()
            .parse()
            .map_err(|_| anyhow!("--shard: bad count {n:?}"))?,
    );
    if n == 0 || i >= n {
        bail!("--shard: need 0 <= I < N, got {i}/{n}");
    }
    Ok((i, n))
}

/// `sea map ...`, `sea map merge ...` and `sea map plot ...`.
pub fn command(a: &MapArgs) -> Result<()> {
    match &a.action {
        Some(MapAction::Merge {
            parts,
            out,
            outputs,
        }) => merge(parts, out.as_deref(), outputs),
        Some(MapAction::Plot { map, outputs }) => replot(map.as_deref(), outputs),
        None => study_command(a),
    }
}

fn experiment(source: &Source) -> Result<Experiment> {
    Ok(match (&source.file, &source.scenario) {
        (Some(f), None) => {
            let text = std::fs::read_to_string(f).with_context(|| format!("cannot read {f}"))?;
            sea_experiment::from_json(&text).map_err(|err| anyhow!("{f}: {err}"))?
        }
        (None, Some(name)) => sea_experiment::builtin(name)
            .ok_or_else(|| anyhow!("unknown scenario {name:?}; see `sea scenarios`"))?,
        (Some(_), Some(_)) => bail!("give either SCENARIO or --file, not both"),
        (None, None) => bail!("expected one SCENARIO (or --file FILE)"),
    })
}

/// `sea map SCENARIO --axis ...` or `--monte-carlo N --dist ...`: computes and writes the study.
fn study_command(a: &MapArgs) -> Result<()> {
    let e = experiment(&a.source)?;
    let study = study(a)?;
    let o = &a.outputs;
    let metrics = metrics(o.metric.as_deref(), &e, &study)?;
    check_plot_options(o.plot.as_deref(), o.slice.as_deref(), &study)?;
    let shard = match (a.shard.as_deref(), a.shard_env.as_deref()) {
        (Some(_), Some(_)) => bail!("give --shard I/N or --shard-env VAR/N, not both"),
        (Some(s), None) => Some(shard(s)?),
        (None, Some(s)) => Some(shard_from_env(s)?),
        (None, None) => None,
    };
    let total = study.cell_count();
    let range = match shard {
        None => 0..total,
        Some((i, n)) => map::shard_range(total, i, n).expect("validated shard"),
    };
    let t = threads(a.threads.as_deref())?;
    let started = std::time::Instant::now();
    let (cells, interrupted) = compute(&e, &study, range.clone(), t)?;
    let secs = started.elapsed().as_secs_f64();
    let complete = !interrupted;
    let header = map_file::header(&study, &e);
    let file = Parts {
        header,
        shard: shard.map(|(i, n)| (i, n, range.start, range.end)),
        complete,
        cells_done: Some(cells.len()),
        cells: cells.iter().map(map_file::cell_line).collect(),
    };
    if let Some(out) = &a.out {
        write(out, &file.text())?;
    }
    let span = map::reference_span(&e);
    if let Some(csv) = &o.csv {
        write(csv, &map_file::csv(&study.factor_names(), span, &cells))?;
    }
    if let Some(p) = &o.plot {
        write(
            p,
            &figure(&e, &study, &cells, &metrics, o.slice.as_deref())?,
        )?;
    }
    for m in &metrics {
        print!("{}", map_file::summary_text(&study, span, &cells, m));
    }
    eprintln!(
        "{} of {} cells in {secs:.2} s on {t} thread(s) ({:.1} cells/s){}",
        cells.len(),
        range.len(),
        cells.len() as f64 / secs.max(1e-9),
        if complete {
            ""
        } else {
            "; INTERRUPTED: partial result"
        }
    );
    if interrupted {
        bail!(
            "interrupted: {} of {} cells written, the file says \"complete\": false",
            cells.len(),
            range.len()
        );
    }
    Ok(())
}

/// `--shard-env VAR/N`: the shard index from an environment variable (Kubernetes Indexed Jobs
/// set `JOB_COMPLETION_INDEX`, SLURM arrays `SLURM_ARRAY_TASK_ID`, ...).
fn shard_from_env(s: &str) -> Result<(usize, usize)> {
    let (var, n) = s
        .split_once('/')
        .ok_or_else(|| anyhow!("--shard-env: expected VAR/N, got {s:?}"))?;
    let i = std::env::var(var).map_err(|_| anyhow!("--shard-env: {var} is not set"))?;
    shard(&format!("{i}/{n}"))
}

fn check_metric(e: &Experiment, metric: &str) -> Result<()> {
    let probe = sea_core::metrics::Metrics {
        windows: e
            .windows
            .iter()
            .map(|w| sea_core::metrics::WindowMetrics {
                name: w.name.clone(),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    if map::metric(&probe, metric).is_none() {
        let windows: Vec<String> = e
            .windows
            .iter()
            .map(|w| format!("{}.rms_error", w.name))
            .collect();
        bail!(
            "--metric: unknown {metric:?}; known: {}, {}",
            map::METRICS.join(", "),
            windows.join(", ")
        );
    }
    Ok(())
}

/// Set by the Ctrl-C handler: workers take no new cell, the run writes what it has.
static STOP: AtomicBool = AtomicBool::new(false);

/// Computes the cells of `range` on `threads` threads, in index order. The second value is
/// true when Ctrl-C stopped the run (the cells are then a prefix-free subset, still in order).
fn compute(
    e: &Experiment,
    study: &Study,
    range: std::ops::Range<usize>,
    threads: usize,
) -> Result<(Vec<Cell>, bool)> {
    // One handler per process; a second Ctrl-C exits at once.
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
    });
    let n = range.len();
    eprintln!("map: {n} cells on {threads} thread(s); Ctrl-C writes a partial result");
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "map [{bar:30}] {pos}/{len} cells, {per_sec}, eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    let next = Arc::new(AtomicUsize::new(range.start));
    let (tx, rx) = mpsc::channel::<(usize, Result<Cell, sea_core::CoreError>)>();
    let mut slots: Vec<Option<Cell>> = vec![None; n];
    let mut first_err: Option<(usize, sea_core::CoreError)> = None;
    std::thread::scope(|s| {
        for _ in 0..threads.min(n.max(1)) {
            let (tx, next) = (tx.clone(), next.clone());
            let end = range.end;
            s.spawn(move || loop {
                if STOP.load(Ordering::SeqCst) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= end {
                    break;
                }
                if tx.send((i, study.cell(e, i))).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for (i, r) in rx {
            match r {
                Ok(c) => slots[i - range.start] = Some(c),
                Err(err) => {
                    STOP.store(true, Ordering::SeqCst);
                    if first_err.as_ref().is_none_or(|(j, _)| i < *j) {
                        first_err = Some((i, err));
                    }
                }
            }
            bar.inc(1);
        }
    });
    bar.finish_and_clear();
    if let Some((i, err)) = first_err {
        bail!("cell {i}: {err}");
    }
    let interrupted = slots.iter().any(|c| c.is_none());
    Ok((slots.into_iter().flatten().collect(), interrupted))
}

/// A map file read from `path`, its layout checked (`map_file::parse`).
fn parse_file(path: &str, text: &str) -> Result<Parts> {
    map_file::parse(text).map_err(|why| anyhow!("{path}: not a {FORMAT} file ({why})"))
}

fn cell_index(line: &str) -> Option<usize> {
    serde_json::from_str::<serde_json::Value>(line).ok()?["index"]
        .as_u64()
        .map(|v| v as usize)
}

/// `sea map merge PART.json... --out map.json`: the shards' cells, checked to be one complete
/// map (same header, every shard of the same count exactly once, all complete).
fn merge(paths: &[String], out: Option<&str>, outs: &MapOutputs) -> Result<()> {
    if paths.is_empty() {
        bail!("sea map merge: give the shard files (PART.json ...) and --out map.json");
    }
    let mut parts = vec![];
    for p in paths {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {p}"))?;
        parts.push((p.clone(), parse_file(p, &text)?));
    }
    let header = parts[0].1.header.clone();
    let mut seen = vec![];
    for (p, f) in &parts {
        if f.header != header {
            bail!(
                "{p}: a different map (scenario, experiment or spec differ from {})",
                parts[0].0
            );
        }
        if !f.complete {
            bail!("{p}: an interrupted (partial) shard; run it again");
        }
        let Some((i, n, from, to)) = f.shard else {
            bail!("{p}: not a shard (already a whole map)");
        };
        seen.push((i, n, from, to, p.clone()));
    }
    seen.sort();
    let n = seen[0].1;
    let total = serde_json::from_str::<serde_json::Value>(&header)?["cells_total"]
        .as_u64()
        .ok_or_else(|| anyhow!("{}: header without cells_total", parts[0].0))?
        as usize;
    for (k, (i, count, from, to, p)) in seen.iter().enumerate() {
        if *count != n {
            bail!("{p}: shard of {count}, others of {n}");
        }
        if *i != k {
            let why = if *i < k { "given twice" } else { "missing" };
            bail!("shard {k}/{n} {why}");
        }
        if map::shard_range(total, *i, n) != Some(*from..*to) {
            bail!(
                "{p}: shard {i}/{n} should hold cells {:?}",
                map::shard_range(total, *i, n)
            );
        }
    }
    if seen.len() != n {
        bail!("shards {}..{n} of {n} missing", seen.len());
    }
    // In shard order the cells are in index order; check each line is the cell it should be.
    let mut order: Vec<&Parts> = parts.iter().map(|(_, f)| f).collect();
    order.sort_by_key(|f| f.shard.map(|s| s.0));
    let cells: Vec<String> = order.iter().flat_map(|f| f.cells.iter().cloned()).collect();
    for (k, l) in cells.iter().enumerate() {
        if cell_index(l) != Some(k) {
            bail!("cell {k} missing or out of order in the shards");
        }
    }
    let file = Parts {
        header,
        shard: None,
        complete: true,
        cells_done: Some(cells.len()),
        cells,
    };
    let out = out.ok_or_else(|| anyhow!("sea map merge: missing --out map.json"))?;
    write(out, &file.text())?;
    eprintln!("merged {} shards, {} cells -> {out}", n, file.cells.len());
    outputs(outs, &file)
}

/// `sea map plot MAP.json [--plot map.svg] [--csv map.csv] [--metric M]`: the heat map and CSV of
/// a whole map file (from `sea map --out`, `sea map merge` or the page's Robustness view).
fn replot(map: Option<&str>, outs: &MapOutputs) -> Result<()> {
    let Some(p) = map else {
        bail!("sea map plot: give one map file (MAP.json) and --plot map.svg and/or --csv map.csv");
    };
    if outs.csv.is_none() && outs.plot.is_none() {
        bail!("sea map plot: nothing to write; give --plot map.svg and/or --csv map.csv");
    }
    let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {p}"))?;
    let file = parse_file(p, &text)?;
    if file.shard.is_some() || !file.complete {
        eprintln!(
            "{p}: not a whole map (a shard or an interrupted run): {} cells; the plot draws the missing ones grey",
            file.cells.len()
        );
    }
    outputs(outs, &file)
}

/// `--csv` and `--plot` of a map file (a whole map, or a shard / interrupted map whose missing
/// cells the plot draws grey), checked by `map_file::open`.
fn outputs(a: &MapOutputs, file: &Parts) -> Result<()> {
    if a.csv.is_none() && a.plot.is_none() {
        return Ok(());
    }
    let o = map_file::open(&file.text()).map_err(|why| anyhow!("{why}"))?;
    let metrics = metrics(a.metric.as_deref(), &o.experiment, &o.study)?;
    check_plot_options(a.plot.as_deref(), a.slice.as_deref(), &o.study)?;
    if let Some(csv) = &a.csv {
        let span = map::reference_span(&o.experiment);
        write(csv, &map_file::csv(&o.study.factor_names(), span, &o.cells))?;
    }
    if let Some(p) = &a.plot {
        write(
            p,
            &figure(
                &o.experiment,
                &o.study,
                &o.cells,
                &metrics,
                a.slice.as_deref(),
            )?,
        )?;
    }
    Ok(())
}

/// `--slice` needs `--plot` and a grid; a bad slice is refused before any cell runs.
fn check_plot_options(plot: Option<&str>, slice: Option<&str>, study: &Study) -> Result<()> {
    if let Some(p) = plot {
        if !p.ends_with(".svg") {
            bail!("--plot: only .svg output is supported, got {p:?}");
        }
    }
    match (slice, study) {
        (None, Study::Grid(g)) if plot.is_some() => map_plot::layout(g, None).map(|_| ()),
        (None, _) => Ok(()),
        (Some(_), _) if plot.is_none() => bail!("--slice belongs to --plot"),
        (Some(s), Study::Grid(g)) => map_plot::layout(g, Some(s)).map(|_| ()),
        (Some(_), Study::MonteCarlo(_)) => bail!("--slice: a Monte Carlo study has no axes"),
    }
}

/// The SVG of `--plot`: the heat map of a grid or the histogram and ECDF of a Monte Carlo study.
fn figure(
    e: &Experiment,
    study: &Study,
    cells: &[Cell],
    metrics: &[String],
    slice: Option<&str>,
) -> Result<String> {
    let force = matches!(e.controller.mode, sea_core::Mode::Force);
    let span = map::reference_span(e);
    let metrics: Vec<&str> = metrics.iter().map(|m| m.as_str()).collect();
    match study {
        Study::Grid(g) => map_plot::heatmap_svg(&e.name, force, span, g, cells, metrics[0], slice),
        Study::MonteCarlo(_) => {
            map_plot::monte_carlo_svg(&e.name, force, span, study, cells, &metrics)
        }
    }
}

/// `--metric M[,M2...]` (default `rms_error`), each checked: one for a grid, up to
/// `map_plot::MAX_METRICS` for Monte Carlo (a summary each and one figure row each).
fn metrics(arg: Option<&str>, e: &Experiment, study: &Study) -> Result<Vec<String>> {
    let list: Vec<String> = arg
        .unwrap_or("rms_error")
        .split(',')
        .map(|m| m.trim().to_string())
        .collect();
    match study {
        Study::Grid(_) if list.len() > 1 => {
            bail!("--metric: a grid map shows one metric (a Monte Carlo study takes several, comma-separated)")
        }
        Study::MonteCarlo(_) if list.len() > map_plot::MAX_METRICS => bail!(
            "--metric: at most {} metrics, got {}",
            map_plot::MAX_METRICS,
            list.len()
        ),
        _ => {}
    }
    for m in &list {
        check_metric(e, m)?;
    }
    Ok(list)
}

fn write(path: &str, text: &str) -> Result<()> {
    let mut f = std::fs::File::create(path).with_context(|| format!("cannot create {path}"))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {path}"))
}
