//! Opening: URL forms, pragmas, migrations from an empty file, refusal of a newer one.

use rusqlite::Connection;

use super::TempDir;
use crate::store::{Store, StoreError, SCHEMA_VERSION};

fn user_version(path: &std::path::Path) -> i64 {
    Connection::open(path)
        .unwrap()
        .pragma_query_value(None, "user_version", |r| r.get(0))
        .unwrap()
}

#[test]
fn an_empty_file_gets_every_migration_once() {
    let dir = TempDir::new();
    let path = dir.file("empty.db");
    std::fs::write(&path, b"").unwrap();
    let store = Store::open(path.to_str().unwrap()).unwrap();
    store.add_ticket("ann", "default", "sim", None, 0).unwrap();
    drop(store);
    assert_eq!(user_version(&path), SCHEMA_VERSION);
    // Reopening runs nothing again (a second CREATE TABLE would fail) and keeps the rows.
    let store = Store::open(path.to_str().unwrap()).unwrap();
    assert_eq!(store.tickets().unwrap().len(), 1);
    assert_eq!(user_version(&path), SCHEMA_VERSION);
}

#[test]
fn a_newer_schema_is_refused_untouched() {
    let dir = TempDir::new();
    let path = dir.file("newer.db");
    drop(Store::open(path.to_str().unwrap()).unwrap());
    Connection::open(&path)
        .unwrap()
        .pragma_update(None, "user_version", SCHEMA_VERSION + 1)
        .unwrap();
    let err = Store::open(path.to_str().unwrap()).unwrap_err();
    assert!(
        matches!(err, StoreError::TooNew { found, known } if found == SCHEMA_VERSION + 1 && known == SCHEMA_VERSION),
        "{err}"
    );
    assert!(err.to_string().contains("newer sea-class"), "{err}");
    assert_eq!(user_version(&path), SCHEMA_VERSION + 1);
}

#[test]
fn a_file_is_wal_synchronous_full_with_foreign_keys() {
    let dir = TempDir::new();
    let path = dir.file("pragmas.db");
    let store = Store::open(&format!("sqlite://{}", path.display())).unwrap();
    let conn = store.lock();
    let get = |pragma: &str| -> String {
        conn.pragma_query_value(None, pragma, |r| r.get::<_, rusqlite::types::Value>(0))
            .map(|v| format!("{v:?}"))
            .unwrap()
    };
    assert_eq!(get("journal_mode"), r#"Text("wal")"#);
    assert_eq!(get("synchronous"), "Integer(2)", "2 = FULL");
    assert_eq!(get("foreign_keys"), "Integer(1)");
    assert_eq!(get("busy_timeout"), "Integer(5000)");
}

#[test]
fn url_forms() {
    let dir = TempDir::new();
    let plain = dir.file("plain.db");
    Store::open(plain.to_str().unwrap()).unwrap();
    assert!(plain.is_file());
    let with_scheme = dir.file("scheme.db");
    Store::open(&format!("sqlite://{}", with_scheme.display())).unwrap();
    assert!(with_scheme.is_file());

    for url in ["postgres://lab@db/class", "postgresql://db/class"] {
        let err = Store::open(url).unwrap_err();
        assert!(matches!(err, StoreError::Unsupported(_)), "{url}: {err}");
        assert_eq!(
            err.to_string(),
            "Postgres is not built in; the schema is docs/store.md"
        );
    }
    assert!(matches!(
        Store::open("mysql://db/class"),
        Err(StoreError::Unsupported(_))
    ));
    assert!(matches!(Store::open(""), Err(StoreError::Invalid { .. })));
    assert!(matches!(
        Store::open("sqlite://"),
        Err(StoreError::Invalid { .. })
    ));
    let dir_url = dir.path().to_str().unwrap().to_owned();
    assert!(matches!(
        Store::open(&dir_url),
        Err(StoreError::Invalid { .. })
    ));
}
