//! Regression tests for the attacks of the hardening review (docs/server.md, "Attacks measured"):
//! server + simulated gateway on 127.0.0.1 port 0, bounded in count and time, asserting on counts
//! and states only.

mod common;

use common::*;
use sea_gateway::CommandWait;
use serde_json::json;
use std::sync::mpsc;
use std::time::Duration;

/// Item 1: with the log's writer blocked for good, and then failing on every write, the loop
/// keeps answering, the operator's commands are acknowledged, and nothing panics.
#[test]
fn a_blocked_or_closed_log_never_stops_the_loop() {
    let _s = serial();
    let (_release, rx) = mpsc::channel::<()>();
    for target in [
        sea_server::logging::LogTarget::new(sea_server::logging::StuckWriter(rx)),
        sea_server::logging::LogTarget::new(sea_server::logging::ClosedWriter),
    ] {
        let srv = server(move |c| {
            c.log_stderr = true;
            c.log_target = Some(target);
        });
        let e = short_fig4();
        let gw = gateway(&srv, &e, CommandWait::Lockstep);
        block_on(async {
            let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
            // Every command is logged (80: within the 100-command burst of the rate limit).
            for _ in 0..80 {
                op.ok(json!({"type":"acquire"})).await;
            }
            let s0 = status(&srv).gateway.samples;
            wait_for("samples keep arriving", 30, || {
                status(&srv).gateway.samples > s0 + 1000
            });
            op.ok(json!({"type":"release"})).await;
            assert!(http_get(&srv, "/api/status").await.contains("\"drive\""));
        });
        let (written, _, _) = srv.state.rig().logger().counts();
        assert_eq!(written, 0, "the log never got a line out");
        gw.shutdown();
    }
}

/// Item 2: 30 viewers flood forbidden commands; each refusal goes to its viewer only (counted in
/// the status, summed up in the audit log), none reaches the operator, whose own command is
/// answered.
#[test]
fn viewer_refusals_go_to_that_viewer_only() {
    let srv = server(|_| {});
    let (viewers, per) = (30usize, 60usize);
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let mut tasks = Vec::new();
        for i in 0..viewers {
            let url = srv.ui_url();
            tasks.push(tokio::spawn(async move {
                let mut v = Ui::connect(&url, None, &format!("v{i}")).await;
                let mut forbidden = 0;
                for _ in 0..per {
                    let r = v.cmd(json!({"type":"arm"})).await;
                    assert_eq!(r["code"], "forbidden", "{r}");
                    forbidden += 1;
                }
                forbidden
            }));
        }
        let mut total = 0;
        for t in tasks {
            total += t.await.unwrap();
        }
        assert_eq!(total, viewers * per);
        assert_eq!(status(&srv).viewer_refusals, total as u64);
        // The operator's next event is its own reply: nothing of the flood was queued for it.
        op.send_text(json!({"type":"acquire","id":1}).to_string())
            .await;
        loop {
            let m = op.next().await.expect("operator still connected");
            assert!(
                m["type"] != "log"
                    || m["who"]
                        .as_str()
                        .is_some_and(|w| w.starts_with("op#") || w == "server"),
                "a viewer's refusal reached the operator: {m}"
            );
            if m["id"] == json!(1) {
                assert_eq!(m["type"], "ack");
                break;
            }
        }
    });
    // The audit log has the operator's line and at most a summary, not one line per refusal.
    let t0 = std::time::Instant::now();
    let audit = srv.state.cfg.runs_dir.join("audit.log");
    while !audit.exists() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let lines = std::fs::read_to_string(&audit).unwrap_or_default();
    eprintln!(
        "viewer flood: {} refusals answered to their viewers, {} audit lines, none to the operator",
        viewers * per,
        lines.lines().count()
    );
    assert!(
        lines.lines().count() < 10,
        "{} audit lines",
        lines.lines().count()
    );
    for l in lines.lines() {
        let v: serde_json::Value = serde_json::from_str(l).expect("audit lines are JSON");
        assert!(v["who"].is_string() && v["cmd"].is_string(), "{l}");
    }
}

