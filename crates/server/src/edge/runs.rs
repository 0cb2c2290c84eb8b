//! An edge's run downloads: `GET /api/runs?rig=ID` and `/api/runs/{file}?rig=ID` are answered
//! by the server that holds the rig (its presence's `--public-url`). An `http://` server is
//! asked by the edge and its answer streamed back (same origin for the page, whose run list and
//! replay use `fetch`); an `https://` one gets a 307 to the same path and query (the edge has no
//! TLS client; a browser follows it for a download, the page's `fetch` needs that server to allow
//! the edge's origin). Nothing of the browser's request is passed on but the path, the query
//! and its `Authorization` header; the answer keeps only its status and the headers of a file.

use super::Edge;
use crate::http::{rig_of, AppError};
use axum::body::Body;
use axum::http::{header, HeaderValue, Request, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use std::time::{Duration, Instant};

/// Connecting to the rig's server and its answer's head, each at most this long.
pub const PROXY_TIMEOUT: Duration = Duration::from_secs(15);

/// The headers of the rig server's answer that reach the browser.
const KEPT: [header::HeaderName; 5] = [
    header::CONTENT_TYPE,
    header::CONTENT_LENGTH,
    header::CONTENT_DISPOSITION,
    header::CACHE_CONTROL,
    header::LAST_MODIFIED,
];

/// Where rig `uri`'s runs are: the base URL its server announced, or the refusal.
fn base_of(edge: &Edge, uri: &Uri) -> Result<String, AppError> {
    let now = Instant::now();
    let rig = rig_of(uri);
    let m = match rig.as_deref() {
        Some(id) => edge.mirrors.get(id),
        None => edge.mirrors.resolve(None, now).ok(),
    }
    .ok_or_else(|| {
        AppError::NotFound(rig.map_or("no rig named (?rig=ID)".to_string(), |r| {
            format!("no rig {r:?} on the bus")
        }))
    })?;
    let p = m.presence(now).ok_or_else(|| {
        AppError::NotFound(format!(
            "rig {} is offline (no presence on the bus): its runs are on its server",
            m.id
        ))
    })?;
    p.url
        .filter(|u| u.starts_with("http://") || u.starts_with("https://"))
        .map(|u| u.trim_end_matches('/').to_string())
        .ok_or_else(|| {
            AppError::NotFound(format!(
                "rig {}'s server ({}) announced no --public-url: its runs cannot be reached from this edge",
                m.id, p.server
            ))
        })
}

/// The handler of both routes.
pub async fn runs(
    axum::extract::State(edge): axum::extract::State<std::sync::Arc<Edge>>,
    headers: axum::http::HeaderMap,
    uri: Uri,
) -> Response {
    let base = match base_of(&edge, &uri) {
        Ok(b) => b,
        Err(e) => return e.into_response(),
    };
    let tail = uri.path_and_query().map_or(uri.path(), |pq| pq.as_str());
    let to = format!("{base}{tail}");
    if base.starts_with("https://") {
        return match HeaderValue::from_str(&to) {
            Ok(v) => (StatusCode::TEMPORARY_REDIRECT, [(header::LOCATION, v)]).into_response(),
            Err(_) => AppError::NotFound("the rig server's --public-url is not usable".into())
                .into_response(),
        };
    }
    let auth = headers.get(header::AUTHORIZATION).cloned();
    match tokio::time::timeout(PROXY_TIMEOUT, fetch(&to, auth)).await {
        Ok(Ok(r)) => r,
        Ok(Err(why)) => bad_gateway(&to, &why),
        Err(_) => bad_gateway(
            &to,
            &format!("no answer within {} s", PROXY_TIMEOUT.as_secs()),
        ),
    }
}

fn bad_gateway(to: &str, why: &str) -> Response {
    let body = serde_json::json!({
        "error": "bad_gateway",
        "message": format!("the rig's server at {to} could not be asked: {why}"),
    });
    (StatusCode::BAD_GATEWAY, axum::Json(body)).into_response()
}

/// `GET to` over HTTP/1.1 on a connection of its own; the answer's body streamed.
async fn fetch(to: &str, auth: Option<HeaderValue>) -> Result<Response, String> {
    let uri: Uri = to.parse().map_err(|e| format!("{e}"))?;
    let authority = uri
        .authority()
        .ok_or_else(|| "no host in the --public-url".to_string())?
        .clone();
    let port = authority.port_u16().unwrap_or(80);
    let stream = tokio::net::TcpStream::connect((authority.host(), port))
        .await
        .map_err(|e| format!("connect: {e}"))?;
    let _ = stream.set_nodelay(true);
    let io = hyper_util::rt::TokioIo::new(stream);
    let (mut send, conn) = hyper::client::conn::http1::handshake(io)
        .await
        .map_err(|e| format!("handshake: {e}"))?;
    // The connection lives as long as the body is read (then it is dropped).
    tokio::spawn(conn);
    let path = uri.path_and_query().map_or("/", |pq| pq.as_str());
    let mut req = Request::get(path)
        .header(header::HOST, authority.as_str())
        .body(Body::empty())
        .map_err(|e| format!("{e}"))?;
    if let Some(a) = auth {
        req.headers_mut().insert(header::AUTHORIZATION, a);
    }
    let answer = send
        .send_request(req)
        .await
        .map_err(|e| format!("request: {e}"))?;
    let (head, body) = answer.into_parts();
    let mut out = Response::new(Body::new(body));
    *out.status_mut() = head.status;
    for h in KEPT {
        if let Some(v) = head.headers.get(&h) {
            out.headers_mut().insert(h, v.clone());
        }
    }
    Ok(out)
}
