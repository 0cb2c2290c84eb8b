//! What the device records each sample, kept in a fixed-capacity ring for the host to drain.

use heapless::Deque;

/// Status bits of a [`Record`].
pub mod flags {
    /// The power stage was on after this sample's write.
    pub const POWER: u8 = 1 << 0;
    /// Controller-on-device mode.
    pub const ON_DEVICE: u8 = 1 << 1;
    /// Host-in-the-loop mode.
    pub const HOST: u8 = 1 << 2;
    /// The torque was clipped by the device's own limit.
    pub const CLIPPED: u8 = 1 << 3;
    /// The host's torque for the previous sample never came (host mode; held for one sample).
    pub const HOST_MISSED: u8 = 1 << 4;
    /// Latched in a fault (the record's `fault` says which).
    pub const FAULT: u8 = 1 << 5;
}

/// One sample as the device saw and drove it (SI units). In host mode the controller fields
/// (`u_ref` .. `flat`) are zero.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Record {
    /// Sample number since the run started (0 at the first tick after a start).
    pub seq: u32,
    /// Motor angle from the encoder, rad.
    pub q1: f64,
    /// Link angle from the encoder, rad.
    pub q2: f64,
    /// Motor velocity, count difference over one sample, rad/s (what the velocity limit checks).
    pub dq1: f64,
    /// Link velocity, count difference over one sample, rad/s.
    pub dq2: f64,
    /// Torque on the board after this tick, N m (on-device: this sample's command; host mode:
    /// the torque held until the host's command for this sample arrives).
    pub u: f64,
    /// Controller feed-forward torque, N m.
    pub u_ref: f64,
    /// Controller's motor velocity estimate, rad/s.
    pub dq1_est: f64,
    /// Controller's link velocity estimate, rad/s.
    pub dq2_est: f64,
    /// Estimated matched disturbance, N m.
    pub tau_m_hat: f64,
    /// Estimated mismatched disturbance, N m.
    pub tau_mis_hat: f64,
    /// Controller's state reference q1_ref, rad.
    pub q1_ref: f64,
    /// Controller's state reference q2_ref, rad.
    pub q2_ref: f64,
    /// Flat output reference y (the core's `Output::flat[0]`).
    pub flat: f64,
    /// [`flags`] bits.
    pub flags: u8,
    /// [`crate::Fault::code`] of the latched fault, 0 if none.
    pub fault: u8,
}

impl Record {
    /// The f64 fields in declaration order (`q1` .. `flat`), e.g. for a checksum.
    pub fn values(&self) -> [f64; 13] {
        [
            self.q1,
            self.q2,
            self.dq1,
            self.dq2,
            self.u,
            self.u_ref,
            self.dq1_est,
            self.dq2_est,
            self.tau_m_hat,
            self.tau_mis_hat,
            self.q1_ref,
            self.q2_ref,
            self.flat,
        ]
    }
}

/// A ring of the last `N` records. When it is full the oldest record is dropped (the host reads
/// [`TelemetryRing::dropped`] to know), so the control loop never waits for the host.
#[derive(Debug, Default)]
pub struct TelemetryRing<const N: usize> {
    buf: Deque<Record, N>,
    dropped: u32,
}

impl<const N: usize> TelemetryRing<N> {
    /// An empty ring.
    pub const fn new() -> Self {
        Self {
            buf: Deque::new(),
            dropped: 0,
        }
    }
    /// Appends `r`, dropping the oldest record when full.
    pub fn push(&mut self, r: Record) {
        if self.buf.is_full() {
            self.buf.pop_front();
            self.dropped = self.dropped.saturating_add(1);
        }
        // Cannot fail: there is room now (N = 0 holds nothing and counts every record dropped).
        if self.buf.push_back(r).is_err() {
            self.dropped = self.dropped.saturating_add(1);
        }
    }
    /// Takes the oldest record.
    pub fn pop(&mut self) -> Option<Record> {
        self.buf.pop_front()
    }
    /// Moves up to `out.len()` records, oldest first, into `out`; returns how many.
    pub fn drain_into(&mut self, out: &mut [Record]) -> usize {
        let mut n = 0;
        while n < out.len() {
            match self.buf.pop_front() {
                Some(r) => {
                    out[n] = r;
                    n += 1;
                }
                None => break,
            }
        }
        n
    }
    /// Records waiting.
    pub fn len(&self) -> usize {
        self.buf.len()
    }
    /// True if no record is waiting.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }
    /// Records dropped because the host did not drain in time, since the device was made.
    pub fn dropped(&self) -> u32 {
        self.dropped
    }
}

/// A 64-bit FNV-1a digest of records (every f64 by its bits, then `seq`, `flags`, `fault`), to
/// compare two runs bit for bit by one number (e.g. the QEMU firmware against the host).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Digest {
    hash: u64,
    count: u64,
}

impl Default for Digest {
    fn default() -> Self {
        Self::new()
    }
}

impl Digest {
    /// The empty digest.
    pub const fn new() -> Self {
        Self {
            hash: 0xcbf2_9ce4_8422_2325,
            count: 0,
        }
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.hash ^= x as u64;
            self.hash = self.hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// Adds one record.
    pub fn add(&mut self, r: &Record) {
        for v in r.values() {
            self.bytes(&v.to_bits().to_le_bytes());
        }
        self.bytes(&r.seq.to_le_bytes());
        self.bytes(&[r.flags, r.fault]);
        self.count += 1;
    }
    /// The hash so far.
    pub fn value(&self) -> u64 {
        self.hash
    }
    /// Records added.
    pub fn count(&self) -> u64 {
        self.count
    }
}
