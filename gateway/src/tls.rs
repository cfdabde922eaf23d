//! TLS for the edge (`trompe serve --tls-cert --tls-key`): rustls with the
//! *ring* provider, TLS 1.2 and 1.3, HTTP/1.1 by ALPN. *ring* builds with a
//! C compiler alone, where aws-lc-rs needs CMake and a long build; the
//! price is key exchange by X25519 and the NIST curves, without rustls'
//! hybrid post-quantum group (hence its deprecation note). The page is then
//! served over `https://` and the client opens `wss://` by itself
//! (web/src/net-link.ts picks the scheme from the page's).

use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tokio_rustls::rustls::{self, ServerConfig};

/// Why a certificate and key could not be served.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    #[error("--tls-cert {path}: {error}")]
    Certificate { path: PathBuf, error: String },
    #[error("--tls-cert {0} holds no PEM certificate (a \"BEGIN CERTIFICATE\" block)")]
    NoCertificate(PathBuf),
    #[error("--tls-key {path}: {error}")]
    Key { path: PathBuf, error: String },
    #[error("--tls-key {key} does not go with --tls-cert {cert}: {error}")]
    Mismatch { cert: PathBuf, key: PathBuf, error: String },
}

/// The server configuration for a PEM certificate chain (leaf first) and
/// its PEM private key (PKCS#8, PKCS#1 or SEC1).
pub fn server_config(cert: &Path, key: &Path) -> Result<Arc<ServerConfig>, TlsError> {
    let chain = CertificateDer::pem_file_iter(cert)
        .and_then(|certs| certs.collect::<Result<Vec<_>, _>>())
        .map_err(|e| TlsError::Certificate { path: cert.to_owned(), error: pem_error(e) })?;
    if chain.is_empty() {
        return Err(TlsError::NoCertificate(cert.to_owned()));
    }
    let private = PrivateKeyDer::from_pem_file(key).map_err(|e| TlsError::Key { path: key.to_owned(), error: pem_error(e) })?;
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| TlsError::Mismatch { cert: cert.to_owned(), key: key.to_owned(), error: e.to_string() })?
        .with_no_client_auth()
        .with_single_cert(chain, private)
        .map_err(|e| TlsError::Mismatch { cert: cert.to_owned(), key: key.to_owned(), error: e.to_string() })?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Arc::new(config))
}

fn pem_error(e: rustls_pki_types::pem::Error) -> String {
    match e {
        rustls_pki_types::pem::Error::Io(io) => io.to_string(),
        rustls_pki_types::pem::Error::NoItemsFound => "no PEM private key in it (a \"BEGIN ... PRIVATE KEY\" block)".into(),
        other => format!("not readable PEM: {other:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
        let c = rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
        let (cert, key) = (dir.join(format!("{name}.crt")), dir.join(format!("{name}.key")));
        std::fs::write(&cert, c.cert.pem()).unwrap();
        std::fs::write(&key, c.key_pair.serialize_pem()).unwrap();
        (cert, key)
    }

    #[test]
    fn a_certificate_and_its_key_make_a_config_that_offers_http_1_1() {
        let dir = tempfile::tempdir().unwrap();
        let (cert, key) = pair(dir.path(), "a");
        let config = server_config(&cert, &key).unwrap();
        assert_eq!(config.alpn_protocols, vec![b"http/1.1".to_vec()]);
    }

    #[test]
    fn each_bad_input_is_refused_naming_the_file_and_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let (cert, key) = pair(dir.path(), "a");
        let (_, other_key) = pair(dir.path(), "b");
        let missing = dir.path().join("missing.pem");
        let e = server_config(&missing, &key).unwrap_err().to_string();
        assert!(e.contains("--tls-cert") && e.contains("missing.pem"), "{e}");
        let e = server_config(&key, &key).unwrap_err().to_string();
        assert!(e.contains("no PEM certificate") && e.contains("a.key"), "{e}");
        let e = server_config(&cert, &cert).unwrap_err().to_string();
        assert!(e.contains("--tls-key") && e.contains("no PEM private key"), "{e}");
        let e = server_config(&cert, &other_key).unwrap_err().to_string();
        assert!(e.contains("does not go with") && e.contains("b.key"), "{e}");
    }
}
