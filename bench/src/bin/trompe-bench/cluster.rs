//! `trompe bench cluster`: the same impostor jobs through the embedded
//! in-process queue and render threads, and through Redis to separate
//! `trompe worker` processes, side by side in one run: jobs/s and Mpix/s
//! for 1..N workers (parallel efficiency), the queue's own cost per job
//! with no rendering, and the time from a worker's SIGKILL to the requeue
//! of the job it held.

use anyhow::{Context, Result};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use trompe_core::impostor::ImpostorPlane;
use trompe_core::target::RenderTarget;
use trompe_queue::redis_queue::server::RedisServer;
use trompe_queue::redis_queue::RedisQueue;
use trompe_queue::worker::WorkerPool;
use trompe_queue::{InProcessQueue, Job, JobKey, JobQueue};
use trompe_queue::{JobResult, ResultSink};
use trompe_render::{Image, Renderer};

struct Channel(Mutex<Sender<JobResult>>);

impl ResultSink for Channel {
    fn deliver(&self, r: JobResult) {
        let _ = self.0.lock().unwrap().send(r);
    }
}

fn channel_sink() -> (Arc<dyn ResultSink>, Receiver<JobResult>) {
    let (tx, rx) = channel();
    (Arc::new(Channel(Mutex::new(tx))), rx)
}

/// The bench's jobs, keyed so none supersedes another: the k-th job of an
/// object goes to session `base + k`.
fn keyed(jobs: &[(u32, ImpostorPlane)], base: u64) -> Vec<Job> {
    let mut seen = std::collections::HashMap::<u32, u64>::new();
    jobs.iter()
        .enumerate()
        .map(|(i, (object, plane))| {
            let k = seen.entry(*object).or_default();
            *k += 1;
            Job {
                key: JobKey { session: base + *k, object: *object },
                generation: 1,
                target: RenderTarget::Impostor(*plane),
                priority: -(i as f64),
                viewpoint_seq: 1,
                strata: None,
            }
        })
        .collect()
}

struct Run {
    seconds: f64,
    jobs: usize,
    texels: u64,
}

/// Submits every job (one batch per session) and waits for all results.
fn run(queue: &dyn JobQueue, results: &Receiver<JobResult>, jobs: &[Job]) -> Result<Run> {
    let t0 = Instant::now();
    let mut sessions: Vec<u64> = jobs.iter().map(|j| j.key.session).collect();
    sessions.sort();
    sessions.dedup();
    for s in sessions {
        queue.submit_all(jobs.iter().filter(|j| j.key.session == s).cloned().collect());
    }
    let mut texels = 0;
    for _ in 0..jobs.len() {
        let r = results.recv_timeout(Duration::from_secs(120)).context("a result within 120 s")?;
        texels += r.image.map(|i| (i.width * i.height) as u64).map_err(anyhow::Error::msg)?;
    }
    Ok(Run { seconds: t0.elapsed().as_secs_f64(), jobs: jobs.len(), texels })
}

/// A `trompe worker` process, killed when dropped.
struct WorkerProc(Child);

