//! # sea-test-support
//!
//! What the gateway's, the server's and the bus's tests (and the gateway's QEMU example) share,
//! so that each is written once: a bounded wait, a child process killed on drop, the simulated
//! rig's [`RigInfo`], a real `nats-server` on a free port ([`nats`]), and the two comparisons of
//! a run with the offline simulation, bit for bit (the device's telemetry as the link carried
//! it, and the rows the server recorded).
//!
//! Dev-only (`publish = false`): it panics on a failed check, as a test does, and is never a
//! dependency of a library or binary.

pub mod nats;
mod offline;

pub use offline::{assert_rows_match_offline, telemetry_vs_offline};
use sea_protocol::gateway::{RigInfo, RigKind};
use std::process::Child;
use std::time::{Duration, Instant};

/// Polls `f` every 5 ms until it holds; panics with "timed out waiting for `what`" after
/// `secs` seconds. A bound, never a measurement: tests wait for events, not for time.
pub fn wait_for(what: &str, secs: u64, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A child process killed (and reaped) when the test ends, whatever happens.
#[derive(Debug)]
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The simulated rig of the paper's experiments, named `name`: 8192/4096 counts per revolution,
/// `Ts` 0.5 ms, 0.2 N m, a 10 ms watchdog, no firmware.
pub fn rig_info(name: &str) -> RigInfo {
    RigInfo {
        name: name.into(),
        kind: RigKind::Sim,
        motor_counts_per_rev: 8192,
        link_counts_per_rev: 4096,
        ts_s: 5e-4,
        torque_limit_nm: 0.2,
        watchdog_s: 0.01,
        firmware: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wait_for_returns_once_it_holds() {
        let mut n = 0;
        wait_for("three polls", 20, || {
            n += 1;
            n >= 3
        });
        assert_eq!(n, 3);
    }

    #[test]
    #[should_panic(expected = "timed out waiting for never")]
    fn wait_for_gives_up() {
        wait_for("never", 0, || false);
    }

    #[test]
    fn the_rig_is_valid() {
        use sea_protocol::Validate;
        assert!(rig_info("t").validate().is_ok());
    }
}
