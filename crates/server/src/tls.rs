//! Optional built-in TLS (`sea-server --tls-cert PEM --tls-key PEM`), so a first deployment needs
//! no reverse proxy: rustls with the `ring` provider (no C toolchain beyond `cc`, no cmake/nasm;
//! classical key exchange, no post-quantum groups), TLS 1.2 and 1.3, HTTP/1.1 only. The accept loop ([`crate::listen`]) does the handshake under
//! the same header-read timeout and connection limits as plain HTTP. A proxy in front
//! (docs/server.md) remains the setup for certificates that renew.

use anyhow::Context;
use std::path::Path;
use std::sync::Arc;
use tokio_rustls::rustls;
use tokio_rustls::rustls::pki_types::pem::PemObject;
use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};

/// The certificate chain and private key files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// PEM certificate chain, leaf first.
    pub cert: std::path::PathBuf,
    /// PEM private key (PKCS#8, PKCS#1 or SEC1).
    pub key: std::path::PathBuf,
}

/// A TLS acceptor for `files` (errors name the file and what is wrong with it).
pub fn acceptor(files: &TlsFiles) -> anyhow::Result<tokio_rustls::TlsAcceptor> {
    let certs = load_certs(&files.cert)?;
    let key = PrivateKeyDer::from_pem_file(&files.key)
        .map_err(|e| anyhow::anyhow!("{}: no private key ({e})", files.key.display()))?;
    // rustls deprecates its ring provider for lacking post-quantum key exchange (aws-lc-rs has
    // it, but its C build is what a fresh machine may lack): classical X25519/P-256 here.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let cfg = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("TLS protocol versions")?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .with_context(|| {
            format!(
                "{} / {}: certificate and key do not match",
                files.cert.display(),
                files.key.display()
            )
        })?;
    let mut cfg = cfg;
    cfg.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(cfg)))
}

fn load_certs(path: &Path) -> anyhow::Result<Vec<CertificateDer<'static>>> {
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    anyhow::ensure!(!certs.is_empty(), "{}: no certificate", path.display());
    Ok(certs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_or_mismatched_files_are_named() {
        let dir = std::env::temp_dir().join(format!("sea-tls-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let a = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
        let b = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
        let (cert, key, other) = (dir.join("c.pem"), dir.join("k.pem"), dir.join("o.pem"));
        std::fs::write(&cert, a.cert.pem()).unwrap();
        std::fs::write(&key, a.signing_key.serialize_pem()).unwrap();
        std::fs::write(&other, b.signing_key.serialize_pem()).unwrap();
        let f = |c: &Path, k: &Path| TlsFiles {
            cert: c.to_path_buf(),
            key: k.to_path_buf(),
        };
        assert!(acceptor(&f(&cert, &key)).is_ok());
        let err = |c: &Path, k: &Path| acceptor(&f(c, k)).err().expect("refused").to_string();
        let e = err(&cert, &other);
        assert!(e.contains("do not match"), "{e}");
        let e = err(&dir.join("none.pem"), &key);
        assert!(e.contains("none.pem"), "{e}");
        let e = err(&key, &key);
        assert!(e.contains("no certificate"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
