//! Real-time pacing on a plain thread: sleep until shortly before the deadline, then spin.
//! (`tokio::time` has 1 ms resolution and cannot pace 2 kHz.)

use std::time::{Duration, Instant};

/// How long before a deadline the pacer stops sleeping and starts spinning.
pub const SPIN: Duration = Duration::from_micros(150);

/// Blocks until `deadline` (returns at once if it has passed).
pub fn wait_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now + SPIN {
        std::thread::sleep(deadline - SPIN - now);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Tick schedule `t0 + k ts`.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    t0: Instant,
    ts: Duration,
}

impl Schedule {
    /// Ticks from `t0` every `ts`.
    pub fn new(t0: Instant, ts: Duration) -> Self {
        Self { t0, ts }
    }
    /// Time of tick `k`.
    pub fn tick(&self, k: u64) -> Instant {
        self.t0 + Duration::from_nanos(k.saturating_mul(self.ts.as_nanos() as u64))
    }
    /// The last tick at or before `now`.
    pub fn current(&self, now: Instant) -> u64 {
        (now.saturating_duration_since(self.t0).as_nanos() / self.ts.as_nanos().max(1)) as u64
    }
    /// Sample period.
    pub fn ts(&self) -> Duration {
        self.ts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_maps_ticks_both_ways() {
        let t0 = Instant::now();
        let s = Schedule::new(t0, Duration::from_micros(500));
        assert_eq!(s.tick(4) - t0, Duration::from_millis(2));
        assert_eq!(s.current(t0 + Duration::from_micros(2_499)), 4);
        wait_until(Instant::now() + Duration::from_micros(300));
    }
}

/// A lock-free histogram of durations with 1 us buckets up to 20 ms (and an overflow bucket),
/// for round trips and wake-up lateness.
#[derive(Debug)]
pub struct Histogram {
    buckets: Vec<std::sync::atomic::AtomicU64>,
    max_ns: std::sync::atomic::AtomicU64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    const N: usize = 20_001;

    /// Empty.
    pub fn new() -> Self {
        Self {
            buckets: (0..Self::N).map(|_| Default::default()).collect(),
            max_ns: Default::default(),
        }
    }

    /// Adds one value.
    pub fn record(&self, d: Duration) {
        use std::sync::atomic::Ordering::Relaxed;
        let us = (d.as_micros() as usize).min(Self::N - 1);
        self.buckets[us].fetch_add(1, Relaxed);
        self.max_ns.fetch_max(d.as_nanos() as u64, Relaxed);
    }

    /// Number of values.
    pub fn count(&self) -> u64 {
        self.buckets
            .iter()
            .map(|b| b.load(std::sync::atomic::Ordering::Relaxed))
            .sum()
    }

    /// The `q`-quantile (0..=1), to 1 us (the overflow bucket reads as 20 ms).
    pub fn quantile(&self, q: f64) -> Duration {
        let counts: Vec<u64> = self
            .buckets
            .iter()
            .map(|b| b.load(std::sync::atomic::Ordering::Relaxed))
            .collect();
        let total: u64 = counts.iter().sum();
        if total == 0 {
            return Duration::ZERO;
        }
        let rank = ((q.clamp(0.0, 1.0) * total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (us, c) in counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Duration::from_micros(us as u64);
            }
        }
        Duration::from_micros((Self::N - 1) as u64)
    }

    /// Largest value recorded.
    pub fn max(&self) -> Duration {
        Duration::from_nanos(self.max_ns.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Empties the histogram (not atomic as a whole: call it between measurements).
    pub fn reset(&self) {
        use std::sync::atomic::Ordering::Relaxed;
        self.buckets.iter().for_each(|b| b.store(0, Relaxed));
        self.max_ns.store(0, Relaxed);
    }

    /// Values at or above `d`.
    pub fn count_at_least(&self, d: Duration) -> u64 {
        let from = (d.as_micros() as usize).min(Self::N - 1);
        self.buckets[from..]
            .iter()
            .map(|b| b.load(std::sync::atomic::Ordering::Relaxed))
            .sum()
    }
}

#[cfg(test)]
mod histogram_tests {
    use super::*;

    #[test]
    fn quantiles() {
        let h = Histogram::new();
        for us in 1..=100 {
            h.record(Duration::from_micros(us));
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile(0.5), Duration::from_micros(50));
        assert_eq!(h.quantile(0.99), Duration::from_micros(99));
        assert_eq!(h.max(), Duration::from_micros(100));
        assert_eq!(h.count_at_least(Duration::from_micros(91)), 10);
    }
}
