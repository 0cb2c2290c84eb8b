//! The crash journal of the running run: a fixed-size memory-mapped ring file
//! (`<runs>/journal.ring`) that the loop writes every run sample into, under the rig lock and
//! before the gateway gets its command. A store into a shared file mapping is a memory write (no
//! system call, nothing that blocks on the disk); the pages belong to the kernel's page cache, so
//! what the loop wrote survives a `kill -9` of the server. The recorder thread still writes the
//! CSV from its channel as before; on the next start, [`recover`] appends to a crashed run's CSV
//! the samples the ring holds beyond the CSV's last complete row.
//!
//! The bound this gives does not depend on how the recorder thread is scheduled: the ring holds
//! the last [`SLOTS`] samples journaled (across runs: a run starts where the last one ended), and
//! the loop ends the run (`recorder_behind`) rather than overwrite a slot whose sample the
//! recorder has not yet handed to the kernel ([`Progress`]). So every sample the loop processed
//! is in a CSV or in the ring when the process dies: a kill loses only what the loop had not
//! processed (with a lockstep gateway, the one measurement it had sent and not had answered). A
//! power cut is another matter: neither the ring nor the CSV is synced to the disk.
//!
//! Layout (all words little-endian `u64`): a 4096-byte header `[MAGIC, VERSION, slots]`, then
//! `slots` slots of [`SLOT_WORDS`] words: `[tag, index, seq, row[N], check]` (the telemetry row's
//! values in `sea_core::telemetry::COLUMNS` order, as f64 bits), where `tag` is [`tag_of`] the run id, `index` the sample's row in the
//! run's CSV and `check` a hash of the other words (a slot torn by the kill fails it and is
//! ignored).

use sea_core::telemetry::{Row, N};
use sea_protocol::ui::LoopSample;
use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Samples the ring holds: 16.4 s of a 2 kHz run (8.7 MB of file).
pub const SLOTS: u64 = 1 << 15;
/// Words per slot.
pub const SLOT_WORDS: usize = 3 + N + 1;
const SLOT_BYTES: usize = SLOT_WORDS * 8;
const HEADER_BYTES: usize = 4096;
const MAGIC: u64 = 0x5345_414c_5249_4e47; // "SEALRING"
const VERSION: u64 = 2;
/// The ring's file name in the runs directory.
pub const FILE: &str = "journal.ring";

/// A run's tag in the ring: a hash of its id (ids are unique in a runs directory), never 0.
pub fn tag_of(id: &str) -> u64 {
    mix(id.bytes().map(u64::from)) | 1
}

