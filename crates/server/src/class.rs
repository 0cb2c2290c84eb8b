//! The class service wired to the pool (`Config::database` set): [`ClassPool`] is
//! `sea_class::pool::RigPool` over the pool's slots (bind, notify, unbind a rig's session, and
//! the health check as a run of the server's own), [`caller_of`] derives the class service's
//! `Caller` from a request's token, and [`start`] opens the store and starts the service whose
//! routes `crate::app` merges. sea-class schedules; this module only carries its decisions to
//! the rigs (every one through a rig's own lock, never held across an await).

use crate::config::token_eq;
use crate::state::AppState;
use sea_class::http::Caller;
use sea_class::pool::{BoxFuture, CheckRun, PoolRig, RigPool};
use std::sync::{Arc, Weak};
use std::time::Duration;

/// The class service's caller for `token`: a valid signed operator token (or one with the
/// `admin` scope) names its holder, group (`default` without one) and scope; the static
/// operator token is `operator`, the static admin token `admin` (with the admin scope). A
/// viewer's token, a wrong one: `None`.
pub fn caller_of(state: &AppState, token: &str) -> Option<Caller> {
    if let Some(r) = state.signed(token) {
        let c = r.ok()?;
        let admin = c.scope.as_deref() == Some("admin");
        if c.role != sea_protocol::ui::Role::Operator && !admin {
            return None;
        }
        return Some(Caller {
            name: c.name,
            group: c.group.unwrap_or_else(|| "default".into()),
            admin,
        });
    }
    let cfg = &state.cfg;
    let who = |name: &str, admin| Caller {
        name: name.into(),
        group: "default".into(),
        admin,
    };
    if cfg
        .admin_token
        .as_deref()
        .is_some_and(|a| token_eq(token, a))
    {
        return Some(who("admin", true));
    }
    token_eq(token, &cfg.operator_token).then(|| who("operator", false))
}

/// `sea_class::pool::RigPool` over the server's pool.
pub struct ClassPool(pub Weak<AppState>);

impl ClassPool {
    fn slot(&self, rig: &str) -> Result<Arc<crate::pool::RigSlot>, String> {
        let state = self.0.upgrade().ok_or("the server is stopping")?;
        state.pool.get(rig).ok_or_else(|| format!("no rig {rig:?}"))
    }
}

impl RigPool for ClassPool {
    fn rigs(&self) -> Vec<PoolRig> {
        let Some(state) = self.0.upgrade() else {
            return Vec::new();
        };
        state.pool.summaries()
    }

    fn bind(&self, rig: &str, user: &str, until_ms: u64) -> Result<(), String> {
        self.slot(rig)?.with_rig(|c| c.bind_session(user, until_ms));
        Ok(())
    }

    fn notify(&self, rig: &str, user: &str, text: &str) {
        if let Ok(s) = self.slot(rig) {
            s.with_rig(|c| c.notify_user(user, text));
        }
    }

    fn unbind(&self, rig: &str, reason: &str) {
        if let Ok(s) = self.slot(rig) {
            s.with_rig(|c| c.end_session(reason));
        }
    }

    fn check_run(
        &self,
        rig: &str,
        experiment: serde_json::Value,
    ) -> BoxFuture<Result<CheckRun, String>> {
        Box::pin(check_run(self.0.clone(), rig.to_string(), experiment))
    }
}

