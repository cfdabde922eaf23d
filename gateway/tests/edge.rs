//! The edge's refusals on a real server on loopback: a foreign page origin
//! is answered 403 before any upgrade, an answer replayed from another
//! connection is refused, failed logins are throttled per address,
//! connections are capped per address, and half-sent headers, a missing
//! Hello and a silent session are closed after their timeouts; each time
//! the server goes on serving everyone else. Several loopback addresses
//! (127.0.0.x) stand for several machines.

mod common;

use common::*;
use futures_util::{SinkExt, StreamExt};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_tungstenite::tungstenite::Message;
use trompe_gateway::auth::{self, Token};
use trompe_gateway::limits::Limits;
use trompe_gateway::origin::AllowedOrigins;
use trompe_gateway::server::Edge;
use trompe_proto::v1::{self as pb, server_message};

fn limits(l: Limits) -> Edge {
    Edge { limits: l, ..Edge::default() }
}

const UNAUTHORIZED: u16 = pb::CloseCode::Unauthorized as i32 as u16;
const TOO_MANY_ATTEMPTS: u16 = pb::CloseCode::TooManyAttempts as i32 as u16;
const TIMEOUT: u16 = pb::CloseCode::Timeout as i32 as u16;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foreign_origin_is_refused_with_403_before_the_upgrade() {
    let r = start_with(Edge { origins: AllowedOrigins::new(["https://viewer.example"]).unwrap(), ..Edge::default() }).await;
    let (_, head) = raw_request("127.0.0.1", r.port, &upgrade_request("Origin: http://evil.example\r\n")).await;
    assert!(head.starts_with("HTTP/1.1 403"), "{head}");
    assert!(head.contains("--allow-origin"), "the body says what to do: {head}");
    for allowed in [format!("http://127.0.0.1:{}", r.port), "http://localhost:3000".into(), "https://viewer.example".into()] {
        let (_, head) = raw_request("127.0.0.1", r.port, &upgrade_request(&format!("Origin: {allowed}\r\n"))).await;
        assert!(head.starts_with("HTTP/1.1 101"), "{allowed}: {head}");
    }
    // Not an upgrade at all: the library's refusal.
    let (_, head) = raw_request("127.0.0.1", r.port, "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n").await;
    assert!(head.starts_with("HTTP/1.1 4"), "{head}");
}

/// An answer captured from one connection, sent on another: refused, as
/// is the same answer twice on one connection's successor.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replayed_answer_is_refused() {
    let r = start().await;
    let mut first = connect(r.port).await;
    let captured = log_in(&mut first).await;
    assert!(matches!(next_server_message(&mut first).await, server_message::Body::SceneInfo(_)), "the original is admitted");
    for _ in 0..2 {
        let mut replay = connect(r.port).await;
        challenge(&mut replay).await;
        replay.send(hello(captured.clone())).await.unwrap();
        let (data, code, reason) = until_close(&mut replay).await;
        assert_eq!((data, code), (0, UNAUTHORIZED), "{reason}");
        assert!(reason.contains("proof does not match"), "{reason}");
    }
}

/// Wrong answers from one address empty its bucket: it is then refused
/// at once, before a challenge, while another address logs in.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn failed_logins_are_throttled_per_address() {
    let r = start_with(limits(Limits { failed_login_burst: 3, failed_logins_per_s: 0.5, ..Limits::default() })).await;
    for _ in 0..3 {
        let mut ws = connect_from("127.0.0.3", r.port).await;
        let c = challenge(&mut ws).await;
        ws.send(hello(auth::answer(&Token::new("guess"), &c, "test"))).await.unwrap();
        assert_eq!(until_close(&mut ws).await.1, UNAUTHORIZED);
    }
    let t0 = Instant::now();
    let refusals = 20;
    for _ in 0..refusals {
        let mut ws = connect_from("127.0.0.3", r.port).await;
        let (data, code, reason) = until_close(&mut ws).await;
        assert_eq!((data, code), (0, TOO_MANY_ATTEMPTS), "{reason}");
        assert!(reason.contains("too many failed logins from 127.0.0.3; try again in 2 s"), "{reason}");
    }
    let each = t0.elapsed() / refusals;
    println!("a throttled address is refused in {:.2} ms per connection", each.as_secs_f64() * 1e3);
    assert!(each < Duration::from_millis(200), "{each:?}");
    session_from("127.0.0.4", r.port).await;
}

