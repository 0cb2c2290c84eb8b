//! The bus against a real `nats-server` on loopback: every message in order with its sequence
//! number, a publisher that never waits when NATS is down, reconnection after a kill and restart,
//! and credentials checked by the server.

use bytes::Bytes;
use sea_bus::{Auth, BusConfig, Feed, FeedMessage, Kind, Publisher};
use sea_test_support::nats::NatsServer;
use sea_test_support::wait_for;
use std::time::Duration;

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// The next message, or a panic naming `what` after 20 s (a bound, not a measurement).
async fn next(feed: &mut Feed, what: &str) -> FeedMessage {
    tokio::time::timeout(Duration::from_secs(20), feed.next())
        .await
        .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
        .unwrap_or_else(|| panic!("the subscription ended before {what}"))
}

fn wait_connected(p: &Publisher) {
    wait_for("the publisher to connect", 20, || p.status().connected);
}

#[test]
fn every_message_arrives_in_order_with_its_sequence_number() {
    let nats = NatsServer::start(&[]);
    rt().block_on(async {
        let mut all = Feed::connect(&nats.url(), &Auth::None, "lab", None)
            .await
            .unwrap();
        let mut one = Feed::connect(&nats.url(), &Auth::None, "lab", Some("sim.2"))
            .await
            .unwrap();
        let mut cfg = BusConfig::new(&nats.url(), "lab");
        cfg.queue = 4096;
        let p = Publisher::spawn(cfg).unwrap();
        let rigs = ["sim-1", "sim.2", "sim-3"];
        const N: u64 = 1000;
        for i in 1..=N {
            for r in rigs {
                assert!(p.publish(r, Kind::Sample, Bytes::from(format!("{r}:{i}"))));
            }
            if i % 100 == 0 {
                assert!(p.publish("sim-1", Kind::Drive, Bytes::from_static(b"{}")));
            }
        }
        let mut seen = std::collections::HashMap::<(String, Kind), u64>::new();
        for _ in 0..(N * 3 + N / 100) {
            let m = next(&mut all, "a message on the lab's subjects").await;
            let last = seen.entry((m.rig.clone(), m.kind)).or_insert(0);
            assert_eq!(
                m.seq,
                Some(*last + 1),
                "{} {:?}: a gap or a reorder",
                m.rig,
                m.kind
            );
            *last += 1;
            if m.kind == Kind::Sample {
                assert_eq!(m.payload, Bytes::from(format!("{}:{}", m.rig, *last)));
            }
        }
        for i in 1..=N {
            let m = next(&mut one, "a message of sim.2").await;
            assert_eq!(
                (m.rig.as_str(), m.kind, m.seq),
                ("sim.2", Kind::Sample, Some(i))
            );
        }
        let s = p.status();
        assert_eq!((s.published, s.dropped), (N * 3 + N / 100, 0), "{s:?}");
        assert!(s.connected);
    });
}

#[test]
fn publishing_never_waits_for_a_nats_that_is_not_there() {
    // A port nothing listens on: the publisher retries in the background.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    rt().block_on(async {
        let mut cfg = BusConfig::new(&format!("nats://127.0.0.1:{port}"), "lab");
        cfg.queue = 64;
        let p = Publisher::spawn(cfg).unwrap();
        let mut queued = 0u64;
        // Far more than the queue and the client's buffer hold: a blocking publish would hang here.
        for i in 0..20_000u64 {
            queued += u64::from(p.publish("sim-1", Kind::Sample, Bytes::from(i.to_string())));
        }
        let s = p.status();
        assert!(!s.connected, "{s:?}");
        assert_eq!(s.dropped + queued, 20_000, "{s:?}");
        assert!(
            s.dropped >= 20_000 - 64 - 4096,
            "the queue is bounded: {s:?}"
        );
    });
}

#[test]
fn a_killed_and_restarted_nats_server_is_reconnected_and_numbering_goes_on() {
    let mut nats = NatsServer::start(&[]);
    let rt = rt();
    let p = rt.block_on(async { Publisher::spawn(BusConfig::new(&nats.url(), "lab")).unwrap() });
    wait_connected(&p);
    rt.block_on(async {
        let mut feed = Feed::connect(&nats.url(), &Auth::None, "lab", None)
            .await
            .unwrap();
        for i in 1..=10u64 {
            p.publish("sim-1", Kind::Log, Bytes::from(i.to_string()));
        }
        for i in 1..=10u64 {
            assert_eq!(next(&mut feed, "a log line").await.seq, Some(i));
        }
    });
    nats.kill();
    wait_for("the publisher to see the server gone", 20, || {
        !p.status().connected
    });
    // While NATS is down, publishing returns at once (queued or dropped, never waiting).
    for i in 11..=20u64 {
        p.publish("sim-1", Kind::Log, Bytes::from(i.to_string()));
    }
    nats.restart();
    wait_connected(&p);
    rt.block_on(async {
        let mut feed = Feed::connect(&nats.url(), &Auth::None, "lab", None)
            .await
            .unwrap();
        // What was published while down may or may not have survived the client's buffer; what
        // is published now arrives, numbered after everything before it.
        let mut last = 0;
        for _ in 0..100 {
            p.publish("sim-1", Kind::Log, Bytes::from_static(b"after"));
            let m = tokio::time::timeout(Duration::from_millis(200), feed.next()).await;
            if let Ok(Some(m)) = m {
                assert!(m.seq.unwrap() > 10, "{m:?}");
                assert!(m.seq.unwrap() > last, "in order");
                last = m.seq.unwrap();
                if m.payload == Bytes::from_static(b"after") {
                    break;
                }
            }
        }
        assert!(
            last > 20,
            "messages after the restart arrived (last seq {last})"
        );
    });
    let s = p.status();
    assert!(s.disconnects >= 1 && s.connected, "{s:?}");
}

