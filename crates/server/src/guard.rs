//! Who may talk to the server at all: the `Host` and `Origin` checks (DNS rebinding, foreign
//! pages; refusals are counted per source and summed up in the log, [`crate::refusals`]), the
//! throttle on failed authentications (per peer IP and for all peers together), and the security
//! headers of every response, refusals included (Content-Security-Policy, nosniff, no framing, no
//! referrer).

use crate::state::AppState;
use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sea_protocol::{ErrorCode, ProtoError};
use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The page's Content-Security-Policy, sent on every response. What the page needs and no more:
/// its own scripts, styles, workers and fetches (`'self'`; the Rig tab's WebSocket is same-origin,
/// which `'self'` covers for `ws:`/`wss:`), `'wasm-unsafe-eval'` to compile sea-core's WebAssembly
/// (no `'unsafe-eval'`, no `'unsafe-inline'`: the page has no inline scripts, style attributes or
/// `<style>` elements; styles set through the CSSOM are not restricted), `data:` and `blob:` images
/// (the favicon `data:,`, PNG export). No plugins, no `<base>`, no framing by any page.
/// web/e2e/server.js (the static server of the other browser tests) sends the same string.
pub const CSP: &str = "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'; \
style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; worker-src 'self'; \
object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Failed authentications a peer may make at once (the bucket's size).
pub const AUTH_BURST: f64 = 5.0;
/// ... and how fast it refills: one try per this.
pub const AUTH_REFILL: Duration = Duration::from_secs(10);
/// Failed authentications all peers together may make at once (the global bucket's size): an
/// attacker rotating source addresses (all of 127.0.0.0/8 reach a loopback server) is held to
/// [`AUTH_GLOBAL_REFILL`] too.
pub const AUTH_GLOBAL_BURST: f64 = 50.0;
/// ... and how fast it refills: one try per this (5 a second).
pub const AUTH_GLOBAL_REFILL: Duration = Duration::from_millis(200);
/// Peers tracked at most (the fullest buckets are forgotten first).
const MAX_PEERS: usize = 4096;

/// The host part of a `Host` header value (`name`, `1.2.3.4`, `[::1]`), without the port.
fn host_name(h: &str) -> &str {
    if let Some(rest) = h.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("");
    }
    h.rsplit_once(':').map_or(h, |(n, _)| n)
}

/// True if `host` (a `Host` header value) names this server: an IP literal (DNS rebinding needs a
/// name), `localhost`, or one of `allowed` (names, compared without the port, case-insensitive).
pub fn host_ok(host: &str, allowed: &[String]) -> bool {
    let name = host_name(host);
    name.parse::<IpAddr>().is_ok()
        || name.eq_ignore_ascii_case("localhost")
        || allowed.iter().any(|a| a.eq_ignore_ascii_case(name))
}

/// True if a request from a page at `origin` may use the server reached as `host`: same origin
/// (`http://HOST` or `https://HOST`), or one of `allowed` (exact, e.g. `https://lab.example.org`).
pub fn origin_ok(origin: &str, host: &str, allowed: &[String]) -> bool {
    let same = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .is_some_and(|o| o.eq_ignore_ascii_case(host));
    same || allowed.iter().any(|a| a == origin)
}

fn header(h: &HeaderMap, name: header::HeaderName) -> Option<&str> {
    h.get(name).and_then(|v| v.to_str().ok())
}

/// Middleware on every route: `Host` must name this server and `Origin`, when a browser sends
/// one, must be this server's (or configured) — else `403`, logged. Adds the security headers.
pub async fn check_request(State(s): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let h = req.headers();
    let host = header(h, header::HOST).unwrap_or("");
    let refusal = if !host_ok(host, &s.cfg.allowed_hosts) {
        Some(format!("Host {host:?} is not this server"))
    } else {
        header(h, header::ORIGIN)
            .filter(|o| !origin_ok(o, host, &s.cfg.allowed_origins))
            .map(|o| format!("Origin {o:?} may not use this server"))
    };
    let mut res = match refusal {
        Some(why) => {
            // Counted, and summed up in the log once per interval: never a line per request.
            s.refusals().record(peer_of(&req).map(|p| p.ip()), &why);
            (
                StatusCode::FORBIDDEN,
                "this server refuses the request's Host or Origin\n",
            )
                .into_response()
        }
        None => next.run(req).await,
    };
    secure_headers(res.headers_mut());
    res
}

