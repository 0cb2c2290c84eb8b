//! Each rig's health-check history.

use rusqlite::{params, Row};

use super::{check_id, check_text, json_column, Store, StoreError, TEXT_MAX};
use crate::model::{HealthRecord, Verdict};

const COLUMNS: &str = "id, rig, at_ms, verdict, reason, fit";

/// The verdict's name as the wire spells it (serde's, so there is one name table).
fn verdict_name(verdict: Verdict) -> Result<String, StoreError> {
    match serde_json::to_value(verdict)? {
        serde_json::Value::String(name) => Ok(name),
        other => Err(StoreError::Invalid {
            what: "verdict",
            why: format!("serialises as {other}, not a name"),
        }),
    }
}

fn health_row(r: &Row<'_>) -> rusqlite::Result<HealthRecord> {
    let name: String = r.get(3)?;
    let verdict = serde_json::from_value(serde_json::Value::String(name)).map_err(|e| {
        rusqlite::Error::FromSqlConversionFailure(3, rusqlite::types::Type::Text, Box::new(e))
    })?;
    Ok(HealthRecord {
        id: r.get(0)?,
        rig: r.get(1)?,
        at_ms: r.get(2)?,
        verdict,
        reason: r.get(4)?,
        fit: json_column(r, 5)?,
    })
}

impl Store {
    /// Keeps one health check of `rig` that ended at `at_ms`.
    pub fn add_health(
        &self,
        rig: &str,
        at_ms: u64,
        verdict: Verdict,
        reason: &str,
        fit: &serde_json::Value,
    ) -> Result<HealthRecord, StoreError> {
        check_id("rig id", rig)?;
        check_text("health reason", reason, TEXT_MAX)?;
        let conn = self.lock();
        conn.execute(
            "INSERT INTO health (rig, at_ms, verdict, reason, fit) VALUES (?1, ?2, ?3, ?4, ?5)",
            params![
                rig,
                at_ms,
                verdict_name(verdict)?,
                reason,
                serde_json::to_string(fit)?
            ],
        )?;
        Ok(HealthRecord {
            id: conn.last_insert_rowid(),
            rig: rig.into(),
            at_ms,
            verdict,
            reason: reason.into(),
            fit: fit.clone(),
        })
    }

    /// The newest `limit` checks of `rig`, oldest first (the last one is the rig's current
    /// verdict).
    pub fn health(&self, rig: &str, limit: usize) -> Result<Vec<HealthRecord>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!(
            "SELECT * FROM (SELECT {COLUMNS} FROM health WHERE rig = ?1
                            ORDER BY at_ms DESC, id DESC LIMIT ?2)
             ORDER BY at_ms, id"
        ))?;
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        let records = stmt
            .query_map(params![rig, limit], health_row)?
            .collect::<Result<_, _>>()?;
        Ok(records)
    }
}