/// Resident memory of this process (the in-process server's), bytes.
fn rss() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// Item 3: with a viewer token configured every route that shows lab data needs it (header or
/// query), and run files are streamed: four parallel downloads of a 256 MiB CSV, each read only
/// to its first 64 KiB, do not bring the file into memory.
#[test]
fn rest_needs_the_viewer_token_and_downloads_stream() {
    // A rig recorded before (offline now): its directory and identity, then the server.
    let mut dir = std::path::PathBuf::new();
    let srv = server(|c| {
        c.viewer_token = Some("viewer-secret".into());
        dir = c.runs_dir.join("sim-fig4");
        std::fs::create_dir_all(&dir).unwrap();
        let info = serde_json::to_string(&sea_test_support::rig_info("sim-fig4")).unwrap();
        std::fs::write(dir.join(sea_server::pool::IDENTITY_FILE), info).unwrap();
    });
    let id = "20260101-000000-big";
    let f = std::fs::File::create(dir.join(format!("{id}.csv"))).unwrap();
    f.set_len(256 << 20).unwrap(); // sparse: no disk used
    std::fs::write(dir.join(format!("{id}.json")), "{}").unwrap();
    block_on(async {
        for path in [
            "/api/status".to_string(),
            "/api/runs".into(),
            format!("/api/runs/{id}.json"),
        ] {
            let no = http_get(&srv, &path).await;
            assert!(no.starts_with("HTTP/1.1 401"), "{path}: {no:.200}");
            if path == "/api/runs" {
                // (Five failures from one address and it is throttled: see
                // origin_host_and_token_guessing.)
                let bad = http_get_with(&srv, &path, "Authorization: Bearer nope\r\n").await;
                assert!(bad.starts_with("HTTP/1.1 401"), "{path}: {bad:.200}");
            }
            for ok in [
                http_get_with(&srv, &path, "Authorization: Bearer viewer-secret\r\n").await,
                http_get_with(
                    &srv,
                    &path,
                    &format!("Authorization: Bearer {}\r\n", srv.operator_token),
                )
                .await,
                http_get(&srv, &format!("{path}?token=viewer-secret")).await,
            ] {
                assert!(ok.starts_with("HTTP/1.1 200"), "{path}: {ok:.200}");
            }
        }
        assert!(http_get(&srv, "/api/health")
            .await
            .starts_with("HTTP/1.1 200"));

        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let before = rss();
        let mut held = Vec::new();
        for _ in 0..4 {
            let mut s = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
            let req = format!(
                "GET /api/runs/{id}.csv?token=viewer-secret HTTP/1.1\r\nHost: {}\r\n\r\n",
                srv.addr
            );
            s.write_all(req.as_bytes()).await.unwrap();
            let mut buf = vec![0u8; 64 << 10];
            let mut got = 0;
            while got < buf.len() {
                let n = s.read(&mut buf[got..]).await.unwrap();
                assert!(n > 0, "closed early");
                got += n;
            }
            let head = String::from_utf8_lossy(&buf[..200]).to_string();
            assert!(head.starts_with("HTTP/1.1 200"), "{head}");
            assert!(
                head.to_ascii_lowercase()
                    .contains("content-length: 268435456"),
                "{head}"
            );
            held.push(s);
        }
        let grown = rss().saturating_sub(before);
        eprintln!(
            "downloads: 4 held of a 256 MiB CSV, RSS grew {} KiB",
            grown >> 10
        );
        assert!(
            grown < 64 << 20,
            "server memory grew by {} MiB for 4 held downloads of 256 MiB",
            grown >> 20
        );
        drop(held);
    });
}

/// A raw gateway hello for `name` with `token`.
fn gateway_hello(name: &str, token: Option<&str>) -> String {
    json!({"type":"hello","protocol":1,"token":token,"rig":{"name":name,"kind":"sim",
        "motor_counts_per_rev":8192,"link_counts_per_rev":4096,"ts_s":0.0005,
        "torque_limit_nm":0.2,"watchdog_s":0.01}})
    .to_string()
}

