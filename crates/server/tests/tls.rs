//! Built-in TLS: a self-signed certificate made here (rcgen), the page and REST over HTTPS with the
//! security headers, the browser protocol over WSS (origin `https://…` accepted), plain HTTP on
//! the TLS port answered by nothing, and the rig on the plain gateway port. 127.0.0.1 only.

mod common;

use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_rustls::rustls;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;

fn connector(cert_der: &[u8]) -> tokio_rustls::TlsConnector {
    let mut roots = rustls::RootCertStore::empty();
    roots
        .add(rustls::pki_types::CertificateDer::from(cert_der.to_vec()))
        .unwrap();
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let cfg = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    tokio_rustls::TlsConnector::from(Arc::new(cfg))
}

#[test]
fn https_and_wss_with_a_self_signed_certificate() {
    let dir = std::env::temp_dir().join(format!("sea-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ck =
        rcgen::generate_simple_self_signed(vec!["127.0.0.1".into(), "localhost".into()]).unwrap();
    let files = sea_server::tls::TlsFiles {
        cert: dir.join("cert.pem"),
        key: dir.join("key.pem"),
    };
    std::fs::write(&files.cert, ck.cert.pem()).unwrap();
    std::fs::write(&files.key, ck.signing_key.serialize_pem()).unwrap();
    let srv = common::server(|c| {
        c.tls = Some(files.clone());
        c.gateway_addr = Some("127.0.0.1:0".parse().unwrap());
    });
    let tls = connector(ck.cert.der());
    let addr = srv.addr;
    let name = rustls::pki_types::ServerName::try_from("127.0.0.1").unwrap();

    // The rig on the plain gateway port.
    let e = common::short_fig4();
    let rig = sea_gateway::SimRig::from_experiment(&e, 0.01).unwrap();
    let mut gcfg =
        sea_gateway::GatewayConfig::new(&format!("ws://{}/ws/gateway", srv.gateway_addr.unwrap()));
    gcfg.token = srv.gateway_token.clone();
    gcfg.reconnect = false;
    let _gw = sea_gateway::spawn(gcfg, Box::new(rig)).unwrap();
    common::wait_for("gateway connected", 20, || {
        srv.state.rig().status().gateway.samples > 10
    });

    common::block_on(async {
        // HTTPS: health with the security headers.
        let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        let mut s = tls.connect(name.clone(), tcp).await.unwrap();
        let req = format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
        s.write_all(req.as_bytes()).await.unwrap();
        let mut out = String::new();
        let _ = s.read_to_string(&mut out).await;
        assert!(out.starts_with("HTTP/1.1 200"), "{out:.300}");
        assert!(
            out.to_ascii_lowercase()
                .contains("content-security-policy: default-src 'self'"),
            "{out:.600}"
        );

        // WSS: the browser protocol, from a page at https://addr.
        let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        let stream = tls.connect(name.clone(), tcp).await.unwrap();
        let mut req = format!("wss://{addr}/ws/ui").into_client_request().unwrap();
        req.headers_mut()
            .insert("origin", format!("https://{addr}").parse().unwrap());
        let (mut ws, _) = tokio_tungstenite::client_async(req, stream).await.unwrap();
        let hello = json!({"type":"hello","protocol":1,"token":srv.operator_token,"name":"op"});
        ws.send(Message::Text(hello.to_string().into()))
            .await
            .unwrap();
        let welcome = loop {
            let m = tokio::time::timeout(Duration::from_secs(10), ws.next())
                .await
                .expect("welcome in time")
                .expect("open")
                .unwrap();
            if let Message::Text(t) = m {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["type"] == "welcome" {
                    break v;
                }
            }
        };
        assert_eq!(welcome["role"], "operator");
        assert_eq!(welcome["status"]["gateway"]["connected"], true);
        // Telemetry arrives over WSS.
        let got = tokio::time::timeout(Duration::from_secs(20), async {
            while let Some(Ok(m)) = ws.next().await {
                if let Message::Text(t) = m {
                    if t.as_str().contains("\"telemetry\"") {
                        return true;
                    }
                }
            }
            false
        })
        .await
        .unwrap_or(false);
        assert!(got, "telemetry over wss");

        // Plain HTTP on the TLS port: no HTTP answer.
        let mut p = tokio::net::TcpStream::connect(addr).await.unwrap();
        p.write_all(format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes())
            .await
            .unwrap();
        let mut buf = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(20), p.read_to_end(&mut buf)).await;
        assert!(
            !String::from_utf8_lossy(&buf).contains("200 OK"),
            "plain HTTP answered on the TLS port"
        );

        // A client that does not trust the certificate fails the handshake.
        let other = rcgen::generate_simple_self_signed(vec!["127.0.0.1".into()]).unwrap();
        let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        assert!(connector(other.cert.der())
            .connect(name, tcp)
            .await
            .is_err());
    });
    let _ = std::fs::remove_dir_all(dir);
}
