//! The network edge: one port serving the built web client over HTTP and
//! the protocol over a WebSocket at `/ws` (axum's upgrade, on hyper
//! connections this module accepts itself so that every connection is
//! counted and its headers timed). An upgrade from a foreign page origin is
//! refused with 403; each WebSocket is challenged, admitted by its Hello's
//! proof, gets the SceneInfo, and then shuttles viewpoints to its session
//! and finished impostors back.

use crate::auth::{admit, Challenge, HelloKey, Refusal, Token};
use crate::codec;
use crate::hub::ResultHub;
use crate::limits::{Connections, FailedLogins, Limits, Slot};
use crate::origin::AllowedOrigins;
use crate::outbox::{Kind, Outbox};
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Extension, Router};
use futures_util::stream::{SplitSink, SplitStream};
use futures_util::{SinkExt, StreamExt};
use hyper_util::rt::{TokioIo, TokioTimer};
use prost::Message as _;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Notify;
use tower::ServiceExt as _;
use tower_http::services::ServeDir;
use trompe_core::camera::Camera;
use trompe_core::scene::Scene;
use trompe_director::session::{Outcome, Payload, Session, Work};
use trompe_director::Settings;
use trompe_proto::v1::{self as pb, client_message, server_message, ClientMessage, CloseCode, Hello, ServerMessage};
use trompe_queue::worker::WorkerPool;
use trompe_queue::{InProcessQueue, JobQueue, JobResult};
use trompe_render::Renderer;

/// Largest client message accepted (viewpoints are ~150 bytes), and
/// largest frame: a frame that announces more is refused from its header,
/// before any of it is buffered.
pub const MAX_CLIENT_MESSAGE: usize = 64 * 1024;
/// What is read from a client's socket at a time.
const READ_BUFFER: usize = 16 * 1024;

/// What every connection shares.
pub struct Shared {
    pub scene: Arc<Scene>,
    pub queue: Arc<dyn JobQueue>,
    pub hub: Arc<ResultHub>,
    pub token: Token,
    pub settings: Settings,
    pub codec: codec::Policy,
    /// The most bytes any one session has had queued for its client.
    pub outgoing_peak: AtomicUsize,
    next_session: AtomicU64,
}

impl Shared {
    pub fn new(scene: Arc<Scene>, queue: Arc<dyn JobQueue>, hub: Arc<ResultHub>, token: Token, settings: Settings) -> Self {
        Shared {
            scene,
            queue,
            hub,
            token,
            settings,
            codec: codec::Policy::Zlib,
            outgoing_peak: AtomicUsize::new(0),
            next_session: AtomicU64::new(1),
        }
    }

    /// Session ids start after `base`: gateways sharing one cluster queue
    /// each take their own range.
    pub fn sessions_after(self, base: u64) -> Self {
        Shared { next_session: AtomicU64::new(base + 1), ..self }
    }
}

/// The embedded one-process cluster: an in-process queue and `workers`
/// render threads behind it. Keep the pool alive as long as the server.
pub fn embedded(
    renderer: Arc<Renderer>,
    workers: usize,
    token: Token,
    settings: Settings,
    codec: codec::Policy,
) -> (Arc<Shared>, WorkerPool) {
    let queue: Arc<dyn JobQueue> = Arc::new(InProcessQueue::new());
    let hub = Arc::new(ResultHub::default());
    let pool = WorkerPool::start(workers, queue.clone(), renderer.clone(), hub.clone());
    let shared = Shared { codec, ..Shared::new(renderer.scene().clone(), queue, hub, token, settings) };
    (Arc::new(shared), pool)
}

/// Who the edge lets in, and how much each may spend.
#[derive(Clone, Debug, Default)]
pub struct Edge {
    /// Page origins allowed besides the server's own and loopback.
    pub origins: AllowedOrigins,
    pub limits: Limits,
    /// Served over TLS with this configuration ([`crate::tls`]), or plain.
    pub tls: Option<Arc<tokio_rustls::rustls::ServerConfig>>,
}

/// The state of a serving edge: the sessions' [`Shared`], the Hello key,
/// and what connections have spent.
struct Gate {
    shared: Arc<Shared>,
    key: HelloKey,
    edge: Edge,
    connections: Arc<Connections>,
    failed_logins: FailedLogins,
}

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("the web client is not built: {0} has no index.html (run `npm run build:web`, or pass --web-dir)")]
    NoWebClient(PathBuf),
    #[error("could not listen on {addr}: {source}")]
    Bind { addr: String, source: std::io::Error },
}

