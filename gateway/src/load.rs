//! A load test of a gateway over loopback (`trompe bench load`): `clients`
//! logged-in clients walking the campus and sending viewpoints at a
//! browser's 20 a second, beside one slow reader (one message a second)
//! and one flood client (viewpoints as fast as its socket takes them).
//! It measures, and asserts nothing: the errors the well-behaved clients
//! met, their latency from a viewpoint to the first impostor it asked for,
//! how many of the flood's viewpoints were decided, and the server's
//! resident memory every second.
//!
//! Clients log in as the page does (the server's challenge answered with
//! the token's HMAC proof, [`crate::auth::answer`]), over real WebSockets.

use crate::auth::{self, Token};
use crate::limits::Limits;
use crate::server::{self, Edge, Shared};
use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use serde::Serialize;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};
use trompe_core::camera::Camera;
use trompe_proto::v1::{self as pb, client_message, server_message, ClientMessage, ServerMessage};
use trompe_queue::worker::WorkerPool;
use trompe_render::Renderer;

/// What to run against the server.
#[derive(Clone, Debug)]
pub struct Load {
    /// Well-behaved walking clients.
    pub clients: usize,
    pub duration: Duration,
    /// Their viewpoints per second.
    pub rate_hz: f64,
    /// Also one client that reads one message a second...
    pub slow_reader: bool,
    /// ...and one that sends viewpoints as fast as its socket takes them.
    pub flood: bool,
    /// The walkers' viewport.
    pub width: u32,
    pub height: u32,
    /// Metres every walker's lane is moved east: runs on one server with
    /// different shifts see different impostor planes (the renderer keeps
    /// what it made, and would hand a repeated walk its images made).
    pub lane_shift_m: f64,
}

impl Default for Load {
    fn default() -> Self {
        Load {
            clients: 64,
            duration: Duration::from_secs(60),
            rate_hz: 20.0,
            slow_reader: true,
            flood: true,
            width: 320,
            height: 240,
            lane_shift_m: 0.0,
        }
    }
}

