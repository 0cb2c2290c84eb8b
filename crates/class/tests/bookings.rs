//! The class routes of bookings and health: the booking policy's refusals, a booked slot holding
//! its rig and binding its user, the health check quarantining a softened spring, a hardware
//! rig without a reference. The harness is tests/common.

use axum::http::StatusCode;
use serde_json::json;

mod common;
use common::{Lab, T0};

#[tokio::test]
async fn bookings_are_refused_per_policy_with_the_reason() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    let lab_group = json!({"name": "lab", "session_s": 600, "bookings_per_day": 1,
        "book_ahead_s": 86_400, "total_hours": 0.25});
    let (s, v) = lab
        .call(
            "POST",
            "/api/admin/groups",
            Some("admin"),
            Some(lab_group.clone()),
        )
        .await;
    assert_eq!((s, &v), (StatusCode::OK, &lab_group));
    let book =
        |start_s: i64, kind: &str| json!({"kind": kind, "start_ms": (T0 as i64 + start_s * 1000)});
    let (s, v) = lab
        .call(
            "POST",
            "/api/bookings",
            Some("ann@lab"),
            Some(book(3600, "sim")),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(
        (v["end_ms"].as_u64(), v["user"].as_str()),
        (Some(T0 + 4_200_000), Some("ann"))
    );
    for (who, body, status, code) in [
        (
            "ann@lab",
            book(7200, "sim"),
            StatusCode::CONFLICT,
            "per_day",
        ),
        (
            "bob@lab",
            book(90_000, "sim"),
            StatusCode::CONFLICT,
            "too_far_ahead",
        ),
        (
            "bob@lab",
            book(-10, "sim"),
            StatusCode::CONFLICT,
            "in_the_past",
        ),
        ("bob@lab", book(3300, "sim"), StatusCode::CONFLICT, "full"),
        (
            "bob@lab",
            book(3000, "gpu"),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            "bob@lab",
            json!({"rig": "sim-2", "start_ms": T0 + 60_000}),
            StatusCode::NOT_FOUND,
            "no_rig",
        ),
        (
            "bob@lab",
            json!({"kind": "sim"}),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
    ] {
        let (s, v) = lab
            .call("POST", "/api/bookings", Some(who), Some(body.clone()))
            .await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (status, Some(code)),
            "{who} {body}: {v}"
        );
    }
    // Bob books after ann's slot; a third slot would pass 0.25 h in all.
    let (s, _) = lab
        .call(
            "POST",
            "/api/bookings",
            Some("bob@lab"),
            Some(book(4200, "sim")),
        )
        .await;
    assert_eq!(s, StatusCode::OK);
    let (s, v) = lab
        .call(
            "POST",
            "/api/bookings",
            Some("bob@lab"),
            Some(book(86_400, "sim")),
        )
        .await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("total_hours")),
        "{v}"
    );
    // Each sees their own; the admin all; nobody cancels another's.
    let (_, mine) = lab
        .call("GET", "/api/bookings", Some("ann@lab"), None)
        .await;
    assert_eq!(mine.as_array().unwrap().len(), 1);
    let (_, all) = lab.call("GET", "/api/bookings", Some("admin"), None).await;
    assert_eq!(all.as_array().unwrap().len(), 2);
    let id = mine[0]["id"].as_i64().unwrap();
    let (s, _) = lab
        .call(
            "DELETE",
            &format!("/api/bookings/{id}"),
            Some("bob@lab"),
            None,
        )
        .await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    let (s, v) = lab
        .call(
            "DELETE",
            &format!("/api/bookings/{id}"),
            Some("ann@lab"),
            None,
        )
        .await;
    assert_eq!((s, v["cancelled"].as_bool()), (StatusCode::OK, Some(true)));
    let (s, _) = lab
        .call("DELETE", "/api/bookings/x1", Some("ann@lab"), None)
        .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
}

#[tokio::test]
async fn a_booked_slot_holds_its_rig_from_the_queue_and_binds_its_user_at_its_start() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    lab.settle().await;
    assert_eq!(lab.state_of("sim-1").await, "healthy");
    let start = T0 + 300_000;
    let (s, b) = lab
        .call(
            "POST",
            "/api/bookings",
            Some("bob"),
            Some(json!({"kind": "sim", "start_ms": start})),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{b}");
    // Ann's session from the queue would run into bob's slot: the rig is held.
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.at(1);
    let ann = lab.standing("ann").await;
    assert_eq!(
        (ann["state"].as_str(), ann["wait_s"].as_u64()),
        (Some("waiting"), Some(899)),
        "{ann}"
    );
    lab.at(300);
    let bob = lab.standing("bob").await;
    assert_eq!(
        (bob["state"].as_str(), bob["rig"].as_str()),
        (Some("bound"), Some("sim-1")),
        "{bob}"
    );
    assert_eq!(bob["session"]["booking"], b["id"]);
    assert_eq!(bob["session"]["end_ms"], start + 600_000);
    assert_eq!(lab.standing("ann").await["state"], "waiting");
    // Bob's slot ends; after the check, ann gets the rig.
    lab.at(900);
    assert!(lab.pool.log().contains(&"unbind sim-1 time_up".to_string()));
    lab.settle().await;
    assert_eq!(lab.standing("ann").await["state"], "bound");
}

