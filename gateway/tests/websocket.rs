//! The real server on a loopback port, driven by a real WebSocket client:
//! the challenge and admission, the SceneInfo, impostors for a viewpoint
//! until the session settles, and the static web client on the same port.
//! The edge's refusals (foreign origins, replayed answers, failed logins,
//! connection caps, timeouts) are in `tests/edge.rs`.

mod common;

use common::*;
use futures_util::SinkExt;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;
use trompe_core::camera::Camera;
use trompe_gateway::auth::{self, Token};
use trompe_gateway::{codec, server};
use trompe_proto::v1::{self as pb, client_message, server_message, PROTOCOL_VERSION};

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
    session_from("127.0.0.1", r.port).await;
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

/// Hellos that do not prove the token, and a viewpoint instead of a
/// Hello: after the challenge, nothing but a close with a reason.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_without_the_token_get_no_bytes_and_a_reason() {
    let r = start().await;
    let wrong = |c: &pb::Challenge| hello(auth::answer(&Token::new("wrong"), c, "test"));
    let none = |_: &pb::Challenge| hello(pb::Hello { protocol_version: PROTOCOL_VERSION, client_name: "test".into(), proof: vec![] });
    let viewpoint = |_: &pb::Challenge| client(client_message::Body::Viewpoint(pb::Viewpoint::default()));
    let firsts: [&dyn Fn(&pb::Challenge) -> Message; 3] = [&wrong, &none, &viewpoint];
    for first in firsts {
        let mut ws = connect(r.port).await;
        let c = challenge(&mut ws).await;
        assert_eq!(c.nonce.len(), auth::NONCE_LEN);
        ws.send(first(&c)).await.unwrap();
        let (data, code, reason) = until_close(&mut ws).await;
        assert_eq!(data, 0, "no message of any kind before admission");
        assert_eq!(code, pb::CloseCode::Unauthorized as i32 as u16);
        assert!(reason.contains("token"), "{reason}");
    }
    let mut ws = connect(r.port).await;
    let c = challenge(&mut ws).await;
    let old = pb::Hello { protocol_version: 1, ..auth::answer(&Token::new(TOKEN), &c, "test") };
    ws.send(hello(old)).await.unwrap();
    let (data, code, reason) = until_close(&mut ws).await;
    assert_eq!((data, code), (0, pb::CloseCode::UnsupportedVersion as i32 as u16));
    assert!(reason.contains("version 1;") && reason.contains(&PROTOCOL_VERSION.to_string()), "{reason}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_viewpoint_brings_decodable_impostors_until_the_session_settles() {
    let r = start().await;
    let (mut ws, info) = session_from("127.0.0.1", r.port).await;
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
                    // Glass fraction and normal per texel, in its own (lossless) codec; glass only where covered.
                    let glass_codec = pb::Codec::try_from(u.reflectance_codec).unwrap();
                    assert!(matches!(glass_codec, pb::Codec::ZlibRgba | pb::Codec::RawRgba), "{glass_codec:?}");
                    let glass = codec::decode(&u.reflectance, glass_codec, u.width, u.height).unwrap();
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
