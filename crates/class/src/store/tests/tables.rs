//! One test per table: what each method keeps and returns, in memory and in a reopened file.

use serde_json::json;

use super::in_memory_and_reopened;
use crate::model::{Group, Verdict};
use crate::store::{Store, StoreError};

fn group(name: &str) -> Group {
    Group {
        name: name.into(),
        session_s: 900,
        bookings_per_day: 2,
        book_ahead_s: 7 * 86_400,
        total_hours: 12.5,
    }
}

fn is_invalid<T: std::fmt::Debug>(r: Result<T, StoreError>) -> bool {
    matches!(r, Err(StoreError::Invalid { .. }))
}

#[test]
fn groups_upsert_and_list_by_name() {
    in_memory_and_reopened(
        |store| {
            store.put_group(&group("lab-b")).unwrap();
            store.put_group(&group("lab-a")).unwrap();
            let edited = Group {
                session_s: 300,
                ..group("lab-b")
            };
            store.put_group(&edited).unwrap();
            assert_eq!(store.group("lab-b").unwrap(), Some(edited.clone()));
            assert_eq!(store.group("nobody").unwrap(), None);
            assert_eq!(store.groups().unwrap(), vec![group("lab-a"), edited]);

            assert!(is_invalid(store.put_group(&group("a/b"))));
            assert!(is_invalid(store.put_group(&group(""))));
            let no_length = Group {
                session_s: 0,
                ..group("x")
            };
            assert!(is_invalid(store.put_group(&no_length)));
            let nan_hours = Group {
                total_hours: f64::NAN,
                ..group("x")
            };
            assert!(is_invalid(store.put_group(&nan_hours)));
            assert_eq!(store.groups().unwrap().len(), 2, "nothing refused was kept");
        },
        |store| store.groups().unwrap(),
    );
}

#[test]
fn tickets_keep_first_come_order_one_per_user() {
    in_memory_and_reopened(
        |store| {
            let a = store.add_ticket("ann", "default", "sim", None, 10).unwrap();
            let b = store
                .add_ticket("bob", "lab-a", "sim", Some("sim-2"), 20)
                .unwrap();
            assert!(a.id < b.id);
            assert_eq!(b.rig.as_deref(), Some("sim-2"));
            // A second join returns the place held, as first asked.
            let again = store
                .add_ticket("ann", "default", "hardware", None, 30)
                .unwrap();
            assert_eq!(again, a);
            let c = store.add_ticket("cy", "default", "sim", None, 40).unwrap();
            assert_eq!(
                store.tickets().unwrap(),
                vec![a.clone(), b.clone(), c.clone()]
            );

            // The newest place leaves; the next one given still comes after every id before.
            assert!(store.remove_ticket(c.id).unwrap());
            assert!(!store.remove_ticket(c.id).unwrap());
            let d = store.add_ticket("dee", "default", "sim", None, 50).unwrap();
            assert!(d.id > c.id, "ids are never given twice");
            assert!(store.remove_ticket(a.id).unwrap());
            assert_eq!(store.tickets().unwrap(), vec![b.clone(), d.clone()]);
            // ann's rig dropped: her place comes back with its join time, before the later ones.
            let back = store
                .add_ticket("ann", "default", "sim", None, a.joined_ms)
                .unwrap();
            assert!(back.id > d.id);
            assert_eq!(store.tickets().unwrap(), vec![back, b, d]);

            assert!(is_invalid(store.add_ticket("", "default", "sim", None, 0)));
            assert!(is_invalid(store.add_ticket(
                "eve",
                "default",
                "sim",
                Some("../x"),
                0
            )));
            assert!(is_invalid(
                store.add_ticket("eve\n", "default", "sim", None, 0)
            ));
        },
        |store| store.tickets().unwrap(),
    );
}

