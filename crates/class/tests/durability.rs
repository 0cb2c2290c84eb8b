//! The store keeps what it acknowledged through a `kill -9`: a child process (this test binary
//! run again, see `writer_child`) books slots, joins and leaves the queue in a loop on a real
//! SQLite file and prints each id after the call returned; the parent kills it with SIGKILL in
//! the middle, reopens the file and finds every printed change, and the file intact. Three
//! rounds on the same file (each reopening what the last kill left). Bounded by count; the only
//! time is a guard against a child that hangs, never an assertion.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use sea_class::store::Store;

/// Set to the database URL in the child's environment.
const CHILD_ENV: &str = "SEA_CLASS_DURABILITY_CHILD_DB";
/// Acknowledged changes the parent reads before it kills the child, per round.
const KILL_AFTER: usize = 150;
/// Kills on the same file.
const ROUNDS: usize = 3;
/// The child's loop bound (it is killed long before).
const CHILD_MAX_ITERATIONS: u64 = 1_000_000;
/// How long the parent waits for the child's next line before calling it hung.
const HANG_GUARD: Duration = Duration::from_secs(120);

/// What a child acknowledged, by kind.
#[derive(Default)]
struct Acknowledged {
    bookings: BTreeSet<i64>,
    tickets: BTreeSet<i64>,
    removed: BTreeSet<i64>,
}

impl Acknowledged {
    fn record(&mut self, line: &str) {
        let Some((what, id)) = line.split_once(' ') else {
            return;
        };
        let Ok(id) = id.parse::<i64>() else { return };
        match what {
            "booking" => self.bookings.insert(id),
            "ticket" => self.tickets.insert(id),
            "removed" => self.removed.insert(id),
            _ => return,
        };
    }

    fn count(&self) -> usize {
        self.bookings.len() + self.tickets.len() + self.removed.len()
    }
}

/// Not a test of its own: the body of the child process, which the parent starts with
/// `CHILD_ENV` set. Without it (a plain `cargo test -- --ignored`) it does nothing.
#[test]
#[ignore = "the child of acknowledged_writes_survive_sigkill; it runs it"]
fn writer_child() {
    let Ok(url) = std::env::var(CHILD_ENV) else {
        return;
    };
    let store = Store::open(&url).expect("the child opens the store");
    let pid = std::process::id();
    let mut out = std::io::stdout().lock();
    for i in 0..CHILD_MAX_ITERATIONS {
        let user = format!("u{pid}-{i}");
        let start_ms = i * 600_000;
        let booking = store
            .add_booking(&user, "default", "sim", None, start_ms, start_ms + 600_000)
            .expect("add_booking");
        writeln!(out, "booking {}", booking.id).unwrap();
        out.flush().unwrap();
        let ticket = store
            .add_ticket(&user, "default", "sim", None, start_ms)
            .expect("add_ticket");
        writeln!(out, "ticket {}", ticket.id).unwrap();
        out.flush().unwrap();
        // Every third place leaves again: an acknowledged removal must stick as well.
        if i % 3 == 2 {
            assert!(store.remove_ticket(ticket.id).expect("remove_ticket"));
            writeln!(out, "removed {}", ticket.id).unwrap();
            out.flush().unwrap();
        }
    }
}

/// Starts the child on `url`, reads `KILL_AFTER` acknowledgements, kills it with SIGKILL and
/// returns every acknowledgement it printed before it died.
fn run_and_kill(url: &str) -> Acknowledged {
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new(exe)
        .args([
            "writer_child",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the test binary starts again as the child");
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut acked = Acknowledged::default();
    while acked.count() < KILL_AFTER {
        match rx.recv_timeout(HANG_GUARD) {
            Ok(line) => acked.record(&line),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let _ = child.kill();
                panic!("the child printed nothing for {HANG_GUARD:?}");
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                panic!("the child ended before it was killed: {:?}", child.wait());
            }
        }
    }
    child.kill().expect("SIGKILL");
    // Lines already in the pipe were acknowledged before the kill: they count too.
    for line in rx {
        acked.record(&line);
    }
    reader.join().unwrap();
    let status = child.wait().unwrap();
    assert_eq!(
        status.signal(),
        Some(9),
        "the child died of SIGKILL: {status:?}"
    );
    acked
}

#[test]
fn acknowledged_writes_survive_sigkill() {
    let dir = TempDir::new();
    let url = format!("sqlite://{}", dir.0.join("class.db").display());
    let mut acked = Acknowledged::default();
    for round in 0..ROUNDS {
        let got = run_and_kill(&url);
        acked.bookings.extend(got.bookings);
        acked.tickets.extend(got.tickets);
        acked.removed.extend(got.removed);

        let store = Store::open(&url).expect("the killed child's file reopens");
        for &id in &acked.bookings {
            assert!(
                store.booking(id).unwrap().is_some(),
                "round {round}: acknowledged booking {id} lost"
            );
        }
        let queued: BTreeSet<i64> = store.tickets().unwrap().iter().map(|t| t.id).collect();
        for &id in &acked.tickets {
            assert_eq!(
                queued.contains(&id),
                !acked.removed.contains(&id),
                "round {round}: ticket {id} (acknowledged removed: {})",
                acked.removed.contains(&id)
            );
        }
        store
            .check_integrity()
            .expect("integrity_check after the kill");
    }
    assert!(acked.bookings.len() >= ROUNDS * KILL_AFTER / 3);
    // An independent connection agrees the file is sound.
    let conn = rusqlite::Connection::open(dir.0.join("class.db")).unwrap();
    let verdict: String = conn
        .query_row("PRAGMA integrity_check", [], |r| r.get(0))
        .unwrap();
    assert_eq!(verdict, "ok");
}

/// A directory of its own, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        let dir = std::env::temp_dir().join(format!("sea-class-durability-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