/// Headers sent but never finished: the connection is closed once the
/// header timeout passes, and the server serves others meanwhile.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn half_sent_headers_are_closed_after_the_timeout() {
    let timeout = Duration::from_secs(1);
    let r = start_with(limits(Limits { header_timeout: timeout, ..Limits::default() })).await;
    let mut tcp = tcp_from("127.0.0.1", r.port).await;
    tcp.write_all(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Half: ").await.unwrap();
    let t0 = Instant::now();
    session_from("127.0.0.1", r.port).await;
    let mut rest = Vec::new();
    let read = tokio::time::timeout(timeout * 5, tcp.read_to_end(&mut rest)).await.expect("closed within five timeouts");
    let closed_after = t0.elapsed();
    assert!(read.is_err() || String::from_utf8_lossy(&rest).is_empty() || String::from_utf8_lossy(&rest).starts_with("HTTP/1.1 408"));
    assert!(closed_after >= timeout * 9 / 10, "closed after {closed_after:?}, before the timeout");
    println!("half-sent headers closed after {:.2} s", closed_after.as_secs_f64());
}

/// The per-address cap: one address past it is answered 503 with the cap,
/// another is served, and a freed slot is used again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_are_capped_per_address() {
    let r = start_with(limits(Limits { max_per_address: 2, ..Limits::default() })).await;
    let (held, _) = session_from("127.0.0.5", r.port).await;
    let _idle = tcp_from("127.0.0.5", r.port).await;
    let (mut third, head) = raw_request("127.0.0.5", r.port, &upgrade_request("")).await;
    let mut body = String::new();
    let _ = third.read_to_string(&mut body).await;
    assert!(head.starts_with("HTTP/1.1 503"), "{head}");
    assert!((head + &body).contains("too many connections from 127.0.0.5 (limit 2)"), "{body}");
    match tokio_tungstenite::client_async(format!("ws://127.0.0.1:{}/ws", r.port), tcp_from("127.0.0.5", r.port).await).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => assert_eq!(response.status(), 503),
        other => panic!("expected a 503, got {:?}", other.map(|(_, r)| r)),
    }
    session_from("127.0.0.6", r.port).await;
    drop(held);
    let t0 = Instant::now();
    loop {
        let tcp = tcp_from("127.0.0.5", r.port).await;
        if let Ok((mut ws, _)) = tokio_tungstenite::client_async(format!("ws://127.0.0.1:{}/ws", r.port), tcp).await {
            challenge(&mut ws).await;
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "the closed session's slot was not freed");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_that_does_not_answer_the_challenge_is_closed() {
    let r = start_with(limits(Limits { hello_timeout: Duration::from_millis(500), ..Limits::default() })).await;
    let mut ws = connect(r.port).await;
    challenge(&mut ws).await;
    let t0 = Instant::now();
    let (data, code, reason) = until_close(&mut ws).await;
    assert_eq!((data, code), (0, TIMEOUT), "{reason}");
    assert!(reason.contains("no Hello within 0.5 s"), "{reason}");
    assert!(t0.elapsed() < Duration::from_secs(3));
}

/// A session is pinged: one whose client reads (and so answers) stays
/// open, one whose client has stopped reading is closed after the idle
/// timeout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_session_is_closed_after_the_idle_timeout() {
    let idle = Duration::from_millis(900);
    let r = start_with(limits(Limits { idle_timeout: idle, ping_interval: idle / 3, ..Limits::default() })).await;
    let (mut silent, _) = session_from("127.0.0.1", r.port).await;
    let (mut live, _) = session_from("127.0.0.1", r.port).await;
    let (mut pings, t0) = (0, Instant::now());
    while t0.elapsed() < idle * 3 {
        match tokio::time::timeout(Duration::from_millis(100), live.next()).await {
            Ok(Some(Ok(Message::Ping(_)))) => pings += 1,
            Ok(Some(Ok(Message::Close(f)))) => panic!("a session that answers pings was closed: {f:?}"),
            _ => {}
        }
    }
    assert!(pings >= 5, "{pings} pings in {:?}", idle * 3);
    // The silent client's pongs were never written; read its socket by hand
    // (a WebSocket client would answer the pings now, into a closed socket).
    let (code, reason) = close_frame(silent.get_mut()).await;
    assert_eq!(code, TIMEOUT, "{reason}");
    assert!(reason.contains("nothing heard for 0.9 s"), "{reason}");
}

