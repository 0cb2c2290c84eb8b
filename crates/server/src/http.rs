//! REST endpoints and the static page.

use crate::pool::RigSlot;
use crate::run_files::{list, valid_id};
use crate::state::AppState;
use axum::extract::{Path, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum::Json;
use std::sync::Arc;

/// The one error type of the REST handlers.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// 404 with a message.
    #[error("{0}")]
    NotFound(String),
    /// 401: the viewer token (or an operator token) is required.
    #[error("unauthorized")]
    Unauthorized,
    /// 429: too many failed authentications from this peer.
    #[error("throttled")]
    Throttled,
    /// 500 with a message.
    #[error("{0}")]
    Internal(String),
}

/// A blocking task that panicked or was cancelled.
impl From<tokio::task::JoinError> for AppError {
    fn from(e: tokio::task::JoinError) -> Self {
        AppError::Internal(e.to_string())
    }
}

/// `ServeFile` never fails (a missing file is its 404).
impl From<std::convert::Infallible> for AppError {
    fn from(e: std::convert::Infallible) -> Self {
        match e {}
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let (code, msg) = match self {
            AppError::NotFound(m) => (StatusCode::NOT_FOUND, m),
            AppError::Throttled => (
                StatusCode::TOO_MANY_REQUESTS,
                "too many failed authentications: wait".into(),
            ),
            AppError::Unauthorized => (
                StatusCode::UNAUTHORIZED,
                "this lab needs a token: Authorization: Bearer TOKEN or ?token=TOKEN".into(),
            ),
            AppError::Internal(m) => (StatusCode::INTERNAL_SERVER_ERROR, m),
        };
        (code, Json(serde_json::json!({ "error": msg }))).into_response()
    }
}

/// `GET /api/health`.
pub async fn health() -> Json<serde_json::Value> {
    Json(serde_json::json!({
        "ok": true,
        "protocol": sea_protocol::PROTOCOL_VERSION,
        "server": format!("sea-server {}", env!("CARGO_PKG_VERSION")),
    }))
}

/// The `rig` query parameter of a request (`?rig=ID`), if it has exactly one.
pub fn rig_of(uri: &axum::http::Uri) -> Option<String> {
    #[derive(serde::Deserialize)]
    struct RigQuery {
        rig: Option<String>,
    }
    axum::extract::Query::<RigQuery>::try_from_uri(uri)
        .ok()?
        .0
        .rig
}

/// The rig a REST request names ([`crate::pool::Pool::resolve`]): 404 for an unknown one.
fn slot_of(s: &AppState, uri: &axum::http::Uri) -> Result<Arc<RigSlot>, AppError> {
    s.pool
        .resolve(rig_of(uri).as_deref())
        .map_err(|e| AppError::NotFound(e.message))
}

/// `GET /api/status?rig=ID`: the same object as the `status` message.
pub async fn status(
    State(s): State<Arc<AppState>>,
    uri: axum::http::Uri,
) -> Result<Json<sea_protocol::ui::Status>, AppError> {
    Ok(Json(slot_of(&s, &uri)?.status()))
}

/// `GET /api/bus`: the NATS publisher's state ([`sea_bus::BusStatus`]) and, as `remote`, the
/// edges' operators on this server's rigs ([`crate::remote::RemoteStatus`]); 404 without `--nats`.
pub async fn bus(State(s): State<Arc<AppState>>) -> Result<Json<serde_json::Value>, AppError> {
    match &s.bus {
        Some(b) => {
            let mut v = serde_json::to_value(b.status()).unwrap_or_default();
            if let (Some(o), Some(r)) = (v.as_object_mut(), s.remote.get()) {
                o.insert(
                    "remote".into(),
                    serde_json::to_value(r.status()).unwrap_or_default(),
                );
            }
            Ok(Json(v))
        }
        None => Err(AppError::NotFound(
            "this server publishes on no bus (start it with --nats)".into(),
        )),
    }
}

/// `GET /api/rigs`: every rig of the pool, in id order, with its state ([`rig_entry`]).
pub async fn rigs(State(s): State<Arc<AppState>>) -> Json<Vec<serde_json::Value>> {
    Json(s.pool.summaries().into_iter().map(rig_entry).collect())
}

