//! The accept loop: HTTP/1 with a header-read timeout (slowloris), a connection limit below the
//! process's file-descriptor limit, and a few connections held in reserve for the gateway, so a
//! flood of idle connections can neither exhaust the descriptors nor keep the rig out.
//!
//! Every accepted socket is counted for as long as it lives (a WebSocket keeps its count after the
//! upgrade), in total and per peer IP, and carries a [`Ticket`] that its handler marks trusted
//! once the connection has authenticated (a gateway with its token, a UI or Foxglove client with
//! a token). When a new socket finds its peer at `max_per_ip`, or every slot taken (the reserve
//! included), the oldest untrusted socket (of that peer, or of anyone) is evicted to make room
//! ([`victim`]) and the new one is served in its place; only if every socket is trusted is the
//! new one closed at once. So idle or
//! half-open sockets, from any address and in any number, cannot keep an authenticating gateway
//! (or operator) out, and cannot exhaust the descriptors. Up to `max_connections` sockets are
//! served normally; the next `gateway_reserve` ones may only open `/ws/gateway` (anything else
//! gets `503`). For a gateway path no client can crowd, give the gateway its own listener
//! (`sea-server --gateway-addr`), served by the same loop with only `/ws/gateway` on it.
//!
//! With TLS ([`crate::tls`]) each socket first completes its handshake, within the header-read
//! timeout, and is then served the same way.

use axum::extract::ConnectInfo;
use axum::http::{Request, Response, StatusCode};
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::{BTreeMap, HashMap};
use std::net::IpAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;

/// Connection counters (for the status and the tests).
#[derive(Debug, Default)]
pub struct ConnStats {
    /// Sockets open now.
    pub open: AtomicUsize,
    /// Sockets closed at once because every slot, the reserve included, was taken.
    pub refused: AtomicU64,
    /// Requests refused with 503 on a reserved (gateway-only) slot.
    pub reserved_refused: AtomicU64,
    /// Sockets closed at once because their peer had `max_per_ip` open.
    pub per_ip_refused: AtomicU64,
    /// Untrusted sockets evicted to make room for a new one.
    pub evicted: AtomicU64,
    per_ip: std::sync::Mutex<HashMap<IpAddr, usize>>,
    live: std::sync::Mutex<BTreeMap<u64, (IpAddr, Ticket)>>,
    next_id: AtomicU64,
}

impl ConnStats {
    fn per_ip(&self) -> std::sync::MutexGuard<'_, HashMap<IpAddr, usize>> {
        self.per_ip.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Sockets accepted so far (served, evicted or closed at once).
    pub fn accepted(&self) -> u64 {
        self.next_id.load(Relaxed)
    }

    fn live(&self) -> std::sync::MutexGuard<'_, BTreeMap<u64, (IpAddr, Ticket)>> {
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Evicts the oldest untrusted socket (of `ip` if given); false if there is none.
    fn evict_for(&self, ip: Option<IpAddr>) -> bool {
        let live = self.live();
        let view = live.iter().map(|(id, (a, t))| (*id, *a, t.trusted()));
        match victim(view, ip).and_then(|id| live.get(&id)) {
            Some((_, t)) => {
                t.evict();
                self.evicted.fetch_add(1, Relaxed);
                true
            }
            None => false,
        }
    }
}

/// The socket to evict for a newcomer: the oldest (lowest id) one that is not trusted and not
/// already evicted, of peer `ip` if given. `live`: `(id, peer, trusted_or_evicted)` in id order.
pub fn victim(
    live: impl IntoIterator<Item = (u64, IpAddr, bool)>,
    ip: Option<IpAddr>,
) -> Option<u64> {
    live.into_iter()
        .find(|(_, a, trusted)| !trusted && ip.is_none_or(|ip| ip == *a))
        .map(|(id, _, _)| id)
}

/// A connection's standing with the accept loop, in each request's extensions: its handler marks
/// it trusted once it authenticated, and it is told when it is evicted.
#[derive(Debug, Clone, Default)]
pub struct Ticket(Arc<TicketInner>);

#[derive(Debug, Default)]
struct TicketInner {
    trusted: AtomicBool,
    evicted: AtomicBool,
    wake: tokio::sync::Notify,
}

impl Ticket {
    /// The connection authenticated: it is never evicted for a newcomer.
    pub fn trust(&self) {
        if !self.0.evicted.load(Relaxed) {
            self.0.trusted.store(true, Relaxed);
        }
    }

    /// Trusted, or already evicted (either way not a candidate).
    fn trusted(&self) -> bool {
        self.0.trusted.load(Relaxed) || self.0.evicted.load(Relaxed)
    }

    fn evict(&self) {
        self.0.evicted.store(true, Relaxed);
        self.0.wake.notify_waiters();
    }

    /// Resolves once the connection was evicted (never, if it is not).
    pub async fn evicted(&self) {
        loop {
            let n = self.0.wake.notified();
            if self.0.evicted.load(Relaxed) {
                return;
            }
            n.await;
        }
    }
}

/// The largest `max_connections` that leaves room under the soft `RLIMIT_NOFILE` (read from
/// `/proc/self/limits`; `None` where that is not available) for the runs, the log and the
/// runtime: the limit minus 64, minus the gateway reserve.
pub fn fd_budget(reserve: usize) -> Option<usize> {
    let limits = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = limits.lines().find(|l| l.starts_with("Max open files"))?;
    let soft: usize = line.split_whitespace().nth(3)?.parse().ok()?;
    Some(soft.saturating_sub(64 + reserve).max(1))
}

/// A counted socket: the count drops when the socket does.
struct Counted {
    io: TcpStream,
    ip: IpAddr,
    id: u64,
    stats: Arc<ConnStats>,
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.stats.open.fetch_sub(1, Relaxed);
        self.stats.live().remove(&self.id);
        let mut m = self.stats.per_ip();
        if let Some(n) = m.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                m.remove(&self.ip);
            }
        }
    }
}

