//! The job queue of a cluster of processes: [`RedisQueue`] implements
//! [`JobQueue`] on one Redis server, shared by any number of gateways (which
//! submit) and worker processes (which pop, render and deliver).
//!
//! Each session has a sorted set of its queued jobs (member: object id,
//! score: priority); the job key (session, object) de-duplicates, so a
//! resubmission or a `ZADD` re-prioritizes in place. Sessions with queued
//! jobs form a ring that [`pop`](JobQueue::pop) serves round robin, each
//! turn taking that session's best job: between sessions the rule is equal
//! turns, within one it is priority (see `pop.lua`).
//!
//! A popped job is leased: it sits in an in-flight set with a deadline that
//! the worker's heartbeat pushes on. A worker that dies stops the heartbeat;
//! the reaper (`reap.lua`, run by every gateway and worker) puts its jobs
//! back. A worker delivers through `finish.lua`, which publishes only while
//! the lease is still its own, so a requeued job is never delivered twice.
//!
//! A job can be poison: its render panics (the worker hands it back through
//! `release.lua`), or its worker dies on it (the lease lapses), or no
//! worker can read it. Every lapsed or handed-back lease is an attempt;
//! after [`MAX_ATTEMPTS`] (an unreadable job: the first) the reaper puts
//! the job on the dead-letter list `trompe:{namespace}:dead`, counts it
//! (`dead` in the stats) and tells its gateway, whose session then has the
//! failure instead of waiting for the image forever.
//!
//! Results go to a Redis stream per gateway, the image cut into chunks of
//! [`CHUNK_BYTES`]. The gateway keeps the jobs it has submitted and not yet
//! received; when Redis comes back empty after a restart (a new `run_id`)
//! it submits them again.
//!
//! Redis is a trust boundary: whatever can write to it can write a result.
//! A gateway takes a result only for a job it issued and still waits for
//! (its key, a generation it submitted, a lease of that job); anything else
//! is dropped at its head, before its image is buffered, counted (the
//! `dropped` field of the stats, [`QueueStats::dropped_results`]) and
//! warned about at most every ten seconds.
//!
//! Every script runs atomically on the server; all keys start with
//! `trompe:{namespace}:`, the namespace naming the scene the jobs are for.

use crate::{Job, JobKey, JobQueue, QueueStats};
use crate::{JobResult, ResultSink};
use redis::{Connection, ConnectionInfo, IntoConnectionInfo, RedisError, RedisResult, Script, Value};
use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use trompe_core::target::RenderTarget;
use trompe_render::Image;

/// Largest piece of an image in one stream entry: well under Redis's
/// 512 MB limit and small enough not to stall the server.
pub const CHUNK_BYTES: usize = 256 * 1024;
/// How long a popped job stays leased without a heartbeat.
pub const LEASE: Duration = Duration::from_millis(1000);
/// How often workers extend their leases and anyone reaps expired ones.
pub const HEARTBEAT: Duration = Duration::from_millis(200);
/// Attempts at one job (renders that panicked, workers that died holding
/// it) before it is given up: put on the dead-letter list
/// ([`dead_letters`](RedisQueue::dead_letters)) and failed to its session.
pub const MAX_ATTEMPTS: u32 = 3;
/// Dead-lettered jobs kept for inspection, newest first.
pub const DEAD_LETTERS_KEPT: usize = 1000;
/// A gateway not heard from for this long has gone; its sessions' jobs are dropped.
const GATEWAY_LEASE: Duration = Duration::from_millis(5000);
/// An undelivered result stream lives this long after its last entry.
const STREAM_LIFETIME: Duration = Duration::from_secs(60);
/// Session ids carry their gateway in the bits above this.
const GATEWAY_SHIFT: u32 = 32;
/// Gateway ids stay below 2^20, so session ids stay exact as Lua numbers (< 2^53).
const GATEWAY_IDS: u32 = 1 << 20;
const MAX_BACKOFF: Duration = Duration::from_secs(2);
/// Generations of one job key a gateway remembers having issued and not
/// yet received; older ones are forgotten (their results are then dropped).
const ISSUED_PER_KEY: usize = 64;
/// At most one warning about dropped results this often.
const DROP_WARNING_EVERY: Duration = Duration::from_secs(10);
/// Where gateways publish the scene each namespace is for.
pub const SCENES_KEY: &str = "trompe:scenes";

/// The prefix of every key of one namespace (one scene's jobs, sessions,
/// workers and gateways): the one place the key scheme is spelled.
pub fn key_prefix(namespace: &str) -> String {
    format!("trompe:{namespace}:")
}

/// The Redis ACL rules of a gateway's user (docker-compose.yml has them,
/// each its own argument of `redis-server --user gateway on >PASSWORD`):
/// the keys of the queue only, no channels, and only the commands a
/// gateway sends and its scripts (submit, cancel, reprioritize,
/// cancel_session, reap, stats) run; no administration, no key listing.
pub const GATEWAY_ACL: &str = "~trompe:* resetchannels -@all \
    +info +ping +evalsha +script|load \
    +set +hset +hget +hdel +hgetall +hmget +hincrby +sadd +srem +sismember +smembers \
    +zadd +zrem +zscore +zrange +zrangebyscore +zcard +rpush +lpush +ltrim +lrem +lrange \
    +del +exists +time +xadd +xread +xdel +pexpire";
/// The Redis ACL rules of a worker's user: the commands a worker sends and
/// its scripts (pop, finish, heartbeat, release, reap) run. It cannot read
/// result streams or claim a gateway's id.
pub const WORKER_ACL: &str = "~trompe:* resetchannels -@all \
    +info +ping +evalsha +script|load +hgetall +scan +blpop \
    +hget +hset +hdel +hincrby +incr +sadd +srem +sismember +smembers \
    +zadd +zrem +zscore +zrange +zrangebyscore +zcard +zpopmax +llen +lmove +lpush +rpush +ltrim +lrem \
    +del +exists +time +xadd +pexpire";

