//! The cluster as separate processes: a real redis-server on a random
//! port, `trompe serve --redis` and `trompe worker` processes, and a
//! headless WebSocket client walking the campus. Faults are real too: a
//! worker killed with SIGKILL mid-path, Redis restarted empty, the gateway
//! killed and started again on the same port.

use futures_util::{SinkExt, StreamExt};
use prost::Message as _;
use std::collections::{HashMap, HashSet};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use trompe_gateway::auth::{self, Token};
use trompe_gateway::codec;
use trompe_proto::v1::{self as pb, client_message, server_message, ClientMessage, ServerMessage};
use trompe_queue::redis_queue::server::RedisServer;

/// The clusters of these tests share two cores: one at a time.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
/// Long enough for a gateway that other machines can reach (the compose one).
const TOKEN: &str = "open-sesame-0123456789";

/// A `trompe` child process, killed when dropped.
struct Proc {
    child: Child,
    /// The lines it printed on stdout before the one waited for.
    lines: Vec<String>,
}

impl Proc {
    /// Starts `trompe args...` and waits for a stdout line containing `ready`.
    fn start(args: &[&str], ready: &str) -> Proc {
        Proc::start_with(args, &[], ready)
    }

    /// [`Proc::start`] with more environment variables.
    fn start_with(args: &[&str], env: &[(&str, &str)], ready: &str) -> Proc {
        let mut child = Command::new(env!("CARGO_BIN_EXE_trompe"))
            .args(args)
            .env("RUST_LOG", "warn")
            .env_remove("TROMPE_REDIS_PASSWORD")
            .envs(env.iter().copied())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("trompe starts");
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut lines = Vec::new();
        loop {
            let mut line = String::new();
            assert!(out.read_line(&mut line).unwrap() > 0, "trompe {args:?} exited before printing {ready:?}: {lines:?}");
            lines.push(line.trim().to_owned());
            if line.contains(ready) {
                break;
            }
        }
        // Keep draining stdout so the child never blocks on a full pipe.
        std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
        Proc { child, lines }
    }

    fn signal(&self, sig: &str) {
        assert!(Command::new("kill").args([sig, &self.child.id().to_string()]).status().unwrap().success());
    }

    /// SIGKILL: no chance to hand anything back.
    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

struct Cluster {
    redis: RedisServer,
    web: tempfile::TempDir,
}

impl Cluster {
    fn new() -> Cluster {
        let web = tempfile::tempdir().unwrap();
        std::fs::write(web.path().join("index.html"), "<!doctype html><title>Trompe</title>").unwrap();
        Cluster { redis: RedisServer::start().expect("redis-server runs (Debian's redis-server package)"), web }
    }

    /// A gateway on `port` (0: any); returns it and the port it took.
    fn gateway(&self, port: u16) -> (Proc, u16) {
        let url = self.redis.url();
        let web = self.web.path().to_str().unwrap().to_owned();
        let p = Proc::start(
            &["serve", "--redis", &url, "--port", &port.to_string(), "--token", TOKEN, "--web-dir", &web, "--strata", "1"],
            "Open http://",
        );
        let open = p.lines.last().unwrap();
        let port =
            open.split("127.0.0.1:").nth(1).and_then(|s| s.split('/').next()).and_then(|s| s.parse().ok()).expect("a port in the URL line");
        (p, port)
    }

    fn worker(&self) -> Proc {
        Proc::start(&["worker", "--redis", &self.redis.url(), "--threads", "1"], "Trompe worker")
    }

    /// A key of the scene's job queue in Redis, under the prefix of the scene key the gateway logs.
    fn key(gateway: &Proc, name: &str) -> String {
        let scene = gateway
            .lines
            .iter()
            .find_map(|l| l.split("scene key ").nth(1))
            .and_then(|s| s.split(')').next())
            .expect("the gateway names its scene key");
        format!("{}{name}", trompe_queue::redis_queue::key_prefix(scene))
    }

