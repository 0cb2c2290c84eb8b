//! The class routes: the queue, late binding, sessions (no-show, notice, time-up, release, a rig
//! dropping), suspension, the admin routes' refusals and bounded bodies. The harness is
//! tests/common (an in-memory pool, the real SQLite store, the test's clock).

use std::sync::Arc;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::json;
use tower::ServiceExt;

mod common;
use common::{Lab, T0};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn five_hundred_users_joining_at_once_get_500_distinct_consecutive_places() {
    let lab = Arc::new(Lab::new());
    let mut joins = tokio::task::JoinSet::new();
    for i in 0..500 {
        let lab = Arc::clone(&lab);
        joins.spawn(async move {
            let user = format!("u{i}");
            let (s, v) = lab
                .call(
                    "POST",
                    "/api/queue",
                    Some(&user),
                    Some(json!({"kind": "sim"})),
                )
                .await;
            assert_eq!(s, StatusCode::OK, "{v}");
            (
                user,
                v["position"].as_u64().unwrap(),
                v["ticket"]["id"].as_i64().unwrap(),
            )
        });
    }
    let mut got = Vec::new();
    while let Some(j) = joins.join_next().await {
        got.push(j.unwrap());
    }
    let mut positions: Vec<u64> = got.iter().map(|g| g.1).collect();
    positions.sort_unstable();
    assert_eq!(positions, (1..=500).collect::<Vec<u64>>());
    let mut ids: Vec<i64> = got.iter().map(|g| g.2).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 500, "ticket ids are distinct");
    // Each user's standing now is the place it was given (nobody left, nobody moved up) ...
    for (user, position, id) in got.iter().step_by(37) {
        let v = lab.standing(user).await;
        assert_eq!(
            (v["position"].as_u64(), v["ticket"]["id"].as_i64()),
            (Some(*position), Some(*id))
        );
        assert_eq!(v["queue_len"], 500);
    }
    // ... and a second join returns the same place.
    let (user, position, id) = &got[0];
    let (_, v) = lab
        .call(
            "POST",
            "/api/queue",
            Some(user),
            Some(json!({"rig": "sim-9"})),
        )
        .await;
    assert_eq!(
        (v["position"].as_u64(), v["ticket"]["id"].as_i64()),
        (Some(*position), Some(*id))
    );
    assert!(v["wait_s"].is_null(), "no rig in service: no estimate, {v}");
}

/// With two free rigs and sessions of 600 s, place `p` waits `(p - 1) / 2` sessions (the rule of
/// `queue::estimate`); after a tick the first two are bound and everyone moves up two places.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_wait_of_500_places_over_two_rigs_follows_the_rule() {
    let lab = Arc::new(Lab::new());
    lab.pool.connect("sim-1");
    lab.pool.connect("sim-2");
    lab.at(0);
    lab.settle().await;
    let mut joins = tokio::task::JoinSet::new();
    for i in 0..500 {
        let lab = Arc::clone(&lab);
        joins.spawn(async move {
            let user = format!("u{i}");
            let body = Some(json!({"kind": "sim"}));
            let (_, v) = lab.call("POST", "/api/queue", Some(&user), body).await;
            (user, v["position"].as_u64().unwrap(), v["wait_s"].as_u64())
        });
    }
    let mut got = Vec::new();
    while let Some(j) = joins.join_next().await {
        got.push(j.unwrap());
    }
    let mut positions: Vec<u64> = got.iter().map(|g| g.1).collect();
    positions.sort_unstable();
    assert_eq!(positions, (1..=500).collect::<Vec<u64>>());
    for (user, p, wait) in &got {
        // A join sees the places before it only: its own estimate is final for it.
        assert_eq!(*wait, Some((p - 1) / 2 * 600), "{user} at {p}");
    }
    lab.at(1);
    for (user, p, _) in got.iter().step_by(23) {
        let v = lab.standing(user).await;
        if *p <= 2 {
            assert_eq!(v["state"], "bound", "{user}");
        } else {
            assert_eq!(v["position"].as_u64(), Some(p - 2), "{user}");
            // Both rigs now end at 601 s: place q waits 600 s per two places, less the 1 s gone.
            assert_eq!(
                v["wait_s"].as_u64(),
                Some((p - 3) / 2 * 600 + 600),
                "{user}: {v}"
            );
        }
    }
}

