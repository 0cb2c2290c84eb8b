//! The gateway's session as the rig keeps it: who connected ([`GatewayIdentity`]), its rig,
//! sequence and loss counters, round-trip statistics, the last measured position; and the rig's
//! gateway events (connect, loss, rig fault, a rejected or a tracked measurement). It must never
//! accept a second gateway while one is connected, nor a measurement out of sequence.

use super::*;

/// Who a gateway connection is, as the server saw it (shown to operators before `arm`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GatewayIdentity {
    /// Remote address, `ip:port`.
    pub peer: Option<String>,
    /// It presented the gateway token.
    pub authenticated: bool,
}

#[derive(Debug, Clone)]
pub(super) struct GatewaySession {
    pub(super) session: String,
    pub(super) identity: GatewayIdentity,
    pub(super) connected_unix_ms: u64,
    pub(super) rig: RigInfo,
    pub(super) rtt: RttWindow,
    pub(super) last_seq: Option<u64>,
    pub(super) samples: u64,
    pub(super) server_missed: u64,
    pub(super) gateway_missed: u64,
    pub(super) late_ticks: u64,
    pub(super) seq_gaps: u64,
    pub(super) link: Option<sea_protocol::gateway::LinkCounters>,
    pub(super) last_meas: Instant,
    pub(super) q: Option<(f64, f64)>,
}

/// The gateway's reported round trips over one status period: 1 us buckets up to 5 ms.
#[derive(Debug, Clone)]
pub(super) struct RttWindow {
    buckets: Vec<u32>,
    max: u64,
    pub(super) last: Option<[u64; 3]>,
}

impl Default for RttWindow {
    fn default() -> Self {
        Self {
            buckets: vec![0; 5001],
            max: 0,
            last: None,
        }
    }
}

impl RttWindow {
    pub(super) fn record(&mut self, us: u64) {
        self.buckets[(us as usize).min(5000)] += 1;
        self.max = self.max.max(us);
    }

    /// Ends the period: `last` becomes its `[p50, p99, max]`.
    pub(super) fn roll(&mut self) {
        let n: u64 = self.buckets.iter().map(|&c| c as u64).sum();
        if n == 0 {
            return;
        }
        let q = |f: f64| {
            let rank = ((f * n as f64).ceil() as u64).max(1);
            let mut seen = 0;
            for (us, &c) in self.buckets.iter().enumerate() {
                seen += c as u64;
                if seen >= rank {
                    return us as u64;
                }
            }
            5000
        };
        self.last = Some([q(0.5), q(0.99), self.max]);
        self.buckets.iter_mut().for_each(|c| *c = 0);
        self.max = 0;
    }
}

impl Rig {
    // ----- gateway -----

    /// A gateway said hello; `Err(busy)` if one is connected already.
    pub fn gateway_connect(
        &mut self,
        hello: &GatewayHello,
        identity: GatewayIdentity,
        now: Instant,
    ) -> Result<String, ProtoError> {
        if let Some(g) = &self.gw {
            return Err(err(
                ErrorCode::Busy,
                format!("gateway {} ({}) is connected", g.rig.name, g.session),
            ));
        }
        self.sessions += 1;
        let session = format!("g{}", self.sessions);
        let from = identity.peer.clone().unwrap_or_else(|| "?".into());
        let auth = if identity.authenticated {
            "token"
        } else {
            "no token"
        };
        self.device = on_device::DeviceMode {
            gateway: hello.controller_on_device,
            default: hello.default_run_mode(),
            ..Default::default()
        };
        self.gw = Some(GatewaySession {
            session: session.clone(),
            identity,
            connected_unix_ms: crate::clock::unix_ms(),
            rig: hello.rig.clone(),
            last_seq: None,
            samples: 0,
            server_missed: 0,
            gateway_missed: 0,
            late_ticks: 0,
            seq_gaps: 0,
            link: None,
            rtt: RttWindow::default(),
            last_meas: now,
            q: None,
        });
        self.log(
            "gateway",
            "connect",
            &format!(
                "{} rig {} ({:?}) from {from} ({auth})",
                session, hello.rig.name, hello.rig.kind
            ),
        );
        self.changed = true;
        Ok(session)
    }

    /// The gateway connection `session` ended.
    pub fn gateway_lost(&mut self, session: &str) {
        if self.gw.as_ref().is_none_or(|g| g.session != session) {
            return;
        }
        self.gw = None;
        self.log("gateway", "disconnect", session);
        self.enter_fault(
            "gateway_lost",
            "the gateway connection was lost",
            Event::LinkLost("gateway_lost"),
        );
        self.pending = None;
        self.changed = true;
    }

    /// The gateway reported a rig error (it has already zeroed the torque and switched the rig
    /// off): the drive faults whatever its state, so nothing enables it before an operator's
    /// `reset`.
    pub fn rig_fault(&mut self, f: &RigFault) {
        if self.gw.is_none() {
            return;
        }
        self.enter_fault("rig_fault", &f.message, Event::Fault("fault"));
    }

    /// A measurement that could not be used (counted as missed by the server).
    pub fn meas_rejected(&mut self) {
        if let Some(g) = self.gw.as_mut() {
            g.server_missed += 1;
        }
    }

    /// Sequence and gateway bookkeeping of one measurement: `(gap, q1, q2, ts)`, or `stale_seq`.
    pub(super) fn track_sequence(
        &mut self,
        m: &Meas,
        now: Instant,
    ) -> Result<(u64, f64, f64, f64), ProtoError> {
        let Some(g) = self.gw.as_mut() else {
            return Err(err(ErrorCode::Internal, "no gateway session"));
        };
        if let Some(last) = g.last_seq {
            if m.seq <= last {
                g.server_missed += 1;
                return Err(err(
                    ErrorCode::StaleSeq,
                    format!("seq {} after {last}", m.seq),
                ));
            }
            g.seq_gaps += m.seq - last - 1;
        }
        let gap = g.last_seq.map_or(0, |last| m.seq - last - 1);
        g.last_seq = Some(m.seq);
        g.samples += 1;
        g.gateway_missed = m.missed;
        if let Some(r) = m.rtt_us {
            g.rtt.record(r);
        }
        g.late_ticks = m.late;
        if m.link.is_some() {
            g.link = m.link;
        }
        g.last_meas = now;
        let (q1, q2) = (
            counts_to_rad(m.q1, g.rig.motor_counts_per_rev),
            counts_to_rad(m.q2, g.rig.link_counts_per_rev),
        );
        g.q = Some((q1, q2));
        Ok((gap, q1, q2, g.rig.ts_s))
    }

    /// Ends the round-trip statistics period (called with each periodic status).
    pub fn roll_rtt(&mut self) {
        if let Some(g) = self.gw.as_mut() {
            g.rtt.roll();
        }
    }
}
