//! The network edge: one port serving the built web client over HTTP and
//! the protocol over a WebSocket at `/ws` (tokio-tungstenite over a hyper
//! upgrade). Each connection is admitted, gets the SceneInfo, and then
//! shuttles viewpoints to its session and finished impostors back.

use crate::auth::{admit, Refusal, Token};
use crate::codec;
use crate::hub::ResultHub;
use axum::extract::{Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::{SinkExt, StreamExt};
use hyper_util::rt::TokioIo;
use prost::Message as _;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio_tungstenite::tungstenite::handshake::derive_accept_key;
use tokio_tungstenite::tungstenite::protocol::frame::{coding::CloseCode as WsCloseCode, CloseFrame};
use tokio_tungstenite::tungstenite::protocol::{Role, WebSocketConfig};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::WebSocketStream;
use tower_http::services::ServeDir;
use trompe_core::camera::Camera;
use trompe_core::scene::Scene;
use trompe_director::session::{Outcome, Session, Work};
use trompe_director::Settings;
use trompe_proto::v1::{self as pb, client_message, server_message, ClientMessage, CloseCode, ServerMessage};
use trompe_queue::worker::WorkerPool;
use trompe_queue::{InProcessQueue, JobQueue};
use trompe_render::Renderer;

/// How long a new connection may take to say Hello.
const HELLO_TIMEOUT: Duration = Duration::from_secs(10);
/// Largest client message accepted (viewpoints are ~150 bytes), and
/// largest frame: a frame that announces more is refused from its header,
/// before any of it is buffered.
pub const MAX_CLIENT_MESSAGE: usize = 64 * 1024;
/// What is read from a client's socket at a time.
const READ_BUFFER: usize = 16 * 1024;

/// The WebSocket limits of a client connection: client messages are small
/// (tungstenite's defaults would buffer up to 64 MiB from anyone, before
/// the Hello).
fn ws_config() -> WebSocketConfig {
    WebSocketConfig::default()
        .read_buffer_size(READ_BUFFER)
        .max_message_size(Some(MAX_CLIENT_MESSAGE))
        .max_frame_size(Some(MAX_CLIENT_MESSAGE))
}

/// What every connection shares.
pub struct Shared {
    pub scene: Arc<Scene>,
    pub queue: Arc<dyn JobQueue>,
    pub hub: Arc<ResultHub>,
    pub token: Token,
    pub settings: Settings,
    pub codec: pb::Codec,
    next_session: AtomicU64,
}

impl Shared {
    pub fn new(scene: Arc<Scene>, queue: Arc<dyn JobQueue>, hub: Arc<ResultHub>, token: Token, settings: Settings) -> Self {
        Shared { scene, queue, hub, token, settings, codec: pb::Codec::ZlibRgba, next_session: AtomicU64::new(1) }
    }

    /// Session ids start after `base`: gateways sharing one cluster queue
    /// each take their own range.
    pub fn sessions_after(self, base: u64) -> Self {
        Shared { next_session: AtomicU64::new(base + 1), ..self }
    }
}

/// The embedded one-process cluster: an in-process queue and `workers`
/// render threads behind it. Keep the pool alive as long as the server.
pub fn embedded(renderer: Arc<Renderer>, workers: usize, token: Token, settings: Settings, codec: pb::Codec) -> (Arc<Shared>, WorkerPool) {
    let queue: Arc<dyn JobQueue> = Arc::new(InProcessQueue::new());
    let hub = Arc::new(ResultHub::default());
    let pool = WorkerPool::start(workers, queue.clone(), renderer.clone(), hub.clone());
    let shared = Shared { codec, ..Shared::new(renderer.scene().clone(), queue, hub, token, settings) };
    (Arc::new(shared), pool)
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

/// Serves until the process ends.
pub async fn serve(listener: TcpListener, web_dir: PathBuf, shared: Arc<Shared>) -> Result<(), ServeError> {
    if !web_dir.join("index.html").is_file() {
        return Err(ServeError::NoWebClient(web_dir));
    }
    let app = Router::new().route("/ws", get(upgrade)).fallback_service(ServeDir::new(web_dir)).with_state(shared);
    axum::serve(listener, app.into_make_service_with_connect_info::<SocketAddr>())
        .await
        .map_err(|source| ServeError::Bind { addr: "the listening socket".into(), source })
}

/// The WebSocket handshake (RFC 6455 section 4.2.2) on a hyper upgrade.
async fn upgrade(State(shared): State<Arc<Shared>>, mut req: Request) -> Response {
    let headers = req.headers();
    let is_ws = headers.get(header::UPGRADE).and_then(|v| v.to_str().ok()).is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
    let Some(key) = headers.get(header::SEC_WEBSOCKET_KEY).filter(|_| is_ws) else {
        return (StatusCode::BAD_REQUEST, "this endpoint speaks WebSocket only").into_response();
    };
    let accept = derive_accept_key(key.as_bytes());
    let on_upgrade = hyper::upgrade::on(&mut req);
    tokio::spawn(async move {
        match on_upgrade.await {
            Ok(upgraded) => {
                let ws = WebSocketStream::from_raw_socket(TokioIo::new(upgraded), Role::Server, Some(ws_config())).await;
                connection(ws, shared).await;
            }
            Err(e) => tracing::warn!("websocket upgrade failed: {e}"),
        }
    });
    Response::builder()
        .status(StatusCode::SWITCHING_PROTOCOLS)
        .header(header::UPGRADE, "websocket")
        .header(header::CONNECTION, "Upgrade")
        .header(header::SEC_WEBSOCKET_ACCEPT, accept)
        .body(axum::body::Body::empty())
        .unwrap()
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
    Message::Close(Some(CloseFrame { code: WsCloseCode::from(r.code as i32 as u16), reason: close_reason(&r.reason).into() }))
}

fn server_message(body: server_message::Body) -> Message {
    Message::Binary(ServerMessage { body: Some(body) }.encode_to_vec().into())
}

fn decode(msg: Option<Result<Message, tokio_tungstenite::tungstenite::Error>>) -> Result<Option<ClientMessage>, String> {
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

/// Hands a session's work to the queue and its swap to the client; false
/// when the client has gone.
async fn dispatch<T>(work: Work, queue: &dyn JobQueue, tx: &mut T) -> bool
where
    T: futures_util::Sink<Message> + Unpin,
{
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
    match work.swap {
        Some(swap) => tx.send(server_message(server_message::Body::Swap(swap))).await.is_ok(),
        None => true,
    }
}

async fn connection<S>(ws: WebSocketStream<S>, shared: Arc<Shared>)
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    let (mut tx, mut rx) = ws.split();
    let first = match tokio::time::timeout(HELLO_TIMEOUT, rx.next()).await {
        Ok(m) => decode(m).and_then(|m| m.ok_or_else(|| "connection closed".to_string())),
        Err(_) => Err(format!("no Hello within {} s", HELLO_TIMEOUT.as_secs())),
    };
    let hello = match admit(first, &shared.token) {
        Ok(h) => h,
        Err(refusal) => {
            tracing::info!(code = refusal.code as i32, "refused a connection: {}", refusal.reason);
            let _ = tx.send(close(&refusal)).await;
            return;
        }
    };
    let id = shared.next_session.fetch_add(1, Ordering::Relaxed);
    tracing::info!(session = id, client = hello.client_name, "session opened");
    let start = Camera::from_pose(&shared.scene.start, 60.0, 1024, 768).expect("the scene's start pose is valid");
    let info = shared.scene.info(&start, shared.settings.threshold_px);
    if tx.send(server_message(server_message::Body::SceneInfo(info))).await.is_err() {
        return;
    }
    let (results_tx, mut results) = tokio::sync::mpsc::unbounded_channel();
    shared.hub.register(id, results_tx);
    let mut session = Session::new(id, shared.scene.clone(), shared.settings);
    let outcome: Result<(), Refusal> = loop {
        tokio::select! {
            msg = rx.next() => match decode(msg) {
                Ok(None) => break Ok(()),
                Ok(Some(ClientMessage { body: Some(client_message::Body::Viewpoint(vp)) })) => {
                    match session.viewpoint(&vp) {
                        Ok(work) => {
                            if !dispatch(work, shared.queue.as_ref(), &mut tx).await {
                                break Ok(());
                            }
                        }
                        // A bad viewpoint is reported and skipped; the
                        // session keeps what it has.
                        Err(e) => tracing::warn!(session = id, "{e}"),
                    }
                    if tx.send(server_message(server_message::Body::Stats(session.stats()))).await.is_err() {
                        break Ok(());
                    }
                }
                Ok(Some(_)) => {}
                Err(e) => break Err(Refusal::new(CloseCode::BadMessage, e)),
            },
            Some(result) = results.recv() => {
                let ready = match session.finished(result) {
                    None => continue,
                    Some(Outcome::Impostor(ready)) => ready,
                    Some(Outcome::Nothing(swap)) => {
                        if tx.send(server_message(server_message::Body::Swap(swap))).await.is_err()
                            || tx.send(server_message(server_message::Body::Stats(session.stats()))).await.is_err()
                        {
                            break Ok(());
                        }
                        continue;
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
                let codec = shared.codec;
                let (ready, payload, reflectance) = tokio::task::spawn_blocking(move || {
                    let p = codec::encode(&ready.image.rgba, codec);
                    let r = ready.image.reflectance.as_deref().map(|r| codec::encode(r, codec)).unwrap_or_default();
                    (ready, p, r)
                })
                .await
                .expect("compression does not panic");
                let update = session.update(&ready, codec, payload, reflectance);
                // A held update may complete its swap now; a near tile's
                // patch asks for its detail.
                let again = update.held || ready.refines;
                if tx.send(server_message(server_message::Body::Impostor(update))).await.is_err()
                    || (again && !dispatch(session.redecide(), shared.queue.as_ref(), &mut tx).await)
                    || tx.send(server_message(server_message::Body::Stats(session.stats()))).await.is_err()
                {
                    break Ok(());
                }
            }
        }
    };
    if let Err(refusal) = &outcome {
        tracing::warn!(session = id, "closing: {}", refusal.reason);
        let _ = tx.send(close(refusal)).await;
    }
    shared.hub.remove(id);
    let dropped = tokio::task::block_in_place(|| shared.queue.cancel_session(id));
    tracing::info!(session = id, dropped, "session closed");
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