#[tokio::test]
async fn late_binding_places_wait_for_a_free_checked_rig_and_a_rig_place_only_takes_its_rig() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0); // the connect makes a check due: it starts
    assert_eq!(lab.state_of("sim-1").await, "in_session");
    let (s, v) = lab
        .call(
            "POST",
            "/api/queue",
            Some("ann"),
            Some(json!({"kind": "sim"})),
        )
        .await;
    assert_eq!(
        (s, v["position"].as_u64()),
        (StatusCode::OK, Some(1)),
        "{v}"
    );
    assert_eq!(lab.standing("ann").await["state"], "waiting");
    lab.settle().await;
    let v = lab.standing("ann").await;
    assert_eq!(
        (v["state"].as_str(), v["rig"].as_str()),
        (Some("bound"), Some("sim-1")),
        "{v}"
    );
    assert_eq!(v["show_up_by_ms"], T0 + 60_000);
    assert_eq!(lab.state_of("sim-1").await, "in_session");
    // Bob waits for ann's session (600 s), Cy for sim-1 by name behind him.
    lab.call(
        "POST",
        "/api/queue",
        Some("bob"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    let (_, v) = lab
        .call(
            "POST",
            "/api/queue",
            Some("cy"),
            Some(json!({"rig": "sim-1"})),
        )
        .await;
    assert_eq!(v["position"], 2);
    let bob = lab.standing("bob").await;
    assert_eq!(
        (bob["position"].as_u64(), bob["wait_s"].as_u64()),
        (Some(1), Some(600)),
        "{bob}"
    );
    assert_eq!(lab.standing("cy").await["wait_s"], 1200);
    // A second rig: bob takes it after its check; cy keeps waiting for sim-1.
    lab.pool.connect("sim-2");
    lab.at(1);
    lab.settle().await;
    assert_eq!(lab.standing("bob").await["rig"], "sim-2");
    let cy = lab.standing("cy").await;
    assert_eq!(
        (cy["state"].as_str(), cy["position"].as_u64()),
        (Some("waiting"), Some(1)),
        "{cy}"
    );
    let binds: Vec<String> = lab
        .pool
        .log()
        .into_iter()
        .filter(|l| l.starts_with("bind"))
        .collect();
    assert_eq!(binds, ["bind sim-1 ann 600000", "bind sim-2 bob 601000"]);
    // Unknown rig, both or neither of kind and rig, an unknown kind: refused with a reason.
    for (body, status, code) in [
        (json!({"rig": "sim-7"}), StatusCode::NOT_FOUND, "no_rig"),
        (
            json!({"rig": "../etc"}),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            json!({"kind": "sim", "rig": "sim-1"}),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (json!({}), StatusCode::BAD_REQUEST, "bad_request"),
        (
            json!({"kind": "gpu"}),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
        (
            json!({"kind": "sim", "extra": 1}),
            StatusCode::BAD_REQUEST,
            "bad_request",
        ),
    ] {
        let (s, v) = lab
            .call("POST", "/api/queue", Some("dee"), Some(body.clone()))
            .await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (status, Some(code)),
            "{body}: {v}"
        );
    }
    // A bound user joining again is told so.
    let (s, v) = lab
        .call(
            "POST",
            "/api/queue",
            Some("ann"),
            Some(json!({"kind": "sim"})),
        )
        .await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("in_session"))
    );
}