#[test]
fn bookings_overlap_half_open_and_cancelled_leave_the_schedule() {
    in_memory_and_reopened(
        |store| {
            let early = store
                .add_booking("ann", "default", "sim", None, 1_000, 2_000)
                .unwrap();
            let late = store
                .add_booking("bob", "default", "sim", Some("sim-1"), 2_000, 3_000)
                .unwrap();
            let ann2 = store
                .add_booking("ann", "default", "hardware", None, 5_000, 6_000)
                .unwrap();
            // [from, to): a slot ending at `from` or starting at `to` is outside.
            assert_eq!(
                store.bookings_between(2_000, 2_001).unwrap(),
                vec![late.clone()]
            );
            assert_eq!(store.bookings_between(0, 1_000).unwrap(), vec![]);
            assert_eq!(
                store.bookings_between(1_999, 2_001).unwrap(),
                vec![early.clone(), late.clone()]
            );
            assert_eq!(store.bookings_between(0, 10_000).unwrap().len(), 3);

            assert!(store.cancel_booking(early.id).unwrap());
            assert!(!store.cancel_booking(early.id).unwrap(), "cancelled once");
            assert!(!store.cancel_booking(9_999).unwrap());
            let cancelled = crate::model::Booking {
                cancelled: true,
                ..early.clone()
            };
            assert_eq!(store.booking(early.id).unwrap(), Some(cancelled.clone()));
            assert_eq!(
                store.bookings_between(0, 10_000).unwrap(),
                vec![late, ann2.clone()]
            );
            assert_eq!(store.bookings_of("ann").unwrap(), vec![cancelled, ann2]);
            assert_eq!(store.bookings_of("nobody").unwrap(), vec![]);

            assert!(is_invalid(
                store.add_booking("ann", "default", "sim", None, 7_000, 7_000)
            ));
            assert!(is_invalid(
                store.add_booking("ann", "default", "sim", None, 8_000, 7_000)
            ));
        },
        |store| store.bookings_of("ann").unwrap(),
    );
}

#[test]
fn sessions_end_once_and_count_used_time() {
    in_memory_and_reopened(
        |store| {
            let booking = store
                .add_booking("ann", "default", "sim", None, 0, 600_000)
                .unwrap();
            let s1 = store
                .start_session("ann", "default", "sim-1", 0, 600_000, Some(booking.id))
                .unwrap();
            let s2 = store
                .start_session("bob", "lab-a", "sim-2", 100_000, 700_000, None)
                .unwrap();
            let s3 = store
                .start_session("ann", "default", "sim-2", 800_000, 1_400_000, None)
                .unwrap();
            assert_eq!(
                store.open_sessions().unwrap(),
                vec![s1.clone(), s2.clone(), s3.clone()]
            );

            // ann left after 90 s; the second end (the ticker's time_up) is ignored.
            assert!(store.end_session(s1.id, 90_000, "released").unwrap());
            assert!(!store.end_session(s1.id, 600_000, "time_up").unwrap());
            // An end stamped before the start (a clock step) ends it at its start.
            assert!(store.end_session(s2.id, 50_000, "no_show").unwrap());
            let s1_ended = store.session(s1.id).unwrap().unwrap();
            assert_eq!(
                (s1_ended.end_ms, s1_ended.ended.as_deref()),
                (90_000, Some("released"))
            );
            assert_eq!(store.session(s2.id).unwrap().unwrap().end_ms, 100_000);
            assert_eq!(store.open_sessions().unwrap(), vec![s3.clone()]);

            // 90 s ended + 600 s planned for the open one.
            assert_eq!(store.used_s("ann").unwrap(), 690.0);
            assert_eq!(store.used_s("bob").unwrap(), 0.0);
            assert_eq!(store.used_s("nobody").unwrap(), 0.0);

            let between = store.sessions_between(95_000, 800_001).unwrap();
            assert_eq!(
                between.iter().map(|s| s.id).collect::<Vec<_>>(),
                vec![s2.id, s3.id]
            );

            // foreign_keys=ON: a session cannot name a booking that does not exist.
            assert!(matches!(
                store.start_session("ann", "default", "sim-1", 0, 1, Some(booking.id + 100)),
                Err(StoreError::Sqlite(_))
            ));
            assert!(is_invalid(
                store.start_session("ann", "default", "sim-1", 5, 4, None)
            ));
            assert!(is_invalid(store.end_session(s3.id, 0, "")));
        },
        |store| store.sessions_between(0, u64::MAX >> 1).unwrap(),
    );
}