/// FNV-1a over words.
fn mix(words: impl Iterator<Item = u64>) -> u64 {
    words.fold(0xcbf2_9ce4_8422_2325, |h, w| {
        (h ^ w).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn encode(tag: u64, index: u64, r: &LoopSample) -> [u64; SLOT_WORDS] {
    let mut w = [0u64; SLOT_WORDS];
    w[0] = tag;
    w[1] = index;
    w[2] = r.seq;
    for (d, v) in w[3..3 + N].iter_mut().zip(r.row.values()) {
        *d = v.to_bits();
    }
    w[SLOT_WORDS - 1] = mix(w[..SLOT_WORDS - 1].iter().copied());
    w
}

fn decode(w: &[u64; SLOT_WORDS]) -> Option<(u64, u64, LoopSample)> {
    if w[0] == 0 || w[SLOT_WORDS - 1] != mix(w[..SLOT_WORDS - 1].iter().copied()) {
        return None;
    }
    let mut values = [0.0; N];
    for (v, b) in values.iter_mut().zip(&w[3..3 + N]) {
        *v = f64::from_bits(*b);
    }
    let rec = LoopSample {
        seq: w[2],
        row: Row::from_values(&values),
    };
    Some((w[0], w[1], rec))
}

/// How far the recorder got, shared with the loop: run rows it has handed to the kernel (or
/// deliberately dropped) since the server started, counted over all runs, and the tag of a run
/// it wants stopped (its disk budget is spent).
#[derive(Debug, Default)]
pub struct Progress {
    handled: AtomicU64,
    stop: AtomicU64,
    why: AtomicU64,
}

/// Why the recorder asks the loop to stop a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopWhy {
    /// The run's CSV would exceed the runs directory's budget or the disk's free space minus the
    /// reserve (`disk_budget`).
    DiskBudget,
    /// Writing the CSV failed (`recording_failed`).
    WriteFailed,
}

impl StopWhy {
    /// The run's `end_reason`.
    pub fn reason(self) -> &'static str {
        match self {
            StopWhy::DiskBudget => "disk_budget",
            StopWhy::WriteFailed => "recording_failed",
        }
    }
}

impl Progress {
    /// The recorder has handled `rows` run rows since the server started.
    pub fn handled(&self, rows: u64) {
        self.handled.store(rows, Ordering::Release);
    }

    /// Run rows the recorder has handled since the server started.
    pub fn rows(&self) -> u64 {
        self.handled.load(Ordering::Acquire)
    }

    /// The recorder asks the loop to stop run `tag`.
    pub fn ask_stop(&self, tag: u64, why: StopWhy) {
        self.why.store(why as u64, Ordering::Release);
        self.stop.store(tag, Ordering::Release);
    }

    /// Why the recorder asked to stop run `tag`, if it did.
    pub fn stop_asked(&self, tag: u64) -> Option<StopWhy> {
        (self.stop.load(Ordering::Acquire) == tag).then(|| {
            if self.why.load(Ordering::Acquire) == StopWhy::WriteFailed as u64 {
                StopWhy::WriteFailed
            } else {
                StopWhy::DiskBudget
            }
        })
    }
}

/// The mapped ring file.
pub struct Ring {
    map: memmap2::MmapMut,
    slots: u64,
}

impl std::fmt::Debug for Ring {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ring").field("slots", &self.slots).finish()
    }
}

impl Ring {
    /// Creates (or empties) the ring file at `path` with `slots` slots, writes it in full (so no
    /// page is a hole the loop would have to allocate) and maps it with its pages populated.
    /// Call only after [`recover`] has read what a crash left in it.
    #[allow(unsafe_code)]
    pub fn create(path: &Path, slots: u64) -> std::io::Result<Ring> {
        let slots = slots.max(1);
        let len = HEADER_BYTES + slots as usize * SLOT_BYTES;
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)?;
        let zeros = vec![0u8; 1 << 16];
        let mut left = len;
        while left > 0 {
            let n = left.min(zeros.len());
            f.write_all(&zeros[..n])?;
            left -= n;
        }
        // The one unsafe call of the server: mapping a file is unsafe because another process
        // could truncate it under us.
        // SAFETY: the file is this server's own (in its runs directory) and sized above; nothing
        // else truncates it while mapped. A second server on the same runs directory would share
        // it (as it would share the CSVs).
        let map = unsafe { memmap2::MmapOptions::new().populate().map_mut(&f)? };
        let mut r = Ring { map, slots };
        r.put(0, MAGIC);
        r.put(1, VERSION);
        r.put(2, slots);
        Ok(r)
    }

    fn put(&mut self, word: usize, v: u64) {
        self.map[word * 8..word * 8 + 8].copy_from_slice(&v.to_le_bytes());
    }

    /// Samples it holds.
    pub fn slots(&self) -> u64 {
        self.slots
    }

    /// Sample `index` of run `tag` into slot `pos % slots` (memory writes only).
    pub fn push(&mut self, pos: u64, tag: u64, index: u64, r: &LoopSample) {
        let off = HEADER_BYTES + (pos % self.slots) as usize * SLOT_BYTES;
        let w = encode(tag, index, r);
        // The check word is written last; a kill between is caught by the check.
        for (i, v) in w.iter().enumerate() {
            self.map[off + i * 8..off + i * 8 + 8].copy_from_slice(&v.to_le_bytes());
        }
        std::sync::atomic::compiler_fence(Ordering::Release);
    }
}

/// The valid slots of a ring file: `(tag, index, record)`.
#[derive(Debug, Default)]
pub struct Contents {
    slots: Vec<(u64, u64, LoopSample)>,
}

