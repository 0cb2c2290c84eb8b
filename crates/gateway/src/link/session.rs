//! What both transports share: the pacing thread's side of the link ([`Ctl`], [`Link`],
//! [`StopKind`]) and the one handshake (the hello, the server's welcome, the frame limits).

use crate::config::GatewayConfig;
use crate::error::{GatewayError, LinkError};
use sea_protocol::gateway::{
    Cmd, GatewayHello, GatewayToServer, Meas, RigFault, RigInfo, RunInfo, ServerToGateway,
};
use sea_protocol::{parse, MAX_TRANSPORT_FRAME, PROTOCOL_VERSION};
use std::time::Duration;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::Message;

/// What the pacing thread hears from its link to the server.
pub(crate) enum Ctl {
    Cmd(Cmd),
    Run(RunInfo),
    Connected,
    Disconnected,
}

/// How the gateway is being stopped (the stop flag's values 0, 1, 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StopKind {
    Running,
    Graceful,
    Kill,
}

impl StopKind {
    pub(crate) fn from_u8(v: u8) -> Self {
        match v {
            0 => StopKind::Running,
            1 => StopKind::Graceful,
            _ => StopKind::Kill,
        }
    }
}

/// The pacing thread's side of the connection.
pub(crate) trait Link {
    /// Sends a measurement; false if there is no connection.
    fn send(&mut self, m: &Meas) -> bool;
    /// Reports a rig fault; false if there is no connection.
    fn send_fault(&mut self, f: &RigFault) -> bool;
    /// Sends a part of the device's fault black box; false if there is no connection.
    fn send_blackbox(&mut self, b: sea_protocol::gateway::BlackBox) -> bool;
    /// Next event, waiting at most `timeout` (zero: only what is already there).
    fn recv(&mut self, timeout: Duration) -> Option<Ctl>;
    /// The pacing thread is stopping.
    fn stop(&mut self, kind: StopKind);
}

/// The WebSocket limits of both transports: no frame or message beyond the protocol's.
pub(super) fn ws_config() -> WebSocketConfig {
    WebSocketConfig::default()
        .max_message_size(Some(MAX_TRANSPORT_FRAME))
        .max_frame_size(Some(MAX_TRANSPORT_FRAME))
}

/// The gateway's hello: protocol version, token, the rig, what it offers.
pub(super) fn hello(cfg: &GatewayConfig, info: &RigInfo) -> Result<Message, LinkError> {
    let hello = GatewayToServer::Hello(GatewayHello {
        protocol: PROTOCOL_VERSION,
        token: cfg.token.clone(),
        rig: info.clone(),
        controller_on_device: cfg.controller_on_device,
        default_mode: cfg.default_mode,
    });
    Ok(Message::Text(serde_json::to_string(&hello)?.into()))
}

/// A message read while waiting for the welcome: `Ok(true)` the welcome, `Ok(false)` not an
/// answer (a ping, a binary frame), an error for anything else (a refusal, a close).
pub(super) fn welcomed(msg: &Message) -> Result<bool, LinkError> {
    match msg {
        Message::Text(t) => match parse::<ServerToGateway>(t.as_str(), MAX_TRANSPORT_FRAME) {
            Ok(ServerToGateway::Welcome(_)) => Ok(true),
            Ok(ServerToGateway::Error(e)) => Err(LinkError::Refused(format!(
                "server refused: {:?}: {}",
                e.code, e.message
            ))),
            Ok(other) => Err(LinkError::Refused(format!(
                "expected welcome, got {other:?}"
            ))),
            Err(e) => Err(LinkError::Refused(format!("bad welcome: {e}"))),
        },
        Message::Close(_) => Err(closed()),
        _ => Ok(false),
    }
}

/// The server closed the connection before its welcome.
pub(super) fn closed() -> LinkError {
    LinkError::Refused("closed during handshake".into())
}

/// `host:port` of a `ws://` URL.
pub(crate) fn authority(url: &str) -> Result<String, GatewayError> {
    let rest = url
        .strip_prefix("ws://")
        .ok_or_else(|| GatewayError::Config(format!("only ws:// URLs are supported: {url}")))?;
    let auth = rest.split('/').next().unwrap_or_default();
    if auth.is_empty() {
        return Err(GatewayError::Config(format!("no host in {url}")));
    }
    Ok(if auth.contains(':') {
        auth.to_string()
    } else {
        format!("{auth}:80")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn authority_of_urls() {
        assert_eq!(
            authority("ws://127.0.0.1:8080/ws/gateway").unwrap(),
            "127.0.0.1:8080"
        );
        assert_eq!(authority("ws://localhost/ws").unwrap(), "localhost:80");
        assert!(authority("wss://x/y").is_err());
        assert!(authority("ws:///ws").is_err());
    }

    /// The welcome ends the handshake, a ping is no answer, an error or a close is a refusal.
    #[test]
    fn the_handshake_reply() {
        let welcome =
            Message::Text(r#"{"type":"welcome","protocol":1,"session":"s","server":"t"}"#.into());
        assert!(welcomed(&welcome).unwrap(), "{welcome:?}");
        assert!(!welcomed(&Message::Ping(Vec::new().into())).unwrap());
        assert!(welcomed(&Message::Close(None)).is_err());
        assert!(welcomed(&Message::Text("{".into())).is_err());
    }
}