pub async fn bind(host: &str, port: u16) -> Result<TcpListener, ServeError> {
    let addr = format!("{host}:{port}");
    TcpListener::bind(&addr).await.map_err(|source| ServeError::Bind { addr, source })
}

/// Serves until the process ends: every connection accepted within the
/// edge's caps is served HTTP/1.1 with a header-read timeout; one over
/// them is answered 503 with the cap it passed.
pub async fn serve(listener: TcpListener, web_dir: PathBuf, shared: Arc<Shared>, edge: Edge) -> Result<(), ServeError> {
    if !web_dir.join("index.html").is_file() {
        return Err(ServeError::NoWebClient(web_dir));
    }
    let key = shared.token.key();
    let gate = Arc::new(Gate { shared, key, edge, connections: Arc::default(), failed_logins: FailedLogins::default() });
    let files = Router::new()
        .fallback_service(ServeDir::new(&web_dir))
        .layer(axum::middleware::from_fn_with_state(Arc::new(web_dir), only_plain_files))
        .layer(axum::middleware::map_response(page_headers));
    let app = Router::new().route("/ws", get(upgrade)).merge(files).with_state(gate.clone());
    loop {
        let (tcp, peer) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(e) => {
                // Out of descriptors, say: the listener stays, the next accept may work.
                tracing::warn!("accepting a connection: {e}");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let (tls, header_timeout) = (gate.edge.tls.clone(), gate.edge.limits.header_timeout);
        match gate.connections.admit(peer.ip(), &gate.edge.limits) {
            Ok(slot) => {
                let (slot, app) = (Arc::new(slot), app.clone());
                drop(tokio::spawn(async move {
                    match tls {
                        None => http(tcp, peer, slot, app, header_timeout).await,
                        Some(config) => {
                            if let Some(tls) = handshake(tcp, peer, config, header_timeout).await {
                                http(tls, peer, slot, app, header_timeout).await
                            }
                        }
                    }
                }));
            }
            Err(why) => {
                tracing::warn!(%peer, "turned a connection away: {why}");
                drop(tokio::spawn(async move {
                    match tls {
                        None => turn_away(tcp, why).await,
                        Some(config) => {
                            if let Some(tls) = handshake(tcp, peer, config, Duration::from_secs(1)).await {
                                turn_away(tls, why).await
                            }
                        }
                    }
                }));
            }
        }
    }
}

/// The TLS handshake of an accepted connection, within `timeout` (the
/// header-read timeout: a client that stalls in it is let go as one that
/// stalls in its headers is).
async fn handshake(
    tcp: TcpStream,
    peer: SocketAddr,
    config: Arc<tokio_rustls::rustls::ServerConfig>,
    timeout: Duration,
) -> Option<tokio_rustls::server::TlsStream<TcpStream>> {
    match tokio::time::timeout(timeout, tokio_rustls::TlsAcceptor::from(config).accept(tcp)).await {
        Ok(Ok(tls)) => Some(tls),
        Ok(Err(e)) => {
            tracing::debug!(%peer, "TLS handshake failed: {e}");
            None
        }
        Err(_) => {
            tracing::debug!(%peer, "no TLS handshake within {timeout:?}");
            None
        }
    }
}

/// The web client's policy for the browser: its own scripts, workers,
/// styles and images (blob: for decoded textures) and WebSockets to its
/// own origin (CSP 3's 'self' covers ws: and wss: there); no framing.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; worker-src 'self' blob:; connect-src 'self'; \
     img-src 'self' blob: data:; style-src 'self' 'unsafe-inline'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'";

/// The headers every static response carries.
async fn page_headers(mut r: Response) -> Response {
    use axum::http::header::{self, HeaderValue};
    let h = r.headers_mut();
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    r
}

/// Static files are served only where no part of the path is hidden (a
/// name starting with '.') or a symbolic link inside the web folder:
/// anything else is answered 404, as a missing file is.
async fn only_plain_files(State(root): State<Arc<PathBuf>>, req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    if plain_path(&root, req.uri().path()) {
        next.run(req).await
    } else {
        StatusCode::NOT_FOUND.into_response()
    }
}

/// Whether `path` (a request's, percent-encoded) names no hidden part and
/// no symbolic link under `root`.
pub fn plain_path(root: &std::path::Path, path: &str) -> bool {
    let mut at = root.to_path_buf();
    for part in path.split('/').filter(|p| !p.is_empty()) {
        let Ok(part) = percent_encoding::percent_decode_str(part).decode_utf8() else { return false };
        if part.starts_with('.') || part.contains('/') || part.contains('\\') {
            return false;
        }
        at.push(&*part);
        match std::fs::symlink_metadata(&at) {
            Ok(m) if m.file_type().is_symlink() => return false,
            Ok(_) => {}
            // What does not exist is ServeDir's to answer (404).
            Err(_) => return true,
        }
    }
    true
}

/// One accepted connection's HTTP, its slot held by every request (and
/// by a WebSocket upgraded from one) until it ends.
async fn http<Io>(io: Io, peer: SocketAddr, slot: Arc<Slot>, app: Router, header_timeout: Duration)
where
    Io: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let service = hyper::service::service_fn(move |mut req: hyper::Request<hyper::body::Incoming>| {
        req.extensions_mut().insert(ConnectInfo(peer));
        req.extensions_mut().insert(slot.clone());
        app.clone().oneshot(req)
    });
    let conn = hyper::server::conn::http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(header_timeout)
        .serve_connection(TokioIo::new(io), service)
        .with_upgrades();
    if let Err(e) = conn.await {
        tracing::debug!(%peer, "connection ended: {e}");
    }
}

