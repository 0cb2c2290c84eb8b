//! How long the health check must be: fits the simulated rig's truth plant (fig4's, with
//! position noise) at several lengths, periods x period, over phase seeds and noise draws, and
//! writes the relative 95 % half-width of each parameter against the run's length
//! (docs/health-length.csv, docs/health-length.svg); then the spread of nominal re-checks at the
//! chosen length against a reference (docs/health-spread.csv), where the limits come from.
//!
//! ```text
//! cargo run --release -p sea-ident --example check_length [-- OUT_DIR]   # default docs/
//! ```

use sea_core::plant::PlantConfig;
use sea_ident::design::design;
use sea_ident::health::{
    assess, check_design, check_experiment, check_period_s, check_periods, fit_check, simulate,
    Fit, Limits, RigShape, CHECK_PERIOD_S,
};
use std::fmt::Write as _;

/// Position noise, rad (before quantisation): about a third of a 1024-count step.
const NOISE_RAD: f64 = 2e-4;
/// Phase seeds / noise draws per length (seed 0: Schroeder phases, the check's own).
const SEEDS: u64 = 10;
/// Nominal re-checks for the spread.
const RECHECKS: u64 = 50;
/// Motor and link counts/rev, sample time s.
const SHAPES: [(u32, u32, f64); 4] = [
    (8192, 4096, 5e-4),
    (2048, 1024, 5e-4),
    (1024, 512, 5e-4),
    (2048, 1024, 1e-3),
];
const PERIODS_S: [f64; 3] = [0.5, 1.0, 2.0];
// Two periods leave one whole period after the filter's edge: the instruments need two.
const PERIODS: [u32; 5] = [3, 4, 6, 8, 12];
const JUDGED: [&str; 5] = ["m1", "m2", "k", "coulomb1_nm", "coulomb2_nm"];

fn rig(counts: (u32, u32, f64)) -> RigShape {
    RigShape {
        ts_s: counts.2,
        torque_limit_nm: 0.2,
        motor_counts_per_rev: counts.0,
        link_counts_per_rev: counts.1,
    }
}

fn param(f: &Fit, name: &str) -> sea_ident::health::Param {
    f.named()
        .into_iter()
        .find(|(n, _)| *n == name)
        .map(|(_, p)| p)
        .expect("a judged name")
}

fn truth_of(p: &PlantConfig, name: &str) -> f64 {
    match name {
        "m1" => p.params.m1,
        "m2" => p.params.m2,
        "k" => p.params.k,
        "coulomb1_nm" => p.motor_friction.coulomb_nm,
        "coulomb2_nm" => p.link_friction.coulomb_nm,
        _ => f64::NAN,
    }
}

/// The check experiment with noise draw `seed` and a leftover position.
fn noisy(mut e: sea_core::Experiment, seed: u64) -> sea_core::Experiment {
    let q0 = 0.3 * ((seed as f64 * 0.618).fract() - 0.5);
    e.plant.noise_rad = NOISE_RAD;
    e.plant.noise_seed = 1000 + seed;
    e.plant.initial_state = [q0, 0.0, q0, 0.0];
    e
}

struct Row {
    counts: (u32, u32, f64),
    period_s: f64,
    periods: u32,
    duration_s: f64,
    /// Per judged parameter: (median, max) relative half-width, rms relative error.
    stats: Vec<(f64, f64, f64)>,
}

