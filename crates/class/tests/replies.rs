//! The class routes' refusals, byte for byte: status, content type and body of every reply the
//! route extractors (`Caller`, `Admin`, the checked JSON body) and the handlers' own checks
//! give, in the order they are checked (the caller before the body, the path before the
//! caller). The expected replies were recorded from the routes before the extractors (each
//! handler checking its caller and body itself) and must not change.

use axum::body::Body;
use axum::http::Request;
use tower::ServiceExt;

mod common;
use common::Lab;

/// One request: method, uri, bearer token, raw body.
type Case = (
    &'static str,
    &'static str,
    Option<&'static str>,
    Option<String>,
);

fn cases() -> Vec<Case> {
    let big = format!("{{\"kind\": \"{}\"}}", "x".repeat(20 * 1024));
    let bad_group = Some("{\"name\": \"x\"}".to_string());
    vec![
        ("GET", "/api/queue", None, None),
        ("GET", "/api/queue", Some("viewer"), None),
        ("GET", "/api/queue?token=viewer", None, None),
        ("GET", "/api/queue?token=ann", None, None),
        ("GET", "/api/rigs/sim-1/health", None, None),
        ("DELETE", "/api/queue", Some("ann"), None),
        ("GET", "/api/admin/groups", Some("ann"), None),
        ("GET", "/api/admin/groups?token=ad%6Din", None, None),
        ("GET", "/api/admin/groups?token=admin+", None, None),
        ("POST", "/api/queue", Some("ann"), Some("{not json".into())),
        ("POST", "/api/queue", Some("ann"), Some(String::new())),
        ("POST", "/api/queue", Some("ann"), None),
        (
            "POST",
            "/api/queue",
            Some("ann"),
            Some("{\"kind\": \"sim\", \"x\": 1}".into()),
        ),
        (
            "POST",
            "/api/queue",
            Some("ann"),
            Some("{\"kind\": 7}".into()),
        ),
        ("POST", "/api/queue", None, Some(big.clone())),
        (
            "POST",
            "/api/queue",
            Some("viewer"),
            Some("{not json".into()),
        ),
        ("POST", "/api/queue", Some("ann"), Some(big.clone())),
        (
            "POST",
            "/api/bookings",
            Some("ann"),
            Some("{\"kind\": \"sim\"}".into()),
        ),
        ("POST", "/api/admin/groups", Some("ann"), bad_group.clone()),
        ("POST", "/api/admin/groups", Some("admin"), bad_group),
        ("POST", "/api/admin/groups", Some("admin"), Some(big)),
        ("DELETE", "/api/bookings/abc", None, None),
        ("DELETE", "/api/bookings/abc", Some("ann"), None),
        ("GET", "/api/admin/usage?from_ms", Some("admin"), None),
        (
            "GET",
            "/api/admin/usage?from_ms=x&to_ms=1",
            Some("admin"),
            None,
        ),
        ("GET", "/api/admin/usage?from_ms=1", Some("ann"), None),
        ("POST", "/api/admin/rigs/sim-1/explode", Some("ann"), None),
        ("POST", "/api/admin/rigs/sim-1/explode", Some("admin"), None),
        (
            "POST",
            "/api/admin/rigs/sim%2F1/suspend",
            Some("admin"),
            None,
        ),
        ("GET", "/api/rigs/%ff/health", None, None),
        ("POST", "/api/admin/rigs/%ff/check", Some("ann"), None),
    ]
}

/// Each case's reply as `METHOD URI [token] -> status content-type body`.
async fn replies(lab: &Lab) -> Vec<String> {
    let mut out = Vec::new();
    for (method, uri, token, body) in cases() {
        let mut req = Request::builder().method(method).uri(uri);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {t}"));
        }
        let body = body.map_or(Body::empty(), Body::from);
        let resp = lab
            .app
            .clone()
            .oneshot(req.body(body).unwrap())
            .await
            .unwrap();
        let status = resp.status().as_u16();
        let ctype = resp
            .headers()
            .get("content-type")
            .map(|v| v.to_str().unwrap_or("?").to_string())
            .unwrap_or_default();
        let bytes = axum::body::to_bytes(resp.into_body(), 1 << 20)
            .await
            .unwrap();
        out.push(format!(
            "{method} {uri} [{}] -> {status} {ctype} {}",
            token.unwrap_or("-"),
            String::from_utf8_lossy(&bytes)
        ));
    }
    out
}

