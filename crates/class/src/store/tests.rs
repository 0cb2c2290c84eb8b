//! The store's unit tests: each table in memory and in a file reopened, the migrations, the
//! URL forms. (The kill -9 test is crates/class/tests/durability.rs.)

use super::*;
use crate::model::Group;

fn group(name: &str) -> Group {
    Group {
        name: name.into(),
        session_s: 900,
        bookings_per_day: 2,
        book_ahead_s: 7 * 86_400,
        total_hours: 12.5,
    }
}

#[test]
fn groups_upsert_and_list_by_name() {
    let store = Store::open_in_memory().unwrap();
    store.put_group(&group("lab-b")).unwrap();
    store.put_group(&group("lab-a")).unwrap();
    let mut edited = group("lab-b");
    edited.session_s = 300;
    store.put_group(&edited).unwrap();
    assert_eq!(store.group("lab-b").unwrap(), Some(edited.clone()));
    assert_eq!(store.group("nobody").unwrap(), None);
    assert_eq!(store.groups().unwrap(), vec![group("lab-a"), edited]);
}
