//! Benchmarks (not tests): `cargo run --release -p sea-cli --bin sea-bench`.
//! Reports the median of repeated measurements; numbers go to docs/results.md with this command.

use sea_core::controller::{Controller, Measurement};
use sea_core::plant::Integrator;
use sea_core::sim;
use std::hint::black_box;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `sea-bench fig4 [N]`: only fig4 as it runs (ROS3P adaptive), N runs (default 200), each
    // run's time printed, for profilers and for A/B comparisons of two builds.
    if std::env::args().nth(1).as_deref() == Some("fig4") {
        let n = std::env::args()
            .nth(2)
            .map_or(200, |s| s.parse().expect("sea-bench fig4 N: N a count"));
        fig4_only(n);
        return;
    }
    controller_step();
    // `sea-bench step`: only the Controller::step rows (for `perf stat` over them).
    if std::env::args().nth(1).as_deref() == Some("step") {
        return;
    }
    // Each scenario three times in the same run: RK4 with 10 substeps (the first default),
    // ROS3P with its phase-bound substeps (the former default) and as it is (ROS3P with one step
    // per sample where its error estimate allows). One law per run (PRC/DFC is two).
    println!(
        "scenario   integrator          simulated  samples   median of 5   real time  ns/sample"
    );
    for name in ["fig4", "fig6-5hz", "fig7", "fig8-5hz"] {
        let now = sea_experiment::builtin(name).expect("scenario");
        let mut before = now.clone();
        before.plant.integrator = Integrator::Rk4;
        before.plant.substeps = 10;
        let mut ros3p = now.clone();
        ros3p.plant.integrator = Integrator::Ros3p;
        for (label, e) in [
            ("rk4 x10 (before)", &before),
            ("ros3p (before)", &ros3p),
            ("ros3p_adaptive", &now),
        ] {
            let m = median(
                (0..5)
                    .map(|_| {
                        let t = Instant::now();
                        black_box(sim::run(e, |s| {
                            black_box(s);
                        }))
                        .expect("run");
                        t.elapsed().as_secs_f64()
                    })
                    .collect(),
            );
            println!(
                "{name:<10} {label:<18} {:>7.1} s {:>8} {:>10.1} ms {:>9.0}x {:>10.0}",
                e.duration_s,
                e.samples(),
                m * 1e3,
                e.duration_s / m,
                m / e.samples() as f64 * 1e9
            );
        }
    }
    map_throughput();
}

/// fig4 (as it runs) `n` times; prints the median, min and max real-time factor.
fn fig4_only(n: usize) {
    let e = sea_experiment::builtin("fig4").expect("fig4");
    let times: Vec<f64> = (0..n.max(1))
        .map(|_| {
            let t = Instant::now();
            black_box(sim::run(&e, |s| {
                black_box(s);
            }))
            .expect("run");
            t.elapsed().as_secs_f64()
        })
        .collect();
    let (lo, hi) = times.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &t| {
        (lo.min(t), hi.max(t))
    });
    let m = median(times.clone());
    println!(
        "fig4 ros3p_adaptive, {} runs: median {:.2} ms ({:.0}x real time), fastest {:.0}x, slowest {:.0}x",
        times.len(),
        m * 1e3,
        e.duration_s / m,
        e.duration_s / lo,
        e.duration_s / hi
    );
}

/// Map throughput: a 4x4 fig4 grid (PRC and DFC, 32 runs) on 1 and 2 threads via `sea map`'s
/// own work distribution is measured by the CLI itself; here the single-thread core loop.
fn map_throughput() {
    use sea_core::map::{grid, Axis, Factor, GridSpec};
    let e = sea_experiment::builtin("fig4").expect("fig4");
    let spec = GridSpec {
        axes: vec![
            Axis::linspace(Factor::M2, 0.5, 2.0, 4).expect("axis"),
            Axis::linspace(Factor::K, 0.6, 1.4, 4).expect("axis"),
        ],
        laws: vec![sea_core::Law::Prc, sea_core::Law::Dfc],
    };
    let t = Instant::now();
    let cells = black_box(grid(&e, &spec).expect("map"));
    let s = t.elapsed().as_secs_f64();
    println!(
        "map fig4 4x4 x2 laws, one thread (sea_core::map::grid): {} cells in {:.2} s, {:.1} cells/s",
        cells.len(),
        s,
        cells.len() as f64 / s
    );
}

/// `Controller::step` alone (PRC, digital observer), median of 7 rounds of 10^6 steps each: on
/// fig4's own measurement stream (the quantised encoder angles, true velocities and the
/// reference with its derivatives, recorded from a closed-loop run and replayed into a fresh
/// controller, which then computes exactly the commands of that run), and on the synthetic
/// sawtooth stream this row used before (a constant reference, `q1` ramping 0..0.1 rad, which
/// keeps the command saturated in 92 % of the steps).
fn controller_step() {
    let e = sea_experiment::builtin("fig4").expect("fig4");
    let fresh = Controller::new(&e.controller, &e.nominal).expect("controller");
    let mut stream = Vec::with_capacity(e.samples() as usize);
    sim::run(&e, |s| {
        let m = Measurement {
            q1: s.q1_meas,
            q2: s.q2_meas,
            dq1: s.dq1_true,
            dq2: s.dq2_true,
        };
        stream.push((m, e.reference.eval(s.t)));
    })
    .expect("fig4");
    // One pass over the stream per fresh controller: replayed past its end (back to the start
    // with the controller's state of the end) the stream is no longer this controller's closed
    // loop, and its estimates run into subnormal and non-finite values that cost 3-7x the time.
    let passes = 20;
    let n = passes * stream.len();
    let mut per_step = Vec::new();
    for _ in 0..7 {
        let mut s = 0.0;
        for _ in 0..passes {
            let mut c = fresh.clone();
            let t = Instant::now();
            for (m, r) in &stream {
                black_box(c.step(black_box(m), black_box(r)));
            }
            s += t.elapsed().as_secs_f64();
        }
        per_step.push(s / n as f64 * 1e9);
    }
    println!(
        "Controller::step (PRC, digital DOb), fig4's measurement stream: {:.1} ns median of 7 x {n}",
        median(per_step)
    );
    let mut c = fresh;
    let n = 1_000_000;
    let mut per_step = Vec::new();
    for _ in 0..7 {
        let t = Instant::now();
        for i in 0..n {
            let x = (i % 1000) as f64 * 1e-4;
            let m = Measurement {
                q1: x,
                q2: 0.9 * x,
                dq1: 0.0,
                dq2: 0.0,
            };
            black_box(c.step(black_box(&m), &[0.32, 0.0, 0.0, 0.0, 0.0]));
        }
        per_step.push(t.elapsed().as_secs_f64() / n as f64 * 1e9);
    }
    println!(
        "Controller::step (PRC, digital DOb), synthetic sawtooth stream: {:.1} ns median of 7 x {n}",
        median(per_step)
    );
}