/// One rig as `GET /api/rigs` lists it (and its presence on the bus announces it,
/// [`crate::remote`]): its state is `offline` without a gateway, `in_session` while someone
/// holds its operator lock or a run is in progress, else `unknown` (no health check has judged
/// it).
pub fn rig_entry(r: sea_class::pool::PoolRig) -> serde_json::Value {
    let state = if !r.connected {
        "offline"
    } else if r.holder.is_some() || r.running {
        "in_session"
    } else {
        "unknown"
    };
    serde_json::json!({
        "id": r.id,
        "kind": r.kind,
        "state": state,
        "identity": r.identity,
        "holder": r.holder,
        "session": null,
        "health": null,
    })
}

/// `GET /api/runs?rig=ID`: the rig's recorded runs, newest first (with `blackbox`: the file of a device's fault
/// black box, if the run has one); the disk budget and what the runs use in the
/// headers `X-Sea-Runs-Budget-Bytes` and `X-Sea-Runs-Used-Bytes` (older runs are deleted to stay
/// under the budget, see `retention.rs`).
pub async fn runs(
    State(s): State<Arc<AppState>>,
    uri: axum::http::Uri,
) -> Result<Response, AppError> {
    let dir = slot_of(&s, &uri)?.runs_dir();
    let (runs, used) = tokio::task::spawn_blocking(move || match dir {
        Some(dir) => {
            let runs = crate::blackbox::runs_json(&dir, list(&dir));
            (runs, crate::retention::used_bytes(&dir))
        }
        // The vacant slot: no rig yet, nothing recorded.
        None => (Vec::new(), 0),
    })
    .await?;
    let mut res = Json(runs).into_response();
    let h = res.headers_mut();
    h.insert("x-sea-runs-budget-bytes", s.cfg.runs_budget_bytes.into());
    h.insert("x-sea-runs-used-bytes", used.into());
    Ok(res)
}

/// `GET /api/experiments`: built-in experiment names and descriptions.
pub async fn experiments() -> Json<serde_json::Value> {
    let list: Vec<_> = sea_experiment::builtin_list()
        .into_iter()
        .map(|(n, d)| serde_json::json!({"name": n, "description": d}))
        .collect();
    Json(serde_json::Value::Array(list))
}

/// The token of a REST request: `Authorization: Bearer TOKEN`, else `?token=TOKEN` (for links).
pub fn request_token(req: &Request) -> Option<String> {
    token_of(req.headers(), req.uri())
}

/// [`request_token`] from a request's headers and URI.
pub fn token_of(headers: &axum::http::HeaderMap, uri: &axum::http::Uri) -> Option<String> {
    let bearer = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|t| t.trim().to_string());
    #[derive(serde::Deserialize)]
    struct TokenQuery {
        token: Option<String>,
    }
    // A query that does not parse (a repeated `token`, say) presents no token.
    bearer.or_else(|| {
        axum::extract::Query::<TokenQuery>::try_from_uri(uri)
            .ok()?
            .0
            .token
    })
}

/// Middleware for the routes that show lab data (status, runs, run files): the same rule as
/// `/ws/ui` (with a viewer token configured, a viewer or operator token is needed).
pub async fn require_viewer(
    State(s): State<Arc<AppState>>,
    req: Request,
    next: Next,
) -> Result<Response, AppError> {
    let token = request_token(&req);
    let peer = crate::guard::peer_of(&req).map(|a| a.ip());
    let r = s.authenticate(peer, "rest", token.is_some(), || {
        if crate::ws_ui::may_watch(&s, token.as_deref()) {
            Ok(())
        } else {
            Err(sea_protocol::ProtoError::new(
                sea_protocol::ErrorCode::Unauthorized,
                "token",
            ))
        }
    });
    match r {
        Ok(()) => {
            if crate::ws_ui::is_credential(&s, token.as_deref()) {
                // Authenticated: a download in progress is not evicted for a newcomer.
                if let Some(t) = req.extensions().get::<crate::listen::Ticket>() {
                    t.trust();
                }
            }
            Ok(next.run(req).await)
        }
        Err(e) if e.code == sea_protocol::ErrorCode::RateLimited => Err(AppError::Throttled),
        Err(_) => Err(AppError::Unauthorized),
    }
}

/// Middleware for the class service's routes: its rig lists (`/api/rigs`, a rig's health
/// history) follow [`require_viewer`]'s rule; its other routes check their caller themselves.
pub async fn require_viewer_for_rigs(
    State(s): State<Arc<AppState>>,
    req: Request,
    next: Next,
) -> Result<Response, AppError> {
    if req.uri().path().starts_with("/api/rigs") {
        require_viewer(State(s), req, next).await
    } else {
        Ok(next.run(req).await)
    }
}

