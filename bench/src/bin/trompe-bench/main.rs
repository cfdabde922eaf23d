//! `trompe-bench` (run as `trompe bench`): Trompe's measurements. The
//! suite and each of its parts is one module; this file only dispatches.
//! A binary of its own, so that `trompe serve` and `trompe worker` never
//! link wgpu and plotters.
//!
//!   trompe bench --quick --out DIR    run time against error, against screen shipping
//!   trompe bench path                 the camera paths against the director, simulated
//!   trompe bench throughput           impostor render throughput
//!   trompe bench light                penumbra limit map and sky-light grid build times
//!   trompe bench terrain              tile impostors: simplified terrain against the full grid
//!   trompe bench gpu                  eq. 1's GPU model fitted (appendix A)
//!   trompe bench cluster              the same through Redis and worker processes
//!   trompe bench load                 many clients, a slow reader and a flood against a loopback gateway
//!   trompe bench composite            a browser frame composited natively
//!   trompe bench numerics             degenerate cases and magnitudes, the error estimate calibrated

mod cluster;
mod composite;
mod gpu;
mod light;
mod load;
mod numerics;
mod path;
mod suite;
mod terrain;
mod throughput;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use trompe_bench::sim::RayCost;
use trompe_gateway::cli::SceneArgs;

#[derive(Parser)]
#[command(name = "trompe bench", bin_name = "trompe bench", version, args_conflicts_with_subcommands = true)]
/// Trompe's benchmarks: `--standard`, `--quick`, `--full` or `--smoke` runs the whole
/// suite (run time against error on the stored camera paths, against screen
/// shipping); the subcommands run one part.
struct BenchArgs {
    #[command(subcommand)]
    pub command: Option<BenchCommand>,
    /// The headline profile: the paper's 1024x768, the minute-long paths,
    /// references every 6 s (walk, drive, fly-over, look-around).
    #[arg(long, group = "profile")]
    pub standard: bool,
    /// The quick profile: minutes on 2 cores (384x288, 3 s of each path).
    #[arg(long, group = "profile")]
    pub quick: bool,
    /// The full profile: the paper's 1024x768, whole paths, P up to 64.
    #[arg(long, group = "profile")]
    pub full: bool,
    /// Every part on a tiny budget (CI): 256x192, 1 s of each path.
    #[arg(long, group = "profile")]
    pub smoke: bool,
    /// The browser's measurements (start-up, viewpoint to screen, fps
    /// with injected latency): `auto` runs `bench/web/latency.mjs` in
    /// Debian's Chromium where node and it are found (not for --smoke),
    /// `off` skips them, a FILE reads a `latency.mjs --json` result.
    #[arg(long, default_value = "auto")]
    pub browser: String,
    /// Where the CSVs, plots, summary.md and summary.json go.
    #[arg(long, default_value = "target/bench/suite")]
    pub out: PathBuf,
    /// The stored camera paths.
    #[arg(long, default_value = "bench/paths")]
    pub paths: PathBuf,
    /// Render workers of the headline runs.
    #[arg(long, default_value_t = 8)]
    pub workers: usize,
    /// WebGL2 measurements (`npm run bench:gpu-web`) to fit in the GPU model beside the native device.
    #[arg(long)]
    pub gpu_browser: Option<PathBuf>,
    /// The render cost model as FIXED_MS,MS_PER_MTEXEL[,IMPOSTOR_NS,GROUND_NS,FRAME_NS]
    /// (a summary's cost_model: the director's texel model, and the time
    /// per Embree query that each kind of render is charged; without them,
    /// renders are charged by texels) instead of measuring it: the
    /// simulated schedule follows it, so runs of two builds compare
    /// exactly on a busy machine.
    #[arg(long, value_parser = parse_cost)]
    pub cost: Option<(f64, f64, Option<RayCost>)>,
    #[command(flatten)]
    pub scene: SceneArgs,
}

fn parse_cost(s: &str) -> Result<(f64, f64, Option<RayCost>), String> {
    let bad = || {
        format!("expected FIXED_MS,MS_PER_MTEXEL or FIXED_MS,MS_PER_MTEXEL,IMPOSTOR_NS,GROUND_NS,FRAME_NS (non-negative numbers, the rates above 0), got {s:?}")
    };
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>().map_err(|_| bad())).collect::<Result<_, _>>()?;
    if !v.iter().all(|x| x.is_finite() && *x >= 0.0) || v[1..].iter().any(|x| *x <= 0.0) {
        return Err(bad());
    }
    match v[..] {
        [fixed, rate] => Ok((fixed, rate, None)),
        [fixed, rate, impostor_ns, ground_ns, frame_ns] => Ok((fixed, rate, Some(RayCost { impostor_ns, ground_ns, frame_ns }))),
        _ => Err(bad()),
    }
}

