//! How a [`SerialRig`] read takes the device's samples: everything queued first (the newest
//! measurement of a free-running device, a fault at once), then a wait bounded by the link's
//! measurement timeout, counted from the newest sample's arrival for a free-running device.

use super::SerialRig;
use crate::rig::{Counts, RigError};
use crate::serial::DeviceEvent;
use sea_device_protocol::{DeviceToHost as D, TelemetrySample};
use sea_protocol::gateway::DeviceOut;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

impl SerialRig {
    /// A telemetry sample as the device's output of this read.
    pub(super) fn take_sample(&mut self, s: TelemetrySample) -> Counts {
        self.last = Counts { q1: s.q1, q2: s.q2 };
        self.out = Some(DeviceOut {
            k: s.k,
            u: s.u,
            u_ref: s.u_ref,
            dq1_est: s.dq1_est,
            dq2_est: s.dq2_est,
            tau_m_hat: s.tau_m_hat,
            tau_mis_hat: s.tau_mis_hat,
            q1_ref: s.q1_ref,
            q2_ref: s.q2_ref,
            flat: s.flat,
        });
        self.last
    }

    /// One event from the device: samples are kept (telemetry queued, the newest measurement
    /// of a free-running device, this tick's of a host-clocked one), the rest handled.
    fn on_device(&mut self, at: Instant, ev: DeviceEvent) -> Result<(), RigError> {
        match ev {
            // During a device run its telemetry is the stream (a measurement says it is alive).
            DeviceEvent::Msg(D::Meas(_)) if self.cod => self.fresh_at = at,
            DeviceEvent::Msg(D::Meas(m)) if self.free => {
                let after = match self.newest {
                    Some(n) => Some(n.seq),
                    None => self.dev_seq_known.then_some(self.dev_seq),
                };
                // Only a new sample number is news (a device repeating itself is silent).
                if after.is_none_or(|a| m.seq > a) {
                    if let Some(old) = self.newest.replace(m) {
                        self.pass_over(old.seq);
                    }
                    self.fresh_at = at;
                }
            }
            DeviceEvent::Msg(D::Meas(m)) if m.seq == self.seq => {
                self.newest = Some(m);
                self.fresh_at = at;
            }
            DeviceEvent::Msg(D::Telemetry(b)) if self.cod => {
                self.samples.extend(b.as_slice().iter().map(|s| (at, *s)));
                self.fresh_at = at;
            }
            other => self.on_event(other)?,
        }
        Ok(())
    }

    /// Device sample `seq` was taken off the link (read or passed over): counts the ones
    /// between it and the last one read as skipped.
    fn skip_to(&mut self, seq: u64) {
        if self.dev_seq_known {
            let n = seq.saturating_sub(self.dev_seq + 1);
            self.skipped += n;
            self.health.skipped.fetch_add(n, Relaxed);
        }
        self.dev_seq = seq;
        self.dev_seq_known = true;
    }

    /// A measurement replaced by a newer one before it was read: skipped too.
    fn pass_over(&mut self, seq: u64) {
        self.skip_to(seq);
        self.skipped += 1;
        self.health.skipped.fetch_add(1, Relaxed);
    }

    /// The sample this read returns, if one is ready.
    fn ready(&mut self) -> Result<Option<Counts>, RigError> {
        if let Some((at, s)) = self.samples.pop_front() {
            let lag = at.elapsed();
            if self.free && lag > self.cfg.meas_timeout {
                return Err(RigError::Timeout(format!(
                    "the gateway fell behind the device: its sample {} arrived {} ms ago \
                     (measurement timeout {} ms)",
                    s.k,
                    lag.as_millis(),
                    self.cfg.meas_timeout.as_millis()
                )));
            }
            return Ok(Some(self.take_sample(s)));
        }
        if self.cod {
            return Ok(None);
        }
        let Some(m) = self.newest.take() else {
            return Ok(None);
        };
        if self.free {
            self.skip_to(m.seq);
        } else {
            self.dev_seq = m.seq;
        }
        self.last = Counts { q1: m.q1, q2: m.q2 };
        Ok(Some(self.last))
    }

    /// Waits for this read's sample until the link's measurement timeout.
    pub(super) fn read_sample(&mut self) -> Result<Counts, RigError> {
        let timeout = self.cfg.meas_timeout;
        // Host-clocked: the `Tick` just sent. Free-running: the device's next sample is due one
        // `Ts` after the newest one arrived, whenever this thread got here.
        let end = if self.free {
            self.fresh_at + Duration::from_secs_f64(self.info.ts_s) + timeout
        } else {
            Instant::now() + timeout
        };
        // Everything already queued first: the newest measurement, a fault at once.
        loop {
            let Some(link) = self.link.as_ref() else {
                return Err(RigError::Lost(format!(
                    "device on {} lost",
                    self.cfg.spec.path
                )));
            };
            match link.recv_stamped(Duration::ZERO) {
                Some((at, ev)) => self.on_device(at, ev)?,
                None => break,
            }
        }
        loop {
            if let Some(c) = self.ready()? {
                return Ok(c);
            }
            let Some(link) = self.link.as_ref() else {
                return Err(RigError::Lost(format!(
                    "device on {} lost",
                    self.cfg.spec.path
                )));
            };
            let left = end.saturating_duration_since(Instant::now());
            match link.recv_stamped(left) {
                Some((at, ev)) => self.on_device(at, ev)?,
                None => {
                    if !self.free || self.tripped != Some(self.fresh_at) {
                        self.health.meas_timeouts.fetch_add(1, Relaxed);
                        self.tripped = Some(self.fresh_at);
                    }
                    return Err(RigError::Timeout(format!(
                        "no measurement from the device within {} ms (the link's timeout)",
                        timeout.as_millis()
                    )));
                }
            }
        }
    }
}
