//! The queue's places: one per user, in the order they were given.

use rusqlite::{params, OptionalExtension, Row, TransactionBehavior};

use super::{check_id, check_text, Store, StoreError, USER_MAX};
use crate::model::Ticket;

const COLUMNS: &str = "id, user_name, group_name, kind, rig, joined_ms";

fn ticket_row(r: &Row<'_>) -> rusqlite::Result<Ticket> {
    Ok(Ticket {
        id: r.get(0)?,
        user: r.get(1)?,
        group: r.get(2)?,
        kind: r.get(3)?,
        rig: r.get(4)?,
        joined_ms: r.get(5)?,
    })
}

impl Store {
    /// Gives `user` a place in the queue for any rig of `kind` (or for `rig`), joined at
    /// `now_ms` (the time of a place they had, to give it back). A user holds one place: if
    /// `user` has one already, that one is returned unchanged (kind, rig and time as first
    /// asked).
    pub fn add_ticket(
        &self,
        user: &str,
        group: &str,
        kind: &str,
        rig: Option<&str>,
        now_ms: u64,
    ) -> Result<Ticket, StoreError> {
        check_text("user", user, USER_MAX)?;
        check_id("group name", group)?;
        check_id("rig kind", kind)?;
        if let Some(rig) = rig {
            check_id("rig id", rig)?;
        }
        let mut conn = self.lock();
        // One transaction: the look-up and the insert cannot interleave with another join.
        let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        let existing = tx
            .query_row(
                &format!("SELECT {COLUMNS} FROM tickets WHERE user_name = ?1"),
                [user],
                ticket_row,
            )
            .optional()?;
        let ticket = match existing {
            Some(ticket) => ticket,
            None => {
                tx.execute(
                    "INSERT INTO tickets (user_name, group_name, kind, rig, joined_ms)
                     VALUES (?1, ?2, ?3, ?4, ?5)",
                    params![user, group, kind, rig, now_ms],
                )?;
                Ticket {
                    id: tx.last_insert_rowid(),
                    user: user.into(),
                    group: group.into(),
                    kind: kind.into(),
                    rig: rig.map(Into::into),
                    joined_ms: now_ms,
                }
            }
        };
        tx.commit()?;
        Ok(ticket)
    }

    /// Takes the place `id` out of the queue (bound, left, lost). `false`: there was none.
    pub fn remove_ticket(&self, id: i64) -> Result<bool, StoreError> {
        let n = self
            .lock()
            .execute("DELETE FROM tickets WHERE id = ?1", [id])?;
        Ok(n == 1)
    }

    /// The queue, first place first: by join time, then id (a user re-queued with the join time
    /// of the place they had, after their rig dropped, comes before everyone who joined later).
    pub fn tickets(&self) -> Result<Vec<Ticket>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM tickets ORDER BY joined_ms, id"
        ))?;
        let tickets = stmt.query_map([], ticket_row)?.collect::<Result<_, _>>()?;
        Ok(tickets)
    }
}
