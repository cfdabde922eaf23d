//! A real server on a loopback port and the clients the WebSocket tests
//! drive it with.
// Each test file uses its own part of this.
#![allow(dead_code)]

use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::WebSocketStream;
use trompe_core::scene::synthetic;
use trompe_director::Settings;
use trompe_gateway::auth::{self, Token};
use trompe_gateway::codec;
use trompe_gateway::server::{self, Edge};
use trompe_proto::v1::{self as pb, client_message, server_message, ClientMessage, ServerMessage};
use trompe_render::{Quality, Renderer};

/// The token the test servers are started with.
pub const TOKEN: &str = "sesame";

pub struct Running {
    pub port: u16,
    pub scene: Arc<trompe_core::scene::Scene>,
    pub shared: Arc<server::Shared>,
    _pool: trompe_queue::worker::WorkerPool,
    _dir: tempfile::TempDir,
}

impl Running {
    /// The folder the server serves its web client from.
    pub fn web_dir(&self) -> &std::path::Path {
        self._dir.path()
    }
}

/// A server with the default origins and limits.
pub async fn start() -> Running {
    start_with(Edge::default()).await
}

/// A server on a loopback port with these origins and limits, serving a
/// small campus and a one-line web client.
pub async fn start_with(edge: Edge) -> Running {
    let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 4, ..Default::default() }));
    let renderer = Arc::new(Renderer::new(scene.clone(), Quality::uniform(1)).unwrap());
    let (shared, pool) = server::embedded(renderer, 2, Token::new(TOKEN), Settings::default(), codec::Policy::Zlib);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("index.html"), "<!doctype html><title>Trompe</title>").unwrap();
    let listener = server::bind("127.0.0.1", 0).await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let web = dir.path().to_owned();
    let serving = shared.clone();
    tokio::spawn(async move { server::serve(listener, web, serving, edge).await.unwrap() });
    Running { port, scene, shared, _pool: pool, _dir: dir }
}

pub fn client(body: client_message::Body) -> Message {
    Message::Binary(ClientMessage { body: Some(body) }.encode_to_vec().into())
}

pub fn hello(h: pb::Hello) -> Message {
    client(client_message::Body::Hello(h))
}

pub type Ws = WebSocketStream<TcpStream>;

/// What a test WebSocket runs over: TCP, or TLS over it.
pub trait Stream: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin {}
impl<S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin> Stream for S {}

/// A TCP connection to the server from loopback address `from` (any
/// 127.x.y.z is this machine).
pub async fn tcp_from(from: &str, port: u16) -> TcpStream {
    let socket = TcpSocket::new_v4().unwrap();
    socket.bind(SocketAddr::new(from.parse().unwrap(), 0)).unwrap();
    socket.connect(SocketAddr::from(([127, 0, 0, 1], port))).await.unwrap()
}

/// A WebSocket to the server from loopback address `from`.
pub async fn connect_from(from: &str, port: u16) -> Ws {
    let tcp = tcp_from(from, port).await;
    tokio_tungstenite::client_async(format!("ws://127.0.0.1:{port}/ws"), tcp).await.unwrap().0
}

pub async fn connect(port: u16) -> Ws {
    connect_from("127.0.0.1", port).await
}

/// The challenge the server opens every WebSocket with.
pub async fn challenge<S: Stream>(ws: &mut WebSocketStream<S>) -> pb::Challenge {
    match next_server_message(ws).await {
        server_message::Body::Challenge(c) => c,
        other => panic!("expected the challenge first, got {other:?}"),
    }
}

/// Answers the challenge as a client holding the token: the Hello sent.
pub async fn log_in<S: Stream>(ws: &mut WebSocketStream<S>) -> pb::Hello {
    let c = challenge(ws).await;
    let h = auth::answer(&Token::new(TOKEN), &c, "test");
    ws.send(hello(h.clone())).await.unwrap();
    h
}