impl Contents {
    /// Run `id`'s samples the ring holds, `(index, record)` by ascending index.
    pub fn run(&self, id: &str) -> Vec<(u64, LoopSample)> {
        let tag = tag_of(id);
        let mut v: Vec<(u64, LoopSample)> = self
            .slots
            .iter()
            .filter(|(t, _, _)| *t == tag)
            .map(|(_, i, r)| (*i, *r))
            .collect();
        v.sort_by_key(|(i, _)| *i);
        v
    }
}

/// Reads the ring file at `path` (missing or foreign: empty).
pub fn read(path: &Path) -> Contents {
    let Ok(b) = std::fs::read(path) else {
        return Contents::default();
    };
    let word = |s: &[u8]| u64::from_le_bytes(s.try_into().unwrap_or([0; 8]));
    if b.len() < HEADER_BYTES || word(&b[0..8]) != MAGIC || word(&b[8..16]) != VERSION {
        return Contents::default();
    }
    let slots = b[HEADER_BYTES..]
        .chunks_exact(SLOT_BYTES)
        .take(word(&b[16..24]) as usize)
        .filter_map(|c| {
            let mut w = [0u64; SLOT_WORDS];
            for (d, s) in w.iter_mut().zip(c.chunks_exact(8)) {
                *d = word(s);
            }
            decode(&w)
        })
        .collect();
    Contents { slots }
}

/// Appends to `csv` (run `id`'s CSV, which has `rows` complete data rows) the samples of run
/// `id` in `contents` from index `rows` on, as long as they are consecutive. Returns how many.
pub fn recover(contents: &Contents, id: &str, csv: &Path, rows: u64) -> std::io::Result<u64> {
    let samples = contents.run(id);
    if !samples.iter().any(|(i, _)| *i == rows) {
        return Ok(0);
    }
    let mut f = std::io::BufWriter::new(OpenOptions::new().append(true).open(csv)?);
    let mut next = rows;
    for (i, r) in &samples {
        if *i < next {
            continue;
        }
        if *i > next {
            break;
        }
        crate::run_files::write_row(&mut f, r)?;
        next += 1;
    }
    f.flush()?;
    Ok(next - rows)
}

/// The loop's side: the ring (if the runs directory has one), the recorder's progress, and
/// where the running run is.
#[derive(Debug, Default)]
pub struct Journal {
    ring: Option<Ring>,
    /// The recorder's progress, shared with the recorder thread.
    pub progress: Arc<Progress>,
    tag: u64,
    /// Run samples journaled since the server started (the next slot is `pos % slots`).
    pos: u64,
}

impl Journal {
    /// A journal writing into `ring`, with the recorder's `progress`.
    pub fn new(ring: Option<Ring>, progress: Arc<Progress>) -> Self {
        Journal {
            ring,
            progress,
            tag: 0,
            pos: 0,
        }
    }

    /// Run `id` starts.
    pub fn begin(&mut self, id: &str) {
        self.tag = tag_of(id);
    }

