//! The class routes driven through `tower::ServiceExt::oneshot` over a small in-memory pool (the
//! unit boundary: the real server's pool is tested in sea-server), with the real SQLite store.
//! Time is the test's: the service runs on a clock the test sets and ticks when told.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

use axum::body::Body;
use axum::http::{HeaderMap, Request, StatusCode};
use axum::Router;
use sea_class::http::{router, Caller};
use sea_class::pool::{BoxFuture, CheckRun, PoolRig, RigPool};
use sea_class::store::Store;
use sea_class::{ClassConfig, Service};
use serde_json::{json, Value};
use tower::ServiceExt;

/// Start of the test's time: 2026-12-22T00:00:00Z, ms.
const T0: u64 = 1_798_502_400_000;

/// A pool of rigs held in memory, with a log of what the service asked of it.
#[derive(Default)]
struct Pool {
    rigs: Mutex<Vec<PoolRig>>,
    bound: Mutex<HashMap<String, String>>,
    log: Mutex<Vec<String>>,
    /// Rigs whose spring is this much stiffer (or softer) than nominal in their check runs.
    k_scale: Mutex<HashMap<String, f64>>,
}

fn identity(name: &str) -> Value {
    json!({"name": name, "kind": "sim", "motor_counts_per_rev": 4096,
        "link_counts_per_rev": 4096, "ts_s": 0.001, "torque_limit_nm": 1.0, "watchdog_s": 0.05})
}

impl Pool {
    fn connect(&self, id: &str) {
        let mut rigs = self.rigs.lock().unwrap();
        rigs.retain(|r| r.id != id);
        rigs.push(PoolRig {
            id: id.into(),
            kind: "sim".into(),
            connected: true,
            identity: identity(id),
            holder: None,
            running: false,
            drive: "disabled".into(),
        });
    }

    fn disconnect(&self, id: &str) {
        for r in self.rigs.lock().unwrap().iter_mut().filter(|r| r.id == id) {
            r.connected = false;
            r.holder = None;
        }
    }

    /// `user` takes the operator lock of `rig`, as the server allows it: only the bound user.
    fn acquire(&self, rig: &str, user: &str) -> bool {
        if self.bound.lock().unwrap().get(rig).map(String::as_str) != Some(user) {
            return false;
        }
        for r in self.rigs.lock().unwrap().iter_mut().filter(|r| r.id == rig) {
            r.holder = Some(user.into());
        }
        true
    }

    fn log(&self) -> Vec<String> {
        self.log.lock().unwrap().clone()
    }

    fn push(&self, line: String) {
        self.log.lock().unwrap().push(line);
    }
}

/// The nominal check run of the check experiment (the same for every rig here), simulated once.
fn simulated(e: &sea_core::Experiment, k_scale: f64) -> CheckRun {
    static NOMINAL: OnceLock<CheckRun> = OnceLock::new();
    let run = |k: f64| {
        let mut e = e.clone();
        e.plant.params.k *= k;
        let r = sea_ident::health::simulate(&e).expect("the check simulates");
        CheckRun {
            ts_s: r.ts_s,
            u: r.u,
            q1: r.q1,
            q2: r.q2,
            fault: None,
        }
    };
    if k_scale == 1.0 {
        NOMINAL.get_or_init(|| run(1.0)).clone()
    } else {
        run(k_scale)
    }
}

impl RigPool for Pool {
    fn rigs(&self) -> Vec<PoolRig> {
        self.rigs.lock().unwrap().clone()
    }

    fn bind(&self, rig: &str, user: &str, until_ms: u64) -> Result<(), String> {
        self.bound.lock().unwrap().insert(rig.into(), user.into());
        self.push(format!("bind {rig} {user} {}", until_ms - T0));
        Ok(())
    }

    fn notify(&self, rig: &str, user: &str, text: &str) {
        self.push(format!("notify {rig} {user} {text}"));
    }