/// Where a Redis password may be given instead of in the URL (where a
/// command line would show it to every user of the machine).
pub const PASSWORD_ENV: &str = "TROMPE_REDIS_PASSWORD";

/// How to reach Redis at `url` (`redis://[user:password@]host:port`,
/// `unix:///path`), the password taken from [`PASSWORD_ENV`] where the URL
/// has none.
pub fn connection_info(url: &str) -> RedisResult<ConnectionInfo> {
    with_password(url, std::env::var(PASSWORD_ENV).ok().filter(|p| !p.is_empty()))
}

/// [`connection_info`] with the password that the environment gives, if any.
fn with_password(url: &str, password: Option<String>) -> RedisResult<ConnectionInfo> {
    let info = url.into_connection_info()?;
    match password {
        Some(password) if info.redis_settings().password().is_none() => {
            let settings = info.redis_settings().clone().set_password(password);
            Ok(info.set_redis_settings(settings))
        }
        _ => Ok(info),
    }
}

/// `url` with its password blanked out, for logs and messages.
pub fn redacted(url: &str) -> String {
    let Some(mut u) = redis::parse_redis_url(url) else { return url.to_owned() };
    if u.password().is_some() {
        let _ = u.set_password(Some("***"));
    }
    if u.query_pairs().any(|(k, _)| k == "pass") {
        let pairs: Vec<(String, String)> =
            u.query_pairs().map(|(k, v)| (k.to_string(), if k == "pass" { "***".into() } else { v.to_string() })).collect();
        u.query_pairs_mut().clear().extend_pairs(pairs);
    }
    u.to_string()
}

/// What went wrong talking to Redis at `url`, naming a refused password or
/// a command the Redis user may not run as such.
pub fn broker_error(url: &str, source: RedisError) -> BrokerError {
    let url = redacted(url);
    match source.code() {
        _ if source.kind() == redis::ErrorKind::AuthenticationFailed => BrokerError::WrongPassword { url, source },
        Some("WRONGPASS") => BrokerError::WrongPassword { url, source },
        Some("NOAUTH") => BrokerError::NoPassword { url, source },
        Some("NOPERM") => BrokerError::NoPermission { url, source },
        _ => BrokerError::Redis { url, source },
    }
}

/// The scenes with a live gateway, by namespace: each one's published spec.
pub fn live_scenes(url: &str) -> redis::RedisResult<HashMap<String, String>> {
    let mut c = redis::Client::open(connection_info(url)?)?.get_connection_with_timeout(Duration::from_secs(1))?;
    let all: HashMap<String, String> = redis::cmd("HGETALL").arg(SCENES_KEY).query(&mut c)?;
    let mut live = HashMap::new();
    for (namespace, spec) in all {
        let mut cursor = 0u64;
        loop {
            let (next, gateways): (u64, Vec<String>) = redis::cmd("SCAN")
                .arg(cursor)
                .arg("MATCH")
                .arg(format!("{}gateway:*", key_prefix(&namespace)))
                .arg("COUNT")
                .arg(1000)
                .query(&mut c)?;
            if !gateways.is_empty() {
                live.insert(namespace, spec);
                break;
            }
            if next == 0 {
                break;
            }
            cursor = next;
        }
    }
    Ok(live)
}

#[derive(Debug, thiserror::Error)]
pub enum BrokerError {
    #[error("Redis at {url}: {source}")]
    Redis { url: String, source: redis::RedisError },
    #[error(
        "Redis at {url} asks for a password and none was given ({source}): put it in the URL, \
         redis://:PASSWORD@host:port (redis://USER:PASSWORD@host:port for an ACL user), or in {PASSWORD_ENV}"
    )]
    NoPassword { url: String, source: redis::RedisError },
    #[error("Redis at {url} refused the user name or password given ({source}): check the URL's user and {PASSWORD_ENV}")]
    WrongPassword { url: String, source: redis::RedisError },
    #[error("Redis at {url} does not let this user run a command or reach a key it needs ({source}): check the user's ACL")]
    NoPermission { url: String, source: redis::RedisError },
    #[error("no free gateway id in Redis at {0} after 64 tries")]
    NoGatewayId(String),
}

struct Scripts {
    submit: Script,
    pop: Script,
    finish: Script,
    reap: Script,
    release: Script,
    cancel: Script,
    reprioritize: Script,
    cancel_session: Script,
    heartbeat: Script,
    stats: Script,
}

impl Scripts {
    fn new() -> Self {
        Scripts {
            submit: Script::new(include_str!("submit.lua")),
            pop: Script::new(include_str!("pop.lua")),
            finish: Script::new(include_str!("finish.lua")),
            reap: Script::new(include_str!("reap.lua")),
            release: Script::new(include_str!("release.lua")),
            cancel: Script::new(include_str!("cancel.lua")),
            reprioritize: Script::new(include_str!("reprioritize.lua")),
            cancel_session: Script::new(include_str!("cancel_session.lua")),
            heartbeat: Script::new(include_str!("heartbeat.lua")),
            stats: Script::new(include_str!("stats.lua")),
        }
    }
}

/// What a worker reports with each heartbeat; gateways read them to say
/// how many workers serve the scene.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorkerReport {
    pub threads: usize,
    pub jobs: u64,
    /// Sum of render times, milliseconds.
    pub render_ms: f64,
}

