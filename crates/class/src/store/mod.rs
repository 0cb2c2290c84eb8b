//! The class's store: groups, the queue's tickets, bookings, sessions, rig flags and references,
//! health history and the admin audit, in one SQLite file (docs/store.md has the schema).
//!
//! Every method is one statement or one transaction on a `Mutex<Connection>`: when it returns
//! `Ok`, the change is on disk (WAL, `synchronous=FULL`), so what a route acknowledged survives a
//! `kill -9`, and a power cut on a disk that honours `fsync`. A write blocks for its commit's
//! `fsync`: call the methods outside any async lock, as short blocking calls.
//!
//! Must never: hold a lock across an await (it has none), trust a caller's names (names are
//! checked here too, so a bad one is a [`StoreError::Invalid`], not a row).

mod audit;
mod bookings;
mod groups;
mod health;
mod migrate;
mod rigs;
mod sessions;
#[cfg(test)]
mod tests;
mod tickets;

use std::path::Path;
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use rusqlite::Connection;

pub use audit::AuditEntry;
pub use migrate::SCHEMA_VERSION;
pub use rigs::Reference;

/// How long a statement waits for another connection's write lock (a second process on the
/// same file, `sqlite3 .backup`) before it fails with `SQLITE_BUSY`.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// What can go wrong in the store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The URL names a database this build cannot open.
    #[error("{0}")]
    Unsupported(String),
    /// The file was written by a newer sea-class (its schema version is past this build's).
    #[error(
        "the database is at schema version {found}, this build knows versions up to {known}: \
         open it with the newer sea-class that wrote it"
    )]
    TooNew {
        /// The file's `PRAGMA user_version`.
        found: i64,
        /// [`SCHEMA_VERSION`].
        known: i64,
    },
    /// A value the store refuses to keep (a bad name, an empty interval).
    #[error("invalid {what}: {why}")]
    Invalid {
        /// Which value.
        what: &'static str,
        /// Why, in a sentence.
        why: String,
    },
    /// `PRAGMA integrity_check` did not answer `ok`.
    #[error("the database failed its integrity check: {0}")]
    Corrupt(String),
    /// SQLite itself failed (IO, a full disk, a busy file, a constraint).
    #[error("SQLite: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// A JSON column did not (de)serialise.
    #[error("a JSON value of the store: {0}")]
    Json(#[from] serde_json::Error),
}

/// The class's store on one SQLite connection.
#[derive(Debug)]
pub struct Store {
    conn: Mutex<Connection>,
}

impl Store {
    /// Opens (creating it if missing) the database `url` names and brings its schema up to
    /// [`SCHEMA_VERSION`]: `sqlite://PATH` or a plain `PATH` (`sqlite:///abs/x.db` is the
    /// absolute `/abs/x.db`). `postgres://...` and any other scheme are
    /// [`StoreError::Unsupported`]; a file from a newer build is [`StoreError::TooNew`].
    pub fn open(url: &str) -> Result<Store, StoreError> {
        let path = sqlite_path(url)?;
        let conn = Connection::open(path)?;
        // WAL: readers never block the one writer, and a commit appends to the log instead of
        // rewriting pages, so a kill mid-write leaves the last commit whole.
        let mode: String =
            conn.pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(StoreError::Unsupported(format!(
                "{path}: SQLite refused WAL mode (it answered {mode:?}); the store needs a local \
                 file system"
            )));
        }
        Store::configure(conn)
    }

    /// A fresh database in memory (tests): the same schema and checks, gone when dropped.
    pub fn open_in_memory() -> Result<Store, StoreError> {
        Store::configure(Connection::open_in_memory()?)
    }

    fn configure(mut conn: Connection) -> Result<Store, StoreError> {
        // FULL, not WAL's usual NORMAL: NORMAL syncs the log only at checkpoints, so a power cut
        // or an OS crash could drop the last commits after the caller was told "ok". FULL syncs
        // the log on every commit: acknowledged means durable, not only against a process kill.
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.pragma_update(None, "foreign_keys", "ON")?;
        conn.busy_timeout(BUSY_TIMEOUT)?;
        migrate::migrate(&mut conn)?;
        Ok(Store {
            conn: Mutex::new(conn),
        })
    }

    /// Runs `PRAGMA integrity_check`: `Ok` when SQLite finds the file sound.
    pub fn check_integrity(&self) -> Result<(), StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare("PRAGMA integrity_check")?;
        let lines = stmt
            .query_map([], |r| r.get::<_, String>(0))?
            .collect::<Result<Vec<_>, _>>()?;
        if lines == ["ok"] {
            Ok(())
        } else {
            Err(StoreError::Corrupt(lines.join("; ")))
        }
    }

    /// The connection. A panic while another thread held it leaves it usable: each method is
    /// one statement or one transaction, which SQLite rolls back when it did not commit.
    fn lock(&self) -> MutexGuard<'_, Connection> {
        self.conn
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// The file path in a database URL.
fn sqlite_path(url: &str) -> Result<&str, StoreError> {
    let path = match url.split_once("://") {
        Some(("sqlite", path)) => path,
        Some(("postgres" | "postgresql", _)) => {
            return Err(StoreError::Unsupported(
                "Postgres is not built in; the schema is docs/store.md".into(),
            ))
        }
        Some((scheme, _)) => {
            return Err(StoreError::Unsupported(format!(
                "database URL scheme {scheme:?}: only sqlite://PATH or a plain path"
            )))
        }
        None => url,
    };
    if path.is_empty() || Path::new(path).is_dir() {
        return Err(StoreError::Invalid {
            what: "database path",
            why: format!("{url:?} names no file"),
        });
    }
    Ok(path)
}

/// A rig, group or kind name: 1..64 characters of `[A-Za-z0-9_.-]` (it may end up in a path).
fn check_id(what: &'static str, name: &str) -> Result<(), StoreError> {
    let ok = (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(StoreError::Invalid {
            what,
            why: format!("{name:?} is not 1..64 characters of A-Z a-z 0-9 _ . -"),
        })
    }
}

/// Free text from a caller (a user name, a reason): 1..`max` bytes, no control characters.
fn check_text(what: &'static str, text: &str, max: usize) -> Result<(), StoreError> {
    if text.is_empty() || text.len() > max || text.chars().any(char::is_control) {
        return Err(StoreError::Invalid {
            what,
            why: format!("must be 1..{max} bytes without control characters"),
        });
    }
    Ok(())
}

/// Longest user name kept (token claims are the source; 128 bytes is plenty for a login).
const USER_MAX: usize = 128;

/// Longest free-text reason or audit line kept.
const TEXT_MAX: usize = 4096;

/// A JSON column read back (the schema's `json_valid` check makes a failure here a damaged file).
fn json_column(row: &rusqlite::Row<'_>, idx: usize) -> rusqlite::Result<serde_json::Value> {
    let text: String = row.get(idx)?;
    serde_json::from_str(&text).map_err(|e| {
        rusqlite::Error::FromSqlConversionFailure(idx, rusqlite::types::Type::Text, Box::new(e))
    })
}
