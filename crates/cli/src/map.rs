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

use crate::args::Args;
use anyhow::{anyhow, bail, Context, Result};
use sea_core::controller::Law;
use sea_core::map::{self, Axis, Cell, Dist, Factor, GridSpec, MonteCarloSpec};
use sea_core::Experiment;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

use sea_experiment::map_file::{self, Study, FORMAT};

/// Parses `F=FROM:TO:N`.
fn parse_axis(s: &str) -> Result<Axis> {
    let (f, range) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--axis: expected FACTOR=FROM:TO:N, got {s:?}"))?;
    let factor = factor(f)?;
    let parts: Vec<&str> = range.split(':').collect();
    let [from, to, n] = parts.as_slice() else {
        bail!("--axis {f}: expected FROM:TO:N, got {range:?}");
    };
    let num = |t: &str| number(&format!("--axis {f}"), t);
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| anyhow!("--axis {f}: N must be a whole number, got {n:?}"))?;
    Axis::linspace(factor, num(from)?, num(to)?, n).map_err(|e| anyhow!("--axis {f}: {e}"))
}

fn number(what: &str, t: &str) -> Result<f64> {
    t.trim()
        .parse::<f64>()
        .map_err(|_| anyhow!("{what}: not a number: {t:?}"))
}

fn factor(f: &str) -> Result<Factor> {
    Factor::parse(f.trim()).ok_or_else(|| {
        let names: Vec<&str> = Factor::ALL.iter().map(|f| f.name()).collect();
        anyhow!("unknown factor {f:?}; known: {}", names.join(", "))
    })
}

/// Parses `F=uniform:LO:HI`, `F=normal:MEAN:SD` or `F=lognormal:MEDIAN:SIGMA`.
fn parse_dist(s: &str) -> Result<(Factor, Dist)> {
    let (f, d) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("--dist: expected FACTOR=KIND:A:B, got {s:?}"))?;
    let parts: Vec<&str> = d.split(':').collect();
    let [kind, a, b] = parts.as_slice() else {
        bail!("--dist {f}: expected uniform:LO:HI, normal:MEAN:SD or lognormal:MEDIAN:SIGMA");
    };
    let num = |t: &str| number(&format!("--dist {f}"), t);
    let (a, b) = (num(a)?, num(b)?);
    let dist = match *kind {
        "uniform" => Dist::Uniform { lo: a, hi: b },
        "normal" => Dist::Normal { mean: a, sd: b },
        "lognormal" => Dist::LogNormal {
            median: a,
            sigma: b,
        },
        k => bail!("--dist {f}: unknown distribution {k:?} (uniform, normal, lognormal)"),
    };
    dist.validate().map_err(|e| anyhow!("--dist {f}: {e}"))?;
    Ok((factor(f)?, dist))
}

fn laws(a: &Args) -> Result<Vec<Law>> {
    a.get("law")
        .unwrap_or("prc,dfc")
        .split(',')
        .map(|l| match l.trim() {
            "prc" => Ok(Law::Prc),
            "dfc" => Ok(Law::Dfc),
            o => bail!("--law: expected prc and/or dfc, got {o:?}"),
        })
        .collect()
}

