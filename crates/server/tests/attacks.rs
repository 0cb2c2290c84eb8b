//! Regression tests for the outside attacks of issue 22, section 3 (docs/server.md, "Attacks
//! measured"): server + simulated gateway on 127.0.0.1 port 0, bounded floods from loopback
//! addresses, asserting on counts, states and close frames only.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use sea_gateway::CommandWait;
use serde_json::json;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// A TCP connection to `to` from source address `from` (any port).
async fn connect_from(from: &str, to: std::net::SocketAddr) -> tokio::net::TcpStream {
    let sock = tokio::net::TcpSocket::new_v4().unwrap();
    sock.bind(format!("{from}:0").parse().unwrap()).unwrap();
    sock.connect(to).await.unwrap()
}

/// `n` idle sockets from `from` to `to`, once the listener counted by `conns` has accepted them
/// all.
async fn idle_sockets(
    n: usize,
    from: &str,
    to: std::net::SocketAddr,
    conns: &sea_server::listen::ConnStats,
) -> Vec<tokio::net::TcpStream> {
    let before = conns.accepted();
    let mut v = Vec::new();
    for _ in 0..n {
        v.push(connect_from(from, to).await);
    }
    wait_for("idle sockets accepted", 20, || {
        conns.accepted() >= before + n as u64
    });
    v
}

/// Item 1: a flood of requests with a foreign 8 KB Origin from three addresses is counted, summed
/// up in at most a few bounded `refused_requests` lines (never one per request: the operator's
/// connection gets no flood of `log` events and keeps working), the 403s carry the security
/// headers, and the audit log stays within its budget.
#[test]
fn refused_requests_are_summed_up_not_broadcast() {
    let budget = 64 << 10;
    let srv = server(|c| c.audit_budget_bytes = budget);
    let n = 300;
    block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let evil = format!("Origin: http://evil.example/{}\r\n", "x".repeat(8 << 10));
        for i in 0..n {
            use tokio::io::{AsyncReadExt, AsyncWriteExt};
            let mut s = connect_from(&format!("127.0.0.{}", 1 + i % 3), srv.addr).await;
            let req = format!(
                "GET /api/health HTTP/1.1\r\nHost: {}\r\n{evil}Connection: close\r\n\r\n",
                srv.addr
            );
            s.write_all(req.as_bytes()).await.unwrap();
            let mut out = Vec::new();
            let _ = s.read_to_end(&mut out).await;
            let out = String::from_utf8_lossy(&out);
            assert!(out.starts_with("HTTP/1.1 403"), "{out:.100}");
            if i == 0 {
                let o = out.to_ascii_lowercase();
                for h in [
                    "content-security-policy:",
                    "x-frame-options: deny",
                    "nosniff",
                ] {
                    assert!(o.contains(h), "403 without {h}: {out:.400}");
                }
                assert!(!out.contains("xxxx"), "the refused value is not echoed");
            }
        }
        assert_eq!(srv.state.refusals().total, n as u64);
        // The operator's connection: its own reply arrives; on the way, a few summaries at most.
        let summary = op
            .until(|m| m["type"] == "log" && m["cmd"] == "refused_requests", 30)
            .await;
        let line = summary["detail"].as_str().unwrap();
        assert!(line.len() < 4096, "{} bytes", line.len());
        assert!(line.contains("127.0.0.2 x"), "{line:.200}");
        op.send_text(json!({"type":"acquire","id":77}).to_string())
            .await;
        let mut refusal_logs = 1;
        loop {
            let m = op.next().await.expect("operator still connected");
            assert_ne!(m["type"], "lagged", "{m}");
            if m["type"] == "log" && m["cmd"].as_str().is_some_and(|c| c.starts_with("refused")) {
                refusal_logs += 1;
            }
            if m["id"] == 77 {
                assert_eq!(m["type"], "ack", "{m}");
                break;
            }
        }
        assert!(
            refusal_logs <= 3,
            "{refusal_logs} refusal lines for {n} refusals"
        );
    });
    let size = |f: &str| std::fs::metadata(srv.state.cfg.runs_dir.join(f)).map_or(0, |m| m.len());
    let used = size("audit.log") + size("audit.log.1");
    eprintln!("{n} refused requests with an 8 KB Origin: audit log {used} bytes");
    assert!(used <= budget, "audit log {used} bytes over its {budget}");
}