/// Item 4: the default server requires a gateway token; a gateway that says hello and then
/// sends no measurement is dropped, so the real one gets the slot; the operator sees the
/// gateway's identity (session, peer) before `arm`, and `arm` pinned to another session is
/// refused.
#[test]
fn rogue_gateways_cannot_hold_the_rig() {
    let _s = serial();
    // 1.5 s (2 s by default): short enough for the test, and the real gateway connected below
    // must not be taken for a silent one when this VM stalls for a few hundred ms.
    let srv = server(|c| c.gateway_silence = Duration::from_millis(1500));
    let token = srv
        .gateway_token
        .clone()
        .expect("a gateway token by default");
    block_on(async {
        // No token: refused.
        let mut rogue = Ui {
            ws: Ui::raw(&srv.gateway_url()).await,
            id: 0,
            next_cmd: 0,
        };
        rogue.send_text(gateway_hello("sim-fig4", None)).await;
        assert_eq!(rogue.until(|_| true, 10).await["code"], "unauthorized");
        // With the token but silent: welcomed, then dropped.
        let mut silent = Ui {
            ws: Ui::raw(&srv.gateway_url()).await,
            id: 0,
            next_cmd: 0,
        };
        silent
            .send_text(gateway_hello("sim-fig4", Some(&token)))
            .await;
        assert_eq!(silent.until(|_| true, 10).await["type"], "welcome");
        let dropped = silent.until(|m| m["type"] == "error", 20).await;
        assert_eq!(dropped["code"], "busy", "{dropped}");
        assert!(silent.next().await.is_none(), "closed");
    });
    wait_for("slot freed", 20, || !status(&srv).gateway.connected);
    let e = short_fig4();
    let gw = gateway(&srv, &e, CommandWait::Lockstep);
    let st = status(&srv).gateway;
    let session = st.session.clone().unwrap();
    assert!(st.authenticated);
    assert!(
        st.peer
            .as_deref()
            .is_some_and(|p| p.starts_with("127.0.0.1:")),
        "{st:?}"
    );
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        let r = op.cmd(json!({"type":"arm","session":"g999"})).await;
        assert_eq!(r["code"], "invalid_state", "{r}");
        let r = op.ok(json!({"type":"arm","session":session})).await;
        let m = r["message"].as_str().unwrap();
        assert!(m.contains(&session) && m.contains("127.0.0.1:"), "{m}");
        op.ok(json!({"type":"disable"})).await;
    });
    gw.shutdown();
}