/// The image size the bench's impostor jobs are planned for.
#[derive(Args)]
struct ViewSize {
    #[arg(long, default_value_t = 1024)]
    width: u32,
    #[arg(long, default_value_t = 768)]
    height: u32,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Replay the stored camera paths against the director under a simulated
    /// clock, prediction on and off side by side.
    Path {
        /// walk, drive, fly, pan, lookaround, or all.
        #[arg(long, default_value = "all")]
        path: String,
        /// Simulated render workers.
        #[arg(long, default_value_t = 2)]
        workers: usize,
        /// Milliseconds per million texels per worker.
        #[arg(long, default_value_t = 700.0)]
        ms_per_mtexel: f64,
        #[arg(long, default_value_t = 1.0)]
        threshold: f64,
        /// The stored camera paths.
        #[arg(long, default_value = "bench/paths")]
        paths: PathBuf,
        /// First write the standard paths for this scene into --paths.
        #[arg(long)]
        store: bool,
        /// Leave out occlusion culling (objects the terrain or buildings hide).
        #[arg(long)]
        no_occlusion: bool,
        /// Write a CSV of the results here.
        #[arg(long, default_value = "target/bench")]
        out_dir: PathBuf,
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// Composite a frame the browser exported (window.trompe.exportFrame())
    /// natively, as the bench does, and compare it with the browser's capture.
    Composite {
        /// The exported frame (JSON).
        #[arg(long)]
        frame: PathBuf,
        /// The native composite (PNG).
        #[arg(long)]
        out: PathBuf,
        /// The browser's capture of the same frame (PNG): prints the RMS difference.
        #[arg(long)]
        against: Option<PathBuf>,
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// Build time of a penumbra limit map over the campus centre (sec. 6.4.1:
    /// under 1 s for 1024 x 1024 unoptimized) and of one tile's sky-light grid.
    Light {
        /// Texels along each side of the map.
        #[arg(long, default_value_t = 1024)]
        size: usize,
        /// Texel size in metres.
        #[arg(long, default_value_t = 0.25)]
        texel: f64,
        /// Builds to time.
        #[arg(long, default_value_t = 3)]
        runs: usize,
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// Tile impostors of the bench poses with simplified terrain and with
    /// the full grid, side by side: triangles, render time and RMS.
    Terrain {
        #[command(flatten)]
        size: ViewSize,
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// The in-process queue and threads against Redis and worker processes,
    /// side by side: jobs/s and Mpix/s for 1..N workers, queue cost per job,
    /// and a killed worker's time to requeue. Needs redis-server.
    Cluster {
        /// Largest worker count to measure.
        #[arg(long, default_value_t = 2)]
        workers: usize,
        #[command(flatten)]
        size: ViewSize,
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// The GPU model of eq. 1 and appendix A: triangle and fill rate of right
    /// triangles 1 to 256 px, alpha and beta of the max and additive models,
    /// per-pixel and texture upload costs, natively through wgpu.
    Gpu {
        /// The short plan (a smoke test: fewer sizes, shorter draws).
        #[arg(long)]
        quick: bool,
        /// Write the CSV, Markdown table, JSON and SVG plots here.
        #[arg(long, default_value = "target/bench")]
        out: PathBuf,
        /// WebGL2 measurements to fit alongside (written by `npm run bench:gpu-web`).
        #[arg(long)]
        browser: Option<PathBuf>,
        /// Fit only the --browser measurements.
        #[arg(long, requires = "browser")]
        skip_native: bool,
    },
    /// The numerics suite: the paper's equations at their edges, degenerate
    /// views, UTM magnitudes, shadow acne, determinism, and the key-point
    /// error calibrated against the true parallax; numerics.md and
    /// numerics.json (every case's name, measured, tolerance, pass).
    Numerics {
        #[arg(long, default_value = "target/bench/numerics")]
        out: PathBuf,
    },
    /// Logged-in clients walking against a gateway on loopback, with a slow
    /// reader and a flood client: errors, viewpoint-to-impostor latency,
    /// the flood's decided rate and resident memory each second.
    Load(load::LoadArgs),
    /// Impostors/s and finished Mpix/s for 1..N worker threads, and bytes per impostor.
    Throughput {
        /// Largest worker count to measure.
        #[arg(long, default_value_t = 2)]
        workers: usize,
        #[command(flatten)]
        size: ViewSize,
        #[command(flatten)]
        scene: SceneArgs,
    },
}

fn main() -> Result<()> {
    trompe_gateway::cli::init_logging();
    let b = BenchArgs::parse();
    match b.command {
        Some(BenchCommand::Throughput { workers, size, scene }) => throughput::bench_throughput(workers, size.width, size.height, scene),
        Some(BenchCommand::Path { path, workers, ms_per_mtexel, threshold, paths, store, no_occlusion, out_dir, scene }) => {
            path::bench_path(&path, workers, ms_per_mtexel, threshold, &paths, store, !no_occlusion, &out_dir, scene)
        }
        Some(BenchCommand::Terrain { size, scene }) => terrain::bench_terrain(size.width, size.height, scene),
        Some(BenchCommand::Light { size, texel, runs, scene }) => light::bench_light(size, texel, runs, scene),
        Some(BenchCommand::Composite { frame, out, against, scene }) => composite::bench_composite(&frame, &out, against.as_deref(), scene),
        Some(BenchCommand::Gpu { quick, out, browser, skip_native }) => {
            gpu::bench_gpu(&trompe_bench::gpu::Options { quick, out_dir: out, browser, skip_native })
        }
        Some(BenchCommand::Cluster { workers, size, scene }) => {
            let spec = scene.spec()?;
            let renderer = spec.load()?;
            let jobs = trompe_bench::jobs_from(&renderer, &trompe_bench::default_poses(&renderer), size.width, size.height);
            cluster::bench(&renderer, &jobs, workers.max(1), &spec.namespace(), &spec.to_json())
        }
        Some(BenchCommand::Numerics { out }) => numerics::bench_numerics(&out),
        Some(BenchCommand::Load(a)) => load::bench_load(a),
        None => suite::bench_suite(b),
    }
}