/// Reads a server's unmasked frames off `tcp` up to its close frame: the
/// close code and reason.
async fn close_frame(tcp: &mut tokio::net::TcpStream) -> (u16, String) {
    loop {
        let (op, len) = (tcp.read_u8().await.unwrap() & 0x0f, tcp.read_u8().await.unwrap());
        let len = match len {
            126 => u64::from(tcp.read_u16().await.unwrap()),
            127 => tcp.read_u64().await.unwrap(),
            n => u64::from(n),
        };
        let mut payload = vec![0u8; len as usize];
        tcp.read_exact(&mut payload).await.unwrap();
        if op == 0x8 {
            return (u16::from_be_bytes([payload[0], payload[1]]), String::from_utf8_lossy(&payload[2..]).into_owned());
        }
    }
}

/// A session that floods viewpoints has them decided at most once per
/// viewpoint interval, and the newest of them last: what waits is
/// replaced by what comes after it, never queued.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_viewpoints_is_decided_once_an_interval_ending_with_the_newest() {
    use trompe_core::camera::Camera;
    use trompe_proto::v1::client_message;
    let interval = Duration::from_millis(100);
    let r = start_with(limits(Limits { viewpoint_interval: interval, ..Limits::default() })).await;
    let (mut ws, _) = session_from("127.0.0.1", r.port).await;
    let n = 400u64;
    let t0 = Instant::now();
    for seq in 1..=n {
        let pose = format!("{},-250,60,90,-12", seq as f64 * 0.05).parse().unwrap();
        let cam = Camera::from_pose(&pose, 60.0, 320, 240).unwrap();
        ws.send(client(client_message::Body::Viewpoint(cam.to_viewpoint(seq)))).await.unwrap();
    }
    // Every Stats names the last viewpoint decided; results repeat it.
    let mut decided: Vec<u64> = Vec::new();
    while decided.last() != Some(&n) {
        if let server_message::Body::Stats(s) = next_server_message(&mut ws).await {
            if decided.last() != Some(&s.viewpoint_seq) {
                decided.push(s.viewpoint_seq);
            }
        }
    }
    let most = (t0.elapsed().as_secs_f64() / interval.as_secs_f64()).floor() as usize + 2;
    assert!(decided.len() <= most, "{} viewpoints decided in {:?}: {decided:?}", decided.len(), t0.elapsed());
    assert!(decided.windows(2).all(|w| w[0] < w[1]), "{decided:?}");
}

/// Static files come with the page's security headers; hidden names and
/// symbolic links in the web folder are not served, however the path is
/// spelled, and files beside them still are.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn static_files_carry_security_headers_and_hidden_files_and_links_are_not_served() {
    let r = start().await;
    let outside = tempfile::tempdir().unwrap();
    std::fs::write(outside.path().join("secret.txt"), "outside the web folder").unwrap();
    let web = r.web_dir();
    std::fs::write(web.join(".env"), "TROMPE_TOKEN=hidden").unwrap();
    std::fs::create_dir(web.join(".git")).unwrap();
    std::fs::write(web.join(".git").join("config"), "hidden").unwrap();
    std::fs::create_dir(web.join("assets")).unwrap();
    std::fs::write(web.join("assets").join("app.js"), "console.log(1)").unwrap();
    std::os::unix::fs::symlink(outside.path().join("secret.txt"), web.join("assets").join("linked.js")).unwrap();
    std::os::unix::fs::symlink(outside.path(), web.join("elsewhere")).unwrap();
    let get = |path: &str| format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n");

    let (_, head) = raw_request("127.0.0.1", r.port, &get("/")).await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    let lower = head.to_ascii_lowercase();
    for h in [
        "x-content-type-options: nosniff",
        "referrer-policy: no-referrer",
        "x-frame-options: deny",
        "content-security-policy: default-src 'self'",
    ] {
        assert!(lower.contains(h), "no {h:?} in {head}");
    }
    let (_, head) = raw_request("127.0.0.1", r.port, &get("/assets/app.js")).await;
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    for path in ["/.env", "/%2eenv", "/.git/config", "/assets/linked.js", "/elsewhere/secret.txt", "/assets/%2e%2e/.env"] {
        let (_, head) = raw_request("127.0.0.1", r.port, &get(path)).await;
        assert!(head.starts_with("HTTP/1.1 404"), "{path}: {head}");
    }
    let (_, head) = raw_request("127.0.0.1", r.port, &get("/")).await;
    assert!(head.starts_with("HTTP/1.1 200"), "still serving: {head}");
}