/// Threads: `--threads`, else `RAYON_NUM_THREADS`, else every core.
fn threads(a: &Args) -> Result<usize> {
    let parse = |what: &str, s: &str| -> Result<usize> {
        match s.trim().parse::<usize>() {
            Ok(n) if (1..=1024).contains(&n) => Ok(n),
            _ => bail!("{what}: expected 1..=1024 threads, got {s:?}"),
        }
    };
    if let Some(t) = a.get("threads") {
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

/// The options of `sea map` (besides the experiment's).
pub const VALUED: [&str; 11] = [
    "law",
    "metric",
    "out",
    "csv",
    "plot",
    "threads",
    "shard",
    "monte-carlo",
    "seed",
    "file",
    "shard-env",
];
/// Options of `sea map` that may repeat.
pub const REPEATED: [&str; 2] = ["axis", "dist"];

/// `sea map ...` and `sea map merge ...`.
pub fn command(rest: &[String]) -> Result<()> {
    if rest.first().map(|s| s.as_str()) == Some("merge") {
        let a = Args::parse(&rest[1..], &["out", "csv", "plot", "metric"], &[])?;
        return merge(&a);
    }
    if rest.first().map(|s| s.as_str()) == Some("plot") {
        let a = Args::parse(&rest[1..], &["csv", "plot", "metric"], &[])?;
        return replot(&a);
    }
    let a = Args::parse_repeated(rest, &VALUED, &REPEATED, &[])?;
    let e = match (a.get("file"), a.positional.as_slice()) {
        (Some(f), []) => {
            let text = std::fs::read_to_string(f).with_context(|| format!("cannot read {f}"))?;
            sea_experiment::from_json(&text).map_err(|err| anyhow!("{f}: {err}"))?
        }
        (None, [name]) => sea_experiment::builtin(name)
            .ok_or_else(|| anyhow!("unknown scenario {name:?}; see `sea scenarios`"))?,
        (Some(_), _) => bail!("give either SCENARIO or --file, not both"),
        (None, _) => bail!("expected one SCENARIO (or --file FILE)"),
    };
    let laws = laws(&a)?;
    let study = match a.get("monte-carlo") {
        None => {
            if !a.all("dist").is_empty() || a.get("seed").is_some() {
                bail!("--dist and --seed belong to --monte-carlo N");
            }
            let axes = a
                .all("axis")
                .into_iter()
                .map(parse_axis)
                .collect::<Result<Vec<_>>>()?;
            if axes.is_empty() {
                bail!("give at least one --axis FACTOR=FROM:TO:N (or --monte-carlo N)");
            }
            let g = GridSpec { axes, laws };
            g.validate().map_err(|err| anyhow!("{err}"))?;
            Study::Grid(g)
        }
        Some(n) => {
            if !a.all("axis").is_empty() {
                bail!("--axis and --monte-carlo exclude each other (use --dist)");
            }
            let samples: usize = n
                .trim()
                .parse()
                .map_err(|_| anyhow!("--monte-carlo: expected a sample count, got {n:?}"))?;
            let seed: u64 = match a.get("seed") {
                None => 1,
                Some(s) => s
                    .trim()
                    .parse()
                    .map_err(|_| anyhow!("--seed: expected a whole number, got {s:?}"))?,
            };
            let factors = a
                .all("dist")
                .into_iter()
                .map(parse_dist)
                .collect::<Result<Vec<_>>>()?;
            if factors.is_empty() {
                bail!("--monte-carlo needs at least one --dist FACTOR=KIND:A:B");
            }
            let m = MonteCarloSpec {
                samples,
                seed,
                factors,
                laws,
            };
            m.validate().map_err(|err| anyhow!("{err}"))?;
            Study::MonteCarlo(m)
        }
    };
    let metric = a.get("metric").unwrap_or("rms_error").to_string();
    check_metric(&e, &metric)?;
    let shard = match (a.get("shard"), a.get("shard-env")) {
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
    let t = threads(&a)?;
    let started = std::time::Instant::now();
    let (cells, interrupted) = compute(&e, &study, range.clone(), t)?;
    let secs = started.elapsed().as_secs_f64();
    let complete = !interrupted;
    let header = study.header(&e);
    let file = MapFile {
        header,
        shard: shard.map(|(i, n)| (i, n, range.start, range.end)),
        complete,
        cells: cells.iter().map(map_file::cell_line).collect(),
    };
    if let Some(out) = a.get("out") {
        write(out, &file.text())?;
    }
    if let Some(csv) = a.get("csv") {
        write(csv, &map_file::csv(&study.factor_names(), &cells))?;
    }
    if let Some(p) = a.get("plot") {
        match &study {
            Study::Grid(g) => write(p, &heatmap_svg(&e.name, g, &cells, &metric)?)?,
            Study::MonteCarlo(_) => bail!("--plot draws grids; for --monte-carlo use --csv"),
        }
    }
    summary(&study, &cells, &metric);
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

/// A map file's parts.
struct MapFile {
    header: String,
    /// `(index, count, from, to)` of a shard.
    shard: Option<(usize, usize, usize, usize)>,
    complete: bool,
    cells: Vec<String>,
}

impl MapFile {
    fn text(&self) -> String {
        map_file::text(&self.header, self.shard, self.complete, &self.cells)
    }

    fn parse(path: &str, text: &str) -> Result<MapFile> {
        let p =
            map_file::parse(text).map_err(|why| anyhow!("{path}: not a {FORMAT} file ({why})"))?;
        Ok(MapFile {
            header: p.header,
            shard: p.shard,
            complete: p.complete,
            cells: p.cells,
        })
    }
}

fn cell_index(line: &str) -> Option<usize> {
    serde_json::from_str::<serde_json::Value>(line).ok()?["index"]
        .as_u64()
        .map(|v| v as usize)
}

/// `sea map merge PART.json... --out map.json`: the shards' cells, checked to be one complete
/// map (same header, every shard of the same count exactly once, all complete).
fn merge(a: &Args) -> Result<()> {
    if a.positional.is_empty() {
        bail!("sea map merge: give the shard files (PART.json ...) and --out map.json");
    }
    let mut parts = vec![];
    for p in &a.positional {
        let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {p}"))?;
        parts.push((p.clone(), MapFile::parse(p, &text)?));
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
    let mut order: Vec<&MapFile> = parts.iter().map(|(_, f)| f).collect();
    order.sort_by_key(|f| f.shard.map(|s| s.0));
    let cells: Vec<String> = order.iter().flat_map(|f| f.cells.iter().cloned()).collect();
    for (k, l) in cells.iter().enumerate() {
        if cell_index(l) != Some(k) {
            bail!("cell {k} missing or out of order in the shards");
        }
    }
    let file = MapFile {
        header,
        shard: None,
        complete: true,
        cells,
    };
    let out = a
        .get("out")
        .ok_or_else(|| anyhow!("sea map merge: missing --out map.json"))?;
    write(out, &file.text())?;
    eprintln!("merged {} shards, {} cells -> {out}", n, file.cells.len());
    outputs(a, &file)
}

/// `sea map plot MAP.json [--plot map.svg] [--csv map.csv] [--metric M]`: the heat map and CSV of
/// a whole map file (from `sea map --out`, `sea map merge` or the page's Robustness view).
fn replot(a: &Args) -> Result<()> {
    let [p] = a.positional.as_slice() else {
        bail!("sea map plot: give one map file (MAP.json) and --plot map.svg and/or --csv map.csv");
    };
    if a.get("csv").is_none() && a.get("plot").is_none() {
        bail!("sea map plot: nothing to write; give --plot map.svg and/or --csv map.csv");
    }
    let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {p}"))?;
    let file = MapFile::parse(p, &text)?;
    if file.shard.is_some() || !file.complete {
        bail!("{p}: not a whole map (a shard or an interrupted run); merge or rerun it first");
    }
    outputs(a, &file)
}

/// `--csv` and `--plot` of a whole map file.
fn outputs(a: &Args, file: &MapFile) -> Result<()> {
    if a.get("csv").is_some() || a.get("plot").is_some() {
        let h: serde_json::Value = serde_json::from_str(&file.header)?;
        let parsed: Vec<Cell> = file
            .cells
            .iter()
            .map(|l| serde_json::from_str(l))
            .collect::<Result<_, _>>()?;
        if h["kind"] == "grid" {
            let g: GridSpec = serde_json::from_value(h["spec"].clone())?;
            let names: Vec<&str> = g.axes.iter().map(|a| a.factor.name()).collect();
            if let Some(csv) = a.get("csv") {
                write(csv, &map_file::csv(&names, &parsed))?;
            }
            if let Some(p) = a.get("plot") {
                let metric = a.get("metric").unwrap_or("rms_error");
                let name = h["scenario"].as_str().unwrap_or("map");
                write(p, &heatmap_svg(name, &g, &parsed, metric)?)?;
            }
        } else {
            let m: MonteCarloSpec = serde_json::from_value(h["spec"].clone())?;
            let names: Vec<&str> = m.factors.iter().map(|(f, _)| f.name()).collect();
            if let Some(csv) = a.get("csv") {
                write(csv, &map_file::csv(&names, &parsed))?;
            }
            if a.get("plot").is_some() {
                bail!("--plot draws grids; for Monte Carlo use --csv");
            }
        }
    }
    Ok(())
}

fn write(path: &str, text: &str) -> Result<()> {
    let mut f = std::fs::File::create(path).with_context(|| format!("cannot create {path}"))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {path}"))
}

/// Per law: stable share and the metric's spread (grid), or its percentiles (Monte Carlo):
/// `map_file::summary_text`, the table the page's Robustness view shows too.
fn summary(study: &Study, cells: &[Cell], metric: &str) {
    print!("{}", map_file::summary_text(study, cells, metric));
}

/// A colour on a perceptually ordered dark-blue -> yellow ramp, `t` in 0..=1.
fn colour(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let m = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    format!("#{:02x}{:02x}{:02x}", m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

/// The heat map: one panel per law side by side on one shared log colour scale, unstable cells
/// hatched grey, the stability boundary drawn as a thick line between stable and unstable
/// neighbours. One axis: a single row; the first axis runs left to right.
fn heatmap_svg(name: &str, g: &GridSpec, cells: &[Cell], metric: &str) -> Result<String> {
    if g.axes.len() > 2 {
        bail!(
            "--plot draws one or two axes, this map has {}",
            g.axes.len()
        );
    }
    let nx = g.axes[0].values.len();
    let ny = g.axes.get(1).map_or(1, |a| a.values.len());
    let (cw, ch) = ((360.0 / nx as f64).max(4.0), (300.0 / ny as f64).max(4.0));
    let (pw, ph) = (cw * nx as f64, ch * ny as f64);
    let (left, top, gap) = (70.0, 50.0, 60.0);
    let width = left + g.laws.len() as f64 * (pw + gap) + 80.0;
    let height = top + ph + 70.0;
    let value = |c: &Cell| {
        map::metric(&c.metrics, metric)
            .filter(|v| c.metrics.stable && *v > 0.0 && v.is_finite())
            .map(f64::log10)
    };
    let (lo, hi) = cells
        .iter()
        .filter_map(value)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\" font-size=\"11\" shape-rendering=\"crispEdges\">\n\
         <defs><pattern id=\"hatch\" width=\"6\" height=\"6\" patternUnits=\"userSpaceOnUse\" patternTransform=\"rotate(45)\">\
         <rect width=\"6\" height=\"6\" fill=\"#ccc\"/><line x1=\"0\" y1=\"0\" x2=\"0\" y2=\"6\" stroke=\"#888\" stroke-width=\"2\"/></pattern></defs>\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{left}\" y=\"18\" font-size=\"13\">{} — {metric} (log colour scale; hatched: diverged; thick line: stability boundary of the runs; dashed red: of the linearised loop)</text>\n",
        xml(name)
    );
    let ax = &g.axes[0];
    for (li, law) in g.laws.iter().enumerate() {
        let x0 = left + li as f64 * (pw + gap);
        s.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"13\" text-anchor=\"middle\">{}</text>\n",
            x0 + pw / 2.0,
            top - 8.0,
            law.name().to_uppercase()
        ));
        let pts = g.points();
        let at = |ix: usize, iy: usize| &cells[li * pts + ix * ny + iy];
        for ix in 0..nx {
            for iy in 0..ny {
                let c = at(ix, iy);
                let fill = match value(c) {
                    Some(v) => colour((v - lo) / span),
                    None => "url(#hatch)".to_string(),
                };
                let (x, y) = (x0 + ix as f64 * cw, top + (ny - 1 - iy) as f64 * ch);
                s.push_str(&format!(
                    "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw:.1}\" height=\"{ch:.1}\" fill=\"{fill}\"><title>{} {}={}{} stable={} spectral_radius={} {metric}={:e}</title></rect>\n",
                    law.name(),
                    ax.factor.name(),
                    ax.values[ix],
                    g.axes.get(1).map_or(String::new(), |a| format!(" {}={}", a.factor.name(), a.values[iy])),
                    c.metrics.stable,
                    c.spectral_radius.map_or("-".to_string(), |r| format!("{r:.6}")),
                    map::metric(&c.metrics, metric).unwrap_or(f64::NAN)
                ));
            }
        }
        // Stability boundaries: edges between a stable and an unstable neighbour, of the runs
        // (thick black) and of the linearised mismatched loop (dashed red).
        let boundary = |stable: &dyn Fn(&Cell) -> Option<bool>| {
            let mut path = String::new();
            for ix in 0..nx {
                for iy in 0..ny {
                    let Some(st) = stable(at(ix, iy)) else {
                        continue;
                    };
                    let (x, y) = (x0 + ix as f64 * cw, top + (ny - 1 - iy) as f64 * ch);
                    if ix + 1 < nx && stable(at(ix + 1, iy)).is_some_and(|o| o != st) {
                        path.push_str(&format!("M{:.1} {y:.1}v{ch:.1}", x + cw));
                    }
                    if iy + 1 < ny && stable(at(ix, iy + 1)).is_some_and(|o| o != st) {
                        path.push_str(&format!("M{x:.1} {y:.1}h{cw:.1}"));
                    }
                }
            }
            path
        };
        let run = boundary(&|c: &Cell| Some(c.metrics.stable));
        if !run.is_empty() {
            s.push_str(&format!(
                "<path d=\"{run}\" stroke=\"black\" stroke-width=\"3\" fill=\"none\"/>\n"
            ));
        }
        let lin = boundary(&|c: &Cell| c.linear_stable);
        if !lin.is_empty() {
            s.push_str(&format!(
                "<path d=\"{lin}\" stroke=\"#d62728\" stroke-width=\"2\" stroke-dasharray=\"5 3\" fill=\"none\"/>\n"
            ));
        }
        s.push_str(&format!(
            "<rect x=\"{x0:.1}\" y=\"{top:.1}\" width=\"{pw:.1}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"black\"/>\n"
        ));
        // Ticks: first, middle and last value of each axis.
        for ix in [0, nx / 2, nx - 1] {
            s.push_str(&format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n",
                x0 + (ix as f64 + 0.5) * cw,
                top + ph + 14.0,
                tick(ax.values[ix])
            ));
        }
        s.push_str(&format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{} scale</text>\n",
            x0 + pw / 2.0,
            top + ph + 30.0,
            ax.factor.name()
        ));
        if let Some(ay) = g.axes.get(1) {
            for iy in [0, ny / 2, ny - 1] {
                s.push_str(&format!(
                    "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
                    x0 - 4.0,
                    top + (ny as f64 - iy as f64 - 0.5) * ch + 4.0,
                    tick(ay.values[iy])
                ));
            }
            s.push_str(&format!(
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 {:.1} {:.1})\">{} scale</text>\n",
                x0 - 40.0, top + ph / 2.0, x0 - 40.0, top + ph / 2.0, ay.factor.name()
            ));
        }
    }
    // Colour bar.
    let bx = width - 60.0;
    for k in 0..50 {
        let t = 1.0 - k as f64 / 49.0;
        s.push_str(&format!(
            "<rect x=\"{bx:.1}\" y=\"{:.1}\" width=\"14\" height=\"{:.2}\" fill=\"{}\"/>\n",
            top + k as f64 * ph / 50.0,
            ph / 50.0 + 0.3,
            colour(t)
        ));
    }
    if lo.is_finite() {
        for (v, y) in [(hi, top + 8.0), (lo, top + ph)] {
            s.push_str(&format!(
                "<text x=\"{:.1}\" y=\"{y:.1}\" font-size=\"10\">{:.2e}</text>\n",
                bx + 16.0,
                10f64.powf(v)
            ));
        }
    }
    s.push_str("</svg>\n");
    Ok(s)
}

fn tick(v: f64) -> String {
    format!("{}", (v * 1000.0).round() / 1000.0)
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
