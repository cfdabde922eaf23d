//! `trompe worker`: a render worker process of a cluster, rendering the
//! jobs of the scene a gateway published in Redis.

use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use trompe_gateway::cli::terminated;
use trompe_gateway::cluster;
use trompe_queue::redis_queue::RedisQueue;
use trompe_queue::worker::WorkerPool;

#[derive(Args)]
pub struct WorkerArgs {
    /// The cluster's Redis (redis://[user[:password]@]host:port,
    /// unix:///path). The password may come in TROMPE_REDIS_PASSWORD
    /// instead, kept off the command line.
    #[arg(long)]
    redis: String,
    /// Render threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Which scene to serve where gateways serve several (the namespace
    /// the gateway logs).
    #[arg(long)]
    scene_key: Option<String>,
}

/// A render worker process: loads the scene a gateway published, then
/// renders that scene's jobs until it is stopped.
pub fn worker(a: WorkerArgs) -> Result<()> {
    let (namespace, spec) = cluster::wait_for_scene(&a.redis, a.scene_key.as_deref())?;
    let renderer = spec.load().with_context(|| format!("the scene the gateway published: {}", spec.to_json()))?;
    let queue = RedisQueue::connect(&a.redis, &namespace)?;
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get())).max(1);
    let _heartbeat = queue.heartbeat(threads);
    let _pool = WorkerPool::start(threads, queue.clone(), renderer.clone(), queue.clone());
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "Trompe worker {} renders \"{}\" (scene key {namespace}) for {} (render threads: {threads}).",
        queue.holder(),
        renderer.scene().name,
        queue.url()
    )?;
    out.flush()?;
    drop(out);
    tokio::runtime::Builder::new_current_thread().enable_all().build()?.block_on(terminated());
    // Dropping the pool closes the queue and lets each thread deliver the job in hand.
    Ok(())
}