    fn redis(&self) -> redis::Connection {
        redis::Client::open(self.redis.url()).unwrap().get_connection().unwrap()
    }

    /// A counter of the scene's job queue.
    fn queue_counter(&self, gateway: &Proc, name: &str) -> u64 {
        redis::cmd("HGET").arg(Self::key(gateway, "stats")).arg(name).query::<Option<u64>>(&mut self.redis()).unwrap().unwrap_or(0)
    }

    /// Whether `worker` holds a job's lease now.
    fn holds_lease(&self, gateway: &Proc, worker: &Proc) -> bool {
        let name = worker.lines.last().and_then(|l| l.split_whitespace().nth(2)).expect("the worker names itself");
        let holders: Vec<String> = redis::cmd("HVALS").arg(Self::key(gateway, "holder")).query(&mut self.redis()).unwrap();
        holders.iter().any(|h| h == name)
    }
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A headless client: what it has been sent, and the impostors it shows.
struct Client {
    ws: Ws,
    start: pb::Viewpoint,
    /// How often each (object, generation) arrived.
    arrivals: HashMap<(u32, u64), u32>,
    shown: HashSet<u32>,
    stats: pb::Stats,
}

fn client_message(body: client_message::Body) -> Message {
    Message::Binary(ClientMessage { body: Some(body) }.encode_to_vec().into())
}

impl Client {
    /// Connects, retrying while the gateway is away (as a browser reconnects).
    async fn connect(port: u16) -> Client {
        let t0 = Instant::now();
        let ws = loop {
            match tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{port}/ws")).await {
                Ok((ws, _)) => break ws,
                Err(e) if t0.elapsed() < Duration::from_secs(30) => {
                    let _ = e;
                    tokio::time::sleep(Duration::from_millis(200)).await;
                }
                Err(e) => panic!("no gateway on port {port}: {e}"),
            }
        };
        let mut c =
            Client { ws, start: pb::Viewpoint::default(), arrivals: HashMap::new(), shown: HashSet::new(), stats: pb::Stats::default() };
        let Some(server_message::Body::Challenge(challenge)) = c.next().await else { panic!("the challenge comes first") };
        let hello = auth::answer(&Token::new(TOKEN), &challenge, "cluster test");
        c.ws.send(client_message(client_message::Body::Hello(hello))).await.unwrap();
        match c.next().await {
            Some(server_message::Body::SceneInfo(info)) => c.start = info.initial_viewpoint.unwrap(),
            other => panic!("SceneInfo comes first, got {other:?}"),
        }
        c
    }

    async fn next(&mut self) -> Option<server_message::Body> {
        match tokio::time::timeout(Duration::from_secs(60), self.ws.next()).await.expect("the gateway answers within 60 s") {
            Some(Ok(Message::Binary(b))) => ServerMessage::decode(b.as_ref()).unwrap().body,
            Some(Ok(_)) => None,
            Some(Err(_)) | None => panic!("the connection closed"),
        }
    }

    /// Takes in one message: counts impostors (checking they decode), retirements and stats.
    async fn receive(&mut self) {
        match self.next().await {
            Some(server_message::Body::Impostor(u)) => {
                let codec = pb::Codec::try_from(u.codec).unwrap();
                let rgba = codec::decode(&u.payload, codec, u.width, u.height).expect("the impostor decodes");
                assert!(rgba.chunks_exact(4).any(|p| p[3] > 0), "impostor {} is not empty", u.object_id);
                *self.arrivals.entry((u.object_id, u.generation)).or_default() += 1;
                self.shown.insert(u.object_id);
            }
            Some(server_message::Body::Retire(r)) => r.object_ids.iter().for_each(|o| {
                self.shown.remove(o);
            }),
            Some(server_message::Body::Stats(s)) => self.stats = s,
            _ => {}
        }
    }

    /// The start pose moved `step` metres east, numbered `seq`, at 640x480.
    async fn look(&mut self, seq: u64, step: f64) {
        let mut vp = self.start;
        vp.seq = seq;
        vp.position.as_mut().unwrap().x += step;
        (vp.width, vp.height) = (640, 480);
        vp.client_time_ms = seq as f64 * 100.0;
        self.ws.send(client_message(client_message::Body::Viewpoint(vp))).await.unwrap();
    }