/// The first entry of a result in the stream; the image follows in chunks.
#[derive(serde::Serialize, serde::Deserialize)]
struct ResultHead {
    key: JobKey,
    generation: u64,
    target: RenderTarget,
    viewpoint_seq: u64,
    render_ms: f64,
    /// [`JobResult::reused`].
    #[serde(default)]
    reused: bool,
    /// The image size, or why there is no image.
    image: Result<(u32, u32), String>,
    /// Whether the chunks carry the glass reflectance after the RGBA
    /// ([`Image::reflectance`], the same size).
    #[serde(default)]
    glass: bool,
}

/// A result being reassembled from the stream.
struct Partial {
    head: ResultHead,
    chunks_left: usize,
    rgba: Vec<u8>,
    /// The bytes its head announces; no more are taken.
    bytes: usize,
    since: Instant,
}

/// The bytes of a result's image (RGBA, and as much again with the
/// glass), if its size is one a worker can have rendered.
fn result_bytes(head: &ResultHead) -> Result<usize, String> {
    let Ok((width, height)) = head.image else { return Ok(0) };
    let texels = width as u64 * height as u64;
    if texels > trompe_render::MAX_JOB_TEXELS {
        return Err(format!("a {width}x{height} image is larger than any job"));
    }
    Ok((texels * 4 * (1 + head.glass as u64)) as usize)
}

pub struct RedisQueue {
    url: String,
    client: redis::Client,
    prefix: String,
    /// Who takes leases: unique per process.
    holder: String,
    scripts: Scripts,
    idle: Mutex<Vec<Connection>>,
    /// The server's run id when last connected; a new one means Redis
    /// restarted and lost what it held.
    run_id: Mutex<Option<String>>,
    restarted: AtomicBool,
    backoff_ms: AtomicU64,
    closed: AtomicBool,
    /// Worker side: the lease of each job this process is rendering.
    held: Mutex<HashMap<(JobKey, u64), String>>,
    report: Mutex<WorkerReport>,
    /// Gateway side: jobs submitted and not yet finished, and which of them
    /// Redis may not have.
    outstanding: Mutex<HashMap<JobKey, Job>>,
    /// Gateway side: the generation last handed to the sink per job key, so
    /// that a job resubmitted after a restart, and so rendered twice, is
    /// still delivered once.
    delivered: Mutex<HashMap<JobKey, u64>>,
    unsent: Mutex<HashSet<JobKey>>,
    /// Gateway side: per job key, the generations submitted and not yet
    /// received (ascending). A result from Redis is taken only for one of
    /// these: Redis is not trusted to hand back only what was asked.
    issued: Mutex<HashMap<JobKey, Vec<u64>>>,
    /// Gateway side: sessions closed lately, whose in-flight results are
    /// expected and dropped quietly.
    closed_sessions: Mutex<HashMap<u64, Instant>>,
    /// Gateway side: results dropped because no worker can have made them
    /// for this gateway (forged, unreadable, or not adding up).
    dropped: AtomicU64,
    drop_warning: Throttle,
}

/// A warning that is logged at most once per [`DROP_WARNING_EVERY`], with
/// the count of those held back since.
#[derive(Default)]
struct Throttle {
    last: Mutex<Option<Instant>>,
    held_back: AtomicU64,
}

impl Throttle {
    fn warn(&self, message: impl FnOnce() -> String) {
        let mut last = self.last.lock().unwrap();
        if last.is_some_and(|t| t.elapsed() < DROP_WARNING_EVERY) {
            self.held_back.fetch_add(1, Ordering::Relaxed);
            return;
        }
        *last = Some(Instant::now());
        let mut m = message();
        let n = self.held_back.swap(0, Ordering::Relaxed);
        if n > 0 {
            let _ = write!(m, " ({n} more like it in the last {} s)", DROP_WARNING_EVERY.as_secs());
        }
        tracing::warn!("{m}");
    }
}

/// What a gateway makes of a result read from its stream.
#[derive(Debug, PartialEq)]
enum Provenance {
    /// For a job it issued and has not received.
    Issued,
    /// For a job it issued but no longer waits for (a closed session, a
    /// generation already received): expected now and then, dropped quietly.
    Late,
    /// For nothing it issued: dropped and counted.
    Forged(String),
}

/// The (session, object) a lease (`session:object:n`) is for.
fn lease_job(lease: &str) -> Option<(u64, u32)> {
    let mut parts = lease.split(':');
    let (s, o, n) = (parts.next()?.parse().ok()?, parts.next()?.parse().ok()?, parts.next()?);
    (parts.next().is_none() && n.parse::<u64>().is_ok()).then_some((s, o))
}

fn lua_ok<T>(r: RedisResult<T>, what: &str) -> Option<T> {
    r.map_err(|e| tracing::warn!("redis {what}: {e}")).ok()
}

impl RedisQueue {
    /// Connects to Redis at `url` (`redis://[user:password@]host:port`,
    /// `unix:///path`; see [`connection_info`]) for the jobs of scene
    /// `namespace`; fails if Redis does not answer, or refuses the password.
    pub fn connect(url: &str, namespace: &str) -> Result<Arc<Self>, BrokerError> {
        let err = |source| broker_error(url, source);
        let client = connection_info(url).and_then(redis::Client::open).map_err(err)?;
        let holder = format!("{}-{}-{:08x}", hostname(), std::process::id(), rand::random::<u32>());
        let q = RedisQueue {
            url: redacted(url),
            client,
            prefix: key_prefix(namespace),
            holder,
            scripts: Scripts::new(),
            idle: Mutex::new(Vec::new()),
            run_id: Mutex::new(None),
            restarted: AtomicBool::new(false),
            backoff_ms: AtomicU64::new(0),
            closed: AtomicBool::new(false),
            held: Mutex::new(HashMap::new()),
            report: Mutex::new(WorkerReport::default()),
            outstanding: Mutex::new(HashMap::new()),
            delivered: Mutex::new(HashMap::new()),
            unsent: Mutex::new(HashSet::new()),
            issued: Mutex::new(HashMap::new()),
            closed_sessions: Mutex::new(HashMap::new()),
            dropped: AtomicU64::new(0),
            drop_warning: Throttle::default(),
        };
        let c = q.open().map_err(err)?;
        q.idle.lock().unwrap().push(c);
        Ok(Arc::new(q))
    }

