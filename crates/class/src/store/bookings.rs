//! Booked slots.

use rusqlite::{params, OptionalExtension, Row};

use super::{check_id, check_text, Store, StoreError, USER_MAX};
use crate::model::Booking;

const COLUMNS: &str = "id, user_name, group_name, kind, rig, start_ms, end_ms, cancelled";

fn booking_row(r: &Row<'_>) -> rusqlite::Result<Booking> {
    Ok(Booking {
        id: r.get(0)?,
        user: r.get(1)?,
        group: r.get(2)?,
        kind: r.get(3)?,
        rig: r.get(4)?,
        start_ms: r.get(5)?,
        end_ms: r.get(6)?,
        cancelled: r.get(7)?,
    })
}

impl Store {
    /// Books `[start_ms, end_ms)` on any rig of `kind` (or on `rig`) for `user`. The policy
    /// (length, per day, ahead, hours) is the caller's to check first; this only keeps it.
    pub fn add_booking(
        &self,
        user: &str,
        group: &str,
        kind: &str,
        rig: Option<&str>,
        start_ms: u64,
        end_ms: u64,
    ) -> Result<Booking, StoreError> {
        check_text("user", user, USER_MAX)?;
        check_id("group name", group)?;
        check_id("rig kind", kind)?;
        if let Some(rig) = rig {
            check_id("rig id", rig)?;
        }
        if end_ms <= start_ms {
            return Err(StoreError::Invalid {
                what: "booking",
                why: format!("the slot [{start_ms}, {end_ms}) ms is empty"),
            });
        }
        let conn = self.lock();
        conn.execute(
            "INSERT INTO bookings (user_name, group_name, kind, rig, start_ms, end_ms)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![user, group, kind, rig, start_ms, end_ms],
        )?;
        Ok(Booking {
            id: conn.last_insert_rowid(),
            user: user.into(),
            group: group.into(),
            kind: kind.into(),
            rig: rig.map(Into::into),
            start_ms,
            end_ms,
            cancelled: false,
        })
    }

    /// Cancels the booking `id` (kept, marked). `false`: no such booking, or cancelled already.
    pub fn cancel_booking(&self, id: i64) -> Result<bool, StoreError> {
        let n = self.lock().execute(
            "UPDATE bookings SET cancelled = 1 WHERE id = ?1 AND cancelled = 0",
            [id],
        )?;
        Ok(n == 1)
    }

    /// The booking `id`, cancelled or not.
    pub fn booking(&self, id: i64) -> Result<Option<Booking>, StoreError> {
        let conn = self.lock();
        let booking = conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM bookings WHERE id = ?1"),
                [id],
                booking_row,
            )
            .optional()?;
        Ok(booking)
    }

    /// The schedule: the bookings not cancelled whose slot overlaps `[from_ms, to_ms)`, by start
    /// then id.
    pub fn bookings_between(&self, from_ms: u64, to_ms: u64) -> Result<Vec<Booking>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM bookings
             WHERE cancelled = 0 AND start_ms < ?2 AND end_ms > ?1 ORDER BY start_ms, id"
        ))?;
        let bookings = stmt
            .query_map(params![from_ms, to_ms], booking_row)?
            .collect::<Result<_, _>>()?;
        Ok(bookings)
    }

    /// Every booking of `user`, cancelled ones included (marked), by start then id.
    pub fn bookings_of(&self, user: &str) -> Result<Vec<Booking>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!(
            "SELECT {COLUMNS} FROM bookings WHERE user_name = ?1 ORDER BY start_ms, id"
        ))?;
        let bookings = stmt
            .query_map([user], booking_row)?
            .collect::<Result<_, _>>()?;
        Ok(bookings)
    }
}
