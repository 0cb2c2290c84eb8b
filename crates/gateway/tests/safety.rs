//! The gateway's own safety against a misbehaving server on 127.0.0.1: torque clamped to the
//! rig's limit, late commands discarded, a torque held for at most one sample, the watchdog
//! switching the rig off when commands stop. Asserts on counts only.

use futures_util::{SinkExt, StreamExt};
use sea_gateway::{spawn, Counts, GatewayConfig, Rig, RigError, SimRig, Transport};
use sea_protocol::gateway::{RigInfo, RunInfo};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// A sim rig that records what the gateway does to it: the largest torque written, when each
/// torque was written; and whose next encoder read fails once `fail` is set.
#[derive(Default, Clone)]
struct Probe {
    max_abs_bits: Arc<AtomicU64>,
    fail: Arc<std::sync::atomic::AtomicBool>,
    writes: Arc<std::sync::Mutex<Vec<(Instant, f64)>>>,
}

struct ProbeRig {
    inner: SimRig,
    probe: Probe,
}

impl Probe {
    fn rig(&self, name: &str) -> Box<dyn Rig> {
        let plant = sea_core::plant::PlantConfig::default();
        Box::new(ProbeRig {
            inner: SimRig::new(&plant, name, 5e-4, 0.2, 0.01).unwrap(),
            probe: self.clone(),
        })
    }
}

impl Rig for ProbeRig {
    fn info(&self) -> RigInfo {
        self.inner.info()
    }
    fn read_counts(&mut self, seq: u64) -> Result<Counts, RigError> {
        if self.probe.fail.swap(false, Relaxed) {
            return Err(RigError::Lost("injected encoder read error".into()));
        }
        self.inner.read_counts(seq)
    }
    fn write_torque(&mut self, t: f64) -> Result<(), RigError> {
        let m = f64::from_bits(self.probe.max_abs_bits.load(Relaxed)).max(t.abs());
        self.probe.max_abs_bits.store(m.to_bits(), Relaxed);
        if let Ok(mut w) = self.probe.writes.lock() {
            if w.len() < 100_000 {
                w.push((Instant::now(), t));
            }
        }
        self.inner.write_torque(t)
    }
    fn enable(&mut self) -> Result<(), RigError> {
        self.inner.enable()
    }
    fn disable(&mut self) -> Result<(), RigError> {
        self.inner.disable()
    }
    fn run(&mut self, info: &RunInfo) {
        self.inner.run(info)
    }
    fn overrun(&self) -> sea_gateway::Overrun {
        self.inner.overrun()
    }
}

/// Runs `server` (a fake sea-server) on its own thread and runtime on 127.0.0.1 port 0; its
/// `/ws/gateway` URL and the thread.
fn fake_server<T, F>(
    server: impl FnOnce(tokio::net::TcpListener) -> F + Send + 'static,
) -> (String, std::thread::JoinHandle<T>)
where
    T: Send + 'static,
    F: std::future::Future<Output = T>,
{
    let std_listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    std_listener.set_nonblocking(true).unwrap();
    let url = format!("ws://{}/ws/gateway", std_listener.local_addr().unwrap());
    let thread = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            server(tokio::net::TcpListener::from_std(std_listener).unwrap()).await
        })
    });
    (url, thread)
}

/// Accepts one gateway, reads its hello and welcomes it.
async fn welcomed(
    listener: tokio::net::TcpListener,
) -> tokio_tungstenite::WebSocketStream<tokio::net::TcpStream> {
    let (stream, _) = listener.accept().await.unwrap();
    stream.set_nodelay(true).unwrap();
    let mut ws = tokio_tungstenite::accept_async(stream).await.unwrap();
    let _hello = ws.next().await;
    let welcome = r#"{"type":"welcome","protocol":1,"session":"x","server":"fake"}"#;
    ws.send(Message::Text(welcome.into())).await.unwrap();
    ws
}

