//! `trompe bench load`: a gateway started in this process on 127.0.0.1,
//! driven by logged-in walking clients, a slow reader and a flood client
//! ([`trompe_gateway::load`]); a table of what they met, and JSON.

use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Duration;
use trompe_gateway::cli::SceneArgs;
use trompe_gateway::limits::Limits;
use trompe_gateway::load::{self, Load};

#[derive(clap::Args)]
pub struct LoadArgs {
    /// Well-behaved clients, each walking its own lane at 10 m/s, north and back.
    #[arg(long, default_value_t = 64)]
    clients: usize,
    /// How long they walk.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Their viewpoints per second (a browser sends at most 20).
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
    /// Where the server listens: loopback only.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Render worker threads (default: one per core).
    #[arg(long)]
    workers: Option<usize>,
    /// Leave out the client that reads one message a second.
    #[arg(long)]
    no_slow_reader: bool,
    /// Leave out the client that sends viewpoints as fast as it can.
    #[arg(long)]
    no_flood: bool,
    /// The walkers' viewport, WIDTHxHEIGHT.
    #[arg(long, default_value_t = 320)]
    width: u32,
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Also write the report as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    #[command(flatten)]
    scene: SceneArgs,
}

pub fn bench_load(a: LoadArgs) -> Result<()> {
    let ip: std::net::IpAddr = if a.host.eq_ignore_ascii_case("localhost") { [127, 0, 0, 1].into() } else { a.host.parse()? };
    anyhow::ensure!(ip.is_loopback(), "--host {}: the load test serves and connects on loopback only", a.host);
    anyhow::ensure!(a.seconds > 0.0 && a.seconds.is_finite(), "--seconds must be a positive number, not {}", a.seconds);
    anyhow::ensure!(a.clients > 0, "--clients must be at least 1");
    let renderer = a.scene.spec()?.load()?;
    let workers = a.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let load = Load {
        clients: a.clients,
        duration: Duration::from_secs_f64(a.seconds),
        rate_hz: a.rate,
        slow_reader: !a.no_slow_reader,
        flood: !a.no_flood,
        width: a.width,
        height: a.height,
        lane_shift_m: 0.0,
    };
    let rt = tokio::runtime::Runtime::new()?;
    let report = rt.block_on(async {
        // The clients' own tasks are this process's too: allow for their
        // connections besides the server's defaults.
        let limits = Limits { max_per_address: a.clients + 8, ..Limits::default() };
        let server = load::serve_locally(renderer, workers, limits).await?;
        println!(
            "load test: {} walking clients at {} viewpoints/s for {} s, {} render workers, server at {} (RSS is this process's: server and clients)",
            a.clients, a.rate, a.seconds, workers, server.addr
        );
        load::run(server.addr, &server.token, &load, "self").await
    });
    // The server's sessions are still open and end with the process: shut
    // down here, their tasks would meet a runtime that is going away.
    std::mem::forget(rt);
    let report = report?;
    print!("{}", report.table());
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?).with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