/// Reads until the server closes the socket (EOF or reset); false if it is still open after
/// `secs`.
async fn closed_by_server(s: &mut tokio::net::TcpStream, secs: u64) -> bool {
    use tokio::io::AsyncReadExt;
    let mut buf = [0u8; 4096];
    let f = async {
        loop {
            match s.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .is_ok()
}

/// `GET path` from source address `from`.
async fn http_get_from(srv: &sea_server::ServerHandle, from: &str, path: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.bind(format!("{from}:0").parse().unwrap()).unwrap();
    let mut s = sock.connect(srv.addr).await.unwrap();
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
        srv.addr
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out).await;
    String::from_utf8_lossy(&out).into_owned()
}

/// Item 5: a slowloris connection is closed at the header-read timeout; one peer holding idle
/// connections gets only its share (past it, its oldest idle ones are evicted), REST from another
/// address still answers, and the gateway reaches its own port.
#[test]
fn slowloris_and_idle_floods_are_bounded() {
    let _s = serial();
    let srv = server(|c| {
        c.header_read_timeout = Duration::from_millis(500);
        c.max_connections = 40;
        c.max_connections_per_ip = 20;
        c.gateway_addr = Some("127.0.0.1:0".parse().unwrap());
    });
    block_on(async {
        use tokio::io::AsyncWriteExt;
        let mut slow = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
        slow.write_all(b"GET /api/health HTTP/1.1\r\nHo")
            .await
            .unwrap();
        assert!(closed_by_server(&mut slow, 20).await, "slowloris held");

        let mut idle = Vec::new();
        for _ in 0..60 {
            idle.push(tokio::net::TcpStream::connect(srv.addr).await.unwrap());
        }
        // Past its share, each new socket of the peer evicts its oldest idle one.
        wait_for("per-peer evictions", 20, || {
            srv.state
                .conns
                .evicted
                .load(std::sync::atomic::Ordering::Relaxed)
                >= 40
        });
        let rest = http_get_from(&srv, "127.0.0.2", "/api/health").await;
        assert!(rest.starts_with("HTTP/1.1 200"), "{rest:.200}");
        let e = short_fig4();
        let mut cfg = sea_gateway::GatewayConfig::new(&format!(
            "ws://{}/ws/gateway",
            srv.gateway_addr.unwrap()
        ));
        cfg.token = srv.gateway_token.clone();
        cfg.reconnect = false;
        cfg.command_wait = CommandWait::Lockstep;
        let rig = sea_gateway::SimRig::from_experiment(&e, 0.01).unwrap();
        let gw = sea_gateway::spawn(cfg, Box::new(rig)).unwrap();
        wait_for("gateway on its own port", 20, || {
            status(&srv).gateway.samples > 10
        });
        // The idle ones are closed too, at the header-read timeout.
        for s in idle.iter_mut() {
            assert!(closed_by_server(s, 20).await, "idle connection held");
        }
        eprintln!(
            "idle flood: 60 sockets from one IP, {} evicted (per-IP 20), the rest cut at the \
             500 ms header timeout; REST from 127.0.0.2 and the gateway port served",
            srv.state
                .conns
                .evicted
                .load(std::sync::atomic::Ordering::Relaxed)
        );
        gw.shutdown();
    });
}

/// Item 5: with every normal slot held, REST gets 503 on a reserved slot and the gateway still
/// connects through one.
#[test]
fn the_gateway_has_reserved_slots() {
    let _s = serial();
    let srv = server(|c| {
        c.max_connections = 6;
        c.gateway_reserve = 2;
    });
    block_on(async {
        let mut held = Vec::new();
        for _ in 0..6 {
            held.push(tokio::net::TcpStream::connect(srv.addr).await.unwrap());
        }
        wait_for("slots taken", 20, || {
            srv.state
                .conns
                .open
                .load(std::sync::atomic::Ordering::Relaxed)
                >= 6
        });
        let r = http_get(&srv, "/api/health").await;
        assert!(r.starts_with("HTTP/1.1 503"), "{r:.200}");
        let e = short_fig4();
        let gw = gateway(&srv, &e, CommandWait::Lockstep);
        gw.shutdown();
        drop(held);
    });
}

/// Item 6: viewers filling the client limit leave the operators' reserve free.
#[test]
fn viewers_cannot_lock_operators_out() {
    let srv = server(|c| {
        c.max_clients = 10;
        c.operator_reserve = 2;
    });
    block_on(async {
        let mut viewers = Vec::new();
        for i in 0..8 {
            viewers.push(Ui::connect(&srv.ui_url(), None, &format!("v{i}")).await);
        }
        let mut extra = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 0,
        };
        extra
            .send_text(json!({"type":"hello","protocol":1}).to_string())
            .await;
        assert_eq!(extra.until(|_| true, 10).await["code"], "busy");
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        let _op2 = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op2").await;
        assert_eq!(status(&srv).viewers, 10);
    });
}

/// A `/ws/ui` hello with `token` from source address `from`; the first reply.
async fn hello_from(srv: &sea_server::ServerHandle, from: &str, token: &str) -> serde_json::Value {
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.bind(format!("{from}:0").parse().unwrap()).unwrap();
    let stream = tokio_tungstenite::MaybeTlsStream::Plain(sock.connect(srv.addr).await.unwrap());
    let (ws, _) = tokio_tungstenite::client_async(srv.ui_url(), stream)
        .await
        .unwrap();
    let mut c = Ui {
        ws,
        id: 0,
        next_cmd: 0,
    };
    c.send_text(json!({"type":"hello","protocol":1,"token":token}).to_string())
        .await;
    c.until(|_| true, 10).await
}

