//! The bench's WebSocket clients: an operator's commands, telemetry viewers that read every
//! frame, Foxglove subscribers.

use futures_util::{SinkExt, StreamExt};
use serde_json::json;
use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// A client WebSocket.
pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A `/ws/ui` client that sent its hello.
pub async fn ui(url: &str, token: Option<&str>, name: &str) -> anyhow::Result<Ws> {
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await?;
    hello(&mut ws, token, name).await?;
    Ok(ws)
}

async fn hello(ws: &mut Ws, token: Option<&str>, name: &str) -> anyhow::Result<()> {
    let hello = json!({"type":"hello","protocol":1,"token":token,"name":name});
    ws.send(Message::Text(hello.to_string().into())).await?;
    Ok(())
}

/// Sends `v` and waits for its `ack` (an `error` reply fails).
pub async fn command(ws: &mut Ws, v: serde_json::Value) -> anyhow::Result<()> {
    let id = v["id"].clone();
    ws.send(Message::Text(v.to_string().into())).await?;
    while let Some(m) = ws.next().await {
        if let Message::Text(t) = m? {
            let r: serde_json::Value = serde_json::from_str(t.as_str())?;
            if r["id"] == id && (r["type"] == "ack" || r["type"] == "error") {
                anyhow::ensure!(r["type"] == "ack", "{v} -> {r}");
                return Ok(());
            }
        }
    }
    anyhow::bail!("closed")
}

/// What a group of viewers received, summed over them.
#[derive(Default)]
pub struct Received {
    /// Text frames.
    pub frames: AtomicU64,
    /// Their bytes.
    pub bytes: AtomicU64,
    /// `telemetry` frames.
    pub batches: AtomicU64,
    /// Breaks in a viewer's sample numbers: a batch whose first `seq` is not one past the
    /// previous batch's last (the rig's own gaps, a gateway skipping ticks, count too).
    pub gaps: AtomicU64,
    /// Samples missing in those breaks.
    pub lost: AtomicU64,
    /// Viewers still reading (their connection open).
    pub open: AtomicU64,
}

/// Connects `n` viewers to `urls` in turn (viewer `i` to `urls[i % len]`), each from the
/// loopback source address 127.0.0.(2 + i / 200) so that no address holds more than 200 of
/// them (a server caps its connections per address), 50 handshakes at a time. Each reads every
/// frame until its connection closes or it is aborted (which closes it). Call on a runtime; the
/// readers run on it.
pub async fn viewers(
    urls: &[String],
    n: usize,
    rx: &Arc<Received>,
) -> anyhow::Result<Vec<tokio::task::AbortHandle>> {
    let mut readers = Vec::with_capacity(n);
    let mut at = 0;
    while at < n {
        let batch = (at..n.min(at + 50)).map(|i| {
            let url = urls[i % urls.len()].clone();
            async move { (i, viewer_from(&url, source(i), &format!("v{i}")).await) }
        });
        for (i, ws) in futures_util::future::join_all(batch).await {
            let ws = ws.map_err(|e| anyhow::anyhow!("viewer {i}: {e}"))?;
            rx.open.fetch_add(1, Relaxed);
            readers.push(tokio::spawn(read_all(ws, rx.clone())).abort_handle());
        }
        at += 50;
    }
    Ok(readers)
}

fn source(i: usize) -> Ipv4Addr {
    Ipv4Addr::new(127, 0, 0, 2 + (i / 200) as u8)
}

async fn viewer_from(url: &str, from: Ipv4Addr, name: &str) -> anyhow::Result<Ws> {
    let host = url
        .trim_start_matches("ws://")
        .split('/')
        .next()
        .unwrap_or_default();
    let addr: std::net::SocketAddr = host.parse()?;
    let sock = tokio::net::TcpSocket::new_v4()?;
    sock.bind((from, 0).into())?;
    let tcp = tokio::time::timeout(Duration::from_secs(20), sock.connect(addr)).await??;
    tcp.set_nodelay(true)?;
    let (mut ws, _) = tokio::time::timeout(
        Duration::from_secs(20),
        tokio_tungstenite::client_async(url, tokio_tungstenite::MaybeTlsStream::Plain(tcp)),
    )
    .await??;
    hello(&mut ws, None, name).await?;
    Ok(ws)
}