#[test]
fn suspensions_and_references_per_rig() {
    in_memory_and_reopened(
        |store| {
            store.set_suspended("sim-2", true, "admin", 10).unwrap();
            store.set_suspended("sim-1", true, "admin", 20).unwrap();
            store.set_suspended("sim-2", true, "other", 30).unwrap();
            assert_eq!(store.suspended().unwrap(), vec!["sim-1", "sim-2"]);
            store.set_suspended("sim-1", false, "admin", 40).unwrap();
            store.set_suspended("sim-9", false, "admin", 40).unwrap();
            assert_eq!(store.suspended().unwrap(), vec!["sim-2"]);

            assert_eq!(store.reference("sim-1").unwrap(), None);
            let fit = json!({"k": {"value": 10.5, "half_width": 0.25}});
            store.set_reference("sim-1", &fit, 50).unwrap();
            let newer = json!({"k": {"value": 10.0, "half_width": 0.125}, "m1": {"value": 0.5, "half_width": 0.01}});
            let set = store.set_reference("sim-1", &newer, 60).unwrap();
            assert_eq!(store.reference("sim-1").unwrap(), Some(set));
            assert_eq!(store.reference("sim-1").unwrap().unwrap().fit, newer);
            assert!(is_invalid(store.set_suspended("a b", true, "admin", 0)));
        },
        |store| {
            (
                store.suspended().unwrap(),
                store.reference("sim-1").unwrap(),
            )
        },
    );
}

#[test]
fn health_history_newest_limit_oldest_first() {
    in_memory_and_reopened(
        |store| {
            let verdicts = [
                Verdict::Healthy,
                Verdict::Degraded,
                Verdict::Unhealthy,
                Verdict::Healthy,
            ];
            let records: Vec<_> = verdicts
                .iter()
                .enumerate()
                .map(|(i, v)| {
                    let fit = json!({"k": {"value": 10.0 - i as f64, "half_width": 0.1}});
                    store
                        .add_health("sim-1", 1_000 * i as u64, *v, &format!("check {i}"), &fit)
                        .unwrap()
                })
                .collect();
            store
                .add_health(
                    "sim-2",
                    500,
                    Verdict::Unhealthy,
                    "faulted: link lost",
                    &json!({}),
                )
                .unwrap();
            assert_eq!(store.health("sim-1", 10).unwrap(), records);
            assert_eq!(store.health("sim-1", 2).unwrap(), records[2..].to_vec());
            assert_eq!(store.health("sim-1", 0).unwrap(), vec![]);
            assert_eq!(
                store.health("sim-2", 1).unwrap()[0].verdict,
                Verdict::Unhealthy
            );
            assert_eq!(store.health("sim-3", 5).unwrap(), vec![]);
            assert!(is_invalid(store.add_health(
                "sim-1",
                0,
                Verdict::Healthy,
                "",
                &json!({})
            )));
        },
        |store| store.health("sim-1", 200).unwrap(),
    );
}

#[test]
fn audit_lines_in_a_half_open_interval() {
    in_memory_and_reopened(
        |store| {
            let a = store.audit("admin", "suspended sim-2", 1_000).unwrap();
            let b = store
                .audit("admin", "group lab-a: session_s 900", 2_000)
                .unwrap();
            let c = store.audit("root", "resumed sim-2", 2_000).unwrap();
            assert!(a.id < b.id && b.id < c.id);
            assert_eq!(store.audit_between(0, 2_000).unwrap(), vec![a.clone()]);
            assert_eq!(store.audit_between(1_000, 3_000).unwrap(), vec![a, b, c]);
            assert!(is_invalid(store.audit("admin", "", 0)));
        },
        |store| store.audit_between(0, 10_000).unwrap(),
    );
}

#[test]
fn a_sound_store_passes_its_integrity_check() {
    let store = Store::open_in_memory().unwrap();
    store.add_ticket("ann", "default", "sim", None, 0).unwrap();
    store.check_integrity().unwrap();
}