/// Item 7: a foreign Origin or Host is refused with 403 (the operator token does not help);
/// token guessing from one address is throttled after 5 failures (even the right token is then
/// refused from there, not from another address), and each failure is in the audit log.
#[test]
fn origin_host_and_token_guessing() {
    let srv = server(|c| c.viewer_token = Some("viewer-secret".into()));
    block_on(async {
        use tokio_tungstenite::tungstenite::client::IntoClientRequest;
        let mut req = srv.ui_url().into_client_request().unwrap();
        req.headers_mut()
            .insert("Origin", "http://evil.example".parse().unwrap());
        let r = tokio_tungstenite::connect_async(req).await;
        assert!(
            matches!(&r, Err(tokio_tungstenite::tungstenite::Error::Http(res)) if res.status() == 403),
            "{r:?}"
        );
        let mut req = srv.ui_url().into_client_request().unwrap();
        let own = format!("http://{}", srv.addr);
        req.headers_mut().insert("Origin", own.parse().unwrap());
        assert!(
            tokio_tungstenite::connect_async(req).await.is_ok(),
            "own origin"
        );
        let r = http_get_with(&srv, "/api/health", "").await;
        assert!(r.starts_with("HTTP/1.1 200"), "{r:.100}");
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let mut s = tokio::net::TcpStream::connect(srv.addr).await.unwrap();
        s.write_all(b"GET /api/health HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n")
            .await
            .unwrap();
        let mut out = String::new();
        let _ = s.read_to_string(&mut out).await;
        assert!(out.starts_with("HTTP/1.1 403"), "{out:.100}");

        let mut codes = Vec::new();
        for i in 0..20 {
            let r = hello_from(&srv, "127.0.0.1", &format!("guess-{i}")).await;
            codes.push(r["code"].as_str().unwrap_or("").to_string());
        }
        let unauthorized = codes.iter().filter(|c| *c == "unauthorized").count();
        eprintln!(
            "token guessing: 20 tries from one address: {unauthorized} unauthorized, {} rate_limited",
            codes.len() - unauthorized
        );
        assert_eq!(unauthorized, 5, "{codes:?}");
        assert!(codes[5..].iter().all(|c| c == "rate_limited"), "{codes:?}");
        let r = hello_from(&srv, "127.0.0.1", &srv.operator_token).await;
        assert_eq!(r["code"], "rate_limited", "{r}");
        let r = hello_from(&srv, "127.0.0.2", &srv.operator_token).await;
        assert_eq!(r["type"], "welcome", "{r}");
    });
    let audit = srv.state.cfg.runs_dir.join("audit.log");
    wait_for("auth failures in the audit log", 20, || {
        std::fs::read_to_string(&audit)
            .unwrap_or_default()
            .matches("auth_failed")
            .count()
            >= 5
    });
}

