-- sea-class schema version 1. docs/store.md explains each table, column and index.
-- Times are ms since the Unix epoch. `user_name` / `group_name` instead of `user` / `group`:
-- both are reserved words in Postgres, and the schema should port as it is.

CREATE TABLE groups (
    name             TEXT PRIMARY KEY NOT NULL CHECK (length(name) BETWEEN 1 AND 64),
    session_s        INTEGER NOT NULL CHECK (session_s > 0),
    bookings_per_day INTEGER NOT NULL CHECK (bookings_per_day >= 0),
    book_ahead_s     INTEGER NOT NULL CHECK (book_ahead_s >= 0),
    total_hours      REAL    NOT NULL CHECK (total_hours >= 0)
) STRICT;

-- The queue's order is joined_ms, then id. AUTOINCREMENT: an id is never given twice, even after
-- the newest ticket left, so ties of join time go in the order places were given, across restarts.
CREATE TABLE tickets (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    user_name  TEXT    NOT NULL UNIQUE,
    group_name TEXT    NOT NULL,
    kind       TEXT    NOT NULL,
    rig        TEXT,
    joined_ms  INTEGER NOT NULL CHECK (joined_ms >= 0)
) STRICT;

CREATE TABLE bookings (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    user_name  TEXT    NOT NULL,
    group_name TEXT    NOT NULL,
    kind       TEXT    NOT NULL,
    rig        TEXT,
    start_ms   INTEGER NOT NULL CHECK (start_ms >= 0),
    end_ms     INTEGER NOT NULL CHECK (end_ms > start_ms),
    cancelled  INTEGER NOT NULL DEFAULT 0 CHECK (cancelled IN (0, 1))
) STRICT;
CREATE INDEX bookings_by_start ON bookings (start_ms);
CREATE INDEX bookings_by_user ON bookings (user_name, start_ms);

CREATE TABLE sessions (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    user_name  TEXT    NOT NULL,
    group_name TEXT    NOT NULL,
    rig        TEXT    NOT NULL,
    start_ms   INTEGER NOT NULL CHECK (start_ms >= 0),
    end_ms     INTEGER NOT NULL CHECK (end_ms >= start_ms),
    ended      TEXT    CHECK (ended IS NULL OR length(ended) BETWEEN 1 AND 64),
    booking    INTEGER REFERENCES bookings (id)
) STRICT;
CREATE INDEX sessions_by_start ON sessions (start_ms);
CREATE INDEX sessions_by_user ON sessions (user_name);
CREATE INDEX sessions_open ON sessions (id) WHERE ended IS NULL;

CREATE TABLE rig_suspensions (
    rig     TEXT PRIMARY KEY NOT NULL,
    by_name TEXT    NOT NULL,
    at_ms   INTEGER NOT NULL CHECK (at_ms >= 0)
) STRICT;

CREATE TABLE rig_references (
    rig   TEXT PRIMARY KEY NOT NULL,
    fit   TEXT    NOT NULL CHECK (json_valid(fit)),
    at_ms INTEGER NOT NULL CHECK (at_ms >= 0)
) STRICT;

CREATE TABLE health (
    id      INTEGER PRIMARY KEY AUTOINCREMENT,
    rig     TEXT    NOT NULL,
    at_ms   INTEGER NOT NULL CHECK (at_ms >= 0),
    verdict TEXT    NOT NULL CHECK (verdict IN ('healthy', 'degraded', 'unhealthy')),
    reason  TEXT    NOT NULL,
    fit     TEXT    NOT NULL CHECK (json_valid(fit))
) STRICT;
CREATE INDEX health_by_rig ON health (rig, at_ms);

CREATE TABLE audit (
    id    INTEGER PRIMARY KEY AUTOINCREMENT,
    at_ms INTEGER NOT NULL CHECK (at_ms >= 0),
    who   TEXT    NOT NULL,
    what  TEXT    NOT NULL
) STRICT;
CREATE INDEX audit_by_time ON audit (at_ms);