    /// The URL, its password blanked out.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// This process's name in leases and worker reports.
    pub fn holder(&self) -> &str {
        &self.holder
    }

    fn open(&self) -> RedisResult<Connection> {
        let mut c = self.client.get_connection_with_timeout(Duration::from_secs(1))?;
        // Long enough for the longest BLPOP or XREAD BLOCK below.
        c.set_read_timeout(Some(Duration::from_secs(5)))?;
        let info: String = redis::cmd("INFO").arg("server").query(&mut c)?;
        let run_id = info.lines().find_map(|l| l.strip_prefix("run_id:")).map(|s| s.trim().to_owned());
        let mut last = self.run_id.lock().unwrap();
        if last.is_some() && *last != run_id {
            tracing::warn!("Redis at {} restarted (run id {:?}): submitting outstanding jobs again", self.url, run_id);
            self.restarted.store(true, Ordering::Relaxed);
        }
        *last = run_id;
        Ok(c)
    }

    /// Runs `f` on a pooled connection, opening one if none is idle; a
    /// connection that failed is dropped, and the next call reconnects.
    fn with<T>(&self, f: impl FnOnce(&mut Connection) -> RedisResult<T>) -> RedisResult<T> {
        let pooled = self.idle.lock().unwrap().pop();
        let mut c = match pooled {
            Some(c) => c,
            None => self.open()?,
        };
        let r = f(&mut c);
        match &r {
            Err(e) if e.is_io_error() || e.is_connection_dropped() || e.is_timeout() || e.is_unrecoverable_error() => {}
            _ => self.idle.lock().unwrap().push(c),
        }
        if r.is_ok() {
            self.backoff_ms.store(0, Ordering::Relaxed);
        }
        r
    }

    /// Waits before the next attempt after a failure: 50 ms, doubling to 2 s.
    fn back_off(&self, at_most: Duration) {
        let ms = self.backoff_ms.load(Ordering::Relaxed).clamp(50, MAX_BACKOFF.as_millis() as u64);
        self.backoff_ms.store((ms * 2).min(MAX_BACKOFF.as_millis() as u64), Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(ms).min(at_most));
    }

    /// The stream that results for `session` go to.
    fn stream_for(&self, session: u64) -> String {
        format!("{}results:{}", self.prefix, session >> GATEWAY_SHIFT)
    }

    /// Claims an id for a new gateway; its sessions are `id << 32 | n`.
    pub fn claim_gateway(&self) -> Result<u32, BrokerError> {
        let err = |source| broker_error(&self.url, source);
        for _ in 0..64 {
            let id = rand::random::<u32>() % (GATEWAY_IDS - 1) + 1;
            let claimed: Option<String> = self
                .with(|c| {
                    redis::cmd("SET")
                        .arg(format!("{}gateway:{id}", self.prefix))
                        .arg(1)
                        .arg("NX")
                        .arg("PX")
                        .arg(GATEWAY_LEASE.as_millis() as u64)
                        .query(c)
                })
                .map_err(err)?;
            if claimed.is_some() {
                return Ok(id);
            }
        }
        Err(BrokerError::NoGatewayId(self.url.clone()))
    }

    /// The first session id of gateway `id`.
    pub fn session_base(gateway: u32) -> u64 {
        (gateway as u64) << GATEWAY_SHIFT
    }

    /// Publishes the recipe of this namespace's scene, for workers to load.
    pub fn publish_scene(&self, namespace: &str, spec: &str) -> RedisResult<()> {
        self.with(|c| redis::cmd("HSET").arg(SCENES_KEY).arg(namespace).arg(spec).query(c))
    }

    /// Every published scene recipe, by namespace.
    pub fn scenes(&self) -> RedisResult<HashMap<String, String>> {
        self.with(|c| redis::cmd("HGETALL").arg(SCENES_KEY).query(c))
    }

    /// The reports of the workers heard from in the last minute, by worker.
    pub fn workers(&self) -> RedisResult<HashMap<String, WorkerReport>> {
        let raw: HashMap<String, String> = self.with(|c| redis::cmd("HGETALL").arg(format!("{}workers", self.prefix)).query(c))?;
        Ok(raw.into_iter().filter_map(|(k, v)| Some((k, serde_json::from_str(&v).ok()?))).collect())
    }

    /// Requeues jobs whose lease ran out, or dead-letters those out of
    /// attempts; returns how many of each.
    pub fn reap(&self) -> RedisResult<(u64, u64)> {
        self.with(|c| self.scripts.reap.arg(&self.prefix).arg(MAX_ATTEMPTS).arg(STREAM_LIFETIME.as_millis() as u64).invoke(c))
    }

    /// Worker side: hands back the job of `lease`, which failed, for the
    /// reaper to retry or (at once where `last`) dead-letter.
    fn release(&self, lease: &str, last: bool, why: &str) {
        let r =
            self.with(|c| self.scripts.release.arg(&self.prefix).arg(lease).arg(if last { "1" } else { "0" }).arg(why).invoke::<i64>(c));
        match r.and_then(|_| self.reap()) {
            Ok((_, dead)) if dead > 0 => tracing::warn!(lease, "{dead} jobs out of attempts are dead-lettered in Redis at {}", self.url),
            Ok(_) => {}
            Err(e) => tracing::warn!(lease, "handing a failed job back to Redis at {}: {e}; its lease will lapse", self.url),
        }
    }