fn main() -> anyhow::Result<()> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "docs".into());
    let mut rows = vec![];
    for counts in SHAPES {
        for period_s in PERIODS_S {
            for periods in PERIODS {
                let mut hw = vec![vec![]; JUDGED.len()];
                let mut err2 = vec![0.0; JUDGED.len()];
                let mut duration_s = 0.0;
                for seed in 0..SEEDS {
                    let d = check_design(&rig(counts), period_s, periods, seed)?;
                    let e = noisy(design(&d)?.experiment, seed);
                    duration_s = e.duration_s;
                    let f = fit_check(&e, &simulate(&e)?)?;
                    for (i, name) in JUDGED.iter().enumerate() {
                        let p = param(&f, name);
                        let t = truth_of(&e.plant, name);
                        hw[i].push(p.half_width / t);
                        err2[i] += (p.value / t - 1.0).powi(2) / SEEDS as f64;
                    }
                }
                let stats = hw
                    .iter_mut()
                    .zip(&err2)
                    .map(|(h, e2)| {
                        h.sort_by(f64::total_cmp);
                        (h[h.len() / 2], h[h.len() - 1], e2.sqrt())
                    })
                    .collect();
                rows.push(Row {
                    counts,
                    period_s,
                    periods,
                    duration_s,
                    stats,
                });
            }
        }
    }
    let mut csv = String::from(
        "motor_counts,link_counts,ts_s,period_s,periods,duration_s,param,median_rel_half_width,max_rel_half_width,rms_rel_error\n",
    );
    for r in &rows {
        for (name, s) in JUDGED.iter().zip(&r.stats) {
            writeln!(
                csv,
                "{},{},{},{},{},{},{name},{:.5},{:.5},{:.5}",
                r.counts.0,
                r.counts.1,
                r.counts.2,
                r.period_s,
                r.periods,
                r.duration_s,
                s.0,
                s.1,
                s.2
            )?;
        }
    }
    std::fs::write(format!("{out}/health-length.csv"), &csv)?;
    println!("relative 95 % half-width, worst of {SEEDS} seeds (%):");
    println!(
        "{:>17} {:>8} {:>7} {:>10} {:>7} {:>7} {:>7} {:>9} {:>9}",
        "counts", "period_s", "periods", "duration_s", "m1", "m2", "k", "coulomb1", "coulomb2"
    );
    for r in &rows {
        println!(
            "{:>17} {:>8} {:>7} {:>10} {}",
            format!("{}/{} {}ms", r.counts.0, r.counts.1, 1e3 * r.counts.2),
            r.period_s,
            r.periods,
            r.duration_s,
            r.stats
                .iter()
                .map(|s| format!("{:>7.2}", 100.0 * s.1))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    std::fs::write(format!("{out}/health-length.svg"), svg(&rows))?;
    spread(&out)?;
    Ok(())
}

/// Nominal re-checks of the chosen check against a reference check of the same rig: the
/// relative change and z of each judged parameter, and the verdicts under the default limits.
fn spread(out: &str) -> anyhow::Result<()> {
    let mut csv = String::from("motor_counts,link_counts,ts_s,period_s,periods,param,max_abs_rel_change,rms_rel_change,max_abs_z,rms_z\n");
    println!("\nnominal re-checks ({RECHECKS}) against a reference check, chosen length:");
    for counts in SHAPES {
        let r = rig(counts);
        let e = check_experiment(&r)?;
        let reference = fit_check(&noisy(e.clone(), 0), &simulate(&noisy(e.clone(), 0))?)?;
        let mut rel = vec![vec![]; JUDGED.len()];
        let mut z = vec![vec![]; JUDGED.len()];
        let mut verdicts = std::collections::BTreeMap::new();
        for seed in 1..=RECHECKS {
            let en = noisy(e.clone(), seed);
            let now = fit_check(&en, &simulate(&en)?)?;
            let a = assess(&reference, &now, &Limits::default());
            *verdicts.entry(format!("{:?}", a.verdict)).or_insert(0) += 1;
            for (i, p) in a.params.iter().enumerate() {
                rel[i].push(p.3);
                z[i].push(p.4);
            }
        }
        let stat = |v: &[f64]| {
            let max = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
            (max, rms)
        };
        println!(
            "  {}/{} at {} ms ({} periods of {} s, {} s): verdicts {verdicts:?}",
            counts.0,
            counts.1,
            1e3 * counts.2,
            check_periods(&r)?,
            check_period_s(&r),
            e.duration_s
        );
        for (i, name) in JUDGED.iter().enumerate() {
            let (rm, rr) = stat(&rel[i]);
            let (zm, zr) = stat(&z[i]);
            println!(
                "    {name:<12} |change| max {:>6.2} % rms {:>6.2} %   |z| max {zm:>5.2} rms {zr:>5.2}",
                100.0 * rm,
                100.0 * rr
            );
            writeln!(
                csv,
                "{},{},{},{},{},{name},{rm:.5},{rr:.5},{zm:.3},{zr:.3}",
                counts.0,
                counts.1,
                counts.2,
                check_period_s(&r),
                check_periods(&r)?
            )?;
        }
    }
    std::fs::write(format!("{out}/health-spread.csv"), &csv)?;
    Ok(())
}

/// One panel per resolution: the worst-seed relative half-width (log scale) against the run's
/// length at the check's period, one line per parameter, the 2 % and 5 % rules dashed.
fn svg(rows: &[Row]) -> String {
    let (pw, ph, ml, mt, gap) = (300.0, 220.0, 60.0, 40.0, 40.0);
    let w = ml + SHAPES.len() as f64 * (pw + gap) + 110.0;
    let h = mt + ph + 60.0;
    let (ymin, ymax) = (0.01f64, 100.0f64); // percent
    let xmax = rows
        .iter()
        .filter(|r| r.period_s == CHECK_PERIOD_S)
        .fold(0.0f64, |m, r| m.max(r.duration_s));
    let colours = ["#1f77b4", "#ff7f0e", "#d62728", "#2ca02c", "#9467bd"];
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="16" text-anchor="middle" font-size="13">Health check: relative 95 % half-width vs run length (period {CHECK_PERIOD_S} s, worst of {SEEDS} seeds, noise {NOISE_RAD} rad)</text>"#,
        w / 2.0
    );
    for (pi, counts) in SHAPES.iter().enumerate() {
        let x0 = ml + pi as f64 * (pw + gap);
        let px = |d: f64| x0 + d / xmax * pw;
        let py =
            |v: f64| mt + ph * (ymax.log10() - v.clamp(ymin, ymax).log10()) / (ymax / ymin).log10();
        let _ = writeln!(
            s,
            r#"<rect x="{x0}" y="{mt}" width="{pw}" height="{ph}" fill="none" stroke="black"/>"#
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">encoders {}/{} counts/rev, Ts {} ms</text>"#,
            x0 + pw / 2.0,
            mt - 6.0,
            counts.0,
            counts.1,
            1e3 * counts.2
        );
        for dec in [0.01, 0.1, 1.0, 10.0, 100.0] {
            let y = py(dec);
            let _ = writeln!(
                s,
                r##"<line x1="{x0}" x2="{}" y1="{y}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{dec}</text>"##,
                x0 + pw,
                x0 - 4.0,
                y + 4.0
            );
        }
        let mut d = 0.0;
        while d <= xmax + 1e-9 {
            let x = px(d);
            let _ = writeln!(
                s,
                r#"<text x="{x}" y="{}" text-anchor="middle">{d}</text>"#,
                mt + ph + 14.0
            );
            d += 2.0;
        }
        for (rule, label) in [(2.0, "2 %"), (5.0, "5 %")] {
            let y = py(rule);
            let _ = writeln!(
                s,
                r#"<line x1="{x0}" x2="{}" y1="{y}" y2="{y}" stroke="black" stroke-dasharray="4 3"/><text x="{}" y="{}" font-size="9">{label}</text>"#,
                x0 + pw,
                x0 + 3.0,
                y - 3.0
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">run length, s</text>"#,
            x0 + pw / 2.0,
            mt + ph + 30.0
        );
        if pi == 0 {
            let _ = writeln!(
                s,
                r#"<text transform="translate({},{}) rotate(-90)" text-anchor="middle">relative 95 % half-width, %</text>"#,
                x0 - 40.0,
                mt + ph / 2.0
            );
        }
        for (j, name) in JUDGED.iter().enumerate() {
            let pts: Vec<String> = rows
                .iter()
                .filter(|r| r.counts == *counts && r.period_s == CHECK_PERIOD_S)
                .map(|r| format!("{:.1},{:.1}", px(r.duration_s), py(100.0 * r.stats[j].1)))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.5"/>"#,
                pts.join(" "),
                colours[j]
            );
            for p in &pts {
                let (x, y) = p.split_once(',').unwrap_or(("0", "0"));
                let _ = writeln!(
                    s,
                    r#"<circle cx="{x}" cy="{y}" r="2" fill="{}"/>"#,
                    colours[j]
                );
            }
            if pi == SHAPES.len() - 1 {
                let ly = mt + 14.0 * j as f64 + 10.0;
                let _ = writeln!(
                    s,
                    r#"<line x1="{}" x2="{}" y1="{ly}" y2="{ly}" stroke="{}" stroke-width="2"/><text x="{}" y="{}">{name}</text>"#,
                    x0 + pw + 10.0,
                    x0 + pw + 28.0,
                    colours[j],
                    x0 + pw + 32.0,
                    ly + 4.0
                );
            }
        }
    }
    s.push_str("</svg>\n");
    s
}