/// What a run measured.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Report {
    pub clients: usize,
    pub seconds: f64,
    /// What went wrong for the well-behaved clients, one line each.
    pub errors: Vec<String>,
    pub viewpoints_sent: u64,
    /// Viewpoints of theirs that an impostor answered...
    pub latencies: usize,
    /// ...and the time from each to its first impostor, milliseconds.
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub impostors: u64,
    /// The server's resident memory, MiB, once a second from the start.
    pub rss_mib: Vec<f64>,
    pub flood: Option<Flood>,
    pub slow: Option<Slow>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Flood {
    pub sent: u64,
    /// Distinct viewpoints the server decided (its Stats' viewpoint_seq).
    pub decided: u64,
    pub sent_per_s: f64,
    pub decided_per_s: f64,
    pub error: Option<String>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Slow {
    pub read: u64,
    pub error: Option<String>,
}

impl Report {
    /// The largest growth of resident memory over the first sample, MiB.
    pub fn rss_growth_mib(&self) -> f64 {
        let first = self.rss_mib.first().copied().unwrap_or(0.0);
        self.rss_mib.iter().fold(0.0f64, |m, r| m.max(r - first))
    }

    /// The report as a table.
    pub fn table(&self) -> String {
        let mut t = String::new();
        let rss = |f: fn(f64, f64) -> f64| self.rss_mib.iter().copied().reduce(f).unwrap_or(f64::NAN);
        let mut row = |k: &str, v: String| t.push_str(&format!("| {k:<44} | {v:>14} |\n"));
        row("well-behaved clients", self.clients.to_string());
        row("seconds", format!("{:.1}", self.seconds));
        row("errors (well-behaved clients)", self.errors.len().to_string());
        row("viewpoints sent (well-behaved)", self.viewpoints_sent.to_string());
        row("viewpoints answered by an impostor", self.latencies.to_string());
        row("impostors received (well-behaved)", self.impostors.to_string());
        row("viewpoint to first impostor p50, ms", format!("{:.1}", self.p50_ms));
        row("viewpoint to first impostor p99, ms", format!("{:.1}", self.p99_ms));
        row("server RSS first / max / last, MiB", format!("{:.0} / {:.0} / {:.0}", rss(|a, _| a), rss(f64::max), rss(|_, b| b)));
        if let Some(f) = &self.flood {
            row("flood: viewpoints sent per second", format!("{:.0}", f.sent_per_s));
            row("flood: viewpoints decided per second", format!("{:.1}", f.decided_per_s));
            row("flood: error", f.error.clone().unwrap_or_else(|| "none".into()));
        }
        if let Some(s) = &self.slow {
            row("slow reader: messages read", s.read.to_string());
            row("slow reader: error", s.error.clone().unwrap_or_else(|| "none".into()));
        }
        for e in self.errors.iter().take(10) {
            t.push_str(&format!("error: {e}\n"));
        }
        t
    }
}

/// A gateway serving on a loopback port in this process, its render
/// workers and a one-file web folder (removed when dropped).
pub struct Local {
    pub addr: SocketAddr,
    pub token: Token,
    pub shared: Arc<Shared>,
    _pool: WorkerPool,
    dir: PathBuf,
}

impl Drop for Local {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Starts a gateway on 127.0.0.1 (a free port) with `workers` render
/// threads and these limits, as `trompe serve` would.
pub async fn serve_locally(renderer: Arc<Renderer>, workers: usize, limits: Limits) -> anyhow::Result<Local> {
    let token = Token::random();
    let (shared, pool) = server::embedded(renderer, workers, token.clone(), Default::default(), crate::codec::Policy::Zlib);
    let dir = std::env::temp_dir().join(format!("trompe-load-{}-{}", std::process::id(), rand::random::<u64>()));
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("index.html"), "<!doctype html><title>Trompe load test</title>")?;
    let listener = server::bind("127.0.0.1", 0).await?;
    let addr = listener.local_addr()?;
    let (serving, web) = (shared.clone(), dir.clone());
    tokio::spawn(async move {
        if let Err(e) = server::serve(listener, web, serving, Edge { limits, ..Edge::default() }).await {
            tracing::error!("the load test's server stopped: {e}");
        }
    });
    Ok(Local { addr, token, shared, _pool: pool, dir })
}

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

fn viewpoint(vp: pb::Viewpoint) -> Message {
    Message::Binary(ClientMessage { body: Some(client_message::Body::Viewpoint(vp)) }.encode_to_vec().into())
}

/// The next server message, or why there is none.
async fn next(ws: &mut Ws) -> Result<server_message::Body, String> {
    loop {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => {
                let m = ServerMessage::decode(b.as_ref()).map_err(|e| format!("not a ServerMessage: {e}"))?;
                return m.body.ok_or_else(|| "an empty ServerMessage".to_string());
            }
            Some(Ok(Message::Close(f))) => return Err(format!("closed by the server: {f:?}")),
            Some(Ok(_)) => {}
            Some(Err(e)) => return Err(format!("connection error: {e}")),
            None => return Err("the connection ended".into()),
        }
    }
}

/// A WebSocket logged in as `name`, its SceneInfo read.
async fn log_in(addr: SocketAddr, token: &Token, name: &str) -> Result<Ws, String> {
    let url = format!("ws://{addr}/ws");
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await.map_err(|e| format!("{name}: connecting to {url}: {e}"))?;
    let challenge = match next(&mut ws).await.map_err(|e| format!("{name}: before the challenge: {e}"))? {
        server_message::Body::Challenge(c) => c,
        other => return Err(format!("{name}: expected the challenge, got {other:?}")),
    };
    let hello = auth::answer(token, &challenge, name);
    let msg = Message::Binary(ClientMessage { body: Some(client_message::Body::Hello(hello)) }.encode_to_vec().into());
    ws.send(msg).await.map_err(|e| format!("{name}: sending the Hello: {e}"))?;
    match next(&mut ws).await.map_err(|e| format!("{name}: after the Hello: {e}"))? {
        server_message::Body::SceneInfo(_) => Ok(ws),
        other => Err(format!("{name}: expected the SceneInfo, got {other:?}")),
    }
}