#[test]
fn the_server_checks_the_credentials_from_a_file() {
    let nats = NatsServer::start(&["--user", "rig-server", "--pass", "s3cret-for-tests"]);
    let dir = std::env::temp_dir().join(format!("sea-bus-creds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good");
    std::fs::write(&good, "user=rig-server\npassword=s3cret-for-tests\n").unwrap();
    let bad = dir.join("bad");
    std::fs::write(&bad, "user=rig-server\npassword=wrong\n").unwrap();
    let rt = rt();
    let (ok, refused) = rt.block_on(async {
        let mut ok = BusConfig::new(&nats.url(), "lab");
        ok.auth = Auth::from_file(&good).unwrap();
        let mut refused = BusConfig::new(&nats.url(), "lab");
        refused.auth = Auth::from_file(&bad).unwrap();
        (
            Publisher::spawn(ok).unwrap(),
            Publisher::spawn(refused).unwrap(),
        )
    });
    wait_connected(&ok);
    wait_for("the refusal to be reported", 20, || {
        refused
            .status()
            .last_error
            .is_some_and(|e| e.contains("uthoriz"))
    });
    assert!(!refused.status().connected);
    rt.block_on(async {
        assert!(Feed::connect(&nats.url(), &Auth::None, "lab", None)
            .await
            .is_err());
        let mut feed = Feed::connect(&nats.url(), &Auth::from_file(&good).unwrap(), "lab", None)
            .await
            .unwrap();
        ok.publish("sim-1", Kind::Run, Bytes::from_static(b"{}"));
        assert_eq!(next(&mut feed, "the run message").await.kind, Kind::Run);
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// The per-server permissions of docs/bus.md's NATS configuration: a rig server may publish its
/// own rig's subjects only (and answer requests), an edge may read everything and publish only
/// requests on `cmd` subjects.
#[test]
fn a_rig_server_may_publish_only_its_own_rigs_subjects() {
    let dir = std::env::temp_dir().join(format!("sea-bus-perm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let conf = dir.join("lab.conf");
    std::fs::write(
        &conf,
        r#"authorization {
  users = [
    { user: rig-a, password: pass-a-for-tests,
      permissions: { publish: ["sea.lab.sim-1.>"], subscribe: ["sea.lab.sim-1.cmd", "_INBOX.>"],
                     allow_responses: true } }
    { user: edge, password: pass-e-for-tests,
      permissions: { publish: ["sea.lab.*.cmd", "_INBOX.>"], subscribe: ["sea.lab.>", "_INBOX.>"] } }
  ]
}
"#,
    )
    .unwrap();
    let nats = NatsServer::start(&["-c", conf.to_str().unwrap()]);
    let user = |u: &str, p: &str| Auth::UserPassword {
        user: u.into(),
        password: p.into(),
    };
    let rt = rt();
    let (rig_a, edge_as_publisher) = rt.block_on(async {
        let mut a = BusConfig::new(&nats.url(), "lab");
        a.auth = user("rig-a", "pass-a-for-tests");
        let mut e = BusConfig::new(&nats.url(), "lab");
        e.auth = user("edge", "pass-e-for-tests");
        (Publisher::spawn(a).unwrap(), Publisher::spawn(e).unwrap())
    });
    wait_connected(&rig_a);
    wait_connected(&edge_as_publisher);
    rt.block_on(async {
        let mut feed = Feed::connect(&nats.url(), &user("edge", "pass-e-for-tests"), "lab", None)
            .await
            .unwrap();
        // Forged: rig-a for another rig, the edge for rig-a's rig. Then rig-a's own message.
        rig_a.publish(
            "sim-2",
            Kind::Sample,
            Bytes::from_static(b"forged by rig-a"),
        );
        edge_as_publisher.publish("sim-1", Kind::Sample, Bytes::from_static(b"forged by edge"));
        rig_a.publish("sim-1", Kind::Sample, Bytes::from_static(b"own"));
        let m = next(&mut feed, "rig-a's own message").await;
        assert_eq!(
            (m.rig.as_str(), m.payload),
            ("sim-1", Bytes::from_static(b"own"))
        );
        // The edges' operators' path: the edge asks on sim-1's cmd subject, rig-a answers.
        let login = |u: &str, p: &str| {
            sea_bus::async_nats::ConnectOptions::with_user_and_password(u.into(), p.into())
        };
        let rig = login("rig-a", "pass-a-for-tests")
            .connect(nats.url())
            .await
            .unwrap();
        let mut cmd = rig.subscribe("sea.lab.sim-1.cmd").await.unwrap();
        rig.flush().await.unwrap();
        let answer = tokio::spawn(async move {
            use futures_util::StreamExt;
            let m = cmd.next().await.expect("the request");
            let to = m.reply.expect("a reply subject");
            rig.publish(to, Bytes::from_static(b"answered"))
                .await
                .unwrap();
            rig.flush().await.unwrap();
        });
        let edge = login("edge", "pass-e-for-tests")
            .connect(nats.url())
            .await
            .unwrap();
        let reply = tokio::time::timeout(
            Duration::from_secs(20),
            edge.request("sea.lab.sim-1.cmd", Bytes::from_static(b"{}")),
        )
        .await
        .expect("a reply within 20 s")
        .expect("the request allowed");
        assert_eq!(reply.payload, Bytes::from_static(b"answered"));
        answer.await.unwrap();
    });
    for p in [&rig_a, &edge_as_publisher] {
        wait_for("the violation to be reported", 20, || {
            p.status()
                .last_error
                .is_some_and(|e| e.contains("ermission"))
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
}