#[tokio::test]
async fn a_rig_going_offline_gives_its_user_the_first_place_back() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.settle().await;
    lab.at(5);
    lab.call(
        "POST",
        "/api/queue",
        Some("bob"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    assert!(lab.pool.acquire("sim-1", "ann"));
    assert!(
        !lab.pool.acquire("sim-1", "bob"),
        "only the bound user acquires"
    );
    lab.pool.disconnect("sim-1");
    lab.at(10);
    assert_eq!(lab.state_of("sim-1").await, "offline");
    assert!(lab
        .pool
        .log()
        .contains(&"unbind sim-1 rig_offline".to_string()));
    let ann = lab.standing("ann").await;
    assert_eq!(
        (ann["state"].as_str(), ann["position"].as_u64()),
        (Some("waiting"), Some(1)),
        "{ann}"
    );
    assert_eq!(lab.standing("bob").await["position"], 2);
    // Another rig comes: ann (first) gets it.
    lab.pool.connect("sim-2");
    lab.at(11);
    lab.settle().await;
    assert_eq!(lab.standing("ann").await["rig"], "sim-2");
}

#[tokio::test]
async fn a_user_who_does_not_show_up_loses_the_place() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.call(
        "POST",
        "/api/queue",
        Some("bob"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.settle().await;
    assert_eq!(lab.standing("ann").await["state"], "bound");
    lab.at(59);
    assert_eq!(lab.standing("ann").await["state"], "bound");
    lab.at(60);
    assert_eq!(lab.standing("ann").await["state"], "none");
    assert!(lab.pool.log().contains(&"unbind sim-1 no_show".to_string()));
    // After its check the rig goes to bob.
    lab.settle().await;
    let bob = lab.standing("bob").await;
    assert_eq!(
        (bob["state"].as_str(), bob["rig"].as_str()),
        (Some("bound"), Some("sim-1")),
        "{bob}"
    );
    let checks = lab
        .pool
        .log()
        .iter()
        .filter(|l| *l == "check sim-1")
        .count();
    assert_eq!(checks, 2, "on connect and after the session");
}

#[tokio::test]
async fn a_session_is_warned_a_minute_before_its_end_and_unbound_at_it() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.settle().await;
    assert!(lab.pool.acquire("sim-1", "ann"));
    lab.at(30);
    lab.at(539);
    let notices = |lab: &Lab| {
        lab.pool
            .log()
            .into_iter()
            .filter(|l| l.starts_with("notify"))
            .collect::<Vec<_>>()
    };
    assert!(notices(&lab).is_empty());
    lab.at(540);
    lab.at(541);
    assert_eq!(
        notices(&lab),
        ["notify sim-1 ann 1 min left in your session"]
    );
    lab.at(599);
    assert_eq!(lab.standing("ann").await["state"], "bound");
    lab.at(600);
    assert_eq!(lab.standing("ann").await["state"], "none");
    assert_eq!(lab.pool.log().last().unwrap(), "unbind sim-1 time_up");
    let uri = format!("/api/admin/usage?from_ms={T0}&to_ms={}", T0 + 3_600_000);
    let (s, v) = lab.call("GET", &uri, Some("admin"), None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(
        (rows[0]["user"].as_str(), rows[0]["rig"].as_str()),
        (Some("ann"), Some("sim-1"))
    );
    assert_eq!(
        (rows[0]["minutes"].as_f64(), rows[0]["ended"].as_str()),
        (Some(10.0), Some("time_up"))
    );
    // Leaving early ends a session as released.
    lab.settle().await;
    lab.call(
        "POST",
        "/api/queue",
        Some("bob"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.at(700);
    assert_eq!(lab.standing("bob").await["state"], "bound");
    let (s, v) = lab.call("DELETE", "/api/queue", Some("bob"), None).await;
    assert_eq!((s, v["state"].as_str()), (StatusCode::OK, Some("none")));
    assert_eq!(lab.pool.log().last().unwrap(), "unbind sim-1 released");
    let (s, v) = lab.call("DELETE", "/api/queue", Some("bob"), None).await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_queued"))
    );
}

#[tokio::test]
async fn admin_routes_refuse_users_403_and_no_caller_401() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    let routes = [
        ("GET", "/api/admin/groups", None),
        (
            "POST",
            "/api/admin/groups",
            Some(json!({"name": "x", "session_s": 600,
            "bookings_per_day": 1, "book_ahead_s": 60, "total_hours": 1.0})),
        ),
        ("POST", "/api/admin/rigs/sim-1/suspend", None),
        ("POST", "/api/admin/rigs/sim-1/resume", None),
        ("POST", "/api/admin/rigs/sim-1/check", None),
        ("POST", "/api/admin/rigs/sim-1/reference", None),
        ("GET", "/api/admin/usage?from_ms=0&to_ms=1", None),
    ];
    for (method, uri, body) in &routes {
        for (token, status, code) in [
            (None, StatusCode::UNAUTHORIZED, "unauthorized"),
            (Some("viewer"), StatusCode::UNAUTHORIZED, "unauthorized"),
            (Some("ann"), StatusCode::FORBIDDEN, "forbidden"),
        ] {
            let (s, v) = lab.call(method, uri, token, body.clone()).await;
            assert_eq!(
                (s, v["error"]["code"].as_str()),
                (status, Some(code)),
                "{method} {uri} {token:?}"
            );
        }
    }
    for (method, uri) in [
        ("GET", "/api/queue"),
        ("POST", "/api/queue"),
        ("DELETE", "/api/queue"),
        ("GET", "/api/bookings"),
        ("POST", "/api/bookings"),
        ("DELETE", "/api/bookings/1"),
        ("GET", "/api/rigs/sim-1/health"),
    ] {
        let (s, v) = lab.call(method, uri, None, None).await;
        assert_eq!(
            (s, v["error"]["code"].as_str()),
            (StatusCode::UNAUTHORIZED, Some("unauthorized")),
            "{method} {uri}"
        );
    }
    // The rig list is open; ?token= works as the header does.
    assert_eq!(
        lab.call("GET", "/api/rigs", None, None).await.0,
        StatusCode::OK
    );
    let (s, _) = lab
        .call("GET", "/api/admin/groups?token=admin", None, None)
        .await;
    assert_eq!(s, StatusCode::OK);
    // The admin's own refusals: an unknown rig, an unknown action, a bad group, a bad range.
    for (method, uri, body, status) in [
        (
            "POST",
            "/api/admin/rigs/sim-9/suspend",
            None,
            StatusCode::NOT_FOUND,
        ),
        (
            "POST",
            "/api/admin/rigs/sim-1/explode",
            None,
            StatusCode::NOT_FOUND,
        ),
        (
            "POST",
            "/api/admin/rigs/sim-1/reference",
            None,
            StatusCode::CONFLICT,
        ),
        (
            "POST",
            "/api/admin/groups",
            Some(json!({"name": "x", "session_s": 5,
            "bookings_per_day": 1, "book_ahead_s": 60, "total_hours": 1.0})),
            StatusCode::BAD_REQUEST,
        ),
        (
            "POST",
            "/api/admin/groups",
            Some(json!({"name": "a b", "session_s": 600,
            "bookings_per_day": 1, "book_ahead_s": 60, "total_hours": 1.0})),
            StatusCode::BAD_REQUEST,
        ),
        (
            "GET",
            "/api/admin/usage?from_ms=5&to_ms=5",
            None,
            StatusCode::BAD_REQUEST,
        ),
        (
            "GET",
            "/api/admin/usage?from_ms=x&to_ms=5",
            None,
            StatusCode::BAD_REQUEST,
        ),
    ] {
        let (s, v) = lab.call(method, uri, Some("admin"), body).await;
        assert_eq!(s, status, "{method} {uri}: {v}");
        assert!(v["error"]["message"].is_string(), "{v}");
    }
}

#[tokio::test]
async fn a_suspended_rig_ends_its_session_and_is_not_handed_out_until_resumed() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    lab.call(
        "POST",
        "/api/queue",
        Some("ann"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.settle().await;
    assert_eq!(lab.standing("ann").await["state"], "bound");
    let (s, _) = lab
        .call("POST", "/api/admin/rigs/sim-1/suspend", Some("admin"), None)
        .await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(lab.pool.log().last().unwrap(), "unbind sim-1 admin");
    lab.call(
        "POST",
        "/api/queue",
        Some("bob"),
        Some(json!({"kind": "sim"})),
    )
    .await;
    lab.at(10);
    assert_eq!(lab.state_of("sim-1").await, "suspended");
    assert_eq!(lab.standing("bob").await["state"], "waiting");
    lab.call("POST", "/api/admin/rigs/sim-1/resume", Some("admin"), None)
        .await;
    lab.at(11);
    lab.settle().await;
    assert_eq!(lab.standing("bob").await["state"], "bound");
}

#[tokio::test]
async fn bodies_are_bounded_and_must_be_json() {
    let lab = Lab::new();
    let big = json!({"kind": "x".repeat(20 * 1024)});
    let (s, v) = lab.call("POST", "/api/queue", Some("ann"), Some(big)).await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::PAYLOAD_TOO_LARGE, Some("too_large")),
        "{v}"
    );
    let req = Request::builder()
        .method("POST")
        .uri("/api/queue")
        .header("authorization", "Bearer ann")
        .body(Body::from("{not json"))
        .unwrap();
    let resp = lab.app.clone().oneshot(req).await.unwrap();
    assert_eq!(resp.status(), StatusCode::BAD_REQUEST);
}
