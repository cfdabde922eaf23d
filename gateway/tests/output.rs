//! A client that stops reading, against the real server: what is queued
//! for it stays within the session's output cap (its lowest-priority
//! impostors dropped), and another session goes on being served.

mod common;

use common::*;
use futures_util::SinkExt;
use std::net::SocketAddr;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use tokio::net::TcpSocket;
use trompe_core::camera::Camera;
use trompe_gateway::limits::Limits;
use trompe_gateway::server::Edge;
use trompe_proto::v1::{client_message, server_message};

const CAP: usize = 256 * 1024;

/// A logged-in session over a socket with a small receive buffer, so that
/// what the server sends piles up on the server's side, not in the kernel.
async fn stalled_session(port: u16) -> Ws {
    let socket = TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let tcp = socket.connect(SocketAddr::from(([127, 0, 0, 1], port))).await.unwrap();
    let mut ws = tokio_tungstenite::client_async(format!("ws://127.0.0.1:{port}/ws"), tcp).await.unwrap().0;
    log_in(&mut ws).await;
    match next_server_message(&mut ws).await {
        server_message::Body::SceneInfo(_) => ws,
        other => panic!("SceneInfo comes after the Hello, got {other:?}"),
    }
}

/// A walker's viewpoint at 1024x768, back and forth along the campus (it
/// never leaves it, however long the machine takes to fill the queue):
/// every step asks for new impostors.
fn walk(seq: u64) -> trompe_proto::v1::Viewpoint {
    let along = (4.0 * seq as f64) % 1120.0;
    let y = -280.0 + if along < 560.0 { along } else { 1120.0 - along };
    let yaw = 90.0 + 20.0 * ((seq as f64) * 0.3).sin();
    Camera::from_pose(&format!("0,{y},40,{yaw},-12").parse().unwrap(), 60.0, 1024, 768).unwrap().to_viewpoint(seq)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_holds_at_most_its_output_cap_and_others_are_served() {
    let limits = Limits { max_output_per_session: CAP, ..Limits::default() };
    let r = start_with(Edge { limits, ..Edge::default() }).await;
    let mut slow = stalled_session(r.port).await;
    // Walk without reading: each step's impostors queue up for it.
    let mut seq = 0;
    let walked = Instant::now();
    while walked.elapsed() < Duration::from_secs(180) && r.shared.outgoing_peak.load(Ordering::Relaxed) < CAP / 2 {
        seq += 1;
        slow.send(client(client_message::Body::Viewpoint(walk(seq)))).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let filled = r.shared.outgoing_peak.load(Ordering::Relaxed);
    let q = r.shared.queue.stats();
    assert!(
        filled >= CAP / 2,
        "the stalled client's queue never filled: {filled} bytes after {seq} viewpoints in {:.0} s ({} jobs submitted, {} queued)",
        walked.elapsed().as_secs_f64(),
        q.submitted,
        q.queued
    );
    // Another session is served meanwhile, while the stalled one walks on.
    let (mut ws, _) = session_from("127.0.0.1", r.port).await;
    let cam = Camera::from_pose(&"0,-250,60,90,-12".parse().unwrap(), 60.0, 320, 240).unwrap();
    ws.send(client(client_message::Body::Viewpoint(cam.to_viewpoint(1)))).await.unwrap();
    let served = Instant::now();
    let mut impostors = 0;
    while impostors < 4 {
        seq += 1;
        slow.send(client(client_message::Body::Viewpoint(walk(seq)))).await.unwrap();
        assert!(served.elapsed() < Duration::from_secs(60), "the other session got {impostors} impostors in 60 s");
        if let Ok(server_message::Body::Impostor(_)) = tokio::time::timeout(Duration::from_millis(100), next_server_message(&mut ws)).await
        {
            impostors += 1;
        }
    }
    // An impostor of the test scene at 1024x768 is well under 1 MiB: what
    // is queued past the cap is at most the one message that pushed it.
    let peak = r.shared.outgoing_peak.load(Ordering::Relaxed);
    assert!(peak <= CAP + (1 << 20), "a stalled session queued {peak} bytes, over its {CAP}-byte cap");
    eprintln!(
        "stalled session: {seq} viewpoints, peak queue {peak} bytes (cap {CAP}); the other got {impostors} impostors in {:.1} s",
        served.elapsed().as_secs_f64()
    );
}
