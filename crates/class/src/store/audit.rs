//! The admin audit: who did what, when.

use rusqlite::params;

use super::{check_text, Store, StoreError, TEXT_MAX, USER_MAX};

/// One line of the admin audit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AuditEntry {
    /// Id (the store's), increasing.
    pub id: i64,
    /// When, ms.
    pub at_ms: u64,
    /// Who (the caller's name).
    pub who: String,
    /// What, in a sentence ("suspended sim-2", "group lab-a: session_s 900").
    pub what: String,
}

impl Store {
    /// Keeps `who` did `what` at `now_ms`.
    pub fn audit(&self, who: &str, what: &str, now_ms: u64) -> Result<AuditEntry, StoreError> {
        check_text("audit who", who, USER_MAX)?;
        check_text("audit what", what, TEXT_MAX)?;
        let conn = self.lock();
        conn.execute(
            "INSERT INTO audit (at_ms, who, what) VALUES (?1, ?2, ?3)",
            params![now_ms, who, what],
        )?;
        Ok(AuditEntry {
            id: conn.last_insert_rowid(),
            at_ms: now_ms,
            who: who.into(),
            what: what.into(),
        })
    }

    /// The audit lines in `[from_ms, to_ms)`, in time then id order.
    pub fn audit_between(&self, from_ms: u64, to_ms: u64) -> Result<Vec<AuditEntry>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(
            "SELECT id, at_ms, who, what FROM audit WHERE at_ms >= ?1 AND at_ms < ?2
             ORDER BY at_ms, id",
        )?;
        let entries = stmt
            .query_map(params![from_ms, to_ms], |r| {
                Ok(AuditEntry {
                    id: r.get(0)?,
                    at_ms: r.get(1)?,
                    who: r.get(2)?,
                    what: r.get(3)?,
                })
            })?
            .collect::<Result<_, _>>()?;
        Ok(entries)
    }
}