/// Item 2 (a): wrong UI hellos from the gateway's own address throttle that address for UI
/// tokens, never the gateway (its token has its own throttle).
#[test]
fn wrong_ui_hellos_do_not_throttle_the_gateway() {
    let _s = serial();
    let srv = server(|_| {});
    block_on(async {
        for i in 0..10 {
            let mut c = Ui {
                ws: Ui::raw(&srv.ui_url()).await,
                id: 0,
                next_cmd: 0,
            };
            c.send_text(
                json!({"type":"hello","protocol":1,"token":format!("guess-{i}")}).to_string(),
            )
            .await;
            let r = c.until(|_| true, 10).await;
            assert!(
                r["code"] == "unauthorized" || r["code"] == "rate_limited",
                "{r}"
            );
        }
    });
    assert!(
        srv.state.auth.lock().unwrap().throttled > 0,
        "the UI throttle held"
    );
    let gw = gateway(&srv, &short_fig4(), CommandWait::Lockstep);
    assert!(status(&srv).gateway.authenticated);
    gw.shutdown();
}

/// Item 2 (b, d): idle sockets filling the gateway's address's share, or every slot of the main
/// listener (reserve included) from two other addresses, are evicted for the gateway (and an
/// operator); once authenticated it is never evicted itself.
#[test]
fn idle_sockets_are_evicted_for_the_gateway() {
    let _s = serial();
    let srv = server(|c| {
        c.max_connections = 6;
        c.gateway_reserve = 2;
        c.max_connections_per_ip = 4;
    });
    let conns = &srv.state.conns;
    let e = short_fig4();
    block_on(async {
        // (b) the gateway's address is at its share.
        let held = idle_sockets(4, "127.0.0.1", srv.addr, conns).await;
        assert_eq!(conns.open.load(Relaxed), 4);
        let gw = gateway(&srv, &e, CommandWait::Lockstep);
        gw.shutdown();
        drop(held);
        wait_for("gateway gone", 20, || !status(&srv).gateway.connected);
        // (d) every slot taken, from two other addresses.
        let mut held = idle_sockets(4, "127.0.0.2", srv.addr, conns).await;
        held.extend(idle_sockets(4, "127.0.0.3", srv.addr, conns).await);
        assert_eq!(
            conns.open.load(Relaxed),
            8,
            "every slot, the reserve included"
        );
        let gw = gateway(&srv, &e, CommandWait::Lockstep);
        // More idle sockets evict untrusted ones, never the gateway.
        let s0 = status(&srv).gateway.samples;
        let more = idle_sockets(8, "127.0.0.4", srv.addr, conns).await;
        wait_for("samples keep coming", 20, || {
            status(&srv).gateway.samples > s0 + 200
        });
        assert!(status(&srv).gateway.connected);
        assert!(conns.evicted.load(Relaxed) >= 8, "{:?}", conns.evicted);
        // Every slot still taken: an operator gets in too, in an evicted socket's place.
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        gw.shutdown();
        drop((held, more));
    });
}

/// Item 2 (c): idle sockets holding every slot of `--gateway-addr` are evicted for the gateway.
#[test]
fn idle_sockets_on_the_gateway_port_are_evicted() {
    let _s = serial();
    let srv = server(|c| c.gateway_addr = Some("127.0.0.1:0".parse().unwrap()));
    let port = srv.gateway_addr.unwrap();
    block_on(async {
        let held = idle_sockets(4, "127.0.0.1", port, &srv.state.gateway_conns).await;
        assert_eq!(srv.state.gateway_conns.open.load(Relaxed), 4, "every slot");
        let mut cfg = sea_gateway::GatewayConfig::new(&format!("ws://{port}/ws/gateway"));
        cfg.token = srv.gateway_token.clone();
        cfg.reconnect = false;
        cfg.command_wait = CommandWait::Lockstep;
        let rig = sea_gateway::SimRig::from_experiment(&short_fig4(), 0.01).unwrap();
        let gw = sea_gateway::spawn(cfg, Box::new(rig)).unwrap();
        wait_for("gateway on its own port", 20, || {
            status(&srv).gateway.samples > 10
        });
        gw.shutdown();
        drop(held);
    });
}

/// The close frame that ends `ws` (its code and reason), skipping other messages.
async fn close_of(ws: &mut Ws, secs: u64) -> Option<(u16, String)> {
    let f = async {
        while let Some(m) = ws.next().await {
            match m {
                Ok(Message::Close(Some(f))) => {
                    return Some((u16::from(f.code), f.reason.to_string()))
                }
                Ok(Message::Close(None)) | Err(_) => return None,
                Ok(_) => {}
            }
        }
        None
    };
    tokio::time::timeout(Duration::from_secs(secs), f)
        .await
        .expect("no close within the time")
}

/// A Foxglove client on `srv` with `token`.
async fn foxglove(srv: &sea_server::ServerHandle, token: Option<&str>) -> Ws {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let q = token.map_or(String::new(), |t| format!("?token={t}"));
    let mut req = format!("ws://{}/ws/foxglove{q}", srv.addr)
        .into_client_request()
        .unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    tokio_tungstenite::connect_async(req).await.unwrap().0
}