/// Client `index` of `of`'s camera `t` seconds into its walk: a lane of
/// its own across the campus, north and back at 10 m/s between y = -250 m
/// and 250 m (within the smallest test campus), swaying its view.
fn walk(index: usize, of: usize, t: f64, load: &Load, seq: u64) -> pb::Viewpoint {
    let x = -150.0 + load.lane_shift_m + 300.0 * index as f64 / of.max(2).saturating_sub(1) as f64;
    let along = (10.0 * t) % 1000.0;
    let (y, vy) = if along < 500.0 { (-250.0 + along, 10.0) } else { (750.0 - along, -10.0) };
    let yaw = if vy > 0.0 { 90.0 } else { -90.0 } + 15.0 * (0.5 * t + index as f64).sin();
    let cam = Camera::from_pose(&format!("{x},{y},50,{yaw},-12").parse().expect("a pose"), 60.0, load.width, load.height)
        .expect("a valid camera");
    pb::Viewpoint { client_time_ms: t * 1e3, velocity: Some(pb::Vec3 { x: 0.0, y: vy, z: 0.0 }), ..cam.to_viewpoint(seq) }
}

/// What one walking client measured.
#[derive(Default)]
struct Walked {
    sent: u64,
    messages: u64,
    impostors: u64,
    latencies_ms: Vec<f64>,
    error: Option<String>,
    /// Distinct viewpoints decided (the flood's measure).
    decided: u64,
}

/// How a client reads.
#[derive(Clone, Copy, PartialEq)]
enum Reader {
    Prompt,
    /// One message a second.
    Slow,
}