    /// The jobs given up, newest first (JSON: lease, generation, attempts,
    /// why, and the job as submitted).
    pub fn dead_letters(&self) -> RedisResult<Vec<String>> {
        self.with(|c| redis::cmd("LRANGE").arg(format!("{}dead", self.prefix)).arg(0).arg(-1).query(c))
    }

    /// Sends `jobs` (all of one session) in one round trip.
    fn send(&self, session: u64, jobs: &[&Job]) -> RedisResult<()> {
        let mut inv = self.scripts.submit.prepare_invoke();
        inv.arg(&self.prefix).arg(session).arg(GATEWAY_LEASE.as_millis() as u64);
        for j in jobs {
            inv.arg(j.key.object).arg(j.priority).arg(j.generation).arg(serde_json::to_vec(j).expect("a job serializes"));
        }
        self.with(|c| inv.invoke::<i64>(c)).map(|_| ())
    }

    /// Submits again what Redis may have lost: everything after a restart,
    /// else the jobs whose submission failed.
    fn resend(&self) {
        let keys: Vec<JobKey> = if self.restarted.swap(false, Ordering::Relaxed) {
            self.outstanding.lock().unwrap().keys().copied().collect()
        } else {
            self.unsent.lock().unwrap().iter().copied().collect()
        };
        if keys.is_empty() {
            return;
        }
        let jobs: Vec<Job> = {
            let out = self.outstanding.lock().unwrap();
            keys.iter().filter_map(|k| out.get(k).cloned()).collect()
        };
        let mut by_session: HashMap<u64, Vec<&Job>> = HashMap::new();
        for j in &jobs {
            by_session.entry(j.key.session).or_default().push(j);
        }
        let mut unsent = self.unsent.lock().unwrap();
        for (session, js) in by_session {
            match self.send(session, &js) {
                Ok(()) => js.iter().for_each(|j| {
                    unsent.remove(&j.key);
                }),
                Err(_) => unsent.extend(js.iter().map(|j| j.key)),
            }
        }
        let out = self.outstanding.lock().unwrap();
        unsent.retain(|k| out.contains_key(k));
        tracing::info!("resubmitted {} jobs, {} still unsent", jobs.len(), unsent.len());
    }

    /// Whether a result with `lease`, `key` and `generation` is for a job
    /// this gateway issued and still waits for.
    fn provenance(&self, lease: &str, key: JobKey, generation: u64) -> Provenance {
        if lease_job(lease) != Some((key.session, key.object)) {
            return Provenance::Forged(format!("its lease {lease:?} is not one for job {}:{}", key.session, key.object));
        }
        if self.issued.lock().unwrap().get(&key).is_some_and(|gens| gens.contains(&generation)) {
            return Provenance::Issued;
        }
        let closed = self.closed_sessions.lock().unwrap().contains_key(&key.session);
        let received = self.delivered.lock().unwrap().get(&key).is_some_and(|g| *g >= generation);
        let newer = self.issued.lock().unwrap().get(&key).is_some_and(|gens| gens.first().is_some_and(|g| *g > generation));
        if closed || received || newer {
            return Provenance::Late;
        }
        Provenance::Forged(format!("this gateway has no job {}:{} of generation {generation} outstanding", key.session, key.object))
    }