    /// Receives until the director has the viewpoint `seq` and nothing is pending.
    async fn settle(&mut self, seq: u64, within: Duration) {
        let t0 = Instant::now();
        while !(self.stats.viewpoint_seq == seq && self.stats.jobs_pending == 0) {
            assert!(t0.elapsed() < within, "not settled within {within:?}: {:?}", self.stats);
            self.receive().await;
        }
    }

    /// Receives for `d`.
    async fn receive_for(&mut self, d: Duration) {
        let _ = tokio::time::timeout(d, async {
            loop {
                self.receive().await
            }
        })
        .await;
    }

    fn applied_twice(&self) -> Vec<(u32, u64)> {
        self.arrivals.iter().filter(|(_, n)| **n > 1).map(|(k, _)| *k).collect()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_processes_render_for_a_client_and_a_killed_worker_loses_nothing() {
    let _one = ONE_AT_A_TIME.lock().await;
    let cluster = Cluster::new();
    let (gateway, port) = cluster.gateway(0);
    let (mut doomed, _survivor) = (cluster.worker(), cluster.worker());
    let mut c = Client::connect(port).await;
    c.look(1, 0.0).await;
    // Kill one worker while it renders a job of the path's first viewpoint:
    // stopped, it cannot finish the job between the look and the kill.
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(30), "the worker takes a job");
        c.receive_for(Duration::from_millis(2)).await;
        doomed.signal("-STOP");
        // What it sent before stopping already waits in Redis's socket;
        // holds_lease asks on a new connection, whose command Redis runs in
        // a later turn of its event loop, after those bytes.
        if cluster.holds_lease(&gateway, &doomed) {
            break;
        }
        doomed.signal("-CONT");
    }
    doomed.kill();
    // Hold still until the reaper has requeued its job (rather than a new
    // viewpoint superseding it).
    let t0 = Instant::now();
    while cluster.queue_counter(&gateway, "requeued") == 0 {
        assert!(t0.elapsed() < Duration::from_secs(60), "the dead worker's job is requeued within 60 s");
        c.receive_for(Duration::from_millis(100)).await;
    }
    for seq in 2..=6 {
        c.look(seq, 4.0 * seq as f64).await;
        c.receive_for(Duration::from_millis(150)).await;
    }
    c.settle(6, Duration::from_secs(90)).await;
    assert!(c.arrivals.len() >= 10, "only {} impostors", c.arrivals.len());
    assert_eq!(c.applied_twice(), [], "no impostor arrives twice");
    assert!(cluster.queue_counter(&gateway, "expired") >= 1, "the dead worker held a lease");
    assert!(cluster.queue_counter(&gateway, "requeued") >= 1, "the dead worker's job was requeued");
    assert_eq!(c.stats.impostors_sent as usize, c.arrivals.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_redis_restarts_gateway_and_workers_reconnect_and_the_session_recovers() {
    let _one = ONE_AT_A_TIME.lock().await;
    let mut cluster = Cluster::new();
    let (mut gateway, port) = cluster.gateway(0);
    let mut worker = cluster.worker();
    let mut c = Client::connect(port).await;
    c.look(1, 0.0).await;
    while c.arrivals.len() < 2 {
        c.receive().await;
    }
    assert!(c.stats.jobs_pending > 0);
    // Redis goes away for a second and comes back empty.
    cluster.redis.restart(Duration::from_secs(1)).unwrap();
    let before = c.arrivals.len();
    c.look(2, 6.0).await;
    c.settle(2, Duration::from_secs(90)).await;
    assert!(c.arrivals.len() > before, "impostors arrive after the restart");
    assert_eq!(c.applied_twice(), []);
    assert!(gateway.alive() && worker.alive());
    // And it keeps serving: a new viewpoint is rendered too.
    c.look(3, 30.0).await;
    c.settle(3, Duration::from_secs(60)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_resynchronises_with_a_restarted_gateway() {
    let _one = ONE_AT_A_TIME.lock().await;
    let cluster = Cluster::new();
    let (mut gateway, port) = cluster.gateway(0);
    let _worker = cluster.worker();
    let mut c = Client::connect(port).await;
    c.look(1, 0.0).await;
    c.settle(1, Duration::from_secs(90)).await;
    let shown = c.shown.clone();
    assert!(shown.len() >= 10, "only {} impostors", shown.len());

    gateway.kill();
    let _again = cluster.gateway(port);
    // The client reconnects, starts an empty cache, and asks for the same view.
    let mut c = Client::connect(port).await;
    c.look(1, 0.0).await;
    c.settle(1, Duration::from_secs(90)).await;
    assert_eq!(c.shown, shown, "the same impostors as before the restart");
    assert_eq!(c.applied_twice(), []);
}

/// A Redis that wants a password: `trompe worker` without it, or with a
/// wrong one, stops at once and says which (never showing a password);
/// with it in TROMPE_REDIS_PASSWORD, or in a gateway's URL, both join.
#[test]
fn without_the_redis_password_a_worker_stops_and_says_why_and_with_it_joins() {
    let _one = ONE_AT_A_TIME.blocking_lock();
    let redis = RedisServer::start_with(&["--requirepass", "cluster-pw-0123"]).expect("redis-server runs");
    let stops = |password: Option<&str>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_trompe"));
        cmd.args(["worker", "--redis", &redis.url()]).env("RUST_LOG", "warn").env_remove("TROMPE_REDIS_PASSWORD");
        if let Some(p) = password {
            cmd.env("TROMPE_REDIS_PASSWORD", p);
        }
        let out = cmd.output().expect("trompe runs");
        assert!(!out.status.success(), "the worker stops");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = stops(None);
    assert!(err.contains("asks for a password and none was given") && err.contains("TROMPE_REDIS_PASSWORD"), "{err}");
    let err = stops(Some("not-it-0123"));
    assert!(err.contains("refused the user name or password") && !err.contains("not-it-0123"), "{err}");
    let web = tempfile::tempdir().unwrap();
    std::fs::write(web.path().join("index.html"), "<!doctype html><title>Trompe</title>").unwrap();
    let url = format!("redis://:cluster-pw-0123@127.0.0.1:{}", redis.port);
    let web = web.path().to_str().unwrap().to_owned();
    let gateway =
        Proc::start(&["serve", "--redis", &url, "--port", "0", "--token", TOKEN, "--web-dir", &web, "--strata", "1"], "Open http://");
    assert!(gateway.lines.iter().all(|l| !l.contains("cluster-pw")), "the gateway does not print the password: {:?}", gateway.lines);
    let worker = Proc::start_with(
        &["worker", "--redis", &redis.url(), "--threads", "1"],
        &[("TROMPE_REDIS_PASSWORD", "cluster-pw-0123")],
        "Trompe worker",
    );
    assert!(worker.lines.last().unwrap().contains(&redis.url()), "{:?}", worker.lines);
}

/// Run by scripts/compose-e2e.sh once `docker compose up` has started
/// docker-compose.yml (through podman): the gateway's published port is in
/// TROMPE_GATEWAY_PORT, its token is this file's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs the compose cluster that scripts/compose-e2e.sh starts"]
async fn a_compose_cluster_serves_impostors() {
    let port = std::env::var("TROMPE_GATEWAY_PORT").expect("TROMPE_GATEWAY_PORT names the gateway's port").parse().unwrap();
    let mut c = Client::connect(port).await;
    c.look(1, 0.0).await;
    c.settle(1, Duration::from_secs(180)).await;
    assert!(c.arrivals.len() >= 10, "only {} impostors", c.arrivals.len());
    assert_eq!(c.applied_twice(), []);
    println!("{} impostors from the compose cluster", c.arrivals.len());
}
