//! `loop-bench queue`: the class service's queue under a lecture's users, on a server whose four
//! sim rigs keep running their loops (no run: a rig between sessions holds, its gateway still
//! sends every sample and waits for its command): `--users` users with signed tokens join
//! `POST /api/queue` at once and poll `GET /api/queue` once a second; the join latency, the
//! loops' round trip meanwhile, whether the places were given first come, first served, and the
//! wait estimates.

use crate::phase::{baseline, measure_many, print};
use crate::pool::RIGS;
use crate::rig::{config, report_rig, sim_gateway, Server};
use crate::Args;
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A signed operator token for `name`, valid for an hour.
fn user_token(secret: &[u8], name: &str) -> String {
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
    sea_server::tokens::issue(secret, &c)
}

/// One REST call as `token` on a fresh connection (as a browser's would be, from loopback
/// address 127.0.0.(2 + user / 200)); the status code and JSON body.
async fn call(
    addr: SocketAddr,
    user: usize,
    method: &str,
    path: &str,
    token: &str,
    body: Option<Value>,
) -> anyhow::Result<(u16, Value)> {
    let sock = tokio::net::TcpSocket::new_v4()?;
    sock.bind(
        (
            std::net::Ipv4Addr::new(127, 0, 0, 2 + (user / 200) as u8),
            0,
        )
            .into(),
    )?;
    let mut s = tokio::time::timeout(Duration::from_secs(60), sock.connect(addr)).await??;
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    s.write_all(req.as_bytes()).await?;
    let mut out = Vec::new();
    tokio::time::timeout(Duration::from_secs(60), s.read_to_end(&mut out)).await??;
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
    Ok((code, json))
}

/// What one user saw.
struct User {
    join_code: u16,
    join_latency: Duration,
    ticket: Option<i64>,
    joined_position: Option<u64>,
    /// The server's estimated wait at the join, s.
    joined_wait_s: Option<u64>,
    polls: u64,
    poll_errors: u64,
}

/// Joins, then polls once a second until `until`.
async fn user(addr: SocketAddr, i: usize, token: String, until: Instant) -> User {
    let t0 = Instant::now();
    let joined = call(
        addr,
        i,
        "POST",
        "/api/queue",
        &token,
        Some(json!({"kind":"sim"})),
    )
    .await;
    let join_latency = t0.elapsed();
    let (join_code, v) = joined.unwrap_or((0, Value::Null));
    let mut u = User {
        join_code,
        join_latency,
        ticket: v["ticket"]["id"].as_i64(),
        joined_position: v["position"].as_u64(),
        joined_wait_s: v["wait_s"].as_u64(),
        polls: 0,
        poll_errors: 0,
    };
    while Instant::now() + Duration::from_secs(1) < until {
        tokio::time::sleep(Duration::from_secs(1)).await;
        match call(addr, i, "GET", "/api/queue", &token, None).await {
            Ok((200, _)) => u.polls += 1,
            _ => u.poll_errors += 1,
        }
    }
    u
}