#[tokio::test]
async fn a_softened_spring_is_quarantined_and_not_handed_out() {
    let lab = Lab::new();
    lab.pool
        .k_scale
        .lock()
        .unwrap()
        .insert("sim-soft".into(), 0.8);
    lab.pool.connect("sim-soft");
    lab.at(0);
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.settle().await;
    assert_eq!(lab.state_of("sim-soft").await, "unhealthy");
    assert_eq!(lab.standing("ann").await["state"], "waiting");
    let (s, h) = lab
        .call("GET", "/api/rigs/sim-soft/health", Some("ann"), None)
        .await;
    assert_eq!(s, StatusCode::OK);
    let h = h.as_array().unwrap();
    assert_eq!(
        (h.len(), h[0]["verdict"].as_str()),
        (1, Some("unhealthy")),
        "{h:?}"
    );
    let k = h[0]["fit"]["k"]["value"].as_f64().unwrap();
    let (_, rigs) = lab.call("GET", "/api/rigs", None, None).await;
    assert_eq!(rigs[0]["health"]["k"]["value"].as_f64(), Some(k));
    // An admin may make that check the reference: the rig is then healthy against it.
    let (s, v) = lab
        .call(
            "POST",
            "/api/admin/rigs/sim-soft/reference",
            Some("admin"),
            None,
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    lab.call(
        "POST",
        "/api/admin/rigs/sim-soft/check",
        Some("admin"),
        None,
    )
    .await;
    lab.settle().await;
    assert_eq!(lab.standing("ann").await["rig"], "sim-soft");
}

#[tokio::test]
async fn a_hardware_rig_without_a_reference_stays_unknown_until_an_admin_sets_one() {
    let lab = Lab::new();
    lab.pool.connect_kind("bench-1", "hardware");
    lab.at(0);
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "hardware"})),
    )
    .await;
    lab.settle().await;
    assert_eq!(lab.pool.log(), ["check bench-1"]);
    assert_eq!(lab.state_of("bench-1").await, "unknown");
    assert_eq!(lab.standing("ann").await["state"], "waiting");
    let (_, h) = lab
        .call("GET", "/api/rigs/bench-1/health", Some("ann"), None)
        .await;
    assert_eq!(h, json!([]), "no verdict without a reference");
    let (s, r) = lab
        .call(
            "POST",
            "/api/admin/rigs/bench-1/reference",
            Some("admin"),
            None,
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert!(r["fit"]["k"]["value"].as_f64().unwrap() > 0.0, "{r}");
    assert_eq!(lab.state_of("bench-1").await, "healthy");
    lab.at(1);
    assert_eq!(lab.standing("ann").await["rig"], "bench-1");
}

#[tokio::test]
async fn a_place_is_refused_when_one_more_session_passes_the_groups_total_hours() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    lab.settle().await;
    let g = json!({"name": "short", "session_s": 600, "bookings_per_day": 1,
        "book_ahead_s": 3600, "total_hours": 0.2});
    lab.call("POST", "/api/admin/groups", Some("admin"), Some(g))
        .await;
    let sim = Some(json!({"kind": "sim"}));
    let (s, v) = lab
        .call("POST", "/api/queue", Some("ann@short"), sim.clone())
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    lab.at(1);
    assert_eq!(lab.standing("ann@short").await["state"], "bound");
    lab.call("DELETE", "/api/queue", Some("ann@short"), None)
        .await;
    // The first session counts in full while it runs; ended early it counts 0 s here, so a
    // second place is given; a third session's 600 s would pass 0.2 h = 720 s.
    let (s, _) = lab
        .call("POST", "/api/queue", Some("ann@short"), sim.clone())
        .await;
    assert_eq!(s, StatusCode::OK);
    lab.settle().await;
    assert!(lab.pool.acquire("sim-1", "ann"));
    lab.at(700);
    assert_eq!(
        lab.standing("ann@short").await["state"],
        "none",
        "time_up at 1 + 600 s"
    );
    let (s, v) = lab.call("POST", "/api/queue", Some("ann@short"), sim).await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("total_hours")),
        "{v}"
    );
}
