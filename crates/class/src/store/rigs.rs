//! What the store knows of a rig: whether an admin suspended it, and its reference fit.

use rusqlite::{params, OptionalExtension};

use super::{check_id, check_text, json_column, Store, StoreError, USER_MAX};

/// A rig's reference fit: what its health checks are compared against.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Reference {
    /// Which rig.
    pub rig: String,
    /// The fitted parameters with their half-widths, as in [`crate::model::HealthRecord::fit`].
    pub fit: serde_json::Value,
    /// When it became the reference, ms.
    pub at_ms: u64,
}

impl Store {
    /// Takes `rig` out of the pool (`true`) or puts it back (`false`); `by` is the admin.
    /// Idempotent: suspending a suspended rig keeps the first suspension's admin and time.
    pub fn set_suspended(
        &self,
        rig: &str,
        suspended: bool,
        by: &str,
        now_ms: u64,
    ) -> Result<(), StoreError> {
        check_id("rig id", rig)?;
        check_text("admin", by, USER_MAX)?;
        let conn = self.lock();
        if suspended {
            conn.execute(
                "INSERT INTO rig_suspensions (rig, by_name, at_ms) VALUES (?1, ?2, ?3)
                 ON CONFLICT (rig) DO NOTHING",
                params![rig, by, now_ms],
            )?;
        } else {
            conn.execute("DELETE FROM rig_suspensions WHERE rig = ?1", [rig])?;
        }
        Ok(())
    }

    /// The suspended rigs, by id.
    pub fn suspended(&self) -> Result<Vec<String>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare("SELECT rig FROM rig_suspensions ORDER BY rig")?;
        let rigs = stmt
            .query_map([], |r| r.get(0))?
            .collect::<Result<_, _>>()?;
        Ok(rigs)
    }

    /// Makes `fit` the reference of `rig` (replacing any before).
    pub fn set_reference(
        &self,
        rig: &str,
        fit: &serde_json::Value,
        now_ms: u64,
    ) -> Result<Reference, StoreError> {
        check_id("rig id", rig)?;
        self.lock().execute(
            "INSERT INTO rig_references (rig, fit, at_ms) VALUES (?1, ?2, ?3)
             ON CONFLICT (rig) DO UPDATE SET fit = excluded.fit, at_ms = excluded.at_ms",
            params![rig, serde_json::to_string(fit)?, now_ms],
        )?;
        Ok(Reference {
            rig: rig.into(),
            fit: fit.clone(),
            at_ms: now_ms,
        })
    }

    /// The reference of `rig`, if one was set.
    pub fn reference(&self, rig: &str) -> Result<Option<Reference>, StoreError> {
        let conn = self.lock();
        let reference = conn
            .query_row(
                "SELECT rig, fit, at_ms FROM rig_references WHERE rig = ?1",
                [rig],
                |r| {
                    Ok(Reference {
                        rig: r.get(0)?,
                        fit: json_column(r, 1)?,
                        at_ms: r.get(2)?,
                    })
                },
            )
            .optional()?;
        Ok(reference)
    }
}