impl AsyncRead for Counted {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_read(cx, buf)
    }
}

impl AsyncWrite for Counted {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

/// Limits of the accept loop.
#[derive(Debug, Clone, Copy)]
pub struct ListenLimits {
    /// Sockets served normally.
    pub max_connections: usize,
    /// Further sockets that may only open `/ws/gateway`.
    pub gateway_reserve: usize,
    /// Sockets one peer IP may have open.
    pub max_per_ip: usize,
    /// A request's headers must arrive within this (also the idle limit between requests).
    pub header_read_timeout: Duration,
}

/// Serves `router` on `listener` until `shutdown` resolves; over TLS if `tls` is given.
pub async fn serve(
    listener: tokio::net::TcpListener,
    router: axum::Router,
    limits: ListenLimits,
    stats: Arc<ConnStats>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    tls: Option<tokio_rustls::TlsAcceptor>,
) -> std::io::Result<()> {
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        .keep_alive(true);
    let http = Arc::new(http);
    tokio::pin!(shutdown);
    loop {
        let (sock, peer) = tokio::select! {
            r = listener.accept() => match r {
                Ok(x) => x,
                // Out of descriptors (EMFILE) or a connection reset before accept: wait a little
                // instead of spinning.
                Err(_) => {
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    continue;
                }
            },
            _ = &mut shutdown => return Ok(()),
        };
        let n = stats.open.fetch_add(1, Relaxed);
        let ip = peer.ip();
        let from_peer = {
            let mut m = stats.per_ip();
            let c = m.entry(ip).or_insert(0);
            *c += 1;
            *c
        };
        let id = stats.next_id.fetch_add(1, Relaxed);
        let io = Counted {
            io: sock,
            ip,
            id,
            stats: stats.clone(),
        };
        if from_peer > limits.max_per_ip && !stats.evict_for(Some(ip)) {
            stats.per_ip_refused.fetch_add(1, Relaxed);
            drop(io);
            continue;
        }
        let full = n >= limits.max_connections + limits.gateway_reserve;
        if full && !stats.evict_for(None) {
            stats.refused.fetch_add(1, Relaxed);
            drop(io);
            continue;
        }
        let ticket = Ticket::default();
        stats.live().insert(id, (ip, ticket.clone()));
        let _ = io.io.set_nodelay(true);
        // A socket that took an evicted one's place is served normally (an operator gets in
        // through an idle flood too); otherwise past `max_connections` only the gateway.
        let reserved = n >= limits.max_connections && !full;
        let (router, http, stats, tls) = (router.clone(), http.clone(), stats.clone(), tls.clone());
        let handshake = limits.header_read_timeout;
        tokio::spawn(async move {
            let evicted = ticket.clone();
            let svc = hyper::service::service_fn(move |mut req: Request<Incoming>| {
                let router = router.clone();
                let stats = stats.clone();
                let ticket = ticket.clone();
                async move {
                    if reserved && req.uri().path() != "/ws/gateway" {
                        stats.reserved_refused.fetch_add(1, Relaxed);
                        let mut res = Response::new(axum::body::Body::from(
                            "the server is at its connection limit\n",
                        ));
                        *res.status_mut() = StatusCode::SERVICE_UNAVAILABLE;
                        crate::guard::secure_headers(res.headers_mut());
                        return Ok::<_, std::convert::Infallible>(res);
                    }
                    req.extensions_mut().insert(ConnectInfo(peer));
                    req.extensions_mut().insert(ticket);
                    use tower::ServiceExt;
                    router.oneshot(req).await
                }
            });
            let served = async {
                match tls {
                    None => {
                        let _ = http
                            .serve_connection(TokioIo::new(io), svc)
                            .with_upgrades()
                            .await;
                    }
                    Some(tls) => {
                        // A handshake that does not finish in time is dropped like a slow header.
                        if let Ok(Ok(io)) = tokio::time::timeout(handshake, tls.accept(io)).await {
                            let _ = http
                                .serve_connection(TokioIo::new(io), svc)
                                .with_upgrades()
                                .await;
                        }
                    }
                }
            };
            // An upgraded WebSocket lives on in its handler, which watches the ticket itself.
            tokio::select! {
                _ = served => {}
                _ = evicted.evicted() => {}
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_oldest_untrusted_socket_is_evicted() {
        let a: IpAddr = "127.0.0.1".parse().unwrap();
        let b: IpAddr = "127.0.0.2".parse().unwrap();
        // (id, peer, trusted) live sockets; (for peer) -> victim
        let live = [(1, a, true), (2, b, false), (3, a, false), (4, b, false)];
        for (ip, want) in [(None, Some(2)), (Some(a), Some(3)), (Some(b), Some(2))] {
            assert_eq!(victim(live, ip), want, "{ip:?}");
        }
        let trusted = [(1, a, true), (2, b, true)];
        assert_eq!(victim(trusted, None), None);
        assert_eq!(victim([(5, b, false)], Some(a)), None);
        let t = Ticket::default();
        t.evict();
        t.trust();
        assert!(
            t.trusted(),
            "an evicted ticket is no candidate and cannot be trusted"
        );
        assert!(!t.0.trusted.load(Relaxed));
    }

    #[test]
    fn the_budget_leaves_room_under_the_fd_limit() {
        if let Some(b) = fd_budget(4) {
            let soft: usize = std::fs::read_to_string("/proc/self/limits")
                .unwrap()
                .lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3)?.parse().ok())
                .unwrap();
            assert!(b + 4 < soft, "{b} + 4 < {soft}");
        }
    }
}