/// `GET /api/runs/{id}.csv?rig=ID` or `/api/runs/{id}.mcap` (samples), `/api/runs/{id}.json`
/// (settings and summary) or `/api/runs/{id}.blackbox.csv` (a device's fault black box), streamed
/// from the file (never read whole into memory; ranges supported).
pub async fn run_file(
    State(s): State<Arc<AppState>>,
    Path(file): Path<String>,
    req: Request,
) -> Result<Response, AppError> {
    let bb = format!(".{}", crate::blackbox::SUFFIX);
    let (id, ext, ctype) = if let Some(id) = file.strip_suffix(bb.as_str()) {
        (id, crate::blackbox::SUFFIX, "text/csv; charset=utf-8")
    } else if let Some(id) = file.strip_suffix(".csv") {
        (id, "csv", "text/csv; charset=utf-8")
    } else if let Some(id) = file.strip_suffix(".json") {
        (id, "json", "application/json")
    } else if let Some(id) = file.strip_suffix(".mcap") {
        (id, "mcap", "application/octet-stream")
    } else {
        return Err(AppError::NotFound(format!(
            "{file}: ask for <id>.csv, <id>.mcap, <id>.json or <id>.blackbox.csv"
        )));
    };
    if !valid_id(id) {
        return Err(AppError::NotFound(format!("{id}: not a run id")));
    }
    let Some(dir) = slot_of(&s, req.uri())?.runs_dir() else {
        return Err(AppError::NotFound(format!("no run {id}")));
    };
    let path = dir.join(format!("{id}.{ext}"));
    if !tokio::fs::metadata(&path).await.is_ok_and(|m| m.is_file()) {
        return Err(AppError::NotFound(format!("no run {id}")));
    }
    use tower::ServiceExt;
    let mut res = tower_http::services::ServeFile::new_with_mime(
        &path,
        &ctype.parse().unwrap_or(mime::TEXT_PLAIN),
    )
    .oneshot(req)
    .await?
    .map(axum::body::Body::new);
    let disposition = format!("attachment; filename=\"{id}.{ext}\"");
    let h = res.headers_mut();
    h.insert(
        header::CONTENT_DISPOSITION,
        HeaderValue::from_str(&disposition).unwrap_or(HeaderValue::from_static("attachment")),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(res)
}

/// The page shown when the web directory does not exist.
pub fn missing_page() -> String {
    String::from(
        "<!doctype html><meta charset=utf-8><title>sea-lab server</title>\
<h1>sea-lab server is running</h1>\
<p>The page is not built: the web directory given with <code>--web-dir</code> (default <code>web/dist</code>) does not exist. \
Build the web page (see <code>web/README.md</code>) or start the server with <code>--web-dir DIR</code>.</p>\
<p>The server itself works: <a href=/api/health>/api/health</a>, <a href=/api/status>/api/status</a>, \
<a href=/api/runs>/api/runs</a>, WebSockets at <code>/ws/ui</code> and <code>/ws/gateway</code> (docs/protocol.md).</p>",
    )
}

/// Static files from `dir` with gzip and cache headers (`no-cache` for HTML, an hour for the
/// rest), or the "not built" page if `dir` is missing.
pub fn static_service(dir: &std::path::Path) -> axum::Router {
    use tower_http::compression::CompressionLayer;
    use tower_http::services::ServeDir;
    use tower_http::set_header::SetResponseHeaderLayer;
    if !dir.is_dir() {
        let page = missing_page();
        return axum::Router::new().fallback(move || {
            let page = page.clone();
            async move {
                (
                    StatusCode::OK,
                    [(header::CACHE_CONTROL, "no-cache")],
                    Html(page),
                )
            }
        });
    }
    let cache =
        SetResponseHeaderLayer::if_not_present(header::CACHE_CONTROL, |res: &Response<_>| {
            let html = res
                .headers()
                .get(header::CONTENT_TYPE)
                .and_then(|v| v.to_str().ok())
                .is_some_and(|v| v.starts_with("text/html"));
            Some(HeaderValue::from_static(if html {
                "no-cache"
            } else {
                "public, max-age=3600"
            }))
        });
    axum::Router::new()
        .fallback_service(ServeDir::new(dir).append_index_html_on_directories(true))
        .layer(cache)
        .layer(CompressionLayer::new())
}
