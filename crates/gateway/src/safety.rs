//! The gateway's own safety rules for one sample, as a plain struct: no socket, no rig, no clock
//! of its own (the caller passes `now`), so they are tested as a table like the server's drive.
//!
//! - a command's torque is clamped to the rig's limit; a non-finite one is zero;
//! - a sample without its command holds the previous torque for that one sample, then zero;
//! - watchdog: no valid command for `watchdog_s` (in samples for a simulated rig, which catches up
//!   after a stall; in samples and wall time for hardware) -> zero torque, power stage off;
//! - a latched rig fault -> zero torque, power stage off, whatever the commands say.

use crate::rig::Overrun;
use sea_protocol::gateway::{Cmd, RigInfo};
use std::time::{Duration, Instant};

/// What to do at the end of a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Power stage on.
    pub enable: bool,
    /// Torque to apply until the next sample (zero whenever `enable` is false).
    pub torque_nm: f64,
    /// The watchdog switched an enabled rig off in this sample.
    pub watchdog_trip: bool,
    /// Consecutive samples so far with a non-zero torque and no fresh command.
    pub unconfirmed: u64,
}

/// The safety state carried from sample to sample.
#[derive(Debug, Clone)]
pub struct Safety {
    limit_nm: f64,
    watchdog: Duration,
    watchdog_samples: u64,
    policy: Overrun,
    torque_nm: f64,
    consecutive_missed: u64,
    last_valid: Option<(u64, Instant)>,
    unconfirmed: u64,
}

impl Safety {
    /// The rules for `rig` with overrun policy `policy`.
    pub fn new(rig: &RigInfo, policy: Overrun) -> Self {
        Self {
            limit_nm: rig.torque_limit_nm,
            watchdog: Duration::from_secs_f64(rig.watchdog_s),
            watchdog_samples: (rig.watchdog_s / rig.ts_s).ceil().max(1.0) as u64,
            policy,
            torque_nm: 0.0,
            consecutive_missed: 0,
            last_valid: None,
            unconfirmed: 0,
        }
    }

    /// The connection was lost: zero torque at once.
    pub fn disconnected(&mut self) {
        self.torque_nm = 0.0;
    }

    /// Sample `seq` ends at `now`: `cmd` is its command if it came in time, `enabled` whether the
    /// power stage is on now, `faulted` whether a rig fault is latched.
    pub fn step(
        &mut self,
        seq: u64,
        now: Instant,
        cmd: Option<&Cmd>,
        enabled: bool,
        faulted: bool,
    ) -> Decision {
        let mut enable = enabled;
        match cmd {
            Some(c) => {
                self.consecutive_missed = 0;
                self.last_valid = Some((seq, now));
                enable = c.enable && !faulted;
                self.torque_nm = if enable && c.torque_nm.is_finite() {
                    c.torque_nm.clamp(-self.limit_nm, self.limit_nm)
                } else {
                    0.0
                };
            }
            None => {
                self.consecutive_missed += 1;
                if self.consecutive_missed >= 2 {
                    self.torque_nm = 0.0;
                }
            }
        }
        let watchdog_ok = self.last_valid.is_some_and(|(s, t)| {
            seq.saturating_sub(s) <= self.watchdog_samples
                && (self.policy == Overrun::CatchUp || now.duration_since(t) <= self.watchdog)
        });
        let mut watchdog_trip = false;
        if !watchdog_ok {
            self.torque_nm = 0.0;
            watchdog_trip = enable;
            enable = false;
        }
        if faulted || !enable {
            self.torque_nm = 0.0;
            enable = enable && !faulted;
        }
        if self.torque_nm != 0.0 && cmd.is_none() {
            self.unconfirmed += 1;
        } else {
            self.unconfirmed = 0;
        }
        Decision {
            enable,
            torque_nm: self.torque_nm,
            watchdog_trip,
            unconfirmed: self.unconfirmed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> RigInfo {
        sea_test_support::rig_info("t")
    }

    fn cmd(seq: u64, torque_nm: f64, enable: bool) -> Cmd {
        Cmd {
            seq,
            torque_nm,
            enable,
        }
    }

    /// (command or none, faulted) per sample -> (enable, torque, watchdog trip).
    type Row = (Option<(f64, bool)>, bool, (bool, f64, bool));

    #[test]
    fn safety_rules_table() {
        let t0 = Instant::now();
        let rows: &[Row] = &[
            (Some((5.0, true)), false, (true, 0.2, false)), // clamped
            (Some((-5.0, true)), false, (true, -0.2, false)),
            (Some((f64::NAN, true)), false, (true, 0.0, false)), // non-finite: zero
            (Some((0.1, true)), false, (true, 0.1, false)),
            (None, false, (true, 0.1, false)), // one sample held
            (None, false, (true, 0.0, false)), // then zero
            (Some((0.1, true)), false, (true, 0.1, false)),
            (Some((0.1, true)), true, (false, 0.0, false)), // rig fault: off
            (Some((0.1, false)), false, (false, 0.0, false)), // disable
        ];
        let mut s = Safety::new(&rig(), Overrun::CatchUp);
        let mut enabled = false;
        for (k, (c, faulted, want)) in rows.iter().enumerate() {
            let c = c.map(|(t, e)| cmd(k as u64, t, e));
            let d = s.step(k as u64, t0, c.as_ref(), enabled, *faulted);
            assert_eq!((d.enable, d.torque_nm, d.watchdog_trip), *want, "row {k}");
            assert!(d.unconfirmed <= 1, "row {k}");
            enabled = d.enable;
        }
        // The watchdog: 20 samples (10 ms at 0.5 ms) without a command switch the rig off.
        let mut s = Safety::new(&rig(), Overrun::CatchUp);
        let d = s.step(0, t0, Some(&cmd(0, 0.0, true)), false, false);
        assert!(d.enable);
        let trip = (1..=21)
            .map(|k| s.step(k, t0, None, true, false))
            .position(|d| d.watchdog_trip);
        assert_eq!(trip, Some(20), "tripped at the 21st silent sample");
        // Hardware also counts wall time: a stall of 20 ms trips it at the next sample.
        let mut s = Safety::new(&rig(), Overrun::Skip);
        s.step(0, t0, Some(&cmd(0, 0.1, true)), false, false);
        let d = s.step(1, t0 + Duration::from_millis(20), None, true, false);
        assert_eq!((d.enable, d.torque_nm, d.watchdog_trip), (false, 0.0, true));
        // Disconnection zeroes the held torque at once.
        let mut s = Safety::new(&rig(), Overrun::CatchUp);
        s.step(0, t0, Some(&cmd(0, 0.1, true)), false, false);
        s.disconnected();
        assert_eq!(s.step(1, t0, None, true, false).torque_nm, 0.0);
    }
}
