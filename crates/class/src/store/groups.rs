//! User groups and their policies.

use rusqlite::{params, OptionalExtension, Row};

use super::{check_id, Store, StoreError};
use crate::model::Group;

const COLUMNS: &str = "name, session_s, bookings_per_day, book_ahead_s, total_hours";

fn group_row(r: &Row<'_>) -> rusqlite::Result<Group> {
    Ok(Group {
        name: r.get(0)?,
        session_s: r.get(1)?,
        bookings_per_day: r.get(2)?,
        book_ahead_s: r.get(3)?,
        total_hours: r.get(4)?,
    })
}

impl Store {
    /// Creates the group or replaces its policy (an admin's edit).
    pub fn put_group(&self, group: &Group) -> Result<(), StoreError> {
        check_id("group name", &group.name)?;
        if group.session_s == 0 {
            return Err(StoreError::Invalid {
                what: "session_s",
                why: "a session lasts at least 1 s".into(),
            });
        }
        if !(group.total_hours.is_finite() && group.total_hours >= 0.0) {
            return Err(StoreError::Invalid {
                what: "total_hours",
                why: format!("{} is not a finite number >= 0", group.total_hours),
            });
        }
        self.lock().execute(
            &format!(
                "INSERT INTO groups ({COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5)
                 ON CONFLICT (name) DO UPDATE SET session_s = excluded.session_s,
                   bookings_per_day = excluded.bookings_per_day,
                   book_ahead_s = excluded.book_ahead_s, total_hours = excluded.total_hours"
            ),
            params![
                group.name,
                group.session_s,
                group.bookings_per_day,
                group.book_ahead_s,
                group.total_hours
            ],
        )?;
        Ok(())
    }

    /// The group named `name`, if an admin created it.
    pub fn group(&self, name: &str) -> Result<Option<Group>, StoreError> {
        let conn = self.lock();
        let group = conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM groups WHERE name = ?1"),
                [name],
                group_row,
            )
            .optional()?;
        Ok(group)
    }

    /// Every group, by name.
    pub fn groups(&self) -> Result<Vec<Group>, StoreError> {
        let conn = self.lock();
        let mut stmt = conn.prepare(&format!("SELECT {COLUMNS} FROM groups ORDER BY name"))?;
        let groups = stmt.query_map([], group_row)?.collect::<Result<_, _>>()?;
        Ok(groups)
    }
}