/// Answers a connection over a cap with 503 and the cap's reason, then
/// lets it go: what it sent is drained for at most a second, so that the
/// answer is not lost to a reset.
async fn turn_away<Io: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin>(mut tcp: Io, why: String) {
    let body = format!("{why}\n");
    let answer = format!(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\nRetry-After: 5\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        tcp.write_all(answer.as_bytes()).await?;
        tcp.shutdown().await?;
        let mut sink = [0u8; 4096];
        while tcp.read(&mut sink).await? > 0 {}
        Ok::<_, std::io::Error>(())
    })
    .await;
}

/// The WebSocket upgrade (axum's, RFC 6455), once the page's origin is
/// allowed; the library refuses requests that are not an upgrade.
async fn upgrade(
    State(gate): State<Arc<Gate>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Extension(slot): Extension<Arc<Slot>>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, axum::extract::ws::rejection::WebSocketUpgradeRejection>,
) -> Response {
    if let Err(why) = gate.edge.origins.check(&headers) {
        tracing::warn!(%peer, "refused an upgrade: {why}");
        return (StatusCode::FORBIDDEN, why).into_response();
    }
    let ws = match ws {
        Ok(ws) => ws,
        Err(rejection) => return rejection.into_response(),
    };
    ws.read_buffer_size(READ_BUFFER)
        .max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .on_failed_upgrade(move |e| tracing::warn!(%peer, "websocket upgrade failed: {e}"))
        .on_upgrade(move |socket| async move {
            connection(socket, peer.ip(), &gate).await;
            drop(slot);
        })
}

/// The longest close reason a close frame carries: a control frame's
/// payload is at most 125 bytes (RFC 6455 section 5.5), two of them the code.
pub const MAX_CLOSE_REASON: usize = 123;

/// `reason` cut to [`MAX_CLOSE_REASON`] bytes at a character boundary,
/// ending in an ellipsis where it was cut (the log keeps it whole).
pub fn close_reason(reason: &str) -> String {
    if reason.len() <= MAX_CLOSE_REASON {
        return reason.to_owned();
    }
    let mut end = MAX_CLOSE_REASON - '…'.len_utf8();
    while !reason.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &reason[..end])
}

fn close(r: &Refusal) -> Message {
    Message::Close(Some(CloseFrame { code: r.code as i32 as u16, reason: close_reason(&r.reason).into() }))
}

fn server_message(body: server_message::Body) -> Message {
    Message::Binary(ServerMessage { body: Some(body) }.encode_to_vec().into())
}

type Tx = SplitSink<WebSocket, Message>;
type Rx = SplitStream<WebSocket>;

/// A received frame as a client message: Ok(None) when the client has
/// closed, an empty message for control frames.
fn decode(msg: Option<Result<Message, axum::Error>>) -> Result<Option<ClientMessage>, String> {
    match msg {
        None | Some(Ok(Message::Close(_))) => Ok(None),
        Some(Err(e)) => Err(format!("connection error: {e}")),
        Some(Ok(Message::Binary(b))) if b.len() > MAX_CLIENT_MESSAGE => {
            Err(format!("message of {} bytes is over the {MAX_CLIENT_MESSAGE}-byte limit", b.len()))
        }
        Some(Ok(Message::Binary(b))) => ClientMessage::decode(b.as_ref()).map(Some).map_err(|e| format!("not a ClientMessage: {e}")),
        Some(Ok(Message::Text(_))) => Err("expected a binary protobuf ClientMessage, got text".into()),
        Some(Ok(_)) => Ok(Some(ClientMessage { body: None })),
    }
}

