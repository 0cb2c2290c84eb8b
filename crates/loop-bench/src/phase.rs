//! One measured phase: its counters, the pacing-only baseline, the server's CPU and the table.

use sea_gateway::pacing::{wait_until, Histogram, Schedule};
use sea_gateway::Stats;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

/// The loop's sample time (2 kHz).
pub const TS: Duration = Duration::from_micros(500);

/// What one phase measured on one rig.
#[derive(Clone)]
pub struct Phase {
    /// Its row's name.
    pub name: String,
    /// Ticks of the phase (samples sent plus ticks skipped).
    pub ticks: u64,
    /// p50, p99, p99.9.
    pub hist: Vec<Duration>,
    /// The longest round trip (or wake-up lateness).
    pub max: Duration,
    /// Missed deadlines (skipped ticks included).
    pub missed: u64,
    /// Ticks skipped (the gateway fell more than its catch-up window behind).
    pub skipped: u64,
    /// Wake-ups later than half a period.
    pub late: u64,
    /// The in-process server threads' CPU time over the phase's samples, us.
    pub cpu_us_per_sample: Option<f64>,
}

impl Phase {
    /// Its p99.
    pub fn p99(&self) -> Duration {
        self.hist[1]
    }
}

/// The phases as a markdown table; with `reference`, a last column p99 / p99(reference).
pub fn print(phases: &[Phase], reference: Option<&Phase>) {
    let ratio_head = if reference.is_some() {
        " p99 / p99 of the first loop phase |"
    } else {
        ""
    };
    println!("| phase | ticks | p50 | p99 | p99.9 | max | missed deadlines | of which skipped | late wake-ups (> Ts/2) | server CPU per sample |{ratio_head}");
    println!(
        "|---|---|---|---|---|---|---|---|---|---|{}",
        if reference.is_some() { "---|" } else { "" }
    );
    for p in phases {
        let cpu = p
            .cpu_us_per_sample
            .map_or("-".to_string(), |c| format!("{c:.1} us"));
        let ratio = reference.map_or(String::new(), |r| {
            if r.p99().is_zero() || p.cpu_us_per_sample.is_none() {
                " - |".to_string()
            } else {
                format!(" {:.2} |", p.p99().as_secs_f64() / r.p99().as_secs_f64())
            }
        });
        println!(
            "| {} | {} | {} us | {} us | {} us | {:.1} ms | {} ({:.2} %) | {} | {} | {cpu} |{ratio}",
            p.name,
            p.ticks,
            p.hist[0].as_micros(),
            p.hist[1].as_micros(),
            p.hist[2].as_micros(),
            p.max.as_secs_f64() * 1e3,
            p.missed,
            100.0 * p.missed as f64 / p.ticks.max(1) as f64,
            p.skipped,
            p.late,
        );
    }
}

fn quantiles(h: &Histogram) -> Vec<Duration> {
    vec![h.quantile(0.5), h.quantile(0.99), h.quantile(0.999)]
}

/// Pacing only: the same sleep-then-spin wait, nothing else.
pub fn baseline(secs: f64) -> Phase {
    let h = Histogram::new();
    let start = Instant::now();
    let sched = Schedule::new(start + TS, TS);
    let end = start + Duration::from_secs_f64(secs);
    let (mut k, mut ticks, mut skipped, mut missed, mut late) = (0u64, 0u64, 0u64, 0u64, 0u64);
    while Instant::now() < end {
        let deadline = sched.tick(k);
        wait_until(deadline);
        let now = Instant::now();
        let lateness = now.saturating_duration_since(deadline);
        h.record(lateness);
        ticks += 1;
        if lateness > TS / 2 {
            late += 1;
        }
        if lateness >= TS {
            missed += 1;
        }
        let current = sched.current(now);
        if current > k {
            skipped += current - k;
            missed += current - k;
            k = current;
        }
        k += 1;
    }
    Phase {
        name: "pacing only (wake-up lateness)".into(),
        ticks: ticks + skipped,
        hist: quantiles(&h),
        max: h.max(),
        missed,
        skipped,
        late,
        cpu_us_per_sample: None,
    }
}

/// A phase measured outside a gateway (the raw client's).
pub fn from_histogram(name: &str, h: &Histogram, ticks: u64, missed: u64, late: u64) -> Phase {
    Phase {
        name: name.into(),
        ticks,
        hist: quantiles(h),
        max: h.max(),
        missed,
        skipped: 0,
        late,
        cpu_us_per_sample: None,
    }
}

/// CPU time (us) of this process's server threads (tokio workers named `sea-srv-worker`, the
/// recorder): every in-process server's, so a phase should have one server running.
pub fn server_cpu_us() -> Option<f64> {
    let tick = 100.0; // USER_HZ on Linux
    let mut total = 0.0;
    for t in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !(comm.starts_with("sea-srv") || comm.starts_with("sea-recorder")) {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("stat")).ok()?;
        let after = stat.rsplit_once(')')?.1;
        let f: Vec<&str> = after.split_whitespace().collect();
        let (u, s): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
        total += (u + s) / tick * 1e6;
    }
    Some(total)
}

/// Counters of one gateway at one instant.
#[derive(Clone, Copy)]
struct Snap {
    samples: u64,
    missed: u64,
    skipped: u64,
    late: u64,
}

impl Snap {
    fn of(s: &Stats) -> Self {
        Self {
            samples: s.samples.load(Relaxed),
            missed: s.deadline_missed.load(Relaxed),
            skipped: s.skipped.load(Relaxed),
            late: s.late.load(Relaxed),
        }
    }
}

/// A phase of `secs` on one gateway.
pub fn measure(name: &str, stats: &Stats, secs: f64) -> Phase {
    let mut p = measure_many(&[(name.to_string(), stats)], secs, || {});
    p.remove(0)
}

/// A phase of `secs` on several gateways at once, while `during` runs on this thread (it may
/// return early; the phase still lasts `secs`). The server CPU per sample is the server's CPU
/// over the samples of every rig (one figure, on every row).
pub fn measure_many(rigs: &[(String, &Stats)], secs: f64, during: impl FnOnce()) -> Vec<Phase> {
    for (_, s) in rigs {
        s.rtt.reset();
    }
    let start = Instant::now();
    let s0: Vec<Snap> = rigs.iter().map(|(_, s)| Snap::of(s)).collect();
    let c0 = server_cpu_us();
    during();
    let left = Duration::from_secs_f64(secs).saturating_sub(start.elapsed());
    std::thread::sleep(left);
    let s1: Vec<Snap> = rigs.iter().map(|(_, s)| Snap::of(s)).collect();
    let c1 = server_cpu_us();
    let all: u64 = s0.iter().zip(&s1).map(|(a, b)| b.samples - a.samples).sum();
    let cpu = c0.zip(c1).map(|(a, b)| (b - a) / all.max(1) as f64);
    rigs.iter()
        .zip(s0.iter().zip(&s1))
        .map(|((name, s), (a, b))| Phase {
            name: name.clone(),
            ticks: (b.samples - a.samples) + (b.skipped - a.skipped),
            hist: quantiles(&s.rtt),
            max: s.rtt.max(),
            missed: b.missed - a.missed,
            skipped: b.skipped - a.skipped,
            late: b.late - a.late,
            cpu_us_per_sample: cpu,
        })
        .collect()
}
