//! A subscriber's side of the bus: the messages of one rig, or of every rig of a lab, with
//! their rig, kind and sequence number.

use crate::subjects::{Kind, Subjects};
use crate::{Auth, BusError, SEQ_HEADER};
use bytes::Bytes;
use futures_util::StreamExt;

/// One message from the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedMessage {
    /// Its headers (a [`Kind::Direct`] message's addressee: [`crate::remote::TO_HEADER`]).
    pub headers: Option<async_nats::HeaderMap>,
    /// The rig it is about.
    pub rig: String,
    /// What it carries.
    pub kind: Kind,
    /// Its sequence number on its subject (`None`: the publisher sent none, not one of ours).
    pub seq: Option<u64>,
    /// The JSON the publisher sent.
    pub payload: Bytes,
}

/// A subscription to a lab's rig subjects.
pub struct Feed {
    // Kept: dropping the client would end the subscription.
    _client: async_nats::Client,
    sub: async_nats::Subscriber,
    subjects: Subjects,
}

impl Feed {
    /// Subscribes to rig `rig`'s subjects of lab `lab` (every rig's when `None`), and waits until
    /// the NATS server has the subscription (so nothing published after this returns is missed).
    pub async fn connect(
        url: &str,
        auth: &Auth,
        lab: &str,
        rig: Option<&str>,
    ) -> Result<Self, BusError> {
        let subjects = Subjects::new(lab)?;
        let subject = match rig {
            Some(r) => format!(
                "sea.{}.{}.*",
                subjects.lab(),
                crate::subjects::encode_rig(r)?
            ),
            None => subjects.everything(),
        };
        let client = auth
            .options()?
            .name("sea-feed")
            .connect(url)
            .await
            .map_err(|e| BusError::Nats(e.to_string()))?;
        let sub = client
            .subscribe(subject)
            .await
            .map_err(|e| BusError::Nats(e.to_string()))?;
        ready(&client).await?;
        Ok(Self {
            _client: client,
            sub,
            subjects,
        })
    }

    /// The next message of the scheme (messages on other subjects are skipped); `None` when the
    /// subscription ended.
    pub async fn next(&mut self) -> Option<FeedMessage> {
        loop {
            let m = self.sub.next().await?;
            // Commands are requests to a rig's server, not what its subscribers follow.
            let Some((rig, kind)) = self
                .subjects
                .parse(m.subject.as_str())
                .filter(|(_, k)| *k != Kind::Cmd)
            else {
                continue;
            };
            let seq = m
                .headers
                .as_ref()
                .and_then(|h| h.get(SEQ_HEADER))
                .and_then(|v| v.as_str().parse().ok());
            return Some(FeedMessage {
                headers: m.headers.clone(),
                rig,
                kind,
                seq,
                payload: m.payload,
            });
        }
    }
}

/// Waits until the NATS server has processed every subscription this client sent: a message
/// to a fresh inbox of its own comes back only after the server read everything before it on
/// the connection (it handles a connection's operations in order). `flush` is not enough: it
/// only empties the client's buffer, and a publisher on another connection can get in between.
async fn ready(client: &async_nats::Client) -> Result<(), BusError> {
    let nats = |e: &dyn std::fmt::Display| BusError::Nats(e.to_string());
    let probe = client.new_inbox();
    let mut echo = client
        .subscribe(probe.clone())
        .await
        .map_err(|e| nats(&e))?;
    client
        .publish(probe, Bytes::new())
        .await
        .map_err(|e| nats(&e))?;
    match tokio::time::timeout(std::time::Duration::from_secs(30), echo.next()).await {
        Ok(Some(_)) => Ok(()),
        _ => Err(BusError::Nats(
            "the NATS server did not confirm the subscription within 30 s".into(),
        )),
    }
}