/// Adds the security headers (those already set are kept).
pub fn secure_headers(h: &mut HeaderMap) {
    for (k, v) in [
        (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        (header::X_FRAME_OPTIONS, "DENY"),
        (header::REFERRER_POLICY, "no-referrer"),
        (header::CONTENT_SECURITY_POLICY, CSP),
    ] {
        h.entry(k).or_insert(HeaderValue::from_static(v));
    }
}

/// The peer address the accept loop recorded.
pub fn peer_of(req: &Request) -> Option<SocketAddr> {
    req.extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|ConnectInfo(a)| *a)
}

/// Failed authentications of one credential (the UI and REST tokens; the gateway token has its
/// own): a token bucket per peer IP and one for all peers together.
#[derive(Debug, Default)]
pub struct AuthThrottle {
    peers: HashMap<IpAddr, (f64, Instant)>,
    global: Option<(f64, Instant)>,
    /// Attempts refused because their peer's bucket, or the global one, was empty.
    pub throttled: u64,
    /// Failed authentications.
    pub failed: u64,
}

/// Refills `b` (tokens, last update) at one token per `refill` up to `burst`.
fn refill(b: &mut (f64, Instant), now: Instant, burst: f64, refill: Duration) {
    let dt = now.saturating_duration_since(b.1).as_secs_f64();
    b.0 = (b.0 + dt / refill.as_secs_f64()).min(burst);
    b.1 = now;
}

impl AuthThrottle {
    fn tokens(&mut self, ip: IpAddr, now: Instant) -> &mut (f64, Instant) {
        let e = self.peers.entry(ip).or_insert((AUTH_BURST, now));
        refill(e, now, AUTH_BURST, AUTH_REFILL);
        e
    }

    fn global(&mut self, now: Instant) -> &mut (f64, Instant) {
        let g = self.global.get_or_insert((AUTH_GLOBAL_BURST, now));
        refill(g, now, AUTH_GLOBAL_BURST, AUTH_GLOBAL_REFILL);
        g
    }

    /// `Err(rate_limited)` if `ip` failed too often lately, or, for an attempt that presents a
    /// token (`guess`), all peers together did (checked before the token is).
    pub fn check(
        &mut self,
        ip: Option<IpAddr>,
        now: Instant,
        guess: bool,
    ) -> Result<(), ProtoError> {
        if let Some(ip) = ip.filter(|ip| self.tokens(*ip, now).0 < 1.0) {
            self.throttled += 1;
            return Err(ProtoError::new(
                ErrorCode::RateLimited,
                format!(
                    "too many failed authentications from {ip}: wait {} s",
                    AUTH_REFILL.as_secs()
                ),
            ));
        }
        if guess && self.global(now).0 < 1.0 {
            self.throttled += 1;
            return Err(ProtoError::new(
                ErrorCode::RateLimited,
                "too many failed authentications from all addresses: wait a second",
            ));
        }
        Ok(())
    }

