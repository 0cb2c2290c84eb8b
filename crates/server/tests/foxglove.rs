//! `/ws/foxglove`: a Foxglove WebSocket client (tokio-tungstenite, subprotocol
//! `foxglove.websocket.v1`) is refused without the viewer token, gets `serverInfo` and the
//! advertised channels with it, subscribes and receives consecutive samples as binary
//! message-data frames, and a drive state change on `/sea/drive`. Bounded in time.

mod common;

use common::{block_on, gateway, server, short_fig4, Ui};
use futures_util::{SinkExt, StreamExt};
use sea_gateway::CommandWait;
use serde_json::{json, Value};
use std::time::Duration;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(url: &str) -> Result<Ws, tokio_tungstenite::tungstenite::Error> {
    let mut req = url.into_client_request().unwrap();
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (ws, res) = tokio_tungstenite::connect_async(req).await?;
    assert_eq!(
        res.headers()["sec-websocket-protocol"],
        "foxglove.websocket.v1"
    );
    Ok(ws)
}

async fn next(ws: &mut Ws) -> Message {
    tokio::time::timeout(Duration::from_secs(30), ws.next())
        .await
        .expect("a frame within 30 s")
        .expect("open")
        .expect("frame")
}

async fn text(ws: &mut Ws) -> Value {
    match next(ws).await {
        Message::Text(t) => serde_json::from_str(t.as_str()).unwrap(),
        m => panic!("expected text, got {m:?}"),
    }
}

/// `(subscription id, log time, payload)` of the next message-data frame.
async fn data(ws: &mut Ws) -> (u32, u64, Value) {
    loop {
        if let Message::Binary(b) = next(ws).await {
            assert_eq!(b[0], 1, "messageData opcode");
            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
            let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
            return (sub, t, serde_json::from_slice(&b[13..]).unwrap());
        }
    }
}

#[test]
fn foxglove_client_subscribes_and_receives_consecutive_samples() {
    let _rt = common::serial();
    let srv = server(|c| c.viewer_token = Some("viewer-secret".into()));
    let _gw = gateway(&srv, &short_fig4(), CommandWait::Lockstep);
    let url = format!("ws://{}/ws/foxglove", srv.addr);
    block_on(async {
        assert!(connect(&url).await.is_err(), "no token: refused");
        assert!(connect(&format!("{url}?token=nope")).await.is_err());
        let mut ws = connect(&format!("{url}?token=viewer-secret"))
            .await
            .unwrap();
        let info = text(&mut ws).await;
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(
            info["capabilities"],
            json!([]),
            "read-only: no clientPublish"
        );
        let adv = text(&mut ws).await;
        assert_eq!(adv["op"], "advertise");
        let ch = |topic: &str| {
            adv["channels"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c["topic"] == topic)
                .unwrap_or_else(|| panic!("{topic} advertised"))
                .clone()
        };
        let sample = ch("/sea/sample");
        assert_eq!(sample["encoding"], "json");
        assert_eq!(sample["schemaEncoding"], "jsonschema");
        let schema: Value = serde_json::from_str(sample["schema"].as_str().unwrap()).unwrap();
        assert!(schema["properties"]["q2_meas"]["description"]
            .as_str()
            .unwrap()
            .contains("[rad]"));
        let drive = ch("/sea/drive");
        let sub = json!({"op": "subscribe", "subscriptions": [
            {"id": 42, "channelId": sample["id"]}, {"id": 43, "channelId": drive["id"]}]});
        ws.send(Message::Text(sub.to_string().into()))
            .await
            .unwrap();
        // consecutive samples: every seq one after the last, log times not going back
        let mut last: Option<(u64, u64)> = None;
        let mut n = 0;
        while n < 400 {
            let (id, t, m) = data(&mut ws).await;
            if id != 42 {
                continue;
            }
            let seq = m["seq"].as_f64().unwrap() as u64;
            assert!(
                m["q2_meas"].is_number() && m.get("q2_true").is_none(),
                "{m}"
            );
            if let Some((s0, t0)) = last {
                assert_eq!(seq, s0 + 1, "consecutive samples");
                assert!(t >= t0);
            }
            last = Some((seq, t));
            n += 1;
        }
        // a drive state change reaches the drive subscription
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        op.ok(json!({"type":"acquire"})).await;
        op.ok(json!({"type":"arm"})).await;
        let state = loop {
            let (id, _, m) = data(&mut ws).await;
            if id == 43 {
                break m;
            }
        };
        assert_eq!(state["state"], "ready", "{state}");
        // unknown or write ops are refused with a status, the connection stays
        ws.send(Message::Text(json!({"op": "publish"}).to_string().into()))
            .await
            .unwrap();
        let w = loop {
            if let Message::Text(t) = next(&mut ws).await {
                break serde_json::from_str::<Value>(t.as_str()).unwrap();
            }
        };
        assert_eq!(w["op"], "status");
        assert!(w["message"].as_str().unwrap().contains("read-only"));
        let (id, _, _) = data(&mut ws).await;
        assert!(id == 42 || id == 43);
    });
}
