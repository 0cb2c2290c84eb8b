//! Sessions: who was bound to which rig, when, and why it ended (the usage record).

use rusqlite::{params, OptionalExtension, Row};

use super::{check_id, check_text, Store, StoreError, USER_MAX};
use crate::model::Session;

const COLUMNS: &str = "id, user_name, group_name, rig, start_ms, end_ms, ended, booking";

fn session_row(r: &Row<'_>) -> rusqlite::Result<Session> {
    Ok(Session {
        id: r.get(0)?,
        user: r.get(1)?,
        group: r.get(2)?,
        rig: r.get(3)?,
        start_ms: r.get(4)?,
        end_ms: r.get(5)?,
        ended: r.get(6)?,
        booking: r.get(7)?,
    })
}

impl Store {
    /// Records that `user` is bound to `rig` from `start_ms`, planned to end at `end_ms`
    /// (`booking`: the slot it came from).
    pub fn start_session(
        &self,
        user: &str,
        group: &str,
        rig: &str,
        start_ms: u64,
        end_ms: u64,
        booking: Option<i64>,
    ) -> Result<Session, StoreError> {
        check_text("user", user, USER_MAX)?;
        check_id("group name", group)?;
        check_id("rig id", rig)?;
        if end_ms < start_ms {
            return Err(StoreError::Invalid {
                what: "session",
                why: format!("ends at {end_ms} ms before it starts at {start_ms} ms"),
            });
        }
        let conn = self.lock();
        conn.execute(
            "INSERT INTO sessions (user_name, group_name, rig, start_ms, end_ms, booking)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![user, group, rig, start_ms, end_ms, booking],
        )?;
        Ok(Session {
            id: conn.last_insert_rowid(),
            user: user.into(),
            group: group.into(),
            rig: rig.into(),
            start_ms,
            end_ms,
            ended: None,
            booking,
        })
    }

    /// Ends the open session `id` at `at_ms` (not before its start) for `reason` (`time_up`,
    /// `no_show`, `released`, `rig_offline`, `admin`). `false`: no such open session (already
    /// ended, or never started): the first end is the one kept.
    pub fn end_session(&self, id: i64, at_ms: u64, reason: &str) -> Result<bool, StoreError> {
        check_id("end reason", reason)?;
        let n = self.lock().execute(
            "UPDATE sessions SET end_ms = max(start_ms, ?2), ended = ?3
             WHERE id = ?1 AND ended IS NULL",
            params![id, at_ms, reason],
        )?;
        Ok(n == 1)
    }

    /// The session `id`.
    pub fn session(&self, id: i64) -> Result<Option<Session>, StoreError> {
        let conn = self.lock();
        let session = conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM sessions WHERE id = ?1"),
                [id],
                session_row,
            )
            .optional()?;
        Ok(session)
    }

    /// The sessions not ended yet, oldest first (after a restart: the ones to close or resume).
    pub fn open_sessions(&self) -> Result<Vec<Session>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM sessions WHERE ended IS NULL ORDER BY id"
        ))?;
        let sessions = stmt.query_map([], session_row)?.collect::<Result<_, _>>()?;
        Ok(sessions)
    }

    /// The sessions overlapping `[from_ms, to_ms)`, by start then id (the usage report).
    pub fn sessions_between(&self, from_ms: u64, to_ms: u64) -> Result<Vec<Session>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM sessions WHERE start_ms < ?2 AND end_ms > ?1
             ORDER BY start_ms, id"
        ))?;
        let sessions = stmt
            .query_map(params![from_ms, to_ms], session_row)?
            .collect::<Result<_, _>>()?;
        Ok(sessions)
    }

    /// The seconds `user` has used: each ended session's length, and each open one's planned
    /// length (a session running now counts in full: the group's total-hours policy holds it).
    pub fn used_s(&self, user: &str) -> Result<f64, StoreError> {
        let used_ms: i64 = self.lock().query_row(
            "SELECT coalesce(sum(end_ms - start_ms), 0) FROM sessions WHERE user_name = ?1",
            [user],
            |r| r.get(0),
        )?;
        Ok(used_ms as f64 / 1000.0)
    }
}
