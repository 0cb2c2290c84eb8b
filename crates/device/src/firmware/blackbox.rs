//! The fault black box: the last [`BLACKBOX_RECORDS`] samples before a fault, kept in a fixed
//! array (allocated once with the firmware, never in a tick), frozen at the fault and sent after the fault report in chunks of
//! [`BLACKBOX_BATCH`] records (`DeviceToHost::BlackBox`, docs/device-protocol.md).
//!
//! A chunk leaves only when the link's sink has room for it whole: what does not fit now goes
//! at the next timer tick (a UART drains ~1 KiB per 10 ms at 1 Mbaud), so the black box never
//! crowds out the fault report and is never cut. A host that says hello while the device is
//! latched (a restarted gateway after the watchdog tripped) gets it again from its first chunk.

use sea_device_protocol::{Batch, BlackBoxChunk, BlackBoxRecord, FaultCode, BLACKBOX_BATCH};

/// Records the black box keeps: 0.5 s at Ts = 0.5 ms. 48 bytes each, 48 000 bytes of RAM.
pub const BLACKBOX_RECORDS: usize = 1000;

/// The ring of the last records, and the sending of a frozen one.
pub(super) struct BlackBox {
    /// [`BLACKBOX_RECORDS`] records, never resized.
    buf: alloc::boxed::Box<[BlackBoxRecord]>,
    /// Where the next record goes.
    head: usize,
    len: usize,
    /// The fault that froze it (no record is added until a reset).
    frozen: Option<(FaultCode, u64)>,
    /// The next chunk to send, while sending.
    next: Option<u16>,
}

impl BlackBox {
    /// Allocates the array (once, when the firmware is made; built in place on the heap, so a
    /// microcontroller's stack never holds it).
    pub(super) fn new() -> Self {
        Self {
            buf: alloc::vec![BlackBoxRecord::default(); BLACKBOX_RECORDS].into_boxed_slice(),
            head: 0,
            len: 0,
            frozen: None,
            next: None,
        }
    }

    /// Keeps `r`, dropping the oldest record when full (nothing while frozen).
    pub(super) fn push(&mut self, r: BlackBoxRecord) {
        if self.frozen.is_some() {
            return;
        }
        self.buf[self.head] = r;
        self.head = (self.head + 1) % BLACKBOX_RECORDS;
        self.len = (self.len + 1).min(BLACKBOX_RECORDS);
    }

    /// The fault `code` at `tick`: no more records; sending starts.
    pub(super) fn freeze(&mut self, code: FaultCode, tick: u64) {
        self.frozen = Some((code, tick));
        self.next = Some(0);
    }

    /// Sends a frozen black box again from its first chunk.
    pub(super) fn resend(&mut self) {
        if self.frozen.is_some() {
            self.next = Some(0);
        }
    }

    /// Forgets everything (the fault was reset).
    pub(super) fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
        self.frozen = None;
        self.next = None;
    }

    /// Records kept.
    pub(super) fn len(&self) -> usize {
        self.len
    }

    fn chunks(&self) -> u16 {
        self.len.div_ceil(BLACKBOX_BATCH).max(1) as u16
    }

    /// The chunk to send next, if any.
    pub(super) fn pending(&self) -> Option<BlackBoxChunk> {
        let (code, fault_tick) = self.frozen?;
        let index = self.next?;
        let start = (self.head + BLACKBOX_RECORDS - self.len) % BLACKBOX_RECORDS;
        let from = index as usize * BLACKBOX_BATCH;
        let to = (from + BLACKBOX_BATCH).min(self.len);
        let mut batch = Batch::new();
        for j in from..to {
            // Cannot fail: at most BLACKBOX_BATCH items.
            let _ = batch.push(self.buf[(start + j) % BLACKBOX_RECORDS]);
        }
        Some(BlackBoxChunk {
            code,
            fault_tick,
            records: self.len as u16,
            index,
            chunks: self.chunks(),
            batch,
        })
    }

    /// The pending chunk left (or could not be encoded): the next one, or done.
    pub(super) fn advance(&mut self) {
        if let Some(i) = self.next {
            self.next = (i + 1 < self.chunks()).then_some(i + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(tick: u64) -> BlackBoxRecord {
        BlackBoxRecord {
            tick,
            ..BlackBoxRecord::default()
        }
    }

    fn drain(b: &mut BlackBox) -> alloc::vec::Vec<BlackBoxChunk> {
        let mut v = alloc::vec::Vec::new();
        while let Some(c) = b.pending() {
            v.push(c);
            b.advance();
        }
        v
    }

    #[test]
    fn keeps_the_last_records_oldest_first_and_freezes() {
        let mut b = BlackBox::new();
        for t in 1..=2500 {
            b.push(rec(t));
        }
        assert!(b.pending().is_none(), "nothing is sent before a fault");
        b.freeze(FaultCode::Watchdog, 2500);
        b.push(rec(2501));
        let chunks = drain(&mut b);
        assert_eq!(chunks.len(), BLACKBOX_RECORDS.div_ceil(BLACKBOX_BATCH));
        let ticks: alloc::vec::Vec<u64> = chunks
            .iter()
            .flat_map(|c| c.batch.as_slice().iter().map(|r| r.tick))
            .collect();
        assert_eq!(ticks, (1501..=2500).collect::<alloc::vec::Vec<_>>());
        for (i, c) in chunks.iter().enumerate() {
            assert_eq!((c.index as usize, c.chunks as usize), (i, chunks.len()));
            assert_eq!((c.records, c.fault_tick), (1000, 2500));
        }
        b.resend();
        assert_eq!(drain(&mut b), chunks, "a resend is the same black box");
        b.clear();
        b.resend();
        assert!(b.pending().is_none());
    }

    #[test]
    fn a_short_history_and_an_empty_one() {
        let mut b = BlackBox::new();
        b.freeze(FaultCode::Board, 0);
        let c = drain(&mut b);
        assert_eq!(c.len(), 1, "an empty black box is one empty chunk");
        assert!(c[0].batch.is_empty());
        b.clear();
        for t in 0..40 {
            b.push(rec(t));
        }
        b.freeze(FaultCode::PositionLimit, 39);
        let c = drain(&mut b);
        assert_eq!(c.len(), 2);
        assert_eq!(c[1].batch.len(), 8);
        assert_eq!(c[1].batch.as_slice()[7].tick, 39);
    }
}
