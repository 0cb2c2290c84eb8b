//! An operator's connection at an edge: a client of the rig's server over NATS
//! ([`sea_bus::remote`]). [`Op::Join`] with the hello's token and name (the rig server's welcome
//! passed through verbatim), each browser frame an [`Op::Frame`] request, one at a time so the
//! replies keep the frames' order, an [`Op::Keepalive`] every [`KEEPALIVE_EVERY`], an
//! [`Op::Leave`] when the browser goes. What the rig's server sends this connection alone
//! arrives through the edge's links ([`super::Edge`]'s `take`); its telemetry and events come
//! from the mirror, as a viewer's. No reply (NATS down, no server, a timeout) is an `error` frame
//! to the browser, never a hang: every request is bounded by
//! [`sea_bus::remote::REQUEST_TIMEOUT`].

use super::ws::{Out, Reader};
use super::Edge;
use crate::clients::Frame;
use crate::ws_gateway::{close_frame, POLICY};
use crate::ws_ui::{error_msg, guess_id};
use sea_bus::remote::{Op, Reply, Request, KEEPALIVE_EVERY};
use sea_protocol::{ErrorCode, ProtoError};
use std::sync::Arc;

/// One operator's connection.
pub(super) struct Operator {
    /// The edge.
    pub edge: Arc<Edge>,
    /// The rig it operates.
    pub rig: String,
    /// The edge's id of the connection.
    pub client: u64,
    /// The hello's token, passed on with every request.
    pub token: Option<String>,
    /// The hello's name.
    pub name: Option<String>,
}

/// The error a browser gets when the rig's server cannot be asked (`why`), answering `id`.
fn unreachable(why: &str, id: Option<u64>) -> Frame {
    let e = ProtoError::new(
        ErrorCode::NoGateway,
        format!("the rig's server did not answer through the bus: {why}"),
    );
    error_msg(&e, id)
}

impl Operator {
    fn request(&self, op: Op) -> Request {
        Request {
            edge: self.edge.name.clone(),
            client: self.client,
            token: self.token.clone(),
            name: self.name.clone(),
            op,
        }
    }

    async fn ask(&self, op: Op) -> Result<Reply, String> {
        self.edge.request(&self.rig, &self.request(op)).await
    }

    /// Joins the rig's server; `false`: refused or unanswered (the error queued to the browser).
    async fn join(&self, out: &mut Out) -> bool {
        match self.ask(Op::Join).await {
            Ok(Reply::Joined { welcome }) => {
                let _ = out.tx.try_send(Frame::from(welcome));
                true
            }
            Ok(Reply::Refused { error }) => {
                let _ = out.tx.try_send(Frame::from(error));
                false
            }
            Ok(other) => {
                let _ = out
                    .tx
                    .try_send(unreachable(&format!("{other:?} to a join"), None));
                false
            }
            Err(why) => {
                let _ = out.tx.try_send(unreachable(&why, None));
                false
            }
        }
    }

    /// Serves the connection until the browser goes (or is closed), then leaves.
    pub async fn run(self, mut reader: Reader<'_>, out: &mut Out) {
        if !self.join(out).await {
            out.close(close_frame(POLICY, "not joined to the rig's server"))
                .await;
            return;
        }
        let mut keepalive = tokio::time::interval(KEEPALIVE_EVERY);
        keepalive.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        keepalive.tick().await; // the first tick is at once: the join just said it all
        loop {
            match reader.next_or(out, keepalive.tick()).await {
                Ok(Some(text)) => self.frame(text, out).await,
                Ok(None) => break,
                Err(_) => {
                    if !self.keepalive(out).await {
                        out.close(close_frame(
                            POLICY,
                            "no longer a client of the rig's server",
                        ))
                        .await;
                        break;
                    }
                }
            }
        }
        // Told without waiting for the browser: the rig's server expires it anyway.
        let req = self.request(Op::Leave);
        let (edge, rig) = (self.edge.clone(), self.rig.clone());
        tokio::spawn(async move {
            let _ = edge.request(&rig, &req).await;
        });
    }

    /// One browser frame, its reply frames to the browser in order.
    async fn frame(&self, text: String, out: &mut Out) {
        let id = guess_id(&text);
        match self.ask(Op::Frame { text }).await {
            Ok(Reply::Frames { frames }) => {
                for f in frames {
                    let _ = out.tx.try_send(Frame::from(f));
                }
            }
            Ok(Reply::Refused { error }) => {
                let _ = out.tx.try_send(Frame::from(error));
            }
            Ok(Reply::Ok | Reply::Joined { .. }) => {}
            Err(why) => {
                let _ = out.tx.try_send(unreachable(&why, id));
            }
        }
    }

    /// Says the connection is still there; a rig server that no longer knows it is joined
    /// again. `false`: it refused the join again (the connection is closed). NATS down is no
    /// reason to close: the keepalive after it is back joins again if needed.
    async fn keepalive(&self, out: &mut Out) -> bool {
        match self.ask(Op::Keepalive).await {
            Ok(Reply::Refused { .. }) => self.join(out).await,
            _ => true,
        }
    }
}