/// Item 11: names are unique and free of bidi/invisible characters; an oversized frame gets a
/// 1009 close frame; the placeholder page shows no path; every response has the security
/// headers.
#[test]
fn names_frames_headers() {
    let srv = server(|_| {});
    block_on(async {
        let a = Ui::connect(&srv.ui_url(), None, "alice").await;
        let mut b = Ui::raw(&srv.ui_url()).await;
        use futures_util::{SinkExt, StreamExt};
        use tokio_tungstenite::tungstenite::Message;
        b.send(Message::Text(
            json!({"type":"hello","protocol":1,"name":"Alice"})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
        let mut b = Ui {
            ws: b,
            id: 0,
            next_cmd: 1,
        };
        let w = b.until(|m| m["type"] == "welcome", 10).await;
        assert_eq!(w["name"], "Alice (2)");
        drop(a);
        let mut c = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 1,
        };
        c.send_text(json!({"type":"hello","protocol":1,"name":"admin\u{202E}nimda"}).to_string())
            .await;
        assert_eq!(c.until(|_| true, 10).await["code"], "out_of_range");

        let mut big = Ui::raw(&srv.ui_url()).await;
        big.send(Message::Text(
            json!({"type":"hello","protocol":1}).to_string().into(),
        ))
        .await
        .unwrap();
        let pad = "x".repeat(sea_protocol::MAX_TRANSPORT_FRAME + 10);
        let _ = big.send(Message::Text(pad.into())).await;
        let mut code = None;
        while let Ok(Some(m)) = tokio::time::timeout(Duration::from_secs(20), big.next()).await {
            match m {
                Ok(Message::Close(f)) => {
                    code = f.map(|f| u16::from(f.code));
                    break;
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        assert_eq!(code, Some(1009));

        let page = http_get(&srv, "/").await;
        assert!(page.contains("not built"), "{page:.300}");
        let dir = srv.state.cfg.runs_dir.display().to_string();
        assert!(!page.contains(&dir), "the page shows a path");
        let low = page.to_ascii_lowercase();
        for h in [
            "x-content-type-options: nosniff",
            "x-frame-options: deny",
            "referrer-policy: no-referrer",
        ] {
            assert!(low.contains(h), "{h} missing: {page:.600}");
        }
    });
}

/// Item 11: 200 viewers connecting and leaving, three times: the server's memory after the third
/// round is within 16 MiB of the first (a leak per connection would grow each round).
#[test]
fn viewers_leave_no_memory_behind() {
    let srv = server(|_| {});
    let mut after = Vec::new();
    for _ in 0..3 {
        block_on(async {
            let mut vs = Vec::new();
            for i in 0..200 {
                vs.push(Ui::connect(&srv.ui_url(), None, &format!("v{i}")).await);
            }
            drop(vs);
        });
        wait_for("viewers gone", 30, || status(&srv).viewers == 0);
        after.push(rss());
    }
    eprintln!(
        "RSS after each round of 200 viewers: {} MiB",
        after
            .iter()
            .map(|b| (b >> 20).to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert!(after[2] < after[0] + (16 << 20), "{after:?}");
}

/// Per-user signed tokens: the holder's name comes from the token, roles are honoured, an
/// expired token is refused, a revoked one drops its connection within a second and is refused
/// after; the static operator token keeps working.
#[test]
fn signed_tokens_name_expire_and_revoke() {
    use sea_server::tokens::{issue, Claims};
    let secret = b"a secret of more than 16 bytes".to_vec();
    let s2 = secret.clone();
    let srv = server(move |c| {
        c.token_secret = Some(s2);
        c.viewer_token = Some("viewer-secret".into());
    });
    let now = sea_server::unix_ms() / 1000;
    let tok = |role, name: &str, nbf: u64, exp: u64, jti: &str| {
        issue(
            &secret,
            &Claims {
                role,
                name: name.into(),
                nbf,
                exp,
                jti: jti.into(),
                group: None,
                scope: None,
            },
        )
    };
    use sea_protocol::ui::Role;
    let alice = tok(Role::Operator, "alice", now - 10, now + 3600, "a1");
    let bob = tok(Role::Viewer, "bob", now - 10, now + 3600, "b1");
    let old = tok(Role::Operator, "carol", now - 100, now - 10, "c1");
    block_on(async {
        let mut a = Ui::connect(&srv.ui_url(), Some(&alice), "mallory").await;
        a.ok(json!({"type":"acquire"})).await;
        let holder = status(&srv).control.holder.unwrap();
        assert_eq!(
            holder.name, "alice",
            "the name is the token's, not the declared one"
        );
        let mut b = Ui::connect(&srv.ui_url(), Some(&bob), "bob").await;
        assert_eq!(b.cmd(json!({"type":"arm"})).await["code"], "forbidden");
        let mut c = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 0,
        };
        c.send_text(json!({"type":"hello","protocol":1,"token":old}).to_string())
            .await;
        let r = c.until(|_| true, 10).await;
        assert_eq!(r["code"], "unauthorized");
        assert!(r["message"].as_str().unwrap().contains("expired"), "{r}");
        let r = http_get(&srv, &format!("/api/status?token={bob}")).await;
        assert!(r.starts_with("HTTP/1.1 200"), "{r:.100}");

        // Revoke alice: her connection is told and closed.
        std::fs::create_dir_all(&srv.state.cfg.runs_dir).unwrap();
        std::fs::write(srv.state.cfg.runs_dir.join("revoked.txt"), "a1\n").unwrap();
        let m = a
            .until(|m| m["type"] == "error" && m["code"] == "unauthorized", 20)
            .await;
        assert!(m["message"].as_str().unwrap().contains("revoked"), "{m}");
        let closed = tokio::time::timeout(Duration::from_secs(20), async {
            while a.next().await.is_some() {}
        })
        .await;
        assert!(closed.is_ok(), "revoked connection not closed");
        let mut again = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 0,
        };
        again
            .send_text(json!({"type":"hello","protocol":1,"token":alice}).to_string())
            .await;
        let r = again.until(|_| true, 10).await;
        assert!(r["message"].as_str().unwrap().contains("revoked"), "{r}");
        // Bob (another token) is still there; the static operator token still works.
        b.ok(json!({"type":"ping"})).await;
        let mut o = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        o.ok(json!({"type":"acquire"})).await;
    });
}