fn signed(srv: &sea_server::ServerHandle, valid_s: u64) -> (String, String) {
    let now = sea_server::unix_ms() / 1000;
    let c = sea_server::tokens::Claims {
        role: sea_protocol::ui::Role::Viewer,
        name: "fox".into(),
        nbf: now.saturating_sub(1),
        exp: now + valid_s,
        jti: sea_server::tokens::random_hex(),
        group: None,
        scope: None,
    };
    let secret = srv.state.cfg.token_secret.clone().unwrap();
    (sea_server::tokens::issue(&secret, &c), c.jti)
}

/// Item 4: a Foxglove viewer whose signed token is revoked, or expires, is dropped within about
/// a second, with close code 1008 and the reason; the core counts it while it is connected.
#[test]
fn foxglove_viewers_are_dropped_on_revocation_and_expiry() {
    let srv = server(|c| {
        c.token_secret = Some(b"0123456789abcdef0123".to_vec());
        c.viewer_token = Some("viewer-secret".into());
    });
    block_on(async {
        let (t, jti) = signed(&srv, 3600);
        let mut fox = foxglove(&srv, Some(&t)).await;
        wait_for("counted", 20, || status(&srv).viewers == 1);
        std::fs::write(srv.state.revoked_path(), format!("{jti}\n")).unwrap();
        let (code, why) = close_of(&mut fox, 30).await.expect("a close frame");
        assert_eq!((code, why.as_str()), (1008, "signed token revoked"));

        // Valid for 2 s from now (whole seconds): dropped at expiry by the once-a-second check.
        let (t, _) = signed(&srv, 2);
        let mut fox = foxglove(&srv, Some(&t)).await;
        let (code, why) = close_of(&mut fox, 30).await.expect("a close frame");
        assert_eq!((code, why.as_str()), (1008, "signed token expired"));
        wait_for("unlisted", 20, || status(&srv).viewers == 0);
    });
}

