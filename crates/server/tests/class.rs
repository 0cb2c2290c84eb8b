//! The class service on the pool: real sim gateways (in process, lockstep) on 127.0.0.1 port 0,
//! the store in SQLite in the runs directory, users with signed tokens. Bounded in count and
//! time; nothing asserts a duration.

mod common;

use common::*;
use sea_gateway::{CommandWait, Gateway, GatewayConfig, SimRig};
use serde_json::{json, Value};
use std::time::Duration;

const SECRET: &[u8] = b"0123456789abcdef0123456789abcdef";

fn named_gateway(srv: &sea_server::ServerHandle, name: &str) -> Gateway {
    gateway_with_spring(srv, name, 1.0)
}

/// A sim rig named `name` whose truth plant's spring is `k_factor` times fig4's (as
/// `sea-gateway --sim --truth k=FACTOR` makes it).
fn gateway_with_spring(srv: &sea_server::ServerHandle, name: &str, k_factor: f64) -> Gateway {
    let e = short_fig4();
    let mut plant = e.plant.clone();
    plant.params.k *= k_factor;
    let rig = SimRig::new(&plant, name, e.controller.ts_s, 0.2, 0.01).unwrap();
    let mut cfg = GatewayConfig::new(&srv.gateway_url());
    cfg.token = srv.gateway_token.clone();
    cfg.reconnect = false;
    cfg.command_wait = CommandWait::Lockstep;
    sea_gateway::spawn(cfg, Box::new(rig)).unwrap()
}

/// A signed operator token for `name`, valid for an hour.
fn user_token(name: &str) -> String {
    let now = sea_server::unix_ms() / 1000;
    let c = sea_server::tokens::Claims {
        role: sea_protocol::ui::Role::Operator,
        name: name.into(),
        nbf: now - 10,
        exp: now + 3600,
        jti: sea_server::tokens::random_hex(),
        group: None,
        scope: None,
    };
    sea_server::tokens::issue(SECRET, &c)
}

/// A REST call with `token`; the status code and the JSON body.
async fn call(
    srv: &sea_server::ServerHandle,
    method: &str,
    path: &str,
    token: &str,
    body: Option<Value>,
) -> (u16, Value) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {}\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        srv.addr,
        body.len()
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.unwrap();
    let text = String::from_utf8_lossy(&out);
    let code = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let json = text
        .split("\r\n\r\n")
        .nth(1)
        .and_then(|b| serde_json::from_str(b).ok())
        .unwrap_or(Value::Null);
    (code, json)
}

/// Polls `GET /api/queue` as `token` (at most 300 s) until `pred` holds; the standing.
async fn standing_until(
    srv: &sea_server::ServerHandle,
    token: &str,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    for _ in 0..3000 {
        let (code, v) = call(srv, "GET", "/api/queue", token, None).await;
        assert_eq!(code, 200, "{v}");
        if pred(&v) {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("timed out waiting for a standing");
}

/// [`common::block_on`] with room for three health checks (each a real-time multisine run and
/// two fits, in a debug build on a busy machine): at most 600 s.
fn block_on_long<F: std::future::Future>(f: F) -> F::Output {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(600), f)
            .await
            .expect("test timed out")
    })
}

