//! The real server on a loopback port, driven by a real WebSocket client:
//! admission, the SceneInfo, impostors for a viewpoint until the session
//! settles, and the static web client on the same port.

use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;
use trompe_core::camera::Camera;
use trompe_core::scene::synthetic;
use trompe_director::Settings;
use trompe_gateway::auth::Token;
use trompe_gateway::{codec, server};
use trompe_proto::v1::{self as pb, client_message, server_message, ClientMessage, ServerMessage, PROTOCOL_VERSION};
use trompe_render::{Quality, Renderer};

struct Running {
    port: u16,
    _pool: trompe_queue::worker::WorkerPool,
    _dir: TempDir,
    scene: Arc<trompe_core::scene::Scene>,
}

struct TempDir(std::path::PathBuf);
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

async fn start() -> Running {
    let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 4, ..Default::default() }));
    let renderer = Arc::new(Renderer::new(scene.clone(), Quality::uniform(1)).unwrap());
    let (shared, pool) = server::embedded(renderer, 2, Token::new("sesame"), Settings::default(), pb::Codec::ZlibRgba);
    let dir = std::env::temp_dir().join(format!("trompe-web-{}-{}", std::process::id(), rand_suffix()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("index.html"), "<!doctype html><title>Trompe</title>").unwrap();
    let listener = server::bind("127.0.0.1", 0).await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let web = dir.clone();
    tokio::spawn(async move { server::serve(listener, web, shared).await.unwrap() });
    Running { port, _pool: pool, _dir: TempDir(dir), scene }
}

fn rand_suffix() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
}

fn client(body: client_message::Body) -> Message {
    Message::Binary(ClientMessage { body: Some(body) }.encode_to_vec().into())
}

