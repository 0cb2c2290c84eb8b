//! The schema's versions: numbered SQL files applied in order, the number kept in
//! `PRAGMA user_version` (0 = an empty file).

use rusqlite::{Connection, TransactionBehavior};

use super::StoreError;

/// The migrations, in order: entry `i` brings version `i` to `i + 1`. Append only: a file that
/// shipped never changes (a database that ran it would not run it again).
const MIGRATIONS: &[&str] = &[include_str!("migrations/0001_init.sql")];

/// The schema version this build writes.
pub const SCHEMA_VERSION: i64 = MIGRATIONS.len() as i64;

/// Brings `conn` up to [`SCHEMA_VERSION`]; refuses a newer file without touching it.
pub(super) fn migrate(conn: &mut Connection) -> Result<(), StoreError> {
    // IMMEDIATE: two processes opening one old file at once take turns, the second one sees the
    // version the first one wrote instead of running the same migration again.
    let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
    let found: i64 = tx.pragma_query_value(None, "user_version", |r| r.get(0))?;
    if found > SCHEMA_VERSION {
        return Err(StoreError::TooNew {
            found,
            known: SCHEMA_VERSION,
        });
    }
    if found < 0 {
        return Err(StoreError::Corrupt(format!(
            "schema version {found} (user_version) is negative"
        )));
    }
    for (done, sql) in MIGRATIONS.iter().enumerate().skip(found as usize) {
        tx.execute_batch(sql)?;
        // The header's user_version is written inside the transaction: the tables and their
        // version commit together or not at all.
        tx.pragma_update(None, "user_version", done as i64 + 1)?;
    }
    tx.commit()?;
    Ok(())
}