const EXPECTED: &str = r#"
GET /api/queue [-] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
GET /api/queue [viewer] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
GET /api/queue?token=viewer [-] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
GET /api/queue?token=ann [-] -> 200 application/json {"state":"none","queue_len":0}
GET /api/rigs/sim-1/health [-] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
DELETE /api/queue [ann] -> 404 application/json {"error":{"code":"not_queued","message":"you hold no place and no session"}}
GET /api/admin/groups [ann] -> 403 application/json {"error":{"code":"forbidden","message":"this route needs an admin's token"}}
GET /api/admin/groups?token=ad%6Din [-] -> 200 application/json []
GET /api/admin/groups?token=admin+ [-] -> 403 application/json {"error":{"code":"forbidden","message":"this route needs an admin's token"}}
POST /api/queue [ann] -> 400 application/json {"error":{"code":"bad_request","message":"the body: key must be a string at line 1 column 2"}}
POST /api/queue [ann] -> 400 application/json {"error":{"code":"bad_request","message":"the body: EOF while parsing a value at line 1 column 0"}}
POST /api/queue [ann] -> 400 application/json {"error":{"code":"bad_request","message":"the body: EOF while parsing a value at line 1 column 0"}}
POST /api/queue [ann] -> 400 application/json {"error":{"code":"bad_request","message":"the body: unknown field `x`, expected `kind` or `rig` at line 1 column 19"}}
POST /api/queue [ann] -> 400 application/json {"error":{"code":"bad_request","message":"the body: invalid type: integer `7`, expected a string at line 1 column 10"}}
POST /api/queue [-] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
POST /api/queue [viewer] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
POST /api/queue [ann] -> 413 application/json {"error":{"code":"too_large","message":"a body holds at most 16384 bytes"}}
POST /api/bookings [ann] -> 400 application/json {"error":{"code":"bad_request","message":"the body: missing field `start_ms` at line 1 column 15"}}
POST /api/admin/groups [ann] -> 403 application/json {"error":{"code":"forbidden","message":"this route needs an admin's token"}}
POST /api/admin/groups [admin] -> 400 application/json {"error":{"code":"bad_request","message":"the body: missing field `session_s` at line 1 column 13"}}
POST /api/admin/groups [admin] -> 413 application/json {"error":{"code":"too_large","message":"a body holds at most 16384 bytes"}}
DELETE /api/bookings/abc [-] -> 401 application/json {"error":{"code":"unauthorized","message":"sign in: this route needs a user's token"}}
DELETE /api/bookings/abc [ann] -> 400 application/json {"error":{"code":"bad_request","message":"a booking id is a number"}}
GET /api/admin/usage?from_ms [admin] -> 400 application/json {"error":{"code":"bad_request","message":"from_ms is missing"}}
GET /api/admin/usage?from_ms=x&to_ms=1 [admin] -> 400 application/json {"error":{"code":"bad_request","message":"from_ms must be a whole number of ms"}}
GET /api/admin/usage?from_ms=1 [ann] -> 403 application/json {"error":{"code":"forbidden","message":"this route needs an admin's token"}}
POST /api/admin/rigs/sim-1/explode [ann] -> 403 application/json {"error":{"code":"forbidden","message":"this route needs an admin's token"}}
POST /api/admin/rigs/sim-1/explode [admin] -> 404 application/json {"error":{"code":"not_found","message":"admin rig actions: suspend, resume, check, reference"}}
POST /api/admin/rigs/sim%2F1/suspend [admin] -> 400 application/json {"error":{"code":"bad_request","message":"rig must be 1..64 characters of A-Z a-z 0-9 _ . -"}}
GET /api/rigs/%ff/health [-] -> 400 text/plain; charset=utf-8 Invalid URL: Invalid UTF-8 in `id`
POST /api/admin/rigs/%ff/check [ann] -> 400 text/plain; charset=utf-8 Invalid URL: Invalid UTF-8 in `id`
"#;

#[tokio::test]
async fn refusals_are_the_same_bytes_in_the_same_order_of_checks() {
    let lab = Lab::new();
    lab.pool.connect("sim-1");
    lab.at(0);
    let got = replies(&lab).await;
    if std::env::var_os("SEA_CLASS_PRINT_REPLIES").is_some() {
        for l in &got {
            println!("{l}");
        }
    }
    let want: Vec<&str> = EXPECTED.trim().lines().collect();
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "case {i}");
    }
    assert_eq!(got.len(), want.len(), "one expected reply per case");
}