    /// Drops a result that no worker can have made for this gateway:
    /// counted, and warned about now and then.
    fn drop_result(&self, lease: &str, why: &str) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
        self.drop_warning.warn(|| format!("a result in Redis at {} is dropped: {why} (lease {lease:?})", self.url));
    }

    /// A result for `key` of `generation` arrived: it and older generations
    /// are no longer waited for.
    fn received(&self, key: JobKey, generation: u64) {
        let mut issued = self.issued.lock().unwrap();
        if let Some(gens) = issued.get_mut(&key) {
            gens.retain(|g| *g > generation);
            if gens.is_empty() {
                issued.remove(&key);
            }
        }
    }

    /// Results dropped so far by this gateway's reader.
    pub fn dropped_results(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Gateway side: reads this gateway's result stream until the queue
    /// closes, handing whole results to `sink`; keeps the gateway known,
    /// the scene published, lost jobs resubmitted and expired leases reaped.
    pub fn serve_results(self: &Arc<Self>, gateway: u32, scene: (String, String), sink: Arc<dyn ResultSink>) -> JoinHandle<()> {
        let q = self.clone();
        std::thread::Builder::new()
            .name("redis-results".into())
            .spawn(move || q.result_loop(gateway, &scene, &*sink))
            .expect("spawn the result reader")
    }

    fn result_loop(&self, gateway: u32, (namespace, spec): &(String, String), sink: &dyn ResultSink) {
        let stream = format!("{}results:{gateway}", self.prefix);
        let gateway_key = format!("{}gateway:{gateway}", self.prefix);
        let mut last_id = "0-0".to_string();
        let mut partial: HashMap<String, Partial> = HashMap::new();
        let mut last_chores = Instant::now() - HEARTBEAT;
        while !self.closed.load(Ordering::Relaxed) {
            if last_chores.elapsed() >= HEARTBEAT {
                last_chores = Instant::now();
                let chores = self.with(|c| {
                    redis::cmd("SET").arg(&gateway_key).arg(1).arg("PX").arg(GATEWAY_LEASE.as_millis() as u64).query::<()>(c)?;
                    redis::cmd("HSET").arg(SCENES_KEY).arg(namespace).arg(spec).query::<()>(c)
                });
                if chores.is_err() {
                    self.back_off(MAX_BACKOFF);
                    continue;
                }
                if self.restarted.load(Ordering::Relaxed) {
                    last_id = "0-0".into();
                    partial.clear();
                }
                // A result whose chunks never all came (the stream expired
                // under it) is given up with the stream.
                partial.retain(|_, p| p.since.elapsed() < STREAM_LIFETIME);
                self.resend();
                let _ = self.reap();
            }
            let read: RedisResult<Value> = self.with(|c| {
                redis::cmd("XREAD")
                    .arg("COUNT")
                    .arg(256)
                    .arg("BLOCK")
                    .arg(HEARTBEAT.as_millis() as u64)
                    .arg("STREAMS")
                    .arg(&stream)
                    .arg(&last_id)
                    .query(c)
            });
            let entries = match read {
                Ok(v) => stream_entries(v),
                Err(e) => {
                    tracing::warn!("reading results from Redis at {}: {e}", self.url);
                    self.back_off(MAX_BACKOFF);
                    continue;
                }
            };
            if entries.is_empty() {
                continue;
            }
            let ids: Vec<&str> = entries.iter().map(|(id, _)| id.as_str()).collect();
            let _ = self.with(|c| redis::cmd("XDEL").arg(&stream).arg(&ids).query::<i64>(c));
            last_id = entries.last().unwrap().0.clone();
            let dropped_before = self.dropped.load(Ordering::Relaxed);
            let mut results = Vec::new();
            for (_, fields) in entries {
                results.extend(self.take_entry(fields, &mut partial));
            }
            let dropped = self.dropped.load(Ordering::Relaxed) - dropped_before;
            if dropped > 0 {
                let _ =
                    self.with(|c| redis::cmd("HINCRBY").arg(format!("{}stats", self.prefix)).arg("dropped").arg(dropped).query::<i64>(c));
            }
            for result in results {
                self.received(result.key, result.generation);
                let mut out = self.outstanding.lock().unwrap();
                if out.get(&result.key).is_some_and(|j| j.generation == result.generation) {
                    out.remove(&result.key);
                }
                drop(out);
                if self.delivered.lock().unwrap().insert(result.key, result.generation) == Some(result.generation) {
                    tracing::debug!(
                        session = result.key.session,
                        object = result.key.object,
                        generation = result.generation,
                        "a second render of a delivered job is dropped"
                    );
                    continue;
                }
                sink.deliver(result);
            }
        }
    }

    /// Adds one stream entry to the result it belongs to; a whole result
    /// comes out. A result is dropped at its head, before any of its image
    /// is buffered, unless it is for a job this gateway issued and waits for.
    fn take_entry(&self, mut fields: HashMap<String, Vec<u8>>, partial: &mut HashMap<String, Partial>) -> Option<JobResult> {
        let Some(lease) = fields.remove("lease").and_then(|l| String::from_utf8(l).ok()) else {
            self.drop_result("", "an entry with no lease");
            return None;
        };
        if let Some(why) = fields.remove("failed") {
            return self.take_failure(&lease, &fields, String::from_utf8_lossy(&why).into_owned());
        }
        if let Some(head) = fields.remove("head") {
            let Some(chunks_left) = fields.get("chunks").and_then(|c| std::str::from_utf8(c).ok()?.parse().ok()) else {
                self.drop_result(&lease, "a head with no chunk count");
                return None;
            };
            let head: ResultHead = match serde_json::from_slice(&head) {
                Ok(h) => h,
                Err(e) => {
                    self.drop_result(&lease, &format!("its head is not readable: {e}"));
                    return None;
                }
            };
            match self.provenance(&lease, head.key, head.generation) {
                Provenance::Issued => {}
                Provenance::Late => {
                    tracing::debug!(lease, generation = head.generation, "a result no longer waited for is dropped");
                    return None;
                }
                Provenance::Forged(why) => {
                    self.drop_result(&lease, &why);
                    return None;
                }
            }
            let bytes = match result_bytes(&head) {
                Ok(n) if chunks_left == n.div_ceil(CHUNK_BYTES) => n,
                Ok(n) => {
                    self.drop_result(&lease, &format!("it announces {chunks_left} chunks for {n} bytes"));
                    return None;
                }
                Err(e) => {
                    self.drop_result(&lease, &e);
                    return None;
                }
            };
            partial.insert(lease.clone(), Partial { head, chunks_left, rgba: Vec::new(), bytes, since: Instant::now() });
        } else {
            // A chunk of a result dropped at its head (or never begun) is dropped with it.
            let p = partial.get_mut(&lease)?;
            let chunk = fields.remove("chunk")?;
            if p.rgba.len() + chunk.len() > p.bytes {
                self.drop_result(&lease, "it has more bytes than its head announces");
                partial.remove(&lease);
                return None;
            }
            p.rgba.extend_from_slice(&chunk);
            p.chunks_left = p.chunks_left.saturating_sub(1);
        }
        if partial.get(&lease)?.chunks_left > 0 {
            return None;
        }
        let Partial { head, rgba, .. } = partial.remove(&lease)?;
        let image = match head.image {
            Ok((width, height)) if rgba.len() == result_bytes(&head).unwrap_or(usize::MAX) => {
                let mut rgba = rgba;
                let reflectance = head.glass.then(|| rgba.split_off((width * height * 4) as usize));
                Ok(Image { width, height, rgba, reflectance })
            }
            Ok((width, height)) => {
                self.drop_result(&lease, &format!("{} bytes for a {width}x{height} image", rgba.len()));
                return None;
            }
            Err(e) => Err(e),
        };
        Some(JobResult {
            key: head.key,
            generation: head.generation,
            target: head.target,
            viewpoint_seq: head.viewpoint_seq,
            image,
            render_ms: head.render_ms,
            reused: head.reused,
        })
    }

    /// A job given up (dead-lettered by a reaper): its failure, for the
    /// session that waits for it.
    fn take_failure(&self, lease: &str, fields: &HashMap<String, Vec<u8>>, why: String) -> Option<JobResult> {
        let (Some((session, object)), Some(generation)) =
            (lease_job(lease), fields.get("generation").and_then(|g| std::str::from_utf8(g).ok()?.parse::<u64>().ok()))
        else {
            self.drop_result(lease, "a failure with no job lease or generation");
            return None;
        };
        let key = JobKey { session, object };
        match self.provenance(lease, key, generation) {
            Provenance::Issued => {}
            Provenance::Late => return None,
            Provenance::Forged(why) => {
                self.drop_result(lease, &why);
                return None;
            }
        }
        let job = self.outstanding.lock().unwrap().get(&key).filter(|j| j.generation == generation).cloned();
        let Some(job) = job else {
            // A superseded (or cancelled) generation: the session waits for a newer one, or for none.
            let mut issued = self.issued.lock().unwrap();
            if let Some(gens) = issued.get_mut(&key) {
                gens.retain(|g| *g != generation);
            }
            return None;
        };
        tracing::warn!(session, object, generation, "job {session}:{object} failed: {why}");
        Some(JobResult {
            key,
            generation,
            target: job.target,
            viewpoint_seq: job.viewpoint_seq,
            image: Err(why),
            render_ms: 0.0,
            reused: false,
        })
    }

    /// Worker side: extends this process's leases and reports it alive
    /// until the queue closes, reaping expired leases on the way.
    pub fn heartbeat(self: &Arc<Self>, threads: usize) -> JoinHandle<()> {
        self.report.lock().unwrap().threads = threads;
        let q = self.clone();
        std::thread::Builder::new()
            .name("redis-heartbeat".into())
            .spawn(move || {
                while !q.closed.load(Ordering::Relaxed) {
                    let leases: Vec<String> = q.held.lock().unwrap().values().cloned().collect();
                    let report = serde_json::to_string(&*q.report.lock().unwrap()).expect("a report serializes");
                    let beat = q.with(|c| {
                        let mut inv = q.scripts.heartbeat.prepare_invoke();
                        inv.arg(&q.prefix).arg(&q.holder).arg(LEASE.as_millis() as u64).arg(report).arg(leases);
                        inv.invoke::<i64>(c)
                    });
                    if let Err(e) = beat.and_then(|_| q.reap()) {
                        tracing::warn!("heartbeat to Redis at {}: {e}", q.url);
                        q.back_off(HEARTBEAT);
                    }
                    std::thread::sleep(HEARTBEAT);
                }
            })
            .expect("spawn the heartbeat")
    }

    /// One pop attempt: a leased job, or none queued.
    fn try_pop(&self) -> RedisResult<Option<Job>> {
        let got: Option<(String, Vec<u8>)> =
            self.with(|c| self.scripts.pop.arg(&self.prefix).arg(&self.holder).arg(LEASE.as_millis() as u64).invoke(c))?;
        let Some((lease, payload)) = got else { return Ok(None) };
        match serde_json::from_slice::<Job>(&payload) {
            Ok(job) => {
                self.held.lock().unwrap().insert((job.key, job.generation), lease);
                Ok(Some(job))
            }
            Err(e) => {
                // Nothing can render it: given up at once, and its session told.
                tracing::error!("job {lease} from Redis is not readable ({e}); dead-lettered");
                self.release(&lease, true, &format!("the job in Redis is not readable: {e}"));
                Ok(None)
            }
        }
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_owned()).unwrap_or_else(|_| "host".into())
}