/// Hands a session's work to the queue and its swap to the client.
fn dispatch(work: Work, queue: &dyn JobQueue, out: &Out, session: &mut Session) {
    // A cluster queue answers over the network: let the runtime's other tasks run meanwhile.
    tokio::task::block_in_place(|| {
        for key in &work.cancel {
            queue.cancel(key);
        }
        for (key, priority) in &work.reprioritize {
            queue.reprioritize(key, *priority);
        }
        queue.submit_all(work.submit);
    });
    if let Some(swap) = work.swap {
        out.push(Kind::Other, server_message::Body::Swap(swap), session);
    }
}

/// A session's side of its [`Outbox`]: what it queues, the writer task
/// sends; what the outbox drops over its cap, the session asks for again.
struct Out {
    outbox: Mutex<Outbox>,
    ready: Notify,
    shared: Arc<Shared>,
}

impl Out {
    fn push(&self, kind: Kind, body: server_message::Body, session: &mut Session) {
        let lost = self.push_message(kind, server_message(body));
        for (object, generation) in lost {
            session.undelivered(object, generation);
        }
    }

    fn push_message(&self, kind: Kind, message: Message) -> Vec<crate::outbox::Lost> {
        let mut outbox = self.outbox.lock().expect("the outbox is never left poisoned");
        let lost = outbox.push(kind, message);
        self.shared.outgoing_peak.fetch_max(outbox.bytes(), Ordering::Relaxed);
        drop(outbox);
        if !lost.is_empty() {
            tracing::debug!(count = lost.len(), "dropped impostor updates for a client that reads slowly");
        }
        self.ready.notify_one();
        lost
    }

    fn stats(&self, session: &mut Session) {
        let stats = session.stats();
        self.push(Kind::Stats, server_message::Body::Stats(stats), session);
    }

    /// Sends what is queued until a send fails (the client has gone) or
    /// a close has gone out.
    async fn write(self: Arc<Self>, mut tx: Tx) {
        loop {
            let next = self.outbox.lock().expect("the outbox is never left poisoned").pop();
            match next {
                Some(m) => {
                    let closing = matches!(m, Message::Close(_));
                    if tx.send(m).await.is_err() || closing {
                        return;
                    }
                }
                None => self.ready.notified().await,
            }
        }
    }
}

/// One WebSocket from `address`: challenged, admitted, then a session.
async fn connection(ws: WebSocket, address: IpAddr, gate: &Gate) {
    let (mut tx, mut rx) = ws.split();
    match login(&mut tx, &mut rx, address, gate).await {
        Ok(hello) => session(tx, rx, hello, gate).await,
        Err(Some(refusal)) => {
            tracing::info!(%address, code = refusal.code as i32, "refused a connection: {}", refusal.reason);
            let _ = tx.send(close(&refusal)).await;
        }
        Err(None) => tracing::debug!(%address, "a connection closed before its Hello"),
    }
}

/// The challenge and its answer: the client's Hello, or why it is refused
/// (None: it went away first). An address that failed too often is
/// refused before it is challenged; every failed login counts against it.
async fn login(tx: &mut Tx, rx: &mut Rx, address: IpAddr, gate: &Gate) -> Result<Hello, Option<Refusal>> {
    let limits = &gate.edge.limits;
    if let Err(wait_s) = gate.failed_logins.check(address, limits) {
        let why = format!("too many failed logins from {address}; try again in {:.0} s", wait_s.ceil().max(1.0));
        return Err(Some(Refusal::new(CloseCode::TooManyAttempts, why)));
    }
    let challenge = Challenge::new(limits.hello_timeout);
    tx.send(server_message(server_message::Body::Challenge(challenge.message()))).await.map_err(|_| None)?;
    let first = match tokio::time::timeout(limits.hello_timeout, rx.next()).await {
        Err(_) => {
            let why = format!("no Hello within {} s of the challenge", limits.hello_timeout.as_secs_f64());
            return Err(Some(Refusal::new(CloseCode::Timeout, why)));
        }
        Ok(msg) => match decode(msg) {
            Ok(Some(first)) => first,
            Ok(None) => return Err(None),
            Err(e) => return Err(Some(Refusal::new(CloseCode::BadMessage, e))),
        },
    };
    admit(first, challenge, &gate.key).map_err(|refusal| {
        if refusal.is_failed_login() {
            gate.failed_logins.failed(address, limits);
        }
        Some(refusal)
    })
}