/// One client until `end`: viewpoints every `interval` (none: as fast as
/// the socket takes them), read promptly or slowly.
async fn client(
    addr: SocketAddr,
    token: Token,
    index: usize,
    load: Load,
    interval: Option<Duration>,
    reader: Reader,
    end: Instant,
) -> Walked {
    let name = format!("load-{index}");
    let ws = match log_in(addr, &token, &name).await {
        Ok(ws) => ws,
        Err(e) => return Walked { error: Some(e), ..Walked::default() },
    };
    let (mut tx, mut rx) = ws.split();
    let sent_at: Arc<Mutex<Vec<Instant>>> = Arc::default();
    let start = Instant::now();
    let sender = {
        let (sent_at, load) = (sent_at.clone(), load.clone());
        tokio::spawn(async move {
            let mut seq = 0u64;
            while Instant::now() < end {
                seq += 1;
                let vp = walk(index, load.clients, start.elapsed().as_secs_f64(), &load, seq);
                sent_at.lock().expect("not poisoned").push(Instant::now());
                // A send the server's flow control holds up ends with the run.
                match tokio::time::timeout_at(end.into(), tx.send(viewpoint(vp))).await {
                    Err(_) => return (seq - 1, None),
                    Ok(Err(e)) => return (seq - 1, Some(format!("{name}: sending viewpoint {seq}: {e}"))),
                    Ok(Ok(())) => {}
                }
                match interval {
                    Some(i) => tokio::time::sleep(i).await,
                    None => tokio::task::yield_now().await,
                }
            }
            let _ = tx.send(Message::Close(None)).await;
            (seq, None)
        })
    };
    let mut w = Walked::default();
    let mut answered = std::collections::HashSet::new();
    let mut decided = std::collections::HashSet::new();
    while Instant::now() < end {
        if reader == Reader::Slow {
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
        let msg = match tokio::time::timeout_at(end.into(), rx.next()).await {
            Err(_) => break,
            Ok(m) => m,
        };
        w.messages += 1;
        let body = match msg {
            Some(Ok(Message::Binary(b))) => ServerMessage::decode(b.as_ref()).ok().and_then(|m| m.body),
            Some(Ok(Message::Close(f))) => {
                w.error = Some(format!("closed by the server: {f:?}"));
                break;
            }
            Some(Ok(_)) => None,
            Some(Err(e)) => {
                w.error = Some(format!("connection error: {e}"));
                break;
            }
            None => {
                w.error = Some("the connection ended".into());
                break;
            }
        };
        match body {
            Some(server_message::Body::Impostor(u)) => {
                w.impostors += 1;
                if answered.insert(u.viewpoint_seq) {
                    let sent = sent_at.lock().expect("not poisoned").get(u.viewpoint_seq.wrapping_sub(1) as usize).copied();
                    if let Some(t) = sent {
                        w.latencies_ms.push(t.elapsed().as_secs_f64() * 1e3);
                    }
                }
            }
            Some(server_message::Body::Stats(s)) => {
                decided.insert(s.viewpoint_seq);
            }
            _ => {}
        }
    }
    let (sent, send_error) = sender.await.unwrap_or((0, Some("the sender panicked".into())));
    w.sent = sent;
    w.decided = decided.len() as u64;
    if w.error.is_none() {
        w.error = send_error;
    }
    if let Some(e) = &mut w.error {
        *e = format!("client {index}: {e}");
    }
    w
}

/// Resident memory of process `pid` (this one: "self"), MiB.
pub fn rss_mib(pid: &str) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs `load` against the gateway at `addr` (loopback only), sampling
/// the resident memory of process `pid` ("self" for a server in this
/// process) once a second.
pub async fn run(addr: SocketAddr, token: &Token, load: &Load, pid: &str) -> anyhow::Result<Report> {
    anyhow::ensure!(addr.ip().is_loopback(), "the load test runs on loopback only, not against {addr}");
    anyhow::ensure!(load.rate_hz > 0.0 && load.rate_hz.is_finite(), "the viewpoint rate must be a positive number, not {}", load.rate_hz);
    let end = Instant::now() + load.duration;
    let interval = Duration::from_secs_f64(1.0 / load.rate_hz);
    let sampler = {
        let pid = pid.to_owned();
        tokio::spawn(async move {
            let mut samples = Vec::new();
            let mut tick = tokio::time::interval(Duration::from_secs(1));
            while Instant::now() < end {
                tick.tick().await;
                samples.extend(rss_mib(&pid));
            }
            samples
        })
    };
    let spawn = |index: usize, interval: Option<Duration>, reader: Reader| {
        tokio::spawn(client(addr, token.clone(), index, load.clone(), interval, reader, end))
    };
    let walkers: Vec<_> = (0..load.clients).map(|i| spawn(i, Some(interval), Reader::Prompt)).collect();
    let slow = load.slow_reader.then(|| spawn(load.clients, Some(interval), Reader::Slow));
    let flood = load.flood.then(|| spawn(load.clients + 1, None, Reader::Prompt));
    let mut report = Report { clients: load.clients, seconds: load.duration.as_secs_f64(), ..Report::default() };
    let mut latencies = Vec::new();
    for w in walkers {
        let w = w.await?;
        report.viewpoints_sent += w.sent;
        report.impostors += w.impostors;
        latencies.extend(w.latencies_ms);
        report.errors.extend(w.error);
    }
    latencies.sort_by(f64::total_cmp);
    (report.latencies, report.p50_ms, report.p99_ms) = (latencies.len(), percentile(&latencies, 0.5), percentile(&latencies, 0.99));
    if let Some(s) = slow {
        let s = s.await?;
        report.slow = Some(Slow { read: s.messages, error: s.error });
    }
    if let Some(f) = flood {
        let f = f.await?;
        let secs = load.duration.as_secs_f64();
        report.flood = Some(Flood {
            sent: f.sent,
            decided: f.decided,
            sent_per_s: f.sent as f64 / secs,
            decided_per_s: f.decided as f64 / secs,
            error: f.error,
        });
    }
    report.rss_mib = sampler.await?;
    Ok(report)
}