/// A WebSocket that has logged in and got its SceneInfo.
pub async fn session_from(from: &str, port: u16) -> (Ws, pb::SceneInfo) {
    let mut ws = connect_from(from, port).await;
    log_in(&mut ws).await;
    match next_server_message(&mut ws).await {
        server_message::Body::SceneInfo(info) => (ws, info),
        other => panic!("SceneInfo comes after the Hello, got {other:?}"),
    }
}

/// What the server sends until it closes: (data messages, binary or
/// text, close code, reason).
pub async fn until_close<S: Stream>(ws: &mut WebSocketStream<S>) -> (usize, u16, String) {
    let mut data = 0;
    loop {
        match tokio::time::timeout(Duration::from_secs(15), ws.next()).await.expect("the server answers") {
            Some(Ok(Message::Binary(_) | Message::Text(_))) => data += 1,
            Some(Ok(Message::Close(Some(f)))) => {
                // RFC 6455: a control frame carries at most 125 bytes; past
                // that a browser sees 1006 and none of the reason.
                assert!(f.reason.len() <= server::MAX_CLOSE_REASON, "a close reason of {} bytes: {}", f.reason.len(), f.reason);
                return (data, f.code.into(), f.reason.to_string());
            }
            Some(Ok(Message::Close(None))) | None => return (data, 0, String::new()),
            Some(Ok(_)) => {}
            Some(Err(e)) => panic!("{e}"),
        }
    }
}

pub async fn next_server_message<S: Stream>(ws: &mut WebSocketStream<S>) -> server_message::Body {
    loop {
        match tokio::time::timeout(Duration::from_secs(60), ws.next()).await.expect("a message in time") {
            Some(Ok(Message::Binary(b))) => return ServerMessage::decode(b.as_ref()).unwrap().body.unwrap(),
            Some(Ok(Message::Close(f))) => panic!("closed: {f:?}"),
            Some(Ok(_)) => {}
            other => panic!("{other:?}"),
        }
    }
}

/// An HTTP request by hand on a raw socket from `from`: the response's
/// status line and headers, and as much of its body as came with them.
pub async fn raw_request(from: &str, port: u16, request: &str) -> (TcpStream, String) {
    let mut tcp = tcp_from(from, port).await;
    tcp.write_all(request.as_bytes()).await.unwrap();
    let mut head = Vec::new();
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        let mut b = [0u8; 1024];
        let n = tokio::time::timeout(Duration::from_secs(10), tcp.read(&mut b)).await.expect("an answer in time").unwrap();
        assert!(n > 0, "closed without an answer: {}", String::from_utf8_lossy(&head));
        head.extend_from_slice(&b[..n]);
    }
    (tcp, String::from_utf8_lossy(&head).into_owned())
}

/// A WebSocket upgrade request for `/ws`, with these extra header lines.
pub fn upgrade_request(extra: &str) -> String {
    format!(
        "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n{extra}\r\n"
    )
}

/// A WebSocket by hand on a raw socket: the upgrade, answered 101, and
/// the challenge read.
pub async fn raw_upgrade(port: u16) -> TcpStream {
    let mut tcp = tcp_from("127.0.0.1", port).await;
    tcp.write_all(upgrade_request("").as_bytes()).await.unwrap();
    let mut head = Vec::new();
    while !head.ends_with(b"\r\n\r\n") {
        head.push(tcp.read_u8().await.unwrap());
    }
    assert!(String::from_utf8_lossy(&head).starts_with("HTTP/1.1 101"), "{}", String::from_utf8_lossy(&head));
    // An unmasked binary frame: ServerMessage.challenge (field 6) holding a 32-byte nonce (field 1).
    let mut frame = [0u8; 2 + 4 + auth::NONCE_LEN];
    tcp.read_exact(&mut frame).await.unwrap();
    assert_eq!(frame[..6], [0x82, 36, 0x32, 34, 0x0a, 32], "the challenge frame");
    tcp
}