/// An admitted client's session until either side ends it: viewpoints in,
/// impostors out (through its bounded [`Outbox`], sent by a task of its
/// own so that a client that reads slowly holds up nothing else), a ping
/// every `ping_interval`, closed when nothing has been heard for
/// `idle_timeout`.
async fn session(tx: Tx, mut rx: Rx, hello: Hello, gate: &Gate) {
    let shared = &gate.shared;
    let limits = &gate.edge.limits;
    let id = shared.next_session.fetch_add(1, Ordering::Relaxed);
    tracing::info!(session = id, client = hello.client_name, "session opened");
    let mut session = Session::new(id, shared.scene.clone(), shared.settings).with_max_jobs_in_flight(limits.max_jobs_per_session);
    let out =
        Arc::new(Out { outbox: Mutex::new(Outbox::new(limits.max_output_per_session)), ready: Notify::new(), shared: shared.clone() });
    let start = Camera::from_pose(&shared.scene.start, 60.0, 1024, 768).expect("the scene's start pose is valid");
    let info = shared.scene.info(&start, shared.settings.threshold_px);
    out.push(Kind::Other, server_message::Body::SceneInfo(info), &mut session);
    let mut writer = tokio::spawn(out.clone().write(tx));
    let (results_tx, mut results) = tokio::sync::mpsc::unbounded_channel();
    shared.hub.register(id, results_tx);
    let mut pings = tokio::time::interval_at(tokio::time::Instant::now() + limits.ping_interval, limits.ping_interval);
    let mut heard = Instant::now();
    // Viewpoints are decided at most once per `viewpoint_interval`; one
    // that comes sooner waits, replaced by any newer one, until then.
    let mut pending: Option<pb::Viewpoint> = None;
    let mut next_decision = tokio::time::Instant::now();
    let mut pace = crate::limits::ReadPace::new(limits.max_messages_per_s);
    let outcome: Result<(), Refusal> = loop {
        let step = tokio::select! {
            // Both the sleep and the read are cancel-safe: a step taken by
            // another branch loses no message.
            msg = async { tokio::time::sleep_until(pace.next()).await; rx.next().await } => {
                pace.read(tokio::time::Instant::now());
                heard = Instant::now();
                match decode(msg) {
                    Ok(Some(ClientMessage { body: Some(client_message::Body::Viewpoint(vp)) })) => {
                        if tokio::time::Instant::now() < next_decision {
                            pending = Some(vp);
                        } else {
                            next_decision = tokio::time::Instant::now() + limits.viewpoint_interval;
                            on_viewpoint(vp, id, &mut session, &out);
                        }
                        Ended::Not
                    }
                    // Anything else after the Hello is ignored.
                    Ok(Some(_)) => Ended::Not,
                    Ok(None) => Ended::Closed,
                    Err(e) => Ended::Refused(Refusal::new(CloseCode::BadMessage, e)),
                }
            }
            _ = tokio::time::sleep_until(next_decision), if pending.is_some() => {
                next_decision = tokio::time::Instant::now() + limits.viewpoint_interval;
                on_viewpoint(pending.take().expect("a pending viewpoint"), id, &mut session, &out);
                Ended::Not
            }
            _ = pings.tick() => ping(&out, heard, limits.idle_timeout),
            Some(result) = results.recv() => {
                on_result(result, id, &mut session, &out, shared).await;
                Ended::Not
            }
            // The writer ends only when a send failed: the client has gone.
            _ = &mut writer => Ended::Closed,
        };
        match step {
            Ended::Not => {}
            Ended::Closed => break Ok(()),
            Ended::Refused(refusal) => break Err(refusal),
        }
    };
    shared.hub.remove(id);
    let dropped = tokio::task::block_in_place(|| shared.queue.cancel_session(id));
    if let Err(refusal) = &outcome {
        tracing::warn!(session = id, "closing: {}", refusal.reason);
        // What was queued is of no use now: only the close goes out, and
        // a client that does not take it within a second is let go.
        {
            let mut outbox = out.outbox.lock().expect("the outbox is never left poisoned");
            outbox.clear();
            outbox.push(Kind::Other, close(refusal));
        }
        out.ready.notify_one();
        let _ = tokio::time::timeout(Duration::from_secs(1), &mut writer).await;
    }
    writer.abort();
    let (lost, superseded) = out.outbox.lock().expect("the outbox is never left poisoned").dropped();
    tracing::info!(session = id, dropped, lost, superseded, "session closed");
}