    fn unbind(&self, rig: &str, reason: &str) {
        self.bound.lock().unwrap().remove(rig);
        for r in self.rigs.lock().unwrap().iter_mut().filter(|r| r.id == rig) {
            r.holder = None;
        }
        self.push(format!("unbind {rig} {reason}"));
    }

    fn check_run(&self, rig: &str, experiment: Value) -> BoxFuture<Result<CheckRun, String>> {
        self.push(format!("check {rig}"));
        let k = self
            .k_scale
            .lock()
            .unwrap()
            .get(rig)
            .copied()
            .unwrap_or(1.0);
        Box::pin(async move {
            let e =
                sea_experiment::from_json(&experiment.to_string()).map_err(|e| e.to_string())?;
            tokio::task::spawn_blocking(move || simulated(&e, k))
                .await
                .map_err(|e| e.to_string())
        })
    }
}

/// Tokens: `admin` is an admin; `viewer` is no caller; `NAME` or `NAME@GROUP` a user.
fn auth(headers: &HeaderMap, query: Option<&str>) -> Option<Caller> {
    let token = headers
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .or(query)?;
    match token {
        "viewer" => None,
        "admin" => Some(Caller {
            name: "admin".into(),
            group: "default".into(),
            admin: true,
        }),
        t => {
            let (name, group) = t.split_once('@').unwrap_or((t, "default"));
            Some(Caller {
                name: name.into(),
                group: group.into(),
                admin: false,
            })
        }
    }
}

struct Lab {
    svc: Arc<Service>,
    app: Router,
    pool: Arc<Pool>,
    now: Arc<AtomicU64>,
}

impl Lab {
    fn new() -> Lab {
        let pool = Arc::new(Pool::default());
        let now = Arc::new(AtomicU64::new(T0));
        let clock = {
            let now = Arc::clone(&now);
            Arc::new(move || now.load(Ordering::SeqCst))
        };
        let store = Store::open_in_memory().expect("store");
        let svc = Service::new(store, pool.clone(), ClassConfig::default(), clock);
        let app = router(Arc::clone(&svc), Arc::new(auth));
        Lab {
            svc,
            app,
            pool,
            now,
        }
    }

    /// Sets the clock to `T0 + s` seconds and ticks once.
    fn at(&self, s: u64) {
        self.now.store(T0 + s * 1000, Ordering::SeqCst);
        self.svc.tick();
    }

    async fn call(
        &self,
        method: &str,
        uri: &str,
        token: Option<&str>,
        body: Option<Value>,
    ) -> (StatusCode, Value) {
        let mut req = Request::builder().method(method).uri(uri);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {t}"));
        }
        let body = body.map_or(Body::empty(), |b| Body::from(b.to_string()));
        let resp = self
            .app
            .clone()
            .oneshot(req.body(body).unwrap())
            .await
            .unwrap();
        let status = resp.status();
        let bytes = axum::body::to_bytes(resp.into_body(), 1 << 20)
            .await
            .unwrap();
        let v = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
        (status, v)
    }

    /// Ticks until no rig runs a check (its fit runs on other threads; bounded by count, not time).
    async fn settle(&self) {
        for _ in 0..20_000 {
            self.svc.tick();
            let (_, rigs) = self.call("GET", "/api/rigs", None, None).await;
            let checking = rigs
                .as_array()
                .unwrap()
                .iter()
                .any(|r| r["state"] == "in_session" && r["session"].is_null());
            if !checking {
                self.svc.tick();
                return;
            }
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
        panic!("a check never ended");
    }

    async fn standing(&self, user: &str) -> Value {
        self.call("GET", "/api/queue", Some(user), None).await.1
    }

    async fn state_of(&self, rig: &str) -> Value {
        let (_, rigs) = self.call("GET", "/api/rigs", None, None).await;
        rigs.as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == rig)
            .unwrap()["state"]
            .clone()
    }
}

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
