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