/// Runs `experiment` on `rig` as the server ([`crate::drive::Rig::start_server_run`]),
/// recorded as a normal run; when its files are complete, reads u, q1, q2 back from its CSV.
/// The rig is disabled again after (its gate stays closed).
async fn check_run(
    state: Weak<AppState>,
    rig: String,
    experiment: serde_json::Value,
) -> Result<CheckRun, String> {
    let slot = ClassPool(state).slot(&rig)?;
    let info = slot
        .rig()
        .rig_info()
        .cloned()
        .ok_or_else(|| format!("rig {rig} is offline"))?;
    let cfg = slot.cfg();
    let ts_s = info.ts_s;
    let p = tokio::task::spawn_blocking(move || {
        crate::runs::prepare_run(&cfg, &info, &experiment, None, "server")
    })
    .await
    .map_err(|e| e.to_string())?
    .map_err(|e| format!("{:?}: {}", e.code, e.message))?;
    let length_s = p.duration_samples as f64 * ts_s;
    // Subscribed before the start: the end cannot be missed.
    let mut events = slot.events.subscribe();
    let id = slot
        .with_rig(|c| c.start_server_run(p))
        .map_err(|e| format!("{:?}: {}", e.code, e.message))?;
    let ended = async {
        loop {
            match events.recv().await {
                Ok(f) => {
                    let v: serde_json::Value = serde_json::from_str(f.as_str()).unwrap_or_default();
                    if v["type"] == "run_ended" && v["run_id"] == id.as_str() {
                        return v["reason"].as_str().unwrap_or("?").to_string();
                    }
                }
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                Err(tokio::sync::broadcast::error::RecvError::Closed) => {
                    return "server_stopped".to_string()
                }
            }
        }
    };
    // A run the rig cannot finish (a gateway that stalls without dropping) is cut; a lockstep
    // gateway on a loaded machine may run several times slower than real time.
    let limit = Duration::from_secs_f64(length_s * 10.0 + 60.0);
    let reason = tokio::time::timeout(limit, ended).await;
    slot.with_rig(|c| c.end_session("health check over"));
    let reason = reason.map_err(|_| format!("the check run {id} did not end in {limit:?}"))?;
    let dir = slot
        .runs_dir()
        .ok_or_else(|| format!("rig {rig} records nowhere"))?;
    let csv =
        tokio::task::spawn_blocking(move || std::fs::read_to_string(dir.join(format!("{id}.csv"))))
            .await
            .map_err(|e| e.to_string())?
            .map_err(|e| format!("the check run's CSV: {e}"))?;
    let (header, rows) =
        sea_telemetry::parse_csv(&csv).ok_or("the check run's CSV does not parse")?;
    let col = |name: &str| -> Result<Vec<f64>, String> {
        let i = header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("the check run's CSV has no {name}"))?;
        Ok(rows.iter().map(|r| r[i]).collect())
    };
    Ok(CheckRun {
        ts_s,
        u: col("u")?,
        q1: col("q1_meas")?,
        q2: col("q2_meas")?,
        fault: (reason != "completed").then_some(reason),
    })
}

/// Opens the store `url` and starts the class service over `state`'s pool.
pub fn start(state: &Arc<AppState>, url: &str) -> anyhow::Result<Arc<sea_class::Service>> {
    let store = sea_class::store::Store::open(url)?;
    let pool: Arc<dyn RigPool> = Arc::new(ClassPool(Arc::downgrade(state)));
    Ok(sea_class::Service::start(
        store,
        pool,
        sea_class::ClassConfig::default(),
    ))
}

/// The class service's `Auth`: the request's bearer token, else its `?token=`, under the
/// failed-authentication throttle of `/ws/ui` ([`AppState::authenticate`]): a token that is no
/// credential at all counts as a failure of the peer (a valid viewer's token does not: it is
/// only not enough), and a throttled peer is refused before its token is looked at.
pub fn auth(state: &Arc<AppState>) -> sea_class::http::Auth {
    let weak = Arc::downgrade(state);
    Arc::new(move |headers, query_token, peer| {
        let s = weak.upgrade()?;
        let bearer = headers
            .get(axum::http::header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(|t| t.trim().to_string());
        let t = bearer.or_else(|| query_token.map(str::to_string))?;
        s.authenticate(peer, "class", true, || {
            if crate::ws_ui::is_credential(&s, Some(&t)) {
                Ok(())
            } else {
                Err(sea_protocol::ProtoError::new(
                    sea_protocol::ErrorCode::Unauthorized,
                    "not a token of this lab",
                ))
            }
        })
        .ok()?;
        caller_of(&s, &t)
    })
}