/// The entries of an XREAD reply for one stream: (id, fields).
fn stream_entries(v: Value) -> Vec<(String, HashMap<String, Vec<u8>>)> {
    let bytes = |v: &Value| match v {
        Value::BulkString(b) => Some(b.clone()),
        Value::SimpleString(s) => Some(s.clone().into_bytes()),
        _ => None,
    };
    let streams = match v {
        Value::Array(s) => s,
        Value::Map(m) => m.into_iter().map(|(k, v)| Value::Array(vec![k, v])).collect(),
        _ => return Vec::new(),
    };
    let mut out = Vec::new();
    for s in streams {
        let Value::Array(mut kv) = s else { continue };
        let Some(Value::Array(entries)) = kv.pop() else { continue };
        for e in entries {
            let Value::Array(e) = e else { continue };
            let (Some(id), Some(Value::Array(f))) = (e.first().and_then(bytes), e.get(1)) else { continue };
            let fields = f.chunks(2).filter_map(|p| Some((String::from_utf8(bytes(p.first()?)?).ok()?, bytes(p.get(1)?)?))).collect();
            out.push((String::from_utf8_lossy(&id).into_owned(), fields));
        }
    }
    out
}

impl JobQueue for RedisQueue {
    fn submit(&self, job: Job) {
        self.submit_all(vec![job]);
    }

    fn submit_all(&self, jobs: Vec<Job>) {
        if jobs.is_empty() || self.closed.load(Ordering::Relaxed) {
            return;
        }
        let session = jobs[0].key.session;
        debug_assert!(jobs.iter().all(|j| j.key.session == session), "one session per batch");
        {
            let mut out = self.outstanding.lock().unwrap();
            let mut issued = self.issued.lock().unwrap();
            for j in &jobs {
                out.insert(j.key, j.clone());
                let gens = issued.entry(j.key).or_default();
                if let Err(at) = gens.binary_search(&j.generation) {
                    gens.insert(at, j.generation);
                    if gens.len() > ISSUED_PER_KEY {
                        gens.remove(0);
                    }
                }
            }
        }
        if let Err(e) = self.send(session, &jobs.iter().collect::<Vec<_>>()) {
            tracing::warn!("submitting {} jobs to Redis at {}: {e}; they will be resubmitted", jobs.len(), self.url);
            self.unsent.lock().unwrap().extend(jobs.iter().map(|j| j.key));
        }
    }