async fn read_all(mut ws: Ws, rx: Arc<Received>) {
    // Counted as closed also when aborted.
    let _open = OpenGuard(rx.clone());
    let mut last: Option<u64> = None;
    while let Some(Ok(m)) = ws.next().await {
        if let Message::Text(t) = m {
            rx.frames.fetch_add(1, Relaxed);
            rx.bytes.fetch_add(t.len() as u64, Relaxed);
            if t.as_str().starts_with(r#"{"type":"telemetry""#) {
                rx.batches.fetch_add(1, Relaxed);
                if let Some((first, end, n)) = seq_range(t.as_str()) {
                    if let Some(l) = last.filter(|l| first > l + 1) {
                        rx.gaps.fetch_add(1, Relaxed);
                        rx.lost.fetch_add(first - l - 1, Relaxed);
                    }
                    // Inside the batch: its numbers span more than its samples.
                    let inside = (end + 1).saturating_sub(first).saturating_sub(n);
                    if inside > 0 {
                        rx.gaps.fetch_add(1, Relaxed);
                        rx.lost.fetch_add(inside, Relaxed);
                    }
                    last = Some(end);
                }
            }
        }
    }
}

/// The first and last sample number of a telemetry batch and its sample count `n`, read
/// without parsing the whole frame (2000 viewers each get 40 batches/s).
pub fn seq_range(t: &str) -> Option<(u64, u64, u64)> {
    let at = t.find(r#""n":"#)? + 4;
    let n = t[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()?;
    let at = t.find(r#""seq":["#)? + 7;
    let list = &t[at..at + t[at..].find(']')?];
    let first = list.split(',').next()?.trim().parse().ok()?;
    let last = list.rsplit(',').next()?.trim().parse().ok()?;
    Some((first, last, n))
}

struct OpenGuard(Arc<Received>);

impl Drop for OpenGuard {
    fn drop(&mut self) {
        self.0.open.fetch_sub(1, Relaxed);
    }
}

/// A Foxglove WebSocket client (`foxglove.websocket.v1`) subscribed to every channel the server
/// advertises.
pub async fn foxglove_client(url: &str) -> anyhow::Result<Ws> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut req = url.into_client_request()?;
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1".parse()?);
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await?;
    loop {
        let Some(m) = tokio::time::timeout(Duration::from_secs(10), ws.next()).await? else {
            anyhow::bail!("closed before advertise");
        };
        let Message::Text(t) = m? else { continue };
        let v: serde_json::Value = serde_json::from_str(t.as_str())?;
        if v["op"] != "advertise" {
            continue;
        }
        let subs: Vec<serde_json::Value> = v["channels"]
            .as_array()
            .map(|c| {
                c.iter()
                    .enumerate()
                    .map(|(i, c)| json!({"id": i, "channelId": c["id"]}))
                    .collect()
            })
            .unwrap_or_default();
        let sub = json!({"op": "subscribe", "subscriptions": subs});
        ws.send(Message::Text(sub.to_string().into())).await?;
        return Ok(ws);
    }
}

#[cfg(test)]
mod tests {
    use super::seq_range;

    #[test]
    fn seq_range_of_a_batch() {
        let t = r#"{"type":"telemetry","run":null,"n":3,"seq":[7,8,9],"t":[0.1,0.2,0.3]}"#;
        assert_eq!(seq_range(t), Some((7, 9, 3)));
        let t = r#"{"type":"telemetry","run":"r1","n":2,"seq":[4,2004]}"#;
        assert_eq!(seq_range(t), Some((4, 2004, 2)));
        assert_eq!(seq_range(r#"{"type":"telemetry","n":0,"seq":[]}"#), None);
        assert_eq!(seq_range(r#"{"type":"telemetry","n":2,"seq":[1,2"#), None);
        assert_eq!(seq_range(r#"{"type":"telemetry","seq":[1,2]}"#), None);
        assert_eq!(seq_range(r#"{"type":"status"}"#), None);
    }
}