/// Whether a session goes on after one step.
enum Ended {
    Not,
    /// The client has gone.
    Closed,
    Refused(Refusal),
}

/// A ping, or the idle timeout's refusal when nothing has been heard
/// since `heard` for `idle`.
fn ping(out: &Out, heard: Instant, idle: Duration) -> Ended {
    if heard.elapsed() >= idle {
        return Ended::Refused(Refusal::new(CloseCode::Timeout, format!("nothing heard for {} s, not even a pong", idle.as_secs_f64())));
    }
    out.push_message(Kind::Other, Message::Ping(Default::default()));
    Ended::Not
}

/// A viewpoint gets the session's work done and its stats sent.
fn on_viewpoint(vp: pb::Viewpoint, id: u64, session: &mut Session, out: &Out) {
    // The director's decision is CPU work: off the async threads' duty.
    match tokio::task::block_in_place(|| session.viewpoint(&vp)) {
        Ok(work) => dispatch(work, out.shared.queue.as_ref(), out, session),
        // A bad viewpoint is reported and skipped; the session keeps what it has.
        Err(e) => tracing::warn!(session = id, "{e}"),
    }
    out.stats(session);
}

/// A finished render: nothing, a swap that needed no image, or an
/// impostor compressed off the async threads and queued; then the stats.
async fn on_result(result: JobResult, id: u64, session: &mut Session, out: &Out, shared: &Shared) {
    let outcome = session.finished(result);
    // Its place in the queue goes to the best request waiting in the session.
    let released = session.release();
    if !released.is_empty() {
        tokio::task::block_in_place(|| shared.queue.submit_all(released));
    }
    let ready = match outcome {
        None => return,
        Some(Outcome::Impostor(ready)) => ready,
        Some(Outcome::Nothing(swap)) => {
            out.push(Kind::Other, server_message::Body::Swap(swap), session);
            out.stats(session);
            return;
        }
    };
    tracing::debug!(
        session = id,
        object = ready.object,
        width = ready.image.width,
        height = ready.image.height,
        render_ms = ready.render_ms,
        ground = ready.drape.is_some(),
        "rendered"
    );
    let policy = shared.codec;
    let compressed = tokio::task::spawn_blocking(move || {
        let p = codec::choose(&ready.image.rgba, ready.image.width, ready.image.height, policy);
        tracing::debug!(codec = ?p.codec, bytes = p.payload.len(), rms = p.rms, webp = ?p.webp, "compressed");
        let lossless = policy.lossless();
        let r = ready.image.reflectance.as_deref().map(|r| codec::encode(r, lossless)).unwrap_or_default();
        (ready, Payload::new(p.codec, p.payload), Payload::new(lossless, r))
    })
    .await;
    let (ready, payload, reflectance) = match compressed {
        Ok(done) => done,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        // Cancelled: the runtime is shutting down.
        Err(_) => return,
    };
    let update = session.update(&ready, payload, reflectance);
    // A held update may complete its swap now; a near tile's patch asks for
    // its detail; a render that leaves few on their way makes room for upgrades.
    let again = update.held || ready.refines;
    let kind = Kind::Impostor {
        object: ready.object,
        generation: ready.generation,
        priority: ready.priority,
        held: update.held,
        ground: ready.drape.is_some(),
    };
    out.push(kind, server_message::Body::Impostor(update), session);
    if again {
        dispatch(session.redecide(), shared.queue.as_ref(), out, session);
    }
    out.stats(session);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn close_reasons_fit_a_control_frame_and_keep_their_start() {
        assert_eq!(close_reason("no Hello within 10 s"), "no Hello within 10 s");
        let exact = "x".repeat(MAX_CLOSE_REASON);
        assert_eq!(close_reason(&exact), exact);
        for long in ["a".repeat(200), "é".repeat(100), format!("bad ClientMessage: {}", "ü".repeat(80))] {
            let r = close_reason(&long);
            assert!(r.len() <= MAX_CLOSE_REASON && r.len() >= MAX_CLOSE_REASON - 4, "{} bytes", r.len());
            assert!(r.ends_with('…') && long.starts_with(r.trim_end_matches('…')), "{r}");
        }
    }
}