    fn cancel(&self, key: &JobKey) -> bool {
        let job = self.outstanding.lock().unwrap().remove(key);
        self.unsent.lock().unwrap().remove(key);
        let dropped =
            lua_ok(self.with(|c| self.scripts.cancel.arg(&self.prefix).arg(key.session).arg(key.object).invoke::<i64>(c)), "cancel")
                == Some(1);
        // The queued job (the newest) will not be rendered; an older one in
        // a worker's hands may still arrive.
        if let (true, Some(job)) = (dropped, job) {
            let mut issued = self.issued.lock().unwrap();
            if let Some(gens) = issued.get_mut(key) {
                gens.retain(|g| *g != job.generation);
                if gens.is_empty() {
                    issued.remove(key);
                }
            }
        }
        dropped
    }

    fn reprioritize(&self, key: &JobKey, priority: f64) -> bool {
        if let Some(j) = self.outstanding.lock().unwrap().get_mut(key) {
            j.priority = priority;
        }
        let r = self.with(|c| self.scripts.reprioritize.arg(&self.prefix).arg(key.session).arg(key.object).arg(priority).invoke::<i64>(c));
        lua_ok(r, "reprioritize") == Some(1)
    }

    fn cancel_session(&self, session: u64) -> usize {
        self.outstanding.lock().unwrap().retain(|k, _| k.session != session);
        self.unsent.lock().unwrap().retain(|k| k.session != session);
        self.delivered.lock().unwrap().retain(|k, _| k.session != session);
        self.issued.lock().unwrap().retain(|k, _| k.session != session);
        {
            let mut closed = self.closed_sessions.lock().unwrap();
            closed.retain(|_, t| t.elapsed() < STREAM_LIFETIME);
            closed.insert(session, Instant::now());
        }
        let n = self.with(|c| self.scripts.cancel_session.arg(&self.prefix).arg(session).invoke::<usize>(c));
        lua_ok(n, "cancel_session").unwrap_or(0)
    }

    fn pop(&self, timeout: Duration) -> Option<Job> {
        let deadline = Instant::now() + timeout;
        let wake = format!("{}wake", self.prefix);
        loop {
            if self.closed.load(Ordering::Relaxed) {
                return None;
            }
            match self.try_pop() {
                Ok(Some(job)) => return Some(job),
                Ok(None) => {}
                Err(e) => {
                    tracing::warn!("taking a job from Redis at {}: {e}", self.url);
                    self.back_off(deadline.saturating_duration_since(Instant::now()));
                    if Instant::now() >= deadline {
                        return None;
                    }
                    continue;
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            // Sleep in Redis until a submit pushes a wake-up (or the time is up).
            let secs = left.as_secs_f64().max(0.01);
            if let Err(e) = self.with(|c| redis::cmd("BLPOP").arg(&wake).arg(secs).query::<Option<(String, String)>>(c)) {
                tracing::warn!("waiting for jobs in Redis at {}: {e}", self.url);
                self.back_off(left);
            }
        }
    }

    fn retry(&self, job: &Job, why: &str) -> bool {
        // Without the lease (it lapsed), the job is someone else's now.
        if let Some(lease) = self.held.lock().unwrap().remove(&(job.key, job.generation)) {
            self.release(&lease, false, why);
        }
        true
    }

    fn close(&self) {
        self.closed.store(true, Ordering::Relaxed);
    }

    fn stats(&self) -> QueueStats {
        let s: Option<Vec<u64>> = lua_ok(self.with(|c| self.scripts.stats.arg(&self.prefix).invoke(c)), "stats");
        let s = s.unwrap_or_default();
        let at = |i: usize| s.get(i).copied().unwrap_or(0);
        QueueStats {
            queued: at(0) as usize,
            submitted: at(1),
            superseded: at(2),
            cancelled: at(3),
            requeued: at(4),
            dead_lettered: at(6),
            dropped_results: self.dropped_results(),
        }
    }
}

impl ResultSink for RedisQueue {
    /// Worker side: publishes the result to the gateway that asked, if this
    /// process still holds the job's lease.
    fn deliver(&self, r: JobResult) {
        let Some(lease) = self.held.lock().unwrap().remove(&(r.key, r.generation)) else {
            tracing::warn!(session = r.key.session, object = r.key.object, "a result with no lease is dropped");
            return;
        };
        {
            let mut report = self.report.lock().unwrap();
            report.jobs += 1;
            report.render_ms += r.render_ms;
        }
        let (size, rgba, glass) = match r.image {
            Ok(img) => {
                let glass = img.reflectance.is_some();
                let mut bytes = img.rgba;
                bytes.extend(img.reflectance.unwrap_or_default());
                (Ok((img.width, img.height)), bytes, glass)
            }
            Err(e) => (Err(e), Vec::new(), false),
        };
        let head = ResultHead {
            key: r.key,
            generation: r.generation,
            target: r.target,
            viewpoint_seq: r.viewpoint_seq,
            render_ms: r.render_ms,
            reused: r.reused,
            image: size,
            glass,
        };
        let mut inv = self.scripts.finish.prepare_invoke();
        inv.arg(&self.prefix)
            .arg(&lease)
            .arg(self.stream_for(r.key.session))
            .arg(STREAM_LIFETIME.as_millis() as u64)
            .arg(serde_json::to_vec(&head).expect("a result head serializes"));
        for chunk in rgba.chunks(CHUNK_BYTES) {
            inv.arg(chunk);
        }
        match self.with(|c| inv.invoke::<i64>(c)) {
            Ok(1) => {}
            Ok(_) => tracing::info!(lease, "lease lost (requeued while rendering); the new holder delivers"),
            Err(e) => tracing::warn!(lease, "delivering to Redis at {}: {e}; the lease will lapse and the job be requeued", self.url),
        }
    }
}

pub mod server;

#[cfg(test)]
mod tests;