fn pct(sorted: &[Duration], q: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Waits (at most 300 s) until `n` rigs are listed, each with a health verdict; their states.
fn until_checked(
    rt: &tokio::runtime::Runtime,
    addr: SocketAddr,
    token: &str,
    n: usize,
) -> anyhow::Result<Value> {
    let t0 = Instant::now();
    loop {
        let (_, rigs) = rt.block_on(call(addr, 0, "GET", "/api/rigs", token, None))?;
        let checked = rigs
            .as_array()
            .is_some_and(|a| a.len() == n && a.iter().all(|r| r["health"]["verdict"].is_string()));
        if checked {
            return Ok(rigs);
        }
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(300),
            "the rigs' health checks did not end: {rigs}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn states(rigs: &Value) -> String {
    rigs.as_array()
        .map(|a| {
            a.iter()
                .map(|r| format!("{} {}", r["id"].as_str().unwrap_or("?"), r["state"]))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default()
}

/// Runs `loop-bench queue` and prints its tables.
pub fn run(a: &Args) -> anyhow::Result<()> {
    let (secs, n) = (a.secs, a.users);
    eprintln!(
        "loop-bench queue: {secs} s per phase; {} sim rigs on a class server; {n} users join at once",
        RIGS.len()
    );
    let rt = crate::client_runtime()?;
    let mut phases = vec![baseline(secs)];
    let secret = sea_server::tokens::random_hex().into_bytes();
    let mut cfg = config("class");
    cfg.token_secret = Some(secret.clone());
    std::fs::create_dir_all(&cfg.runs_dir)?;
    cfg.database = Some(format!(
        "sqlite://{}",
        cfg.runs_dir.join("lab.sqlite").display()
    ));
    let server = Server::spawn(cfg)?;
    let addr = server.srv.addr;
    let tokens: Vec<String> = (0..n)
        .map(|i| user_token(&secret, &format!("u{i:04}")))
        .collect();
    // Reads the rigs' list; never joins.
    let probe = user_token(&secret, "bench-probe");
    // One rig at a time: each one's health check (a real-time multisine run and its fits) runs
    // alone, as on a lab's machine where the rigs came up one by one.
    let mut gws = Vec::new();
    let mut rigs = Value::Null;
    for (k, r) in RIGS.iter().enumerate() {
        gws.push(sim_gateway(&server.srv, r, a.transport)?);
        rigs = until_checked(&rt, addr, &probe, k + 1)?;
    }
    println!("rigs after their health checks: {}", states(&rigs));
    let in_service = rigs.as_array().map_or(0, |a| {
        a.iter()
            .filter(|r| r["state"] == "healthy" || r["state"] == "degraded")
            .count()
    }) as u64;
    let stats: Vec<&sea_gateway::Stats> = gws.iter().map(|g| &**g.stats()).collect();
    let named = |what: &str| -> Vec<(String, &sea_gateway::Stats)> {
        RIGS.iter()
            .zip(&stats)
            .map(|(r, s)| (format!("{what}: {r}"), *s))
            .collect()
    };
    phases.extend(measure_many(&named("class server, no user"), secs, || {}));
    let reference = phases[1].clone();
    let mut users = Vec::new();
    let during = || {
        let until = Instant::now() + Duration::from_secs_f64(secs);
        users = rt.block_on(futures_util::future::join_all(
            tokens
                .iter()
                .enumerate()
                .map(|(i, t)| rt.spawn(user(addr, i, t.clone(), until))),
        ));
    };
    let what = format!("{n} users join at once, then poll 1/s");
    phases.extend(measure_many(&named(&what), secs, during));
    let users: Vec<User> = users.into_iter().collect::<Result<_, _>>()?;
    print(&phases, Some(&reference));
    println!();
    report_joins(&users);
    let finals = rt.block_on(futures_util::future::join_all(
        tokens
            .iter()
            .enumerate()
            .map(|(i, t)| call(addr, i, "GET", "/api/queue", t, None)),
    ));
    let finals: Vec<Value> = finals
        .into_iter()
        .map(|r| r.map(|(_, v)| v).unwrap_or(Value::Null))
        .collect();
    report_order(&users, &finals);
    report_waits(&users, &finals, in_service);
    let (_, rigs) = rt.block_on(call(addr, 0, "GET", "/api/rigs", &probe, None))?;
    println!("rigs at the end: {}", states(&rigs));
    for r in RIGS {
        report_rig(&server.srv, r, false);
    }
    for g in gws {
        g.shutdown();
    }
    server.stop();
    Ok(())
}

fn report_joins(users: &[User]) {
    let ok = users.iter().filter(|u| u.join_code == 200).count();
    let mut lat: Vec<Duration> = users.iter().map(|u| u.join_latency).collect();
    lat.sort();
    let (polls, errors): (u64, u64) = users
        .iter()
        .fold((0, 0), |s, u| (s.0 + u.polls, s.1 + u.poll_errors));
    println!(
        "joins: {ok} of {} answered 200; latency (connect to last byte) p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; polls answered 200: {polls}, failed: {errors}",
        users.len(),
        pct(&lat, 0.5).as_secs_f64() * 1e3,
        pct(&lat, 0.99).as_secs_f64() * 1e3,
        lat.last().copied().unwrap_or_default().as_secs_f64() * 1e3,
    );
}

/// First come, first served, and consistent: distinct tickets; each join's position is its
/// ticket's rank less the places already handed a rig; at the end the waiting places are
/// exactly 1..W in ticket order, every user is waiting or was served, and every user served
/// (bound, or bound and gone) holds an earlier ticket than every user still waiting.
fn report_order(users: &[User], finals: &[Value]) {
    let mut tickets: Vec<(i64, usize)> = users
        .iter()
        .enumerate()
        .filter_map(|(i, u)| u.ticket.map(|t| (t, i)))
        .collect();
    tickets.sort();
    let distinct = {
        let mut t: Vec<i64> = tickets.iter().map(|t| t.0).collect();
        t.dedup();
        t.len()
    };
    let rank_ok = tickets
        .iter()
        .enumerate()
        .filter(|(rank, (_, i))| {
            users[*i]
                .joined_position
                .is_some_and(|p| p <= *rank as u64 + 1 && p >= 1)
        })
        .count();
    let exact = tickets
        .iter()
        .enumerate()
        .filter(|(rank, (_, i))| users[*i].joined_position == Some(*rank as u64 + 1))
        .count();
    let mut join_positions: Vec<u64> = users.iter().filter_map(|u| u.joined_position).collect();
    join_positions.sort();
    let n_joined = join_positions.len();
    join_positions.dedup();
    let once = join_positions.len() == n_joined
        && join_positions
            .iter()
            .enumerate()
            .all(|(k, p)| *p == k as u64 + 1);
    let state = |i: usize| finals[i]["state"].as_str().unwrap_or("?").to_string();
    let waiting: Vec<(i64, u64)> = tickets
        .iter()
        .filter(|(_, i)| state(*i) == "waiting")
        .map(|(t, i)| (*t, finals[*i]["position"].as_u64().unwrap_or(0)))
        .collect();
    let in_order = waiting
        .iter()
        .enumerate()
        .all(|(k, (_, p))| *p == k as u64 + 1);
    let served: Vec<i64> = tickets
        .iter()
        .filter(|(_, i)| state(*i) != "waiting")
        .map(|(t, _)| *t)
        .collect();
    let bound = tickets.iter().filter(|(_, i)| state(*i) == "bound").count();
    let first_come = match (served.iter().max(), waiting.first()) {
        (Some(s), Some((w, _))) => s < w,
        _ => true,
    };
    let queue_len: Vec<u64> = finals
        .iter()
        .filter_map(|f| f["queue_len"].as_u64())
        .collect();
    let len_agrees = queue_len.iter().all(|l| *l == waiting.len() as u64);
    // A join's position is its ticket's rank less the places handed a rig before it: never
    // more places than were handed out in all.
    let shift_ok = tickets.iter().enumerate().all(|(rank, (_, i))| {
        users[*i].joined_position.is_some_and(|p| {
            p >= 1 && rank as u64 + 1 - p.min(rank as u64 + 1) <= served.len() as u64
        })
    });
    println!(
        "order: {} tickets, {distinct} distinct; join positions: {} distinct, 1..{n_joined} each exactly once: {once} (a place handed a rig between two joins repeats a position); {exact} equal their ticket's rank, {rank_ok} at or before it, every one at most {} (the places handed a rig) before it: {shift_ok}",
        tickets.len(),
        join_positions.len(),
        served.len()
    );
    let mut end_positions: Vec<u64> = waiting.iter().map(|w| w.1).collect();
    end_positions.sort();
    let end_once = end_positions
        .iter()
        .enumerate()
        .all(|(k, p)| *p == k as u64 + 1);
    println!(
        "at the end: {} waiting, positions 1..{} each exactly once: {end_once}, in ticket (acknowledgement) order: {in_order}; {bound} bound, {} served and gone; every served ticket earlier than every waiting one: {first_come}; queue_len = waiting in every answer: {len_agrees}; users accounted for: {} of {}",
        waiting.len(),
        waiting.len(),
        served.len() - bound,
        waiting.len() + served.len(),
        users.len()
    );
    // A place only moves up (places ahead bound or left): a waiting user now behind the place
    // the join acknowledged was overtaken by a later join.
    let moved_back: Vec<String> = tickets
        .iter()
        .filter(|(_, i)| state(*i) == "waiting")
        .filter_map(|(t, i)| {
            let (j, e) = (users[*i].joined_position?, finals[*i]["position"].as_u64()?);
            (e > j).then(|| {
                format!(
                    "ticket {t} (joined_ms {}): joined at {j}, now {e}",
                    finals[*i]["ticket"]["joined_ms"]
                )
            })
        })
        .collect();
    println!(
        "waiting users now behind the place their join was acknowledged with: {}{}",
        moved_back.len(),
        if moved_back.is_empty() {
            String::new()
        } else {
            format!(
                " (e.g. {}: the queue orders by joined_ms, read before the service's lock, then id)",
                moved_back[..moved_back.len().min(3)].join("; ")
            )
        }
    );
}

/// The class service's default session, s (sea-class's `default_session_s`).
const SESSION_S: u64 = 600;

/// The wait estimates at the join and at the end, next to what 10-min sessions give on the `r`
/// rigs in service: with them all free at the join, place p waits (p - 1) div r sessions; with
/// them all just handed out, ceil(p / r) sessions.
fn report_waits(users: &[User], finals: &[Value], r: u64) {
    let rigs = RIGS.len() as u64;
    let free = |p: u64| p.saturating_sub(1) / r.max(1) * SESSION_S;
    let naive = |p: u64| p.div_ceil(r.max(1)) * SESSION_S;
    let mut joined: Vec<(u64, u64)> = users
        .iter()
        .filter_map(|u| u.joined_position.zip(u.joined_wait_s))
        .collect();
    joined.sort();
    let mut at_end: Vec<(u64, u64)> = finals
        .iter()
        .filter(|f| f["state"] == "waiting")
        .filter_map(|f| f["position"].as_u64().zip(f["wait_s"].as_u64()))
        .collect();
    at_end.sort();
    let no_estimate = users
        .iter()
        .filter(|u| u.joined_position.is_some() && u.joined_wait_s.is_none())
        .count();
    println!();
    println!("wait estimates ({r} of {rigs} rigs in service after their checks, {SESSION_S} s sessions; the server's estimate leaves out show-up time, health checks and early ends):");
    println!();
    println!("| place | estimate at the join | estimate at the end | (p-1) div {r} x {SESSION_S} s (rigs free) | ceil(p/{r}) x {SESSION_S} s (rigs just handed out) |");
    println!("|---|---|---|---|---|");
    let n = joined.len().max(at_end.len()) as u64;
    let mut places: Vec<u64> = [
        1,
        2,
        rigs,
        rigs + 1,
        2 * rigs + 1,
        n / 2,
        n.saturating_sub(1),
        n,
    ]
    .into_iter()
    .filter(|p| (1..=n).contains(p))
    .collect();
    places.sort();
    places.dedup();
    let find = |v: &[(u64, u64)], p: u64| {
        v.iter()
            .find(|(q, _)| *q == p)
            .map_or("-".to_string(), |(_, w)| {
                format!("{w} s ({:.2} h)", *w as f64 / 3600.0)
            })
    };
    for p in places {
        let h = |s: u64| format!("{s} s ({:.2} h)", s as f64 / 3600.0);
        println!(
            "| {p} | {} | {} | {} | {} |",
            find(&joined, p),
            find(&at_end, p),
            h(free(p)),
            h(naive(p))
        );
    }
    println!();
    println!("joins answered without an estimate (no rig in service): {no_estimate}");
}