/// Item 5: a client flooding subscribe frames is refused past the rate and then closed (1008);
/// a frame over the size limit is closed with 1009; a client that stops reading is dropped and its
/// connection released.
#[test]
fn foxglove_inbound_is_bounded_and_a_stopped_reader_is_released() {
    let _s = serial();
    let srv = server(|_| {});
    block_on(async {
        let mut fox = foxglove(&srv, None).await;
        let sub = json!({"op":"subscribe","subscriptions":[{"id":1,"channelId":3}]}).to_string();
        for _ in 0..400 {
            if fox.send(Message::Text(sub.clone().into())).await.is_err() {
                break;
            }
        }
        let (code, why) = close_of(&mut fox, 30).await.expect("a close frame");
        assert_eq!(code, 1008, "{why}");
        assert!(why.contains("frames/s"), "{why}");

        let mut fox = foxglove(&srv, None).await;
        let big = format!(
            "{{\"op\":\"subscribe\",\"pad\":\"{}\"}}",
            "x".repeat(20 << 10)
        );
        let _ = fox.send(Message::Text(big.into())).await;
        let (code, _) = close_of(&mut fox, 30).await.expect("a close frame");
        assert_eq!(code, 1009);
        wait_for("both gone", 20, || status(&srv).viewers == 0);
    });
    let gw = gateway(&srv, &short_fig4(), CommandWait::Lockstep);
    block_on(async {
        let mut fox = foxglove(&srv, None).await;
        let subs: Vec<_> = (0..16).map(|i| json!({"id":i,"channelId":1})).collect();
        fox.send(Message::Text(
            json!({"op":"subscribe","subscriptions":subs})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
        wait_for("listed", 20, || status(&srv).viewers == 1);
        // It never reads: the server drops it (send queue bounded, close bounded) ...
        wait_for("stopped reader dropped", 60, || status(&srv).viewers == 0);
        // ... and the socket is closed: what was sent is followed by the end of the stream.
        let drained = tokio::time::timeout(Duration::from_secs(60), async {
            while let Some(Ok(_)) = fox.next().await {}
        })
        .await;
        assert!(drained.is_ok(), "connection released");
    });
    gw.shutdown();
}

/// Item 7: Foxglove connections count in `max_clients`, so the operators' reserve holds against
/// them.
#[test]
fn foxglove_connections_count_in_the_client_limit() {
    let srv = server(|c| {
        c.max_clients = 4;
        c.operator_reserve = 1;
    });
    block_on(async {
        let mut held = Vec::new();
        for _ in 0..3 {
            held.push(foxglove(&srv, None).await);
        }
        wait_for("listed", 20, || status(&srv).viewers == 3);
        let mut extra = foxglove(&srv, None).await;
        let (code, why) = close_of(&mut extra, 30).await.expect("a close frame");
        assert_eq!(code, 1013, "{why}");
        assert!(why.contains("clients connected"), "{why}");
        let mut ui = Ui {
            ws: Ui::raw(&srv.ui_url()).await,
            id: 0,
            next_cmd: 0,
        };
        ui.send_text(json!({"type":"hello","protocol":1}).to_string())
            .await;
        assert_eq!(ui.until(|_| true, 10).await["code"], "busy");
        let (code, why) = close_of(&mut ui.ws, 20).await.expect("a close frame");
        assert_eq!(code, 1013, "{why}");
        assert!(why.starts_with("Busy: "), "{why}");
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        drop(held);
    });
}

/// Item 8: a 503 on a reserved slot carries the security headers; a refused hello (UI or
/// gateway), a revoked signed token, are closed with 1008 and the reason; a frame with `1e999`
/// gets its error with its `id`.
#[test]
fn refusals_carry_headers_and_closes_say_why() {
    let full = server(|c| {
        c.max_connections = 1;
        c.gateway_reserve = 1;
    });
    block_on(async {
        let _held = idle_sockets(1, "127.0.0.1", full.addr, &full.state.conns).await;
        let r = http_get(&full, "/api/health").await;
        assert!(r.starts_with("HTTP/1.1 503"), "{r:.100}");
        let o = r.to_ascii_lowercase();
        for h in [
            "content-security-policy:",
            "x-frame-options: deny",
            "nosniff",
        ] {
            assert!(o.contains(h), "503 without {h}: {r:.400}");
        }
    });
    full.stop();
    let srv = server(|c| c.token_secret = Some(b"0123456789abcdef0123".to_vec()));
    block_on(async {
        let mut c = Ui::raw(&srv.ui_url()).await;
        c.send(Message::Text(
            json!({"type":"hello","protocol":1,"token":"wrong-token"})
                .to_string()
                .into(),
        ))
        .await
        .unwrap();
        let (code, why) = close_of(&mut c, 20).await.expect("a close frame");
        assert_eq!(code, 1008);
        assert!(why.contains("wrong or missing token"), "{why}");

        let mut g = Ui::raw(&srv.gateway_url()).await;
        let hello = json!({"type":"hello","protocol":1,"token":"wrong-token","rig":{"name":"x",
            "kind":"sim","motor_counts_per_rev":8192,"link_counts_per_rev":4096,"ts_s":0.0005,
            "torque_limit_nm":0.2,"watchdog_s":0.01}});
        g.send(Message::Text(hello.to_string().into()))
            .await
            .unwrap();
        let (code, why) = close_of(&mut g, 20).await.expect("a close frame");
        assert_eq!(code, 1008);
        assert!(why.contains("gateway token"), "{why}");

        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.send_text(
            r#"{"type":"start_run","id":5,"experiment":{"duration_s":1e999}}"#.to_string(),
        )
        .await;
        let r = op.until(|m| m["type"] == "error", 20).await;
        assert_eq!(r["id"], 5, "{r}");

        let (t, jti) = signed(&srv, 3600);
        let mut v = Ui::connect(&srv.ui_url(), Some(&t), "v").await;
        std::fs::write(srv.state.revoked_path(), format!("{jti}\n")).unwrap();
        let (code, why) = close_of(&mut v.ws, 30).await.expect("a close frame");
        assert_eq!((code, why.as_str()), (1008, "signed token revoked"));
    });
}

/// Item 2: an anonymous viewer, and a Foxglove client with a made-up token (an open lab lets it
/// watch), hold no trusted slot: with every slot taken the gateway evicts them (close 1013), the
/// operator (a real credential) stays.
#[test]
fn anonymous_connections_make_room_and_operators_stay() {
    let _s = serial();
    let srv = server(|c| {
        c.max_connections = 3;
        c.gateway_reserve = 0;
    });
    block_on(async {
        let mut viewer = Ui::connect(&srv.ui_url(), None, "anon").await;
        let mut fox = foxglove(&srv, Some("made-up")).await;
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        assert_eq!(srv.state.conns.open.load(Relaxed), 3, "every slot");
        let gw = gateway(&srv, &short_fig4(), CommandWait::Lockstep);
        let (code, why) = close_of(&mut viewer.ws, 20).await.expect("a close frame");
        assert_eq!(code, 1013, "{why}");
        assert!(why.starts_with("evicted"), "{why}");
        // One more socket: the Foxglove client goes next, never the operator or the gateway.
        let _more = idle_sockets(1, "127.0.0.2", srv.addr, &srv.state.conns).await;
        let (code, _) = close_of(&mut fox, 20).await.expect("a close frame");
        assert_eq!(code, 1013);
        op.ok(json!({"type":"acquire"})).await;
        assert!(status(&srv).gateway.connected);
        gw.shutdown();
    });
}
