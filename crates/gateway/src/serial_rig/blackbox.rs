//! The device's fault black box through the serial rig: its chunks (`DeviceToHost::BlackBox`,
//! [`BLACKBOX_BATCH`] records each) put together, then handed on to the server in parts of
//! [`BLACKBOX_ROWS`] rows ([`sea_protocol::gateway::BlackBox`], through
//! [`crate::Rig::take_blackbox`]).

use super::SerialRig;
use sea_device_protocol::{BlackBoxChunk, BlackBoxRecord, BLACKBOX_BATCH};
use sea_protocol::gateway::{BlackBox, BlackBoxRow, BLACKBOX_ROWS};

/// A black box being received: its first chunk (the header) and the records so far.
#[derive(Debug, Default)]
pub(super) struct Incoming {
    cur: Option<(BlackBoxChunk, Vec<BlackBoxRecord>)>,
}

impl Incoming {
    /// Adds chunk `c`; the whole black box (header, records) after its last chunk. Chunks
    /// that do not continue the current one drop it (chunk 0 starts another).
    pub(super) fn add(&mut self, c: BlackBoxChunk) -> Option<(BlackBoxChunk, Vec<BlackBoxRecord>)> {
        if c.index == 0 {
            self.cur = Some((c, Vec::with_capacity(c.records as usize)));
        }
        let (h, rows) = self.cur.as_mut()?;
        let continues = (h.code, h.fault_tick, h.records, h.chunks)
            == (c.code, c.fault_tick, c.records, c.chunks)
            && rows.len() == c.index as usize * BLACKBOX_BATCH;
        if !continues {
            self.cur = None;
            return None;
        }
        rows.extend_from_slice(c.batch.as_slice());
        if c.index + 1 < c.chunks {
            return None;
        }
        let whole = self.cur.take()?;
        (whole.1.len() == whole.0.records as usize).then_some(whole)
    }
}

/// The server's parts of a whole black box.
pub fn parts(h: &BlackBoxChunk, records: &[BlackBoxRecord]) -> Vec<BlackBox> {
    let rows: Vec<BlackBoxRow> = records
        .iter()
        .map(|r| BlackBoxRow {
            tick: r.tick,
            flags: r.flags,
            fault: r.fault,
            q1: r.q1,
            q2: r.q2,
            u: r.u,
            u_ref: r.u_ref as f64,
            d_matched: r.d_matched as f64,
            d_mismatched: r.d_mismatched as f64,
        })
        .collect();
    let n = rows.len().div_ceil(BLACKBOX_ROWS).max(1);
    (0..n)
        .map(|i| BlackBox {
            fault: format!("{:?}", h.code),
            fault_tick: h.fault_tick,
            records: rows.len() as u32,
            index: i as u32,
            parts: n as u32,
            rows: rows
                [(i * BLACKBOX_ROWS).min(rows.len())..((i + 1) * BLACKBOX_ROWS).min(rows.len())]
                .to_vec(),
        })
        .collect()
}

impl SerialRig {
    /// The chunks a latched device sent while the link was connecting.
    pub(super) fn take_early_blackbox(&mut self) {
        let early = match self.link.as_mut() {
            Some(l) => l.take_early_blackbox(),
            None => return,
        };
        for c in early {
            self.blackbox_chunk(c);
        }
    }

    /// A black-box chunk from the device.
    pub(super) fn blackbox_chunk(&mut self, c: BlackBoxChunk) {
        if let Some((h, records)) = self.bb_in.add(c) {
            self.health
                .blackboxes
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.bb_out.extend(parts(&h, &records));
        }
    }
}