impl WorkerProc {
    fn start(url: &str) -> Result<Self> {
        // `trompe`, built beside this binary.
        let exe = std::env::current_exe()?.with_file_name("trompe");
        anyhow::ensure!(exe.is_file(), "the cluster bench starts {} workers, which is not built", exe.display());
        let child = Command::new(exe)
            .args(["worker", "--redis", url, "--threads", "1"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .context("starting a worker process")?;
        Ok(WorkerProc(child))
    }

    fn signal(&self, sig: &str) {
        let _ = Command::new("kill").args([sig, &self.0.id().to_string()]).status();
    }
}

impl Drop for WorkerProc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for_workers(queue: &RedisQueue, n: usize) -> Result<()> {
    let t0 = Instant::now();
    while queue.workers()?.len() < n {
        anyhow::ensure!(t0.elapsed() < Duration::from_secs(120), "{n} workers did not report within 120 s");
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Submit (through `queue`), pop and deliver (through `worker`, which
/// `sink` is the result side of) of `n` jobs with a 1x1 image, no
/// rendering: the queue's own cost per job, in microseconds.
fn queue_cost(
    queue: Arc<dyn JobQueue>,
    worker: Arc<dyn JobQueue>,
    sink: Arc<dyn ResultSink>,
    results: &Receiver<JobResult>,
    plane: ImpostorPlane,
    base: u64,
    n: usize,
) -> Result<f64> {
    let jobs: Vec<Job> = (0..n)
        .map(|i| Job {
            key: JobKey { session: base + 1, object: i as u32 },
            generation: 1,
            target: RenderTarget::Impostor(plane),
            priority: 1.0,
            viewpoint_seq: 1,
            strata: None,
        })
        .collect();
    let t0 = Instant::now();
    let popper = std::thread::spawn(move || {
        for _ in 0..n {
            let Some(j) = worker.pop(Duration::from_secs(10)) else { return };
            sink.deliver(JobResult {
                key: j.key,
                generation: j.generation,
                target: j.target,
                viewpoint_seq: j.viewpoint_seq,
                image: Ok(Image { width: 1, height: 1, rgba: vec![0; 4], reflectance: None }),
                render_ms: 0.0,
                reused: false,
            });
        }
    });
    for batch in jobs.chunks(50) {
        queue.submit_all(batch.to_vec());
    }
    for _ in 0..n {
        results.recv_timeout(Duration::from_secs(30)).context("a queue round trip within 30 s")?;
    }
    let _ = popper.join();
    Ok(t0.elapsed().as_secs_f64() * 1e6 / n as f64)
}

/// `spec_json`/`namespace`: the scene the workers must load (the bench's own).
pub fn bench(renderer: &Arc<Renderer>, jobs: &[(u32, ImpostorPlane)], max_workers: usize, namespace: &str, spec_json: &str) -> Result<()> {
    let redis = RedisServer::start()?;
    let url = redis.url();
    let gateway = RedisQueue::connect(&url, namespace)?;
    let id = gateway.claim_gateway()?;
    let base = RedisQueue::session_base(id);
    gateway.publish_scene(namespace, spec_json)?;
    let (sink, results) = channel_sink();
    let _reader = gateway.serve_results(id, (namespace.to_owned(), spec_json.to_owned()), sink);
    let cluster_jobs = keyed(jobs, base);
    let local_jobs = keyed(jobs, 0);

    println!(
        "{} jobs, {} Mpix; redis-server {}",
        jobs.len(),
        cluster_jobs.iter().map(|j| j.target.texels() as f64).sum::<f64>() / 1e6,
        url
    );
    println!("workers  queue                jobs/s   Mpix/s  efficiency  seconds");
    let mut procs: Vec<WorkerProc> = Vec::new();
    let (mut local_base, mut cluster_base) = (None, None);
    for k in 1..=max_workers {
        // In-process: the embedded server's queue and render threads.
        let local = Arc::new(InProcessQueue::new());
        let (local_sink, local_results) = channel_sink();
        let pool = WorkerPool::start(k, local.clone(), renderer.clone(), local_sink);
        run(&*local, &local_results, &local_jobs)?; // builds each object's BVH once, as a worker's first job does
        let l = run(&*local, &local_results, &local_jobs)?;
        drop(pool);
        // Through Redis: one more worker process, warmed up alone.
        procs.iter().for_each(|p| p.signal("-STOP"));
        procs.push(WorkerProc::start(&url)?);
        wait_for_workers(&gateway, k)?;
        run(&*gateway, &results, &cluster_jobs)?;
        procs.iter().for_each(|p| p.signal("-CONT"));
        let c = run(&*gateway, &results, &cluster_jobs)?;
        for (name, r, base) in [("in-process", &l, &mut local_base), ("redis + processes", &c, &mut cluster_base)] {
            let mpix = r.texels as f64 / r.seconds / 1e6;
            let b = *base.get_or_insert(mpix);
            println!(
                "{k:>7}  {name:<18} {:>8.1} {:>8.3} {:>10.0}% {:>8.2}",
                r.jobs as f64 / r.seconds,
                mpix,
                100.0 * mpix / (b * k as f64),
                r.seconds
            );
        }
    }

    // The worker processes sleep while the queues are timed alone.
    procs.iter().for_each(|p| p.signal("-STOP"));
    let n = 2000;
    let plane = jobs[0].1;
    let (local_sink, local_results) = channel_sink();
    let local = Arc::new(InProcessQueue::new());
    let local_us = queue_cost(local.clone(), local, local_sink, &local_results, plane, 0, n)?;
    let worker_side = RedisQueue::connect(&url, namespace)?;
    let redis_us = queue_cost(gateway.clone(), worker_side.clone(), worker_side, &results, plane, base + 1000, n)?;
    println!(
        "queue cost per job, no rendering ({n} jobs): in-process {local_us:.1} us, redis {redis_us:.1} us, overhead {:.1} us",
        redis_us - local_us
    );

    // A worker's death: SIGKILL while it holds a lease, then wait for the requeue.
    let before = gateway.stats().requeued;
    procs[0].signal("-CONT");
    let holder_key = format!("trompe:{namespace}:holder");
    let mut c = redis::Client::open(url.as_str())?.get_connection()?;
    gateway.submit_all(cluster_jobs.iter().filter(|j| j.key.session == base + 1).cloned().collect());
    let t0 = Instant::now();
    while redis::cmd("HLEN").arg(&holder_key).query::<usize>(&mut c)? == 0 {
        anyhow::ensure!(t0.elapsed() < Duration::from_secs(30), "the worker took no job");
    }
    let victim = procs.remove(0);
    victim.signal("-KILL");
    let killed = Instant::now();
    while gateway.stats().requeued == before {
        anyhow::ensure!(killed.elapsed() < Duration::from_secs(30), "no requeue within 30 s");
        std::thread::sleep(Duration::from_millis(2));
    }
    println!(
        "worker SIGKILL to requeue of its job: {:.0} ms (lease {} ms, heartbeat {} ms)",
        killed.elapsed().as_secs_f64() * 1e3,
        trompe_queue::redis_queue::LEASE.as_millis(),
        trompe_queue::redis_queue::HEARTBEAT.as_millis()
    );
    gateway.close();
    Ok(())
}