fn hello(token: &str, version: u32) -> Message {
    client(client_message::Body::Hello(pb::Hello { protocol_version: version, token: token.into(), client_name: "test".into() }))
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn connect(port: u16) -> Ws {
    tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{port}/ws")).await.unwrap().0
}

/// What the server sends until it closes: (data messages, binary or
/// text, close code, reason).
async fn until_close(ws: &mut Ws) -> (usize, u16, String) {
    let mut data = 0;
    loop {
        match tokio::time::timeout(Duration::from_secs(15), ws.next()).await.expect("the server answers") {
            Some(Ok(Message::Binary(_) | Message::Text(_))) => data += 1,
            Some(Ok(Message::Close(Some(f)))) => {
                // RFC 6455: a control frame carries at most 125 bytes; past
                // that a browser sees 1006 and none of the reason.
                assert!(
                    f.reason.len() <= trompe_gateway::server::MAX_CLOSE_REASON,
                    "a close reason of {} bytes: {}",
                    f.reason.len(),
                    f.reason
                );
                return (data, f.code.into(), f.reason.to_string());
            }
            Some(Ok(Message::Close(None))) | None => return (data, 0, String::new()),
            Some(Ok(_)) => {}
            Some(Err(e)) => panic!("{e}"),
        }
    }
}

async fn next_server_message(ws: &mut Ws) -> server_message::Body {
    loop {
        match tokio::time::timeout(Duration::from_secs(60), ws.next()).await.expect("a message in time") {
            Some(Ok(Message::Binary(b))) => return ServerMessage::decode(b.as_ref()).unwrap().body.unwrap(),
            Some(Ok(Message::Close(f))) => panic!("closed: {f:?}"),
            Some(Ok(_)) => {}
            other => panic!("{other:?}"),
        }
    }
}

/// A frame header that announces 1 MiB, from a client that has not said
/// Hello, then 10 bytes of it: refused from the header at once, not
/// buffered while the server waits for the rest (or for the Hello's
/// timeout); the server goes on serving others.
/// A WebSocket by hand on a raw socket: the upgrade, answered 101.
async fn raw_upgrade(port: u16) -> tokio::net::TcpStream {
    let mut tcp = tokio::net::TcpStream::connect(("127.0.0.1", port)).await.unwrap();
    let request = "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
                   Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
    tcp.write_all(request.as_bytes()).await.unwrap();
    let mut head = Vec::new();
    while !head.ends_with(b"\r\n\r\n") {
        let mut b = [0u8; 1];
        tcp.read_exact(&mut b).await.unwrap();
        head.push(b[0]);
    }
    assert!(String::from_utf8_lossy(&head).starts_with("HTTP/1.1 101"), "{}", String::from_utf8_lossy(&head));
    tcp
}

/// The server's answer to a refused message: a close frame (0x88) or the
/// end of the connection, within 5 s (well before the Hello's timeout);
/// a close frame's reason names the size limit.
async fn refused_at_once(tcp: &mut tokio::net::TcpStream) {
    let mut answer = [0u8; 256];
    let n = tokio::time::timeout(Duration::from_secs(5), tcp.read(&mut answer))
        .await
        .expect("refused at once, not after waiting for the rest of the message")
        .unwrap_or(0);
    if n > 0 {
        assert_eq!(answer[0], 0x88, "a close frame: {:?}", &answer[..n]);
        let reason = String::from_utf8_lossy(&answer[4.min(n)..n]).into_owned();
        assert!(reason.contains("too long") || reason.contains("limit") || reason.contains("size"), "{reason}");
    }
}

/// A masked client frame (the zero mask leaves the payload as it is).
fn raw_frame(first_byte: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = vec![first_byte, 0x80 | 127];
    f.extend_from_slice(&(payload.len() as u64).to_be_bytes());
    f.extend_from_slice(&[0; 4]);
    f.extend_from_slice(payload);
    f
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_oversize_frame_is_refused_from_its_header() {
    let r = start().await;
    let mut tcp = raw_upgrade(r.port).await;
    let announced: u64 = 1 << 20;
    assert!(announced as usize > server::MAX_CLIENT_MESSAGE);
    // FIN + binary; masked, 64-bit length; the mask; 10 bytes of payload.
    let mut frame = vec![0x82, 0x80 | 127];
    frame.extend_from_slice(&announced.to_be_bytes());
    frame.extend_from_slice(&[1, 2, 3, 4]);
    frame.extend_from_slice(&[0u8; 10]);
    tcp.write_all(&frame).await.unwrap();
    refused_at_once(&mut tcp).await;
    // Others are still served.
    let mut ws = connect(r.port).await;
    ws.send(hello("sesame", PROTOCOL_VERSION)).await.unwrap();
    assert!(matches!(next_server_message(&mut ws).await, server_message::Body::SceneInfo(_)));
}

/// Fragments each under the frame limit that add up past the message
/// limit: refused once the total passes it, the rest never awaited.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fragmented_message_over_the_limit_is_refused() {
    let r = start().await;
    let mut tcp = raw_upgrade(r.port).await;
    let piece = vec![0u8; 40 * 1024];
    assert!(piece.len() < server::MAX_CLIENT_MESSAGE && 2 * piece.len() > server::MAX_CLIENT_MESSAGE);
    // A binary frame without FIN, then a continuation without FIN: the
    // message is never finished.
    tcp.write_all(&raw_frame(0x02, &piece)).await.unwrap();
    tcp.write_all(&raw_frame(0x00, &piece)).await.unwrap();
    refused_at_once(&mut tcp).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_without_the_token_get_no_bytes_and_a_reason() {
    let r = start().await;
    for first in
        [hello("wrong", PROTOCOL_VERSION), hello("", PROTOCOL_VERSION), client(client_message::Body::Viewpoint(pb::Viewpoint::default()))]
    {
        let mut ws = connect(r.port).await;
        ws.send(first).await.unwrap();
        let (data, code, reason) = until_close(&mut ws).await;
        assert_eq!(data, 0, "no message of any kind before admission");
        assert_eq!(code, pb::CloseCode::Unauthorized as i32 as u16);
        assert!(reason.contains("token"), "{reason}");
    }
    let mut ws = connect(r.port).await;
    ws.send(hello("sesame", 999)).await.unwrap();
    let (data, code, reason) = until_close(&mut ws).await;
    assert_eq!((data, code), (0, pb::CloseCode::UnsupportedVersion as i32 as u16));
    assert!(reason.contains("999") && reason.contains(&PROTOCOL_VERSION.to_string()), "{reason}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewpoint_brings_decodable_impostors_until_the_session_settles() {
    let r = start().await;
    let mut ws = connect(r.port).await;
    ws.send(hello("sesame", PROTOCOL_VERSION)).await.unwrap();
    let server_message::Body::SceneInfo(info) = next_server_message(&mut ws).await else { panic!("SceneInfo comes first") };
    assert_eq!(info.object_count as usize, r.scene.cut.len());
    assert_eq!(info.tiles.unwrap().nx, 4);
    assert!(info.glass_f0 > 0.0, "SceneInfo says how window glass reflects");

    let cam = Camera::from_pose(&"0,-250,60,90,-12".parse().unwrap(), 60.0, 320, 240).unwrap();
    ws.send(client(client_message::Body::Viewpoint(cam.to_viewpoint(1)))).await.unwrap();
    let (mut impostors, mut with_glass) = (0, 0);
    loop {
        match next_server_message(&mut ws).await {
            server_message::Body::Impostor(u) => {
                impostors += 1;
                assert_eq!(u.corners.len(), 4);
                let codec = pb::Codec::try_from(u.codec).unwrap();
                let rgba = codec::decode(&u.payload, codec, u.width, u.height).unwrap();
                assert!(rgba.chunks_exact(4).any(|p| p[3] > 0), "impostor {} is not empty", u.object_id);
                if !u.reflectance.is_empty() {
                    // Glass fraction and normal per texel, in the payload's codec; glass only where covered.
                    let glass = codec::decode(&u.reflectance, codec, u.width, u.height).unwrap();
                    assert!(glass.chunks_exact(4).zip(rgba.chunks_exact(4)).all(|(g, p)| g[0] <= p[3]));
                    with_glass += 1;
                }
                assert_eq!(u.viewpoint_seq, 1);
            }
            server_message::Body::Stats(s) if s.viewpoint_seq == 1 && s.jobs_pending == 0 && impostors > 0 => {
                assert_eq!(s.impostors_sent, impostors);
                assert_eq!(s.impostors_sent + s.impostors_empty, s.jobs_requested);
                break;
            }
            _ => {}
        }
    }
    assert!(impostors >= 4, "only {impostors} impostors");
    assert!(with_glass > 0 && with_glass < impostors, "{with_glass} of {impostors} impostors show window glass");

    // The same viewpoint again needs nothing new.
    ws.send(client(client_message::Body::Viewpoint(cam.to_viewpoint(2)))).await.unwrap();
    match next_server_message(&mut ws).await {
        server_message::Body::Stats(s) => assert_eq!((s.viewpoint_seq, s.jobs_pending), (2, 0)),
        other => panic!("expected Stats, got {other:?}"),
    }

    // A malformed message closes with a reason naming the problem.
    ws.send(Message::Binary(vec![0xff, 0xff, 0xff].into())).await.unwrap();
    let (_, code, reason) = until_close(&mut ws).await;
    assert_eq!(code, pb::CloseCode::BadMessage as i32 as u16);
    assert!(reason.contains("ClientMessage"), "{reason}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_web_client_is_served_on_the_same_port() {
    let r = start().await;
    let mut s = tokio::net::TcpStream::connect(("127.0.0.1", r.port)).await.unwrap();
    s.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").await.unwrap();
    let mut body = String::new();
    s.read_to_string(&mut body).await.unwrap();
    assert!(body.starts_with("HTTP/1.1 200"), "{body}");
    assert!(body.contains("<title>Trompe</title>"));
}
