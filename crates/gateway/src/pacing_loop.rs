//! The gateway's pacing and safety loop: tick, read the rig, send the measurement, wait for the
//! command and apply it under the gateway's own safety rules ([`crate::safety`], a plain struct
//! tested without sockets). The socket belongs to the `link` of the configured
//! [`crate::Transport`].

use crate::config::{CommandWait, GatewayConfig, LOCKSTEP_WAIT};
use crate::error::GatewayError;
use crate::fault::FaultLatch;
use crate::link::{self, authority, Ctl, Link, StopKind};
use crate::pacing::{wait_until, Schedule};
use crate::rig::{Overrun, Rig};
use crate::safety::Safety;
use crate::stats::Stats;
use sea_protocol::gateway::{Cmd, Meas};
use std::sync::atomic::{AtomicU8, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// A CatchUp rig more than this many samples behind resynchronises (skips).
const CATCH_UP_WINDOW: u64 = 2000;
/// The schedule of `ts` on which tick `k + 1` is one period after `now` (a rig call that
/// failed took the time in between: no sample was taken, so none is owed).
fn rebased(now: Instant, k: u64, ts: Duration) -> Option<Schedule> {
    now.checked_sub(Duration::from_nanos(k.saturating_mul(ts.as_nanos() as u64)))
        .map(|t0| Schedule::new(t0, ts))
}

/// A running gateway (pacing thread + IO or connector thread).
pub struct Gateway {
    stats: Arc<Stats>,
    stop: Arc<AtomicU8>,
    stop_io: watch::Sender<StopKind>,
    rt: Option<JoinHandle<()>>,
    io: Option<JoinHandle<()>>,
}

/// Starts the gateway for `rig`.
pub fn spawn(mut cfg: GatewayConfig, rig: Box<dyn Rig>) -> Result<Gateway, GatewayError> {
    cfg.controller_on_device = rig.controller_on_device();
    cfg.default_mode = Some(rig.default_mode());
    if cfg.command_wait == CommandWait::Lockstep && rig.overrun() != Overrun::CatchUp {
        return Err(GatewayError::Config(
            "lockstep command wait is for simulated, host-clocked rigs only".into(),
        ));
    }
    authority(&cfg.url)?;
    let stats = Arc::new(Stats::default());
    let stop = Arc::new(AtomicU8::new(0));
    let (stop_io, stop_rx) = watch::channel(StopKind::Running);
    let info = rig.info();
    let wait = cfg.command_wait;
    let (link, io) = link::start(cfg, info, stats.clone(), stop.clone(), stop_rx)?;
    let rt = {
        let (stats, stop) = (stats.clone(), stop.clone());
        std::thread::Builder::new()
            .name("sea-gw-rt".into())
            .spawn(move || pacing_loop(rig, wait, link, stats, stop))?
    };
    Ok(Gateway {
        stats,
        stop,
        stop_io,
        rt: Some(rt),
        io: Some(io),
    })
}

impl Gateway {
    /// Live counters.
    pub fn stats(&self) -> &Arc<Stats> {
        &self.stats
    }

    /// Closes the connection cleanly (close frame), then stops pacing with zero torque.
    pub fn shutdown(mut self) {
        self.finish(StopKind::Graceful);
    }

    /// Drops the connection without a close frame, as if the process died; the pacing thread
    /// stops too.
    pub fn kill(mut self) {
        self.finish(StopKind::Kill);
    }

    fn finish(&mut self, kind: StopKind) {
        let code = match kind {
            StopKind::Running => return,
            StopKind::Graceful => 1,
            StopKind::Kill => 2,
        };
        let _ = self.stop.compare_exchange(0, code, Relaxed, Relaxed);
        let _ = self.stop_io.send(kind);
        if let Some(io) = self.io.take() {
            let _ = io.join();
        }
        if let Some(rt) = self.rt.take() {
            let _ = rt.join();
        }
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        self.finish(StopKind::Graceful);
    }
}

/// The pacing thread: tick, read, send, wait for the command, apply it under the safety rules.
fn pacing_loop(
    mut rig: Box<dyn Rig>,
    wait: CommandWait,
    mut link: Box<dyn Link + Send>,
    stats: Arc<Stats>,
    stop: Arc<AtomicU8>,
) {
    let info = rig.info();
    let ts = Duration::from_secs_f64(info.ts_s);
    let policy = rig.overrun();
    let mut safety = Safety::new(&info, policy);
    let start = Instant::now();
    let mut sched = Schedule::new(start + ts, ts);
    let (mut k, mut torque, mut enabled, mut connected) = (0u64, 0.0f64, false, false);
    let (mut missed, mut late) = (0u64, 0u64);
    let mut last_rtt: Option<Duration> = None;
    // The link counters the server has on this connection.
    let mut link_sent = None;
    let mut fault = FaultLatch::default();
    if let Err(e) = rig.disable() {
        fault.trip(&mut *rig, &stats, 0, &e);
    }
    *stats.link.lock().unwrap_or_else(|p| p.into_inner()) = rig.link_counters();
    while stop.load(Relaxed) == 0 {
        // A rig with its own clock paces the loop: `read_counts` waits for its next sample.
        let rig_clock = policy == Overrun::RigClock;
        let deadline = sched.tick(k);
        if !rig_clock {
            wait_until(deadline);
        }
        let now = Instant::now();
        if !rig_clock {
            stats
                .wake_late
                .record(now.saturating_duration_since(deadline));
            if now > deadline + ts / 2 {
                late += 1;
            }
        }
        let current = sched.current(now);
        if !rig_clock && current > k && (policy == Overrun::Skip || current - k > CATCH_UP_WINDOW) {
            // Lockstep: the simulated world waits for the controller, so a machine that fell
            // far behind restarts the schedule from now instead of skipping samples.
            let rebased = (wait == CommandWait::Lockstep)
                .then(|| {
                    now.checked_sub(Duration::from_nanos(k.saturating_mul(ts.as_nanos() as u64)))
                })
                .flatten();
            match rebased {
                Some(t0) => sched = Schedule::new(t0, ts),
                None => {
                    stats.skipped.fetch_add(current - k, Relaxed);
                    stats.deadline_missed.fetch_add(current - k, Relaxed);
                    k = current;
                }
            }
        }
        let mut seq = k;
        let applied = torque;
        let counts = match rig.read_counts(seq) {
            Ok(c) => Some(c),
            Err(e) => {
                fault.trip(&mut *rig, &stats, seq, &e);
                enabled = false;
                if rig_clock {
                    // No sample to pace the loop (a lost device fails at once): one period.
                    wait_until(now + ts);
                } else if policy == Overrun::CatchUp {
                    // A host-clocked rig's samples are its ticks: the time the failed call took
                    // is no sample of it, so the sequence goes on without a jump.
                    sched = rebased(Instant::now(), k, ts).unwrap_or(sched);
                }
                None
            }
        };
        let skipped = rig.take_skipped();
        if skipped > 0 {
            // The rig's own samples passed over: the sequence follows them.
            stats.skipped.fetch_add(skipped, Relaxed);
            stats.deadline_missed.fetch_add(skipped, Relaxed);
            seq += skipped;
            k = seq;
        }
        let link_now = rig.link_counters();
        if link_now != stats.link() {
            *stats.link.lock().unwrap_or_else(|p| p.into_inner()) = link_now;
        }
        let sent_at = Instant::now();
        let mut sent = false;
        // A controller-on-device sample: the device closed the loop, the command only says the
        // server is alive and whether to stay enabled.
        let mut relayed = false;
        if connected {
            fault.report(&mut *link);
            // After the fault's report: what the device recorded before it.
            while let Some(b) = rig.take_blackbox() {
                link.send_blackbox(b);
            }
            if let Some(counts) = counts {
                let t_us = sent_at.duration_since(start).as_micros() as u64;
                let device = rig.device_out();
                relayed = device.is_some();
                let link_new = link_now.filter(|l| Some(*l) != link_sent);
                sent = link.send(&Meas {
                    seq,
                    t_us,
                    q1: counts.q1,
                    q2: counts.q2,
                    applied_nm: applied,
                    missed,
                    late,
                    rtt_us: last_rtt.map(|d| d.as_micros() as u64),
                    device,
                    link: link_new,
                });
                if sent && link_new.is_some() {
                    link_sent = link_new;
                }
            }
        }
        let wait_end = match (wait, policy) {
            (CommandWait::Lockstep, _) => sent_at + LOCKSTEP_WAIT,
            (_, Overrun::Skip) => sched.tick(k + 1),
            (_, Overrun::CatchUp) => sched.tick(k + 1).max(sent_at + ts),
            // Samples already read go on at once (their commands are taken as they come).
            (_, Overrun::RigClock) if relayed && rig.backlog() > 0 => sent_at,
            // The rig's next sample is due about one period after this one.
            (_, Overrun::RigClock) => sent_at + ts,
        };
        let mut got: Option<Cmd> = None;
        last_rtt = None;
        loop {
            let timeout = if sent && connected {
                wait_end.saturating_duration_since(Instant::now())
            } else {
                Duration::ZERO
            };
            match link.recv(timeout) {
                Some(Ctl::Cmd(c)) if c.seq == seq => {
                    let rtt = sent_at.elapsed();
                    stats.rtt.record(rtt);
                    last_rtt = Some(rtt);
                    got = Some(c);
                    break;
                }
                // Relayed samples go on without waiting: the answer to an earlier one is the
                // newest word from the server.
                Some(Ctl::Cmd(c))
                    if relayed && c.seq < seq && c.seq > stats.last_cmd_seq.load(Relaxed) =>
                {
                    stats.last_cmd_seq.store(c.seq, Relaxed);
                    got = Some(c);
                }
                Some(Ctl::Cmd(_)) => {
                    stats.stale_cmds.fetch_add(1, Relaxed);
                }
                Some(Ctl::Run(r)) => rig.run(&r),
                Some(Ctl::Connected) => {
                    connected = true;
                    link_sent = None;
                }
                Some(Ctl::Disconnected) => {
                    connected = false;
                    fault.reported = false;
                    safety.disconnected();
                    if enabled {
                        enabled = false;
                        if let Err(e) = rig.disable() {
                            fault.trip(&mut *rig, &stats, seq, &e);
                        }
                    }
                    if let Err(e) = rig.write_torque(0.0) {
                        fault.trip(&mut *rig, &stats, seq, &e);
                    }
                }
                None => break,
            }
        }
        let now = Instant::now();
        if sent && (got.is_none() || (!rig_clock && now > sched.tick(seq + 1))) {
            stats.deadline_missed.fetch_add(1, Relaxed);
        }
        if let Some(c) = &got {
            fault.acknowledge(c);
            stats.cmds.fetch_add(1, Relaxed);
            stats.last_cmd_seq.store(c.seq, Relaxed);
        } else if sent {
            missed += 1;
        }
        let d = safety.step(seq, now, got.as_ref(), enabled, fault.active.is_some());
        if d.watchdog_trip {
            stats.watchdog_trips.fetch_add(1, Relaxed);
        }
        if d.enable && !enabled {
            match rig.enable() {
                Ok(()) => enabled = true,
                Err(e) => fault.trip(&mut *rig, &stats, seq, &e),
            }
        } else if !d.enable && enabled {
            enabled = false;
            if let Err(e) = rig.disable() {
                fault.trip(&mut *rig, &stats, seq, &e);
            }
        }
        torque = if enabled && fault.active.is_none() {
            d.torque_nm
        } else {
            0.0
        };
        stats
            .max_unconfirmed_nonzero
            .fetch_max(d.unconfirmed, Relaxed);
        if let Err(e) = rig.write_torque(torque) {
            fault.trip(&mut *rig, &stats, seq, &e);
            torque = 0.0;
            enabled = false;
        }
        stats.torque_bits.store(torque.to_bits(), Relaxed);
        stats.enabled.store(enabled, Relaxed);
        stats.faulted.store(fault.active.is_some(), Relaxed);
        stats.missed.store(missed, Relaxed);
        stats.late.store(late, Relaxed);
        stats.last_seq.store(seq, Relaxed);
        stats.samples.fetch_add(1, Relaxed);
        k += 1;
    }
    let _ = rig.write_torque(0.0);
    let _ = rig.disable();
    *stats.link.lock().unwrap_or_else(|p| p.into_inner()) = rig.link_counters();
    link.stop(StopKind::from_u8(stop.load(Relaxed)));
    stats.torque_bits.store(0.0f64.to_bits(), Relaxed);
    stats.enabled.store(false, Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With no server, the gateway paces, applies zero torque and keeps the rig disabled.
    #[test]
    fn no_server_means_zero_torque() {
        let rig = crate::SimRig::new(
            &sea_core::plant::PlantConfig::default(),
            "t",
            5e-4,
            0.2,
            0.01,
        )
        .unwrap();
        // A port nobody listens on: bound, then released.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let mut cfg = GatewayConfig::new(&format!("ws://127.0.0.1:{port}/ws/gateway"));
        cfg.reconnect = false;
        let g = spawn(cfg, Box::new(rig)).unwrap();
        let t0 = Instant::now();
        while g.stats().samples.load(Relaxed) < 20 && t0.elapsed() < Duration::from_secs(20) {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(g.stats().samples.load(Relaxed) >= 20);
        assert_eq!(g.stats().torque_nm(), 0.0);
        assert!(!g.stats().enabled.load(Relaxed));
        assert_eq!(g.stats().cmds.load(Relaxed), 0);
        g.shutdown();
    }
}
