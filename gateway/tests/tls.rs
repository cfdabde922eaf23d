//! The edge over TLS (`trompe serve --tls-cert --tls-key`): the page over
//! https and a session over wss, with a self-signed certificate the test
//! client trusts; a plain client on the TLS port gets nothing served and
//! the server goes on serving.

mod common;

use common::*;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_rustls::rustls::{self, pki_types::ServerName, ClientConfig, RootCertStore};
use trompe_gateway::server::Edge;
use trompe_proto::v1::server_message;

struct Tls {
    server: Running,
    connector: tokio_rustls::TlsConnector,
    _dir: tempfile::TempDir,
}

/// A server with a fresh self-signed certificate for localhost, and a
/// client configuration that trusts only it.
async fn start_tls() -> Tls {
    let cert = rcgen::generate_simple_self_signed(vec!["localhost".into()]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (crt, key) = (dir.path().join("server.crt"), dir.path().join("server.key"));
    std::fs::write(&crt, cert.cert.pem()).unwrap();
    std::fs::write(&key, cert.key_pair.serialize_pem()).unwrap();
    let config = trompe_gateway::tls::server_config(&crt, &key).unwrap();
    let server = start_with(Edge { tls: Some(config), ..Edge::default() }).await;
    let mut roots = RootCertStore::empty();
    roots.add(cert.cert.der().clone()).unwrap();
    // The provider the server uses (gateway/src/tls.rs says why *ring*).
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let client = ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    Tls { server, connector: tokio_rustls::TlsConnector::from(Arc::new(client)), _dir: dir }
}

impl Tls {
    async fn connect(&self) -> tokio_rustls::client::TlsStream<tokio::net::TcpStream> {
        let tcp = tcp_from("127.0.0.1", self.server.port).await;
        self.connector.connect(ServerName::try_from("localhost").unwrap(), tcp).await.expect("the TLS handshake")
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_and_a_session_are_served_over_tls() {
    let t = start_tls().await;
    let mut https = t.connect().await;
    https.write_all(b"GET / HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n").await.unwrap();
    let mut page = String::new();
    tokio::time::timeout(Duration::from_secs(10), https.read_to_string(&mut page)).await.expect("the page in time").ok();
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(page.contains("<title>Trompe</title>"), "{page}");

    let url = format!("wss://localhost:{}/ws", t.server.port);
    let (mut ws, _) = tokio_tungstenite::client_async(url, t.connect().await).await.expect("the upgrade over TLS");
    log_in(&mut ws).await;
    match next_server_message(&mut ws).await {
        server_message::Body::SceneInfo(info) => assert!(!info.scene_id.is_empty(), "{info:?}"),
        other => panic!("SceneInfo comes after the Hello, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plain_client_on_the_tls_port_is_served_nothing_and_others_still_are() {
    let t = start_tls().await;
    let mut plain = tcp_from("127.0.0.1", t.server.port).await;
    plain.write_all(b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n").await.unwrap();
    let mut answer = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), plain.read_to_end(&mut answer)).await.expect("closed in time").ok();
    assert!(!String::from_utf8_lossy(&answer).contains("HTTP/1.1 200"), "a plain request was served");

    let url = format!("wss://localhost:{}/ws", t.server.port);
    let (mut ws, _) = tokio_tungstenite::client_async(url, t.connect().await).await.expect("the upgrade over TLS");
    log_in(&mut ws).await;
    assert!(matches!(next_server_message(&mut ws).await, server_message::Body::SceneInfo(_)));
}
