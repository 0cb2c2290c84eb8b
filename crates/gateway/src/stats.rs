//! The gateway's live counters, shared between the pacing thread, its link and whoever runs
//! the gateway.

use crate::pacing::Histogram;
use sea_protocol::gateway::LinkCounters;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;

/// Counters shared with whoever runs the gateway (all cumulative).
#[derive(Debug, Default)]
pub struct Stats {
    /// Ticks run.
    pub samples: AtomicU64,
    /// Valid commands applied.
    pub cmds: AtomicU64,
    /// Samples whose command did not arrive in time while connected.
    pub missed: AtomicU64,
    /// Ticks the pacing thread woke up more than half a sample late.
    pub late: AtomicU64,
    /// Commands that arrived after their sample (discarded).
    pub stale_cmds: AtomicU64,
    /// Watchdog trips (enabled rig switched off for lack of commands).
    pub watchdog_trips: AtomicU64,
    /// Longest run of consecutive samples with non-zero torque and no fresh command (safety
    /// invariant: at most 1).
    pub max_unconfirmed_nonzero: AtomicU64,
    /// Torque applied in the last sample (f64 bits).
    pub torque_bits: AtomicU64,
    /// Rig power stage on.
    pub enabled: AtomicBool,
    /// Connected to the server (after welcome).
    pub connected: AtomicBool,
    /// Successful connections so far.
    pub connections: AtomicU64,
    /// `error` messages received from the server.
    pub server_errors: AtomicU64,
    /// Frames from the server that did not parse (discarded).
    pub bad_frames: AtomicU64,
    /// Last sequence number sent.
    pub last_seq: AtomicU64,
    /// Sequence number of the last valid command applied (the last sample the server answered).
    pub last_cmd_seq: AtomicU64,
    /// Ticks skipped after a stall (sequence gaps), for rigs that skip.
    pub skipped: AtomicU64,
    /// Samples whose command was not applied by the sample's nominal deadline (the next tick of
    /// the ideal schedule), plus skipped ticks: the real-time figure, whatever the wait policy.
    pub deadline_missed: AtomicU64,
    /// Rig errors (a failed read, write or switch), each one a gateway fault.
    pub rig_faults: AtomicU64,
    /// A rig fault is latched: zero torque, rig off, until the server answers `enable: false`.
    pub faulted: AtomicBool,
    /// The rig's link counters as last read (a serial rig's; `None` for a rig without a link).
    pub link: Mutex<Option<LinkCounters>>,
    /// Round trip measurement sent -> its command back on the pacing thread.
    pub rtt: Histogram,
    /// How late the pacing thread woke up after each tick's deadline.
    pub wake_late: Histogram,
}

impl Stats {
    /// Torque applied in the last sample, N m.
    pub fn torque_nm(&self) -> f64 {
        f64::from_bits(self.torque_bits.load(Relaxed))
    }

    /// The rig's link counters as last read.
    pub fn link(&self) -> Option<LinkCounters> {
        *self.link.lock().unwrap_or_else(|p| p.into_inner())
    }
}
