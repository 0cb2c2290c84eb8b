//! The routes tests' harness: the class router driven through `tower::ServiceExt::oneshot` over a
//! small in-memory pool (the unit boundary: the real server's pool is tested in sea-server),
//! with the real SQLite store. Time is the test's: the service runs on a clock the test sets and
//! ticks when told.

// Each test binary uses a part of the harness.
#![allow(dead_code)]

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

/// Start of the test's time: 2026-12-29T00:00:00Z (a UTC midnight), ms.
pub const T0: u64 = 1_798_502_400_000;

/// A pool of rigs held in memory, with a log of what the service asked of it.
#[derive(Default)]
pub struct Pool {
    pub rigs: Mutex<Vec<PoolRig>>,
    pub bound: Mutex<HashMap<String, String>>,
    pub log: Mutex<Vec<String>>,
    /// Rigs whose spring is this much stiffer (or softer) than nominal in their check runs.
    pub k_scale: Mutex<HashMap<String, f64>>,
    /// Rigs that refuse every binding.
    pub refuse: Mutex<Vec<String>>,
    /// The next this many calls of `rigs` panic.
    pub panics: std::sync::atomic::AtomicU32,
}

pub fn identity(name: &str, kind: &str) -> Value {
    json!({"name": name, "kind": kind, "motor_counts_per_rev": 4096,
        "link_counts_per_rev": 4096, "ts_s": 0.001, "torque_limit_nm": 1.0, "watchdog_s": 0.05})
}

impl Pool {
    /// A simulated rig's gateway connects.
    pub fn connect(&self, id: &str) {
        self.connect_kind(id, "sim");
    }

    /// A gateway of `kind` connects.
    pub fn connect_kind(&self, id: &str, kind: &str) {
        let mut rigs = self.rigs.lock().unwrap();
        rigs.retain(|r| r.id != id);
        rigs.push(PoolRig {
            id: id.into(),
            kind: kind.into(),
            connected: true,
            identity: identity(id, kind),
            holder: None,
            running: false,
            drive: "disabled".into(),
        });
    }

    pub fn disconnect(&self, id: &str) {
        for r in self.rigs.lock().unwrap().iter_mut().filter(|r| r.id == id) {
            r.connected = false;
            r.holder = None;
        }
    }

    /// `user` takes the operator lock of `rig`, as the server allows it: only the bound user.
    pub fn acquire(&self, rig: &str, user: &str) -> bool {
        if self.bound.lock().unwrap().get(rig).map(String::as_str) != Some(user) {
            return false;
        }
        for r in self.rigs.lock().unwrap().iter_mut().filter(|r| r.id == rig) {
            r.holder = Some(user.into());
        }
        true
    }

    pub fn log(&self) -> Vec<String> {
        self.log.lock().unwrap().clone()
    }

    pub fn push(&self, line: String) {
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
        let left = self.panics.load(Ordering::SeqCst);
        if left > 0 {
            self.panics.store(left - 1, Ordering::SeqCst);
            panic!("the pool's rigs() panics ({left} left)");
        }
        self.rigs.lock().unwrap().clone()
    }

    fn bind(&self, rig: &str, user: &str, until_ms: u64) -> Result<(), String> {
        if self.refuse.lock().unwrap().iter().any(|r| r == rig) {
            self.push(format!("refused {rig} {user}"));
            return Err(format!("{rig} refuses"));
        }
        self.bound.lock().unwrap().insert(rig.into(), user.into());
        self.push(format!("bind {rig} {user} {}", until_ms.saturating_sub(T0)));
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
pub fn auth(
    headers: &HeaderMap,
    query: Option<&str>,
    _peer: Option<std::net::IpAddr>,
) -> Option<Caller> {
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

pub struct Lab {
    pub svc: Arc<Service>,
    pub app: Router,
    pub pool: Arc<Pool>,
    pub now: Arc<AtomicU64>,
}

impl Lab {
    /// A lab on a fresh in-memory store.
    pub fn new() -> Lab {
        Lab::on(Store::open_in_memory().expect("store"), Arc::default(), T0)
    }

    /// A lab on `store` and `pool`, its clock at `now_ms`.
    pub fn on(store: Store, pool: Arc<Pool>, now_ms: u64) -> Lab {
        let now = Arc::new(AtomicU64::new(now_ms));
        let clock = {
            let now = Arc::clone(&now);
            Arc::new(move || now.load(Ordering::SeqCst))
        };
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
    pub fn at(&self, s: u64) {
        self.now.store(T0 + s * 1000, Ordering::SeqCst);
        self.svc.tick();
    }

    pub async fn call(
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
    pub async fn settle(&self) {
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

    pub async fn standing(&self, user: &str) -> Value {
        self.call("GET", "/api/queue", Some(user), None).await.1
    }

    pub async fn state_of(&self, rig: &str) -> Value {
        let (_, rigs) = self.call("GET", "/api/rigs", None, None).await;
        rigs.as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == rig)
            .unwrap()["state"]
            .clone()
    }
}