    /// `ip` failed to authenticate; `guess`: it presented a (wrong) token, which costs the global
    /// bucket too (a missing token guesses nothing, so it cannot lock everyone out).
    pub fn failed(&mut self, ip: Option<IpAddr>, now: Instant, guess: bool) {
        self.failed += 1;
        if guess {
            let g = self.global(now);
            g.0 = (g.0 - 1.0).max(0.0);
        }
        let Some(ip) = ip else { return };
        let t = self.tokens(ip, now);
        t.0 = (t.0 - 1.0).max(0.0);
        if self.peers.len() > MAX_PEERS {
            self.peers.retain(|_, (t, _)| *t < AUTH_BURST);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_origins_and_the_throttle() {
        let none: Vec<String> = Vec::new();
        let lab = vec!["lab.example.org".to_string()];
        for (h, want) in [
            ("127.0.0.1:8080", true),
            ("[::1]:8080", true),
            ("localhost:8080", true),
            ("10.0.0.5", true),
            ("evil.example:8080", false),
            ("", false),
        ] {
            assert_eq!(host_ok(h, &none), want, "{h}");
        }
        assert!(host_ok("LAB.example.org", &lab));
        assert!(origin_ok("http://127.0.0.1:8080", "127.0.0.1:8080", &none));
        assert!(!origin_ok("http://evil.example", "127.0.0.1:8080", &none));
        assert!(!origin_ok("http://127.0.0.1:9999", "127.0.0.1:8080", &none));
        let o = vec!["https://lab.example.org".to_string()];
        assert!(origin_ok("https://lab.example.org", "127.0.0.1:8080", &o));

        let (mut t, now) = (AuthThrottle::default(), Instant::now());
        let ip: IpAddr = "127.0.0.1".parse().unwrap();
        for _ in 0..AUTH_BURST as usize {
            assert!(t.check(Some(ip), now, true).is_ok());
            t.failed(Some(ip), now, true);
        }
        assert_eq!(
            t.check(Some(ip), now, true).unwrap_err().code,
            ErrorCode::RateLimited
        );
        assert!(t
            .check(Some("127.0.0.2".parse().unwrap()), now, true)
            .is_ok());
        assert!(
            t.check(Some(ip), now + AUTH_REFILL, true).is_ok(),
            "refilled"
        );
    }

    /// Guesses rotating over 127.0.0.0/8 (one per address, so no peer's bucket empties) meet
    /// the global bucket: 50 at once, then 5 a second, on an injected clock.
    #[test]
    fn guesses_from_rotating_addresses_meet_the_global_throttle() {
        let (mut t, t0) = (AuthThrottle::default(), Instant::now());
        let addr = |i: u32| {
            Some(IpAddr::from([
                127,
                (i >> 16) as u8,
                (i >> 8) as u8,
                i as u8,
            ]))
        };
        let mut allowed = 0;
        // 84 guesses a second for 10 s (what the review measured), each from a new address.
        for i in 0..840u32 {
            let now = t0 + Duration::from_secs_f64(f64::from(i) / 84.0);
            if t.check(addr(i), now, true).is_ok() {
                allowed += 1;
                t.failed(addr(i), now, true);
            }
        }
        // 50 (the burst) + 5/s over the 10 s, and not one more.
        assert!((95..=101).contains(&allowed), "{allowed} guesses allowed");
        let last = t0 + Duration::from_secs_f64(839.0 / 84.0);
        let e = t.check(addr(9999), last, true).unwrap_err();
        assert!(e.message.contains("all addresses"), "{}", e.message);
        // Attempts without a token guess nothing: they neither meet nor drain the global bucket.
        assert!(t.check(addr(10_000), last, false).is_ok());
        let mut fresh = AuthThrottle::default();
        for i in 0..1000 {
            fresh.failed(addr(i), t0, false);
        }
        assert!(fresh.check(addr(5000), t0, true).is_ok());
    }

    #[test]
    fn the_e2e_static_server_sends_the_same_csp() {
        let js = include_str!("../../../web/e2e/server.js");
        // `const CSP =` and the string, on one line or (as the formatter breaks it) the next.
        let assigned = js
            .split_once("const CSP =")
            .map(|(_, rest)| rest.trim_start());
        assert!(
            assigned.is_some_and(|v| v.starts_with(&format!("\"{CSP}\";"))),
            "web/e2e/server.js must send guard::CSP"
        );
        for d in [
            "frame-ancestors 'none'",
            "object-src 'none'",
            "base-uri 'none'",
        ] {
            assert!(CSP.contains(d), "{d}");
        }
        assert!(!CSP.contains("unsafe-inline") && !CSP.contains("'unsafe-eval'"));
    }
}