/// Two users queue for a sim rig and are bound to the two (each once its health check passed);
/// a third waits at position 1 and is bound to the first rig freed. The first user's session
/// end (leaving early) stops their run, disables the rig and releases the lock; another user's
/// client cannot take a bound rig's lock.
#[test]
fn two_users_get_rigs_a_third_waits_and_gets_the_first_freed() {
    let _s = serial();
    let srv = server(|c| {
        c.token_secret = Some(SECRET.to_vec());
        c.database = Some(format!(
            "sqlite://{}",
            c.runs_dir.join("lab.sqlite").display()
        ));
    });
    let g1 = named_gateway(&srv, "sim-1");
    let g2 = named_gateway(&srv, "sim-2");
    let (alice, bob, carol) = (user_token("alice"), user_token("bob"), user_token("carol"));
    block_on_long(async {
        // Both rigs pass their health check on connect before anyone gets them.
        for _ in 0..3000 {
            let (_, rigs) = call(&srv, "GET", "/api/rigs", &alice, None).await;
            let states: Vec<&str> = rigs
                .as_array()
                .map(|a| a.iter().filter_map(|r| r["state"].as_str()).collect())
                .unwrap_or_default();
            if states == ["healthy", "healthy"] {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let (_, rigs) = call(&srv, "GET", "/api/rigs", &alice, None).await;
        assert_eq!(rigs[0]["state"], "healthy", "{rigs}");
        assert_eq!(rigs[1]["state"], "healthy", "{rigs}");
        // Before any session nobody may take a rig's lock, the operator token included.
        let mut op = Ui::connect(
            &format!("{}?rig=sim-1", srv.ui_url()),
            Some(&srv.operator_token),
            "op",
        )
        .await;
        let r = op.cmd(json!({"type":"acquire"})).await;
        assert_eq!(r["code"], "forbidden", "{r}");
        for t in [&alice, &bob, &carol] {
            let (code, v) = call(&srv, "POST", "/api/queue", t, Some(json!({"kind":"sim"}))).await;
            assert_eq!(code, 200, "{v}");
        }
        let a = standing_until(&srv, &alice, |v| v["state"] == "bound").await;
        let b = standing_until(&srv, &bob, |v| v["state"] == "bound").await;
        let (ra, rb) = (a["rig"].as_str().unwrap(), b["rig"].as_str().unwrap());
        assert_ne!(ra, rb, "{a} {b}");
        let c = standing_until(&srv, &carol, |v| v["state"] == "waiting").await;
        assert_eq!(c["position"], 1, "{c}");
        // Alice operates her rig; bob's client cannot take it.
        let url = |rig: &str| format!("{}?rig={rig}", srv.ui_url());
        let mut ua = Ui::connect(&url(ra), Some(&alice), "alice").await;
        let mut ub = Ui::connect(&url(ra), Some(&bob), "bob").await;
        let r = ub.cmd(json!({"type":"acquire"})).await;
        assert_eq!(r["code"], "forbidden", "{r}");
        let e = short_fig4();
        let run = start(&mut ua, &e).await;
        ua.until(|m| m["type"] == "telemetry" && m["run"] == run.as_str(), 30)
            .await;
        // Alice leaves early: her run stops, the rig is disabled, the lock released.
        let (code, v) = call(&srv, "DELETE", "/api/queue", &alice, None).await;
        assert_eq!(code, 200, "{v}");
        let ended = ua
            .until(
                |m| m["type"] == "run_ended" && m["run_id"] == run.as_str(),
                30,
            )
            .await;
        assert_ne!(ended["reason"], "completed", "{ended}");
        let st = ua
            .until(
                |m| {
                    m["type"] == "status"
                        && m["drive"] == "disabled"
                        && m["control"]["holder"].is_null()
                },
                30,
            )
            .await;
        assert!(st["run"].is_null(), "{st}");
        // Carol gets the rig alice freed (after its check), not bob's.
        let c = standing_until(&srv, &carol, |v| v["state"] == "bound").await;
        assert_eq!(c["rig"], ra, "{c}");
        let (_, rigs) = call(&srv, "GET", "/api/rigs", &carol, None).await;
        let mine = rigs
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["id"] == ra)
            .unwrap();
        assert_eq!(mine["session"]["user"], "carol", "{rigs}");
        let mut uc = Ui::connect(&url(ra), Some(&carol), "carol").await;
        uc.ok(json!({"type":"acquire"})).await;
        drop((ua, ub, uc, op));
    });
    g1.shutdown();
    g2.shutdown();
}

/// Both rigs are sim rigs, so both are judged against the nominal sim reference: the one whose
/// spring is 20 % softer is quarantined by its connect check (`unhealthy`, with the reason), the
/// nominal one is handed out, and a queued user is bound to the nominal one only.
#[test]
fn a_rig_with_a_spring_20_percent_softer_is_quarantined() {
    let _s = serial();
    let srv = server(|c| {
        c.token_secret = Some(SECRET.to_vec());
        c.database = Some(format!(
            "sqlite://{}",
            c.runs_dir.join("lab.sqlite").display()
        ));
    });
    let good = named_gateway(&srv, "sim-good");
    let soft = gateway_with_spring(&srv, "sim-soft", 0.8);
    let dana = user_token("dana");
    block_on_long(async {
        let mut rigs = Value::Null;
        for _ in 0..3000 {
            rigs = call(&srv, "GET", "/api/rigs", &dana, None).await.1;
            let checked = rigs.as_array().is_some_and(|a| {
                a.len() == 2 && a.iter().all(|r| r["health"]["verdict"].is_string())
            });
            if checked {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let rig = |id: &str| {
            rigs.as_array()
                .unwrap()
                .iter()
                .find(|r| r["id"] == id)
                .cloned()
                .unwrap_or_else(|| panic!("{id} not in {rigs}"))
        };
        let s = rig("sim-soft");
        assert_eq!(s["state"], "unhealthy", "{s}");
        assert_eq!(s["health"]["verdict"], "unhealthy", "{s}");
        let k = s["health"]["k"]["value"].as_f64().unwrap();
        let g = rig("sim-good");
        let k_ref = g["health"]["k"]["value"].as_f64().unwrap();
        assert!(
            (k / k_ref - 0.8).abs() < 0.03,
            "the fit sees the softer spring: k {k} against {k_ref}"
        );
        assert_eq!(g["state"], "healthy", "{g}");
        let (_, history) = call(&srv, "GET", "/api/rigs/sim-soft/health", &dana, None).await;
        let reason = history[0]["reason"].as_str().unwrap_or_default();
        eprintln!("quarantine reason: {reason}");
        assert!(
            reason.contains('k'),
            "the reason names the spring: {history}"
        );
        let (code, v) = call(
            &srv,
            "POST",
            "/api/queue",
            &dana,
            Some(json!({"kind":"sim"})),
        )
        .await;
        assert_eq!(code, 200, "{v}");
        let d = standing_until(&srv, &dana, |v| v["state"] == "bound").await;
        assert_eq!(d["rig"], "sim-good", "{d}");
    });
    good.shutdown();
    soft.shutdown();
}

/// Token guessing on the class routes is throttled as on `/ws/ui` (one throttle per address):
/// after 5 tokens that are no credential, even a user's good token is refused from that
/// address, and a hello there too; a valid viewer's token is not a failure.
#[test]
fn token_guessing_on_the_class_routes_is_throttled() {
    let _s = serial();
    let srv = server(|c| {
        c.token_secret = Some(SECRET.to_vec());
        c.viewer_token = Some("viewer-secret".into());
        c.database = Some(format!(
            "sqlite://{}",
            c.runs_dir.join("lab.sqlite").display()
        ));
    });
    let alice = user_token("alice");
    block_on_long(async {
        for _ in 0..10 {
            let (code, _) = call(&srv, "GET", "/api/queue", "viewer-secret", None).await;
            assert_eq!(code, 401, "a viewer is no caller");
        }
        let (code, standing) = call(&srv, "GET", "/api/queue", &alice, None).await;
        assert_eq!(code, 200, "viewers' tokens are no failures: {standing}");
        let mut codes = Vec::new();
        for i in 0..8 {
            codes.push(
                call(&srv, "GET", "/api/queue", &format!("guess-{i}"), None)
                    .await
                    .0,
            );
        }
        assert!(codes.iter().all(|c| *c == 401), "{codes:?}");
        let (code, body) = call(&srv, "GET", "/api/queue", &alice, None).await;
        assert_eq!(
            code, 401,
            "the right token from a throttled address: {body}"
        );
        let mut ui = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 1,
        };
        let hello = json!({"type":"hello","protocol":1,"token": srv.operator_token});
        ui.send_text(hello.to_string()).await;
        let r = ui.until(|_| true, 30).await;
        assert_eq!(r["code"], "rate_limited", "{r}");
    });
    assert!(
        srv.state.auth.lock().unwrap().throttled > 0,
        "the throttle held"
    );
}