/// Phase A (100 samples): commands of 5 N m (over the 0.2 N m limit). Phase B (100): commands
/// for the wrong sample, past or future. Phase C: silence on an open connection.
async fn bad_server(listener: tokio::net::TcpListener) {
    let mut ws = welcomed(listener).await;
    let mut n = 0u64;
    while let Some(Ok(m)) = ws.next().await {
        let Message::Text(t) = m else { continue };
        let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
        let seq = v["seq"].as_u64().unwrap();
        n += 1;
        let reply = match n {
            0..=100 => format!(r#"{{"type":"cmd","seq":{seq},"torque_nm":5.0,"enable":true}}"#),
            // Half of them answer a past sample, half a future one (far enough ahead that
            // the gateway never reaches it while the command is in flight): neither applies.
            101..=200 => format!(
                r#"{{"type":"cmd","seq":{},"torque_nm":0.1,"enable":true}}"#,
                if n.is_multiple_of(2) {
                    seq + 1000
                } else {
                    seq - 1
                }
            ),
            _ => continue,
        };
        if ws.send(Message::Text(reply.into())).await.is_err() {
            return;
        }
    }
}

#[test]
fn gateway_protects_the_rig_from_a_bad_server() {
    for transport in [Transport::Direct, Transport::Threaded] {
        protects(transport);
    }
}

fn protects(transport: Transport) {
    let (url, server) = fake_server(bad_server);
    let probe = Probe::default();
    let max_abs = probe.max_abs_bits.clone();
    let mut cfg = GatewayConfig::new(&url);
    cfg.reconnect = false;
    cfg.transport = transport;
    let g = spawn(cfg, probe.rig("spy")).unwrap();
    let st = g.stats().clone();
    let t0 = Instant::now();
    // Wait for all 200 commands to be either applied or discarded (not for 100 stale ones: a
    // stall that makes some of phase A's commands stale would end that wait while phase B's
    // last commands are still in flight), and for the watchdog.
    let settled = |st: &sea_gateway::Stats| {
        st.watchdog_trips.load(Relaxed) > 0
            && st.stale_cmds.load(Relaxed) >= 100
            && st.cmds.load(Relaxed) + st.stale_cmds.load(Relaxed) >= 200
    };
    while !settled(&st) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "timed out; stats {st:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let s0 = st.samples.load(Relaxed);
    while st.samples.load(Relaxed) < s0 + 50 {
        assert!(t0.elapsed() < Duration::from_secs(60), "pacing stopped");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Phase A's commands count unless one came back after its sample (a stall): then it is
    // stale too. Phase B's never count. The server sends no more than 200.
    let (cmds, stale) = (st.cmds.load(Relaxed), st.stale_cmds.load(Relaxed));
    assert!(
        cmds <= 100 && cmds > 0,
        "only commands for the right sample are applied: {cmds}"
    );
    assert_eq!(
        cmds + stale,
        200,
        "every command is either applied or discarded as stale"
    );
    assert_eq!(
        f64::from_bits(max_abs.load(Relaxed)),
        0.2,
        "clamped to the rig's limit"
    );
    assert!(
        st.max_unconfirmed_nonzero.load(Relaxed) <= 1,
        "torque held at most one sample"
    );
    assert!(st.missed.load(Relaxed) >= 100);
    assert_eq!(st.torque_nm(), 0.0);
    assert!(!st.enabled.load(Relaxed), "watchdog switched the rig off");
    assert!(
        st.connected.load(Relaxed),
        "the connection itself is still open"
    );
    g.kill();
    let _ = server.join();
}

/// What the fault server saw.
#[derive(Debug, Default)]
struct FaultSeen {
    fault: Option<String>,
    /// Measurements after the fault report (commands said `enable: true`) with torque applied.
    applied_while_faulted: u64,
    /// Measurements after the acknowledgement with torque applied again.
    applied_after_ack: u64,
}

/// Commands 0.1 N m enabled; sets `fail` after 50 samples; after the fault report keeps
/// commanding enabled for 50 samples (must be ignored), answers `enable: false` once, then
/// enabled again.
async fn fault_server(
    listener: tokio::net::TcpListener,
    fail: Arc<std::sync::atomic::AtomicBool>,
) -> FaultSeen {
    let mut ws = welcomed(listener).await;
    let (mut seen, mut n, mut after) = (FaultSeen::default(), 0u64, 0u64);
    while let Some(Ok(m)) = ws.next().await {
        let Message::Text(t) = m else { continue };
        let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
        if v["type"] == "fault" {
            seen.fault = v["message"].as_str().map(String::from);
            continue;
        }
        let seq = v["seq"].as_u64().unwrap();
        n += 1;
        if n == 50 {
            fail.store(true, Relaxed);
        }
        let mut enable = true;
        if seen.fault.is_some() {
            after += 1;
            let applied = v["applied_nm"].as_f64().unwrap() != 0.0;
            match after {
                1..=50 => seen.applied_while_faulted += applied as u64,
                51 => enable = false,
                52..=100 => seen.applied_after_ack += applied as u64,
                _ => return seen,
            }
        }
        let reply = format!(r#"{{"type":"cmd","seq":{seq},"torque_nm":0.1,"enable":{enable}}}"#);
        if ws.send(Message::Text(reply.into())).await.is_err() {
            break;
        }
    }
    seen
}

/// A failing rig read faults the gateway: zero torque and rig off, one `fault` report, enable
/// commands ignored until the server answered `enable: false`.
#[test]
fn rig_error_faults_the_gateway() {
    for transport in [Transport::Direct, Transport::Threaded] {
        let probe = Probe::default();
        let fail = probe.fail.clone();
        let (url, server) = fake_server(move |l| fault_server(l, fail));
        let mut cfg = GatewayConfig::new(&url);
        cfg.reconnect = false;
        cfg.transport = transport;
        // Lockstep: the phases are counted in samples, whatever the machine's load.
        cfg.command_wait = sea_gateway::CommandWait::Lockstep;
        let g = spawn(cfg, probe.rig("flaky")).unwrap();
        let st = g.stats().clone();
        let t0 = Instant::now();
        while !server.is_finished() {
            assert!(t0.elapsed() < Duration::from_secs(60), "timed out: {st:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
        let seen = server.join().unwrap();
        assert_eq!(st.rig_faults.load(Relaxed), 1, "{transport:?}");
        assert!(
            seen.fault
                .as_deref()
                .is_some_and(|m| m.contains("injected encoder read error")),
            "{transport:?}: {seen:?}"
        );
        assert_eq!(seen.applied_while_faulted, 0, "{transport:?}: {seen:?}");
        assert!(seen.applied_after_ack > 0, "{transport:?}: {seen:?}");
        g.kill();
    }
}

/// Answers 200 measurements with 0.1 N m enabled, then reads on and answers nothing.
async fn silent_server(listener: tokio::net::TcpListener) {
    let mut ws = welcomed(listener).await;
    let mut n = 0u64;
    while let Some(Ok(m)) = ws.next().await {
        let Message::Text(t) = m else { continue };
        let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
        n += 1;
        if n <= 200 {
            let seq = v["seq"].as_u64().unwrap();
            let reply = format!(r#"{{"type":"cmd","seq":{seq},"torque_nm":0.1,"enable":true}}"#);
            if ws.send(Message::Text(reply.into())).await.is_err() {
                return;
            }
        }
    }
}

/// Against a server that falls silent, the one-sample hold holds in wall time too: the ticks go
/// on at the sample rate (median interval under 4 samples, or 3x the median while the server
/// answered when the machine is that loaded; a 4 ms kernel tick in the command wait made it
/// ~8 ms), and the torque is zeroed after one sample without a command.
#[test]
fn silent_server_ticks_on_time() {
    let (url, server) = fake_server(silent_server);
    let probe = Probe::default();
    let writes = probe.writes.clone();
    let mut cfg = GatewayConfig::new(&url);
    cfg.reconnect = false;
    let g = spawn(cfg, probe.rig("c")).unwrap();
    let st = g.stats().clone();
    let t0 = Instant::now();
    // Commands came (torque applied), then 400 samples of silence.
    while st.cmds.load(Relaxed) < 100 || st.missed.load(Relaxed) < 400 {
        assert!(t0.elapsed() < Duration::from_secs(60), "timed out: {st:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
    g.kill();
    let _ = server.join();
    let w = writes.lock().unwrap().clone();
    let last_nonzero = w
        .iter()
        .rposition(|&(_, t)| t != 0.0)
        .expect("torque applied");
    let silent: Vec<Duration> = w[last_nonzero..]
        .windows(2)
        .map(|p| p[1].0.duration_since(p[0].0))
        .collect();
    assert!(silent.len() >= 300, "{} silent ticks", silent.len());
    let mut sorted = silent.clone();
    sorted.sort();
    let median = sorted[sorted.len() / 2];
    // The same machine's ticks while the server answered (the commanded phase, same load): the
    // baseline the silent ticks are judged against, so that a loaded machine, which stretches
    // both, does not fail the test, while the regression (a command wait rounded up to the
    // kernel's 4 ms tick: ~8 ms per silent tick against ~0.5 ms answered) still does.
    let mut answered: Vec<Duration> = w[..last_nonzero]
        .windows(2)
        .map(|p| p[1].0.duration_since(p[0].0))
        .collect();
    answered.sort();
    let base = answered[answered.len() / 2];
    eprintln!(
        "silent server: median tick {median:?}, p90 {:?}, max {:?}; the torque after its last command \
         was held {:?}; median tick while answered {base:?}",
        sorted[sorted.len() * 9 / 10],
        sorted.last().unwrap(),
        silent[0]
    );
    let bound = Duration::from_millis(2).max(base * 3);
    assert!(
        median < bound,
        "median silent tick {median:?} (answered {base:?}, bound {bound:?})"
    );
    assert!(st.max_unconfirmed_nonzero.load(Relaxed) <= 1);
}
