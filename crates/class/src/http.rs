//! The class's REST routes (docs/server.md lists them): JSON in and out, errors as
//! `{"error": {"code", "message"}}`, bodies at most [`BODY_LIMIT`] bytes, every input checked.
//! The server mounts [`router`] behind its own Host/Origin guard and derives the [`Caller`].
//!
//! A handler's signature says what it needs: a [`Caller`] (any signed-in user; `401` without
//! one), an `Admin` (`403` for a user without the admin scope) and a `Checked<T>` body (the
//! JSON as `T`, unknown fields refused); all three reject with the same [`ClassError`] replies
//! the handlers gave when they checked these themselves.

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{
    DefaultBodyLimit, FromRequest, FromRequestParts, Path, RawQuery, Request, State,
};
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post};
use axum::{Json, Router};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{ClassError, Status};
use crate::model::Group;
use crate::ops::{check_id, Want};
use crate::service::Service;

/// Largest request body, bytes.
pub const BODY_LIMIT: usize = 16 * 1024;

/// Who calls, as the server derives it from the request's token.
///
/// In the class routes it is also an extractor: the request's bearer header or `?token=` through
/// the router's [`Auth`], rejected as `401 unauthorized` when that names no caller.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Caller {
    /// The user's name.
    pub name: String,
    /// The user's group (its policy applies).
    pub group: String,
    /// The token has the admin scope.
    pub admin: bool,
}

/// The server's token check: the request's headers, its `?token=` (if any) and the peer's
/// address (for the server's failed-authentication throttle) to a caller; `None` for no token,
/// a bad one, a viewer's, or a peer throttled for failing too often.
pub type Auth =
    Arc<dyn Fn(&HeaderMap, Option<&str>, Option<std::net::IpAddr>) -> Option<Caller> + Send + Sync>;

#[derive(Clone)]
struct Ctx {
    svc: Arc<Service>,
    auth: Auth,
}

impl IntoResponse for ClassError {
    fn into_response(self) -> Response {
        let status = match self.status {
            Status::BadRequest => StatusCode::BAD_REQUEST,
            Status::Unauthorized => StatusCode::UNAUTHORIZED,
            Status::Forbidden => StatusCode::FORBIDDEN,
            Status::NotFound => StatusCode::NOT_FOUND,
            Status::Conflict => StatusCode::CONFLICT,
            Status::TooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            Status::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
            Status::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        };
        let body = serde_json::json!({"error": {"code": self.code, "message": self.message}});
        (status, Json(body)).into_response()
    }
}

type Answer = Result<Response, ClassError>;

fn ok<T: Serialize>(v: T) -> Answer {
    Ok(Json(v).into_response())
}

// Why not `axum::extract::Query` (serde_urlencoded, i.e. `application/x-www-form-urlencoded`)
// in place of `param`/`percent_decode`: measured with `Query::<HashMap<String, String>>`
// (axum 0.8.9) on the unit test's inputs and a few more, it differs where a token can tell:
// - `t=%ff` (not UTF-8 once decoded): Query gives `"\u{FFFD}"` (lossy), `param` gives `None`
//   (the unit test asserts `None`);
// - `token=x+y`: Query gives `"x y"` (form encoding's `+` is a space), `param` gives `"x+y"`,
//   so a static token holding a `+` would stop matching;
// - `token=a&token=b`: Query keeps the last (`"b"`), `param` the first (`"a"`);
// - `tok%65n=k`: Query decodes keys (finds `token`), `param` does not;
// - a bare `from_ms` (no `=`): Query gives `""` ("must be a whole number of ms"), `param`
//   gives `None` ("from_ms is missing").
// Same for `a=1&token=x%2By%3d&b=%zz%4` (bad escapes kept). A `Query<struct>` would also
// reject with axum's own plain-text 400, not a `ClassError`. So `param` stays.

/// The query parameter `key`, percent-decoded (`None`: absent, or not UTF-8 once decoded).
fn param(query: &Option<String>, key: &str) -> Option<String> {
    let raw = query
        .as_deref()?
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .find(|(k, _)| *k == key)?
        .1;
    percent_decode(raw)
}

fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (b[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

impl FromRequestParts<Ctx> for Caller {
    type Rejection = ClassError;

    async fn from_request_parts(parts: &mut Parts, cx: &Ctx) -> Result<Self, ClassError> {
        let query = parts.uri.query().map(str::to_owned);
        let peer = parts
            .extensions
            .get::<axum::extract::ConnectInfo<std::net::SocketAddr>>()
            .map(|c| c.0.ip());
        (cx.auth)(&parts.headers, param(&query, "token").as_deref(), peer).ok_or_else(|| {
            ClassError::new(
                Status::Unauthorized,
                "unauthorized",
                "sign in: this route needs a user's token",
            )
        })
    }
}

/// A [`Caller`] with the admin scope: `401` as for any caller, `403 forbidden` for a user's.
struct Admin(Caller);

impl FromRequestParts<Ctx> for Admin {
    type Rejection = ClassError;

    async fn from_request_parts(parts: &mut Parts, cx: &Ctx) -> Result<Self, ClassError> {
        let c = Caller::from_request_parts(parts, cx).await?;
        if c.admin {
            Ok(Admin(c))
        } else {
            Err(ClassError::new(
                Status::Forbidden,
                "forbidden",
                "this route needs an admin's token",
            ))
        }
    }
}

/// The body as `T` (unknown fields refused where `T` says so), or why not: `413 too_large`
/// past [`BODY_LIMIT`], `400 bad_request` for an unreadable body or JSON that is not a `T`.
struct Checked<T>(T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for Checked<T> {
    type Rejection = ClassError;

    async fn from_request(req: Request, state: &S) -> Result<Self, ClassError> {
        let b = Bytes::from_request(req, state).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ClassError::new(
                    Status::TooLarge,
                    "too_large",
                    format!("a body holds at most {BODY_LIMIT} bytes"),
                )
            } else {
                ClassError::bad(e.body_text())
            }
        })?;
        serde_json::from_slice(&b)
            .map(Checked)
            .map_err(|e| ClassError::bad(format!("the body: {e}")))
    }
}

/// The class routes over `svc`, callers from `auth`.
pub fn router(svc: Arc<Service>, auth: Auth) -> Router {
    Router::new()
        .route("/api/rigs", get(rigs))
        .route("/api/rigs/{id}/health", get(rig_health))
        .route("/api/queue", post(join).get(standing).delete(leave))
        .route("/api/bookings", get(bookings).post(book))
        .route("/api/bookings/{id}", delete(cancel))
        .route("/api/admin/groups", get(groups).post(put_group))
        .route("/api/admin/rigs/{id}/{action}", post(admin_rig))
        .route("/api/admin/usage", get(usage))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .with_state(Ctx { svc, auth })
}

impl Ctx {
    /// `f` on the service, on a blocking thread: a store write waits for its fsync (about
    /// 3.5 ms, docs/store.md) under the service's lock, and a lecture's joins at once must not
    /// hold up the server's async workers, which carry the rigs' loop traffic.
    async fn off_loop<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Service) -> Result<T, ClassError> + Send + 'static,
    ) -> Result<T, ClassError> {
        let svc = self.svc.clone();
        tokio::task::spawn_blocking(move || f(&svc))
            .await
            .map_err(|e| ClassError::new(Status::Internal, "internal", format!("{e}")))?
    }
}

/// Anyone who may view the server may list the rigs (the server's guard decides that).
async fn rigs(State(cx): State<Ctx>) -> Answer {
    ok(cx.svc.rigs())
}

