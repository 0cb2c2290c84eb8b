//! The transport's floor: the gateway protocol spoken by a synchronous client on the pacing
//! thread itself.

use crate::phase::{from_histogram, Phase, TS};
use sea_gateway::pacing::{wait_until, Histogram, Schedule};
use serde_json::json;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// Transport floor: a raw synchronous WebSocket client on the pacing thread itself (no thread
/// handoff), speaking the gateway protocol to the server with the drive disabled.
pub fn raw_client(url: &str, token: Option<&str>, secs: f64) -> anyhow::Result<Phase> {
    use tokio_tungstenite::tungstenite;
    let addr = url
        .trim_start_matches("ws://")
        .split('/')
        .next()
        .unwrap_or_default()
        .to_string();
    let stream = std::net::TcpStream::connect(addr)?;
    stream.set_nodelay(true)?;
    let (mut ws, _) =
        tungstenite::client::client(url, stream).map_err(|e| anyhow::anyhow!("{e}"))?;
    let rig = json!({"name":"raw","kind":"sim","motor_counts_per_rev":8192,"link_counts_per_rev":4096,
                     "ts_s":0.0005,"torque_limit_nm":0.2,"watchdog_s":0.01});
    ws.send(Message::Text(
        json!({"type":"hello","protocol":1,"rig":rig,"token":token})
            .to_string()
            .into(),
    ))?;
    let welcome = ws.read()?;
    anyhow::ensure!(
        welcome.to_text().unwrap_or("").contains("\"welcome\""),
        "the server refused the raw client: {welcome}"
    );
    ws.get_ref()
        .set_read_timeout(Some(Duration::from_millis(100)))?;
    let h = Histogram::new();
    let start = Instant::now();
    let sched = Schedule::new(start + TS, TS);
    let end = start + Duration::from_secs_f64(secs);
    let (mut k, mut ticks, mut missed, mut late) = (0u64, 0u64, 0u64, 0u64);
    while Instant::now() < end {
        let deadline = sched.tick(k);
        wait_until(deadline);
        if Instant::now() > deadline + TS / 2 {
            late += 1;
        }
        let sent = Instant::now();
        let m = json!({"type":"meas","seq":k,"t_us":0,"q1":0,"q2":0,"applied_nm":0.0,"missed":0,"late":0});
        ws.send(Message::Text(m.to_string().into()))?;
        loop {
            if let Message::Text(t) = ws.read()? {
                if t.as_str().starts_with(r#"{"type":"cmd""#) {
                    break;
                }
            }
        }
        let now = Instant::now();
        h.record(now - sent);
        if now > sched.tick(k + 1) {
            missed += 1;
        }
        ticks += 1;
        let current = sched.current(Instant::now());
        if current > k {
            missed += current - k;
            ticks += current - k;
            k = current;
        }
        k += 1;
    }
    let _ = ws.close(None);
    Ok(from_histogram(
        "raw sync client on the pacing thread, drive disabled (round trip)",
        &h,
        ticks,
        missed,
        late,
    ))
}
