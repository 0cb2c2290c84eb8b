//! The gateway's rig-fault latch and the fault message the server gets.

use crate::link::Link;
use crate::rig::Rig;
use crate::stats::Stats;
use sea_protocol::gateway::{Cmd, RigFault, MAX_FAULT_MESSAGE};
use std::sync::atomic::Ordering::Relaxed;

/// The gateway's rig-fault latch: set by any rig error, reported to the server once per
/// connection, cleared only by a command with `enable: false` for a later sample than the fault
/// (the server has faulted its drive and an operator must reset it before enabling again).
#[derive(Debug, Default)]
pub(crate) struct FaultLatch {
    pub(crate) active: Option<RigFault>,
    pub(crate) reported: bool,
}

impl FaultLatch {
    /// A rig call failed at `seq`: zero torque and power stage off (their own errors ignored,
    /// there is nothing more to do), latched and counted once.
    pub(crate) fn trip(&mut self, rig: &mut dyn Rig, stats: &Stats, seq: u64, e: &anyhow::Error) {
        let _ = rig.write_torque(0.0);
        let _ = rig.disable();
        if self.active.is_none() {
            stats.rig_faults.fetch_add(1, Relaxed);
            self.active = Some(RigFault {
                seq,
                message: fault_message(e),
            });
            self.reported = false;
        }
    }

    /// Sends the latched fault if it has not been sent on this connection.
    pub(crate) fn report(&mut self, link: &mut dyn Link) {
        if let (Some(f), false) = (&self.active, self.reported) {
            self.reported = link.send_fault(f);
        }
    }

    /// A command arrived: `enable: false` after the reported fault clears it.
    pub(crate) fn acknowledge(&mut self, c: &Cmd) {
        if self
            .active
            .as_ref()
            .is_some_and(|f| self.reported && !c.enable && c.seq > f.seq)
        {
            self.active = None;
            self.reported = false;
        }
    }
}

/// `e` as a protocol fault message: printable, 1..=[`MAX_FAULT_MESSAGE`] characters.
fn fault_message(e: &anyhow::Error) -> String {
    let s: String = format!("rig: {e:#}")
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .take(MAX_FAULT_MESSAGE)
        .collect();
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::RigError;

    /// Control characters become spaces and the message stops at the protocol's limit.
    #[test]
    fn fault_messages_are_printable_and_bounded() {
        let e = anyhow::Error::new(RigError::Lost("device\non /dev/x lost".into()));
        assert_eq!(fault_message(&e), "rig: device on /dev/x lost");
        let long = anyhow::Error::new(RigError::Faulted("x".repeat(2 * MAX_FAULT_MESSAGE)));
        assert_eq!(fault_message(&long).chars().count(), MAX_FAULT_MESSAGE);
    }
}