async fn rig_health(State(cx): State<Ctx>, Path(id): Path<String>, _: Caller) -> Answer {
    ok(cx.off_loop(move |s| s.health(&id)).await?)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JoinBody {
    kind: Option<String>,
    rig: Option<String>,
}

async fn join(State(cx): State<Ctx>, c: Caller, Checked(b): Checked<JoinBody>) -> Answer {
    let want = Want::parse(b.kind, b.rig)?;
    ok(cx
        .off_loop(move |s| s.join(&c.name, &c.group, &want))
        .await?)
}

async fn standing(State(cx): State<Ctx>, c: Caller) -> Answer {
    ok(cx.svc.standing(&c.name))
}

async fn leave(State(cx): State<Ctx>, c: Caller) -> Answer {
    ok(cx.off_loop(move |s| s.leave(&c.name)).await?)
}

async fn bookings(State(cx): State<Ctx>, c: Caller) -> Answer {
    ok(cx.off_loop(move |s| s.bookings(&c.name, c.admin)).await?)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BookBody {
    kind: Option<String>,
    rig: Option<String>,
    start_ms: u64,
}

async fn book(State(cx): State<Ctx>, c: Caller, Checked(b): Checked<BookBody>) -> Answer {
    let want = Want::parse(b.kind, b.rig)?;
    ok(cx
        .off_loop(move |s| s.book(&c.name, &c.group, &want, b.start_ms))
        .await?)
}

async fn cancel(State(cx): State<Ctx>, Path(id): Path<String>, c: Caller) -> Answer {
    let id: i64 = id
        .parse()
        .map_err(|_| ClassError::bad("a booking id is a number"))?;
    ok(cx.off_loop(move |s| s.cancel(&c.name, c.admin, id)).await?)
}

async fn groups(State(cx): State<Ctx>, _: Admin) -> Answer {
    ok(cx.off_loop(|s| s.groups()).await?)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GroupBody {
    name: String,
    session_s: u64,
    bookings_per_day: u32,
    book_ahead_s: u64,
    total_hours: f64,
}

async fn put_group(
    State(cx): State<Ctx>,
    Admin(c): Admin,
    Checked(g): Checked<GroupBody>,
) -> Answer {
    let g = Group {
        name: g.name,
        session_s: g.session_s,
        bookings_per_day: g.bookings_per_day,
        book_ahead_s: g.book_ahead_s,
        total_hours: g.total_hours,
    };
    ok(cx.off_loop(move |s| s.put_group(&c.name, g)).await?)
}

async fn admin_rig(
    State(cx): State<Ctx>,
    Path((id, action)): Path<(String, String)>,
    Admin(c): Admin,
) -> Answer {
    check_id("rig", &id)?;
    let rig = id.clone();
    let done = move |what: &str| ok(serde_json::json!({"rig": rig, "done": what}));
    match action.as_str() {
        "suspend" => {
            cx.off_loop(move |s| s.suspend(&c.name, &id, true)).await?;
            done("suspended")
        }
        "resume" => {
            cx.off_loop(move |s| s.suspend(&c.name, &id, false)).await?;
            done("resumed")
        }
        "check" => {
            cx.off_loop(move |s| s.request_check(&c.name, &id)).await?;
            done("check_due")
        }
        "reference" => ok(cx.off_loop(move |s| s.make_reference(&c.name, &id)).await?),
        _ => Err(ClassError::not_found(
            "not_found",
            "admin rig actions: suspend, resume, check, reference",
        )),
    }
}

async fn usage(State(cx): State<Ctx>, _: Admin, RawQuery(q): RawQuery) -> Answer {
    let num = |key: &str| -> Result<u64, ClassError> {
        param(&q, key)
            .ok_or_else(|| ClassError::bad(format!("{key} is missing")))?
            .parse()
            .map_err(|_| ClassError::bad(format!("{key} must be a whole number of ms")))
    };
    let (from, to) = (num("from_ms")?, num("to_ms")?);
    ok(cx.off_loop(move |s| s.usage(from, to)).await?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_parameters_are_found_and_percent_decoded() {
        let q = Some("a=1&token=x%2By%3d&b=%zz%4".to_string());
        assert_eq!(param(&q, "token").as_deref(), Some("x+y="));
        assert_eq!(param(&q, "a").as_deref(), Some("1"));
        assert_eq!(
            param(&q, "b").as_deref(),
            Some("%zz%4"),
            "bad escapes kept as they are"
        );
        assert_eq!(param(&q, "c"), None);
        assert_eq!(param(&None, "a"), None);
        assert_eq!(param(&Some("t=%ff".into()), "t"), None, "not UTF-8");
    }
}