    /// Why the run must stop before its next sample is journaled, if it must: the recorder is a
    /// whole ring behind (`recorder_behind`: the next slot holds a sample not yet in a CSV), or
    /// it asked ([`StopWhy`]).
    pub fn must_stop(&self) -> Option<&'static str> {
        if let Some(why) = self.progress.stop_asked(self.tag) {
            return Some(why.reason());
        }
        let r = self.ring.as_ref()?;
        (self.pos >= self.progress.rows() + r.slots()).then_some("recorder_behind")
    }

    /// Sample `index` of the running run.
    pub fn push(&mut self, index: u64, rec: &LoopSample) {
        if let Some(r) = self.ring.as_mut() {
            r.push(self.pos, self.tag, index, rec);
        }
        self.pos += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(seq: u64) -> LoopSample {
        let mut row = Row::from_values(&[seq as f64 * 0.5; N]);
        row.seq = seq as f64;
        row.t_gateway_us = (seq * 500) as f64;
        row.q1_counts = -(seq as f64);
        row.q2_counts = seq as f64;
        LoopSample { seq, row }
    }

    #[test]
    fn the_ring_keeps_the_last_slots_and_recovers_beyond_the_csv() {
        let dir = std::env::temp_dir().join(format!("sea-ring-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(FILE);
        let mut ring = Ring::create(&path, 8).unwrap();
        let (a, b) = (tag_of("run-a"), tag_of("run-b"));
        for i in 0..17 {
            ring.push(i, a, i, &rec(100 + i));
        }
        // Run b starts where a ended: a's last slots stay until b overwrites them.
        for i in 0..3 {
            ring.push(17 + i, b, i, &rec(500 + i));
        }
        // Tear run a's last slot (pos 16, slot 0 of 8) as a kill mid-write would.
        let off = HEADER_BYTES + 21 * 8;
        ring.map[off] ^= 0xff;
        drop(ring);
        let c = read(&path);
        let idx = |id| c.run(id).iter().map(|(i, _)| *i).collect::<Vec<u64>>();
        assert_eq!(
            idx("run-a"),
            (12..16).collect::<Vec<_>>(),
            "overwritten by b; torn one dropped"
        );
        assert_eq!(idx("run-b"), vec![0, 1, 2]);
        assert_eq!(c.run("run-a")[0].1, rec(112));

        let csv = dir.join("run-a.csv");
        std::fs::write(&csv, "seq\n").unwrap();
        // A CSV with 13 rows: 13..15 come from the ring.
        assert_eq!(recover(&c, "run-a", &csv, 13).unwrap(), 3);
        let text = std::fs::read_to_string(&csv).unwrap();
        assert_eq!(text.lines().count(), 4);
        let mut want = Vec::new();
        crate::run_files::write_row(&mut want, &rec(113)).unwrap();
        assert_eq!(
            text.lines().nth(1).unwrap(),
            String::from_utf8(want).unwrap().trim_end(),
            "sample 113, every column"
        );
        let row = text.lines().nth(1).unwrap();
        let col = |name| {
            let i = sea_core::telemetry::index(name).unwrap();
            row.split(',').nth(i).unwrap().to_string()
        };
        assert_eq!(
            [col("seq"), col("t_gateway_us"), col("q1_counts")],
            ["113", "56500", "-113"]
        );
        // Another run's CSV, or a CSV older than the ring holds: nothing appended.
        assert_eq!(recover(&c, "run-z", &csv, 0).unwrap(), 0);
        assert_eq!(recover(&c, "run-a", &csv, 3).unwrap(), 0, "a gap");
        // A new file is empty.
        let _ring = Ring::create(&path, 8).unwrap();
        assert!(read(&path).run("run-b").is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_loop_stops_a_run_before_overwriting_what_the_csv_lacks() {
        let dir = std::env::temp_dir().join(format!("sea-ring-j-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let progress = Arc::new(Progress::default());
        let ring = Ring::create(&dir.join(FILE), 4).unwrap();
        let mut j = Journal::new(Some(ring), progress.clone());
        j.begin("r");
        for i in 0..4 {
            assert_eq!(j.must_stop(), None);
            j.push(i, &rec(i));
        }
        assert_eq!(
            j.must_stop(),
            Some("recorder_behind"),
            "nothing flushed yet"
        );
        progress.handled(1);
        assert_eq!(j.must_stop(), None);
        j.push(4, &rec(4));
        assert_eq!(j.must_stop(), Some("recorder_behind"));
        progress.ask_stop(tag_of("other"), StopWhy::DiskBudget);
        progress.handled(5);
        assert_eq!(j.must_stop(), None);
        progress.ask_stop(tag_of("r"), StopWhy::DiskBudget);
        assert_eq!(j.must_stop(), Some("disk_budget"));
        progress.ask_stop(tag_of("r"), StopWhy::WriteFailed);
        assert_eq!(j.must_stop(), Some("recording_failed"));
        // Without a ring, only the disk budget stops a run.
        let mut k = Journal::new(None, Arc::new(Progress::default()));
        k.begin("s");
        for i in 0..10 {
            k.push(i, &rec(i));
        }
        assert_eq!(k.must_stop(), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
