//! `trompe`: the one command a user runs.
//!
//!   trompe serve                      the campus at http://127.0.0.1:8080/?token=...
//!   trompe serve --redis URL          the same, rendered by `trompe worker`s through Redis
//!   trompe worker --redis URL         a render worker process of a cluster
//!   trompe render --camera ... --out  a full-frame reference render
//!   trompe bench --quick --out DIR    run time against error, against screen shipping
//!   trompe bench throughput           impostor render throughput
//!   trompe bench light                penumbra limit map and sky-light grid build times
//!   trompe bench terrain              tile impostors: simplified terrain against the full grid
//!   trompe bench gpu                  eq. 1's GPU model fitted (appendix A)
//!   trompe bench cluster              the same through Redis and worker processes
//!   trompe sun --time ... --lat --lon where the sun is (NREL SPA)
//!   trompe import --elevation ... --out  real data (GeoTIFF, OSM) into a scene file

mod bench_cluster;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;
use trompe_cluster::camera::{Camera, Pose};
use trompe_cluster::director::Settings;
use trompe_cluster::import::{self as importer, Inputs};
use trompe_cluster::redis_queue::RedisQueue;
use trompe_cluster::render::{Quality, Renderer};
use trompe_cluster::scene::source::SceneSource;
use trompe_cluster::scene::{build, synthetic, NodeKind, Scene};
use trompe_cluster::sky::sun::{sun_position_with, Weather};
use trompe_cluster::sky::{SkyConditions, UtcTime};
use trompe_cluster::worker::WorkerPool;
use trompe_gateway::auth::Token;
use trompe_gateway::cluster::{self, SceneSpec};
use trompe_gateway::{codec, server};
use trompe_proto::v1::Codec;

#[derive(Parser)]
#[command(name = "trompe", version, about = "Trompe: a parallel impostor renderer for the web")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the campus to browsers: web client and WebSocket on one port.
    Serve(ServeArgs),
    /// Render jobs from a cluster's Redis queue for the gateways that share it.
    Worker(WorkerArgs),
    /// Render one full reference frame of the scene from a camera.
    Render(RenderArgs),
    /// Measure: `--quick` or `--full` runs the whole suite (run time
    /// against error on the stored camera paths, against screen shipping);
    /// the subcommands run one part.
    Bench(BenchArgs),
    /// Where the sun is at a UTC time and place (NREL SPA).
    Sun(SunArgs),
    /// Write the scene's sky map as a PNG (zenith at the top).
    Sky(SkyArgs),
    /// Make a scene file from a GeoTIFF elevation model, an OpenStreetMap
    /// extract and an orthophoto, re-projected into UTM.
    Import(ImportArgs),
}

#[derive(Args)]
struct SunArgs {
    /// UTC time, e.g. 2025-06-21T20:30:00Z.
    #[arg(long)]
    time: Option<UtcTime>,
    /// Latitude in degrees, north positive.
    #[arg(long, allow_hyphen_values = true)]
    lat: Option<f64>,
    /// Longitude in degrees, east positive.
    #[arg(long, allow_hyphen_values = true)]
    lon: Option<f64>,
    /// Height above sea level in metres.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    height: f64,
    /// Pressure (hPa) and temperature (degrees Celsius) for refraction.
    #[arg(long, default_value_t = 1013.25)]
    pressure: f64,
    #[arg(long, default_value_t = 12.0, allow_hyphen_values = true)]
    temperature: f64,
    /// TT - UT1 in seconds (default: an estimate for the date).
    #[arg(long, allow_hyphen_values = true)]
    delta_t: Option<f64>,
    /// Print JSON (one object per line).
    #[arg(long)]
    json: bool,
    /// Read "TIME LAT LON [DELTA_T]" lines from standard input, one answer each.
    #[arg(long, conflicts_with_all = ["time", "lat", "lon", "delta_t"])]
    batch: bool,
}

#[derive(Args)]
struct SkyArgs {
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
}

#[derive(Args)]
struct ImportArgs {
    /// Elevation GeoTIFF (EPSG:4326 or WGS84 UTM; int16, uint16, int32, float32 or float64).
    #[arg(long)]
    elevation: PathBuf,
    /// OpenStreetMap extract (.osm.pbf or .osm XML).
    #[arg(long)]
    osm: Option<PathBuf>,
    /// RGB orthophoto GeoTIFF, draped over the ground as its albedo.
    #[arg(long)]
    orthophoto: Option<PathBuf>,
    /// Scene name (default: the OSM file's name, else the elevation's).
    #[arg(long)]
    name: Option<String>,
    /// Skip features with missing nodes and ignore unreadable tags, with a
    /// warning each, instead of failing.
    #[arg(long)]
    lenient: bool,
    /// The scene file to write.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Clone)]
struct SceneArgs {
    /// Seed of the synthetic campus.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A scene file made by `trompe import`, instead of the synthetic campus.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Samples per pixel are strata x strata (stratified, jittered).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=8))]
    strata: u32,
    /// Exactly strata x strata samples in every pixel, not (2 strata)^2
    /// more where they disagree (edges, foliage).
    #[arg(long)]
    no_refine: bool,
    /// UTC time of the sun and sky (default: a June afternoon, 2025-06-21T21:30:00Z).
    #[arg(long)]
    time: Option<UtcTime>,
    /// Turbidity of the air: 2 very clear, 3 clear, 6 hazy.
    #[arg(long, default_value_t = 2.0)]
    turbidity: f64,
}

/// The scene arguments alone, as a worker parses a gateway's [`SceneSpec`].
#[derive(Parser)]
struct SceneOnly {
    #[command(flatten)]
    scene: SceneArgs,
}

impl SceneArgs {
    /// These arguments as a command line, a scene file by its absolute path.
    fn to_args(&self) -> Result<Vec<String>> {
        let mut args = vec![
            "--seed".into(),
            self.seed.to_string(),
            "--strata".into(),
            self.strata.to_string(),
            "--turbidity".into(),
            self.turbidity.to_string(),
        ];
        if let Some(path) = &self.scene {
            let abs = std::fs::canonicalize(path).with_context(|| format!("--scene {}", path.display()))?;
            args.extend(["--scene".into(), abs.display().to_string()]);
        }
        if let Some(t) = self.time {
            args.extend(["--time".into(), t.to_string()]);
        }
        if self.no_refine {
            args.push("--no-refine".into());
        }
        Ok(args)
    }

    fn spec(&self) -> Result<SceneSpec> {
        Ok(SceneSpec::new(self.to_args()?, self.scene.as_deref())?)
    }

    fn sky(&self) -> SkyConditions {
        let mut sky = SkyConditions { turbidity: self.turbidity, ..SkyConditions::default() };
        if let Some(t) = self.time {
            sky.time = t;
        }
        sky
    }

    /// The scene file's, or the synthetic campus, with the sky of `--time`.
    fn scene(&self) -> Result<Scene> {
        anyhow::ensure!(self.turbidity >= 1.0 && self.turbidity.is_finite(), "--turbidity must be at least 1, not {}", self.turbidity);
        let t0 = Instant::now();
        let scene = match &self.scene {
            Some(path) => {
                let source = SceneSource::read(path)?;
                tracing::info!(
                    "{}: scene \"{}\", {} buildings, {} trees, {} ways, EPSG:{}",
                    path.display(),
                    source.name,
                    source.buildings.len(),
                    source.trees.len(),
                    source.ways.len(),
                    source.epsg
                );
                let params = build::BuildParams { sky: self.sky(), ..build::BuildParams::default() };
                build::from_source(&source, &params).with_context(|| format!("{}: building the scene", path.display()))?
            }
            None => synthetic::try_generate(&synthetic::Params { seed: self.seed, sky: self.sky(), ..Default::default() })
                .context("the synthetic campus")?,
        };
        tracing::info!("scene built with its sky in {:.2} s", t0.elapsed().as_secs_f64());
        Ok(scene)
    }

    fn load(&self) -> Result<Arc<Renderer>> {
        let t0 = Instant::now();
        let scene = Arc::new(self.scene()?);
        let renderer = Renderer::new(scene.clone(), Quality { strata: self.strata, refine: !self.no_refine })
            .context("starting the Embree renderer")?;
        tracing::info!(
            "scene {} ready: {} nodes ({} buildings, {} trees, {} terrain tiles), {} triangles, in {:.2} s",
            scene.id,
            scene.objects.len(),
            scene.objects.iter().filter(|o| o.kind == NodeKind::Building).count(),
            scene.objects.iter().filter(|o| o.kind == NodeKind::Tree).count(),
            scene.objects.iter().filter(|o| o.kind == NodeKind::Tile).count(),
            scene.triangle_count(),
            t0.elapsed().as_secs_f64()
        );
        Ok(Arc::new(renderer))
    }
}

#[derive(Args)]
struct ServeArgs {
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port to listen on; 0 picks a free one.
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// The built web client (npm run build:web).
    #[arg(long, default_value = "web/dist")]
    web_dir: PathBuf,
    /// Render worker threads (default: one per core).
    #[arg(long, conflicts_with = "redis")]
    workers: Option<usize>,
    /// Leave rendering to `trompe worker` processes sharing this Redis
    /// (redis://host:port, unix:///path) instead of in-process threads.
    #[arg(long)]
    redis: Option<String>,
    /// Access token (default: a random one, printed in the URL).
    #[arg(long, env = "TROMPE_TOKEN")]
    token: Option<String>,
    /// Impostor compression on the wire.
    #[arg(long, value_enum, default_value_t = WireCodec::Zlib)]
    codec: WireCodec,
    /// Re-render an impostor when its key-point error passes this many pixels.
    #[arg(long, default_value_t = 1.0)]
    threshold: f64,
    /// Draw every terrain tile as an impostor, without near-field ground
    /// patches (what `trompe bench` composites natively).
    #[arg(long)]
    no_near_field: bool,
    #[command(flatten)]
    scene: SceneArgs,
}

#[derive(Args)]
struct WorkerArgs {
    /// The cluster's Redis (redis://host:port, unix:///path).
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

#[derive(Clone, Copy, clap::ValueEnum)]
enum WireCodec {
    /// zlib of premultiplied RGBA (lossless).
    Zlib,
    /// Uncompressed premultiplied RGBA.
    Raw,
}

#[derive(Args)]
struct RenderArgs {
    /// Camera as x,y,z,yaw,pitch (metres; degrees, yaw counter-clockwise from east).
    #[arg(long, allow_hyphen_values = true)]
    camera: Pose,
    /// Vertical field of view in degrees.
    #[arg(long, default_value_t = 60.0)]
    fov: f64,
    #[arg(long, default_value_t = 1024)]
    width: u32,
    #[arg(long, default_value_t = 768)]
    height: u32,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
struct BenchArgs {
    #[command(subcommand)]
    command: Option<BenchCommand>,
    /// The quick profile: minutes on 2 cores (half resolution, 4 s of each path).
    #[arg(long, conflicts_with = "full")]
    quick: bool,
    /// The full profile: the paper's 1024x768, whole paths, P up to 64.
    #[arg(long, conflicts_with = "smoke")]
    full: bool,
    /// Every part on a tiny budget (CI): 256x192, 1 s of each path.
    #[arg(long, conflicts_with = "quick")]
    smoke: bool,
    /// Where the CSVs, plots, summary.md and summary.json go.
    #[arg(long, default_value = "target/bench/suite")]
    out: PathBuf,
    /// The stored camera paths.
    #[arg(long, default_value = "bench/paths")]
    paths: PathBuf,
    /// Render workers of the headline runs.
    #[arg(long, default_value_t = 8)]
    workers: usize,
    /// WebGL2 measurements (`npm run bench:gpu-web`) to fit in the GPU model beside the native device.
    #[arg(long)]
    gpu_browser: Option<PathBuf>,
    #[command(flatten)]
    scene: SceneArgs,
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
        /// walk, drive, fly, pan, or all.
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
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Serve(a) => serve(a),
        Command::Worker(a) => worker(a),
        Command::Render(a) => render(a),
        Command::Bench(b) => match b.command {
            Some(BenchCommand::Throughput { workers, size, scene }) => bench_throughput(workers, size.width, size.height, scene),
            Some(BenchCommand::Path { path, workers, ms_per_mtexel, threshold, paths, store, no_occlusion, out_dir, scene }) => {
                bench_path(&path, workers, ms_per_mtexel, threshold, &paths, store, !no_occlusion, &out_dir, scene)
            }
            Some(BenchCommand::Terrain { size, scene }) => bench_terrain(size.width, size.height, scene),
            Some(BenchCommand::Light { size, texel, runs, scene }) => bench_light(size, texel, runs, scene),
            Some(BenchCommand::Composite { frame, out, against, scene }) => bench_composite(&frame, &out, against.as_deref(), scene),
            Some(BenchCommand::Gpu { quick, out, browser, skip_native }) => {
                bench_gpu(&trompe_bench::gpu::Options { quick, out_dir: out, browser, skip_native })
            }
            Some(BenchCommand::Cluster { workers, size, scene }) => {
                let spec = scene.spec()?;
                let renderer = scene.load()?;
                let jobs = trompe_bench::jobs_from(&renderer, &trompe_bench::default_poses(&renderer), size.width, size.height);
                bench_cluster::bench(&renderer, &jobs, workers.max(1), &spec.namespace(), &serde_json::to_string(&spec)?)
            }
            None => bench_suite(b),
        },
        Command::Sun(a) => sun(a),
        Command::Sky(a) => sky(a),
        Command::Import(a) => import(a),
    }
}

fn sun(a: SunArgs) -> Result<()> {
    let weather = Weather { pressure_hpa: a.pressure, temperature_c: a.temperature };
    let answer = |time: &UtcTime, lat: f64, lon: f64, delta_t: Option<f64>| -> Result<String> {
        let p = sun_position_with(time, lat, lon, a.height, weather, delta_t)?;
        let d = p.direction();
        Ok(if a.json {
            serde_json::json!({
                "time": time.to_string(),
                "latitude_deg": lat,
                "longitude_deg": lon,
                "azimuth_deg": p.azimuth_deg,
                "elevation_deg": p.elevation_deg,
                "geometric_elevation_deg": p.geometric_elevation_deg,
                "delta_t_s": p.delta_t_s,
                "direction": [d.x, d.y, d.z],
            })
            .to_string()
        } else {
            format!(
                "{time} at {lat}, {lon}: azimuth {:.4} (clockwise from north), elevation {:.4} apparent, {:.4} geometric (delta T {:.1} s); towards the sun (east, north, up) {:.6} {:.6} {:.6}",
                p.azimuth_deg, p.elevation_deg, p.geometric_elevation_deg, p.delta_t_s, d.x, d.y, d.z
            )
        })
    };
    let mut out = std::io::stdout().lock();
    if a.batch {
        for (n, line) in std::io::stdin().lines().enumerate() {
            let line = line?;
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.is_empty() {
                continue;
            }
            anyhow::ensure!(f.len() == 3 || f.len() == 4, "line {}: expected TIME LAT LON [DELTA_T], got {line:?}", n + 1);
            let time: UtcTime = f[0].parse()?;
            let num = |s: &str| s.parse::<f64>().with_context(|| format!("line {}: {s:?} is not a number", n + 1));
            let delta_t = f.get(3).map(|s| num(s)).transpose()?;
            writeln!(out, "{}", answer(&time, num(f[1])?, num(f[2])?, delta_t)?)?;
        }
    } else {
        let (Some(time), Some(lat), Some(lon)) = (a.time, a.lat, a.lon) else {
            anyhow::bail!("give --time, --lat and --lon (or --batch)");
        };
        writeln!(out, "{}", answer(&time, lat, lon, a.delta_t)?)?;
    }
    Ok(())
}

fn sky(a: SkyArgs) -> Result<()> {
    let scene = a.scene.scene()?;
    let tmp = a.out.with_extension("png.partial");
    scene.sky.image().write_png(&tmp)?;
    std::fs::rename(&tmp, &a.out).with_context(|| format!("moving the image to {}", a.out.display()))?;
    println!("{}", a.out.display());
    Ok(())
}

fn serve(a: ServeArgs) -> Result<()> {
    anyhow::ensure!(a.threshold > 0.0 && a.threshold.is_finite(), "--threshold must be a positive number of pixels, not {}", a.threshold);
    let token = a.token.map(Token::new).unwrap_or_else(Token::random);
    let settings = Settings { threshold_px: a.threshold, near_field: !a.no_near_field, ..Settings::default() };
    let codec = match a.codec {
        WireCodec::Zlib => Codec::ZlibRgba,
        WireCodec::Raw => Codec::RawRgba,
    };
    // What must live as long as the server: the render threads, or the Redis result reader.
    let (shared, _keep, rendered_by): (_, Box<dyn std::any::Any>, String) = match &a.redis {
        None => {
            let renderer = a.scene.load()?;
            let workers = a.workers.unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
            let (shared, pool) = server::embedded(renderer, workers, token.clone(), settings, codec);
            (shared, Box::new(pool), format!("with {workers} render workers"))
        }
        Some(url) => {
            let spec = a.scene.spec()?;
            let scene = Arc::new(a.scene.scene()?);
            let (shared, _queue, reader) = cluster::gateway(scene, url, &spec, token.clone(), settings, codec)?;
            (shared, Box::new(reader), format!("through Redis at {url} (scene key {})", spec.namespace()))
        }
    };
    let scene = shared.scene.clone();
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let listener = server::bind(&a.host, a.port).await?;
        let addr = listener.local_addr()?;
        let mut out = std::io::stdout().lock();
        writeln!(out, "Trompe is serving \"{}\" {rendered_by}.", scene.name)?;
        writeln!(out, "Open http://{addr}/?token={}", token.as_str())?;
        out.flush()?;
        drop(out);
        tokio::select! {
            served = server::serve(listener, a.web_dir, shared) => served?,
            _ = terminated() => tracing::info!("stopping on a signal"),
        }
        Ok(())
    })
}

/// SIGTERM or SIGINT. Handled, they also stop the process where it is a
/// container's PID 1, which has no default action for them.
async fn terminated() {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).expect("a SIGTERM handler");
    tokio::select! {
        _ = term.recv() => {}
        _ = tokio::signal::ctrl_c() => {}
    }
}

/// A render worker process: loads the scene a gateway published, then
/// renders that scene's jobs until it is stopped.
fn worker(a: WorkerArgs) -> Result<()> {
    let (namespace, spec) = cluster::wait_for_scene(&a.redis, a.scene_key.as_deref())?;
    let args = SceneOnly::try_parse_from(std::iter::once("trompe".to_owned()).chain(spec.args.iter().cloned()))
        .with_context(|| format!("the scene arguments the gateway published: {:?}", spec.args))?
        .scene;
    spec.check_file(args.scene.as_deref())?;
    let renderer = args.load()?;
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
        a.redis
    )?;
    out.flush()?;
    drop(out);
    tokio::runtime::Builder::new_current_thread().enable_all().build()?.block_on(terminated());
    // Dropping the pool closes the queue and lets each thread deliver the job in hand.
    Ok(())
}

fn render(a: RenderArgs) -> Result<()> {
    let cam = Camera::from_pose(&a.camera, a.fov, a.width, a.height).context("--camera")?;
    let renderer = a.scene.load()?;
    let t0 = Instant::now();
    let img = renderer.render_frame(&cam);
    tracing::info!("rendered {}x{} in {:.2} s", a.width, a.height, t0.elapsed().as_secs_f64());
    // Write to a temporary name first, so a failure leaves no partial file.
    let tmp = a.out.with_extension("png.partial");
    img.write_png(&tmp)?;
    std::fs::rename(&tmp, &a.out).with_context(|| format!("moving the image to {}", a.out.display()))?;
    println!("{}", a.out.display());
    Ok(())
}

fn bench_throughput(max_workers: usize, width: u32, height: u32, scene: SceneArgs) -> Result<()> {
    let renderer = scene.load()?;
    let poses = trompe_bench::default_poses(&renderer);
    let jobs = trompe_bench::jobs_from(&renderer, &poses, width, height);
    // Warm up: build every object BVH once, so both runs pay the same.
    trompe_bench::throughput(&renderer, &jobs, max_workers, &|_| {});
    let bytes = AtomicU64::new(0);
    println!("workers  jobs  seconds  jobs/s   Mpix/s  efficiency  zlib bytes/impostor  raw bytes/impostor");
    let mut base = None;
    for w in 1..=max_workers {
        bytes.store(0, Ordering::Relaxed);
        let t = trompe_bench::throughput(&renderer, &jobs, w, &|img| {
            bytes.fetch_add(codec::encode(&img.rgba, Codec::ZlibRgba).len() as u64, Ordering::Relaxed);
        });
        // Compression is timed with rendering here; measure it apart as well.
        let base_rate = *base.get_or_insert(t.mpix_per_s);
        println!(
            "{:>7} {:>5} {:>8.2} {:>7.1} {:>8.3} {:>10.0}% {:>20.0} {:>19.0}",
            w,
            t.jobs,
            t.seconds,
            t.jobs_per_s,
            t.mpix_per_s,
            100.0 * t.mpix_per_s / (base_rate * w as f64),
            bytes.load(Ordering::Relaxed) as f64 / t.jobs as f64,
            4.0 * t.texels as f64 / t.jobs as f64,
        );
    }
    Ok(())
}

fn bench_light(size: usize, texel: f64, runs: usize, scene: SceneArgs) -> Result<()> {
    use trompe_cluster::render::penumbra::{LightFrame, Window};
    anyhow::ensure!(size > 0 && texel > 0.0 && texel.is_finite(), "--size and --texel must be positive, not {size} and {texel}");
    let renderer = scene.load()?;
    let scene = renderer.scene();
    anyhow::ensure!(scene.sun.z > 0.0, "the sun is down at that --time: no shadows to build");
    let frame = LightFrame::new(scene.sun, trompe_cluster::render::SUN_DIAMETER_DEG, &scene.bounds);
    let centre = frame.project(glam::DVec3::new(0.0, 0.0, scene.terrain.sample(0.0, 0.0)));
    let half = 0.5 * size as f64 * texel;
    let window = Window { u0: centre.x - half, v0: centre.y - half, texel, nu: size, nv: size };
    // The tallest thing on the campus, seen along the light.
    let top = scene.objects.iter().filter(|o| o.kind != NodeKind::Tile).map(|o| o.bounds.max.z).fold(0.0, f64::max);
    let reach = top / scene.sun.z.max(0.05);
    println!(
        "penumbra limit map {size} x {size}, {texel} m texels, sun at {:.1} degrees elevation, {:.2} degrees across",
        scene.sun.z.asin().to_degrees(),
        trompe_cluster::render::SUN_DIAMETER_DEG
    );
    for run in 1..=runs.max(1) {
        let t0 = Instant::now();
        renderer.penumbra_map(window, reach).context("the sun is down")?;
        let s = t0.elapsed().as_secs_f64();
        println!("  run {run}: {:.3} s ({:.2} Mtexel/s)", s, (size * size) as f64 / s / 1e6);
    }
    let tile = scene.tiles.tile_at(0.0, 0.0).context("the campus centre lies on no tile")? as usize;
    for run in 1..=runs.max(1) {
        let t0 = Instant::now();
        let grid = renderer.sky_light_grid(tile);
        let s = t0.elapsed().as_secs_f64();
        println!(
            "  sky-light grid of tile {tile} (2 m voxels), run {run}: {:.3} s, {} planes kept",
            s,
            grid.map_or(0, |g| g.stored_planes())
        );
    }
    Ok(())
}

fn bench_terrain(width: u32, height: u32, scene: SceneArgs) -> Result<()> {
    let mut renderer = Arc::into_inner(scene.load()?).expect("a renderer just made has one owner");
    let t0 = Instant::now();
    anyhow::ensure!(
        renderer.scene().terrain_tree().is_some(),
        "this scene's height map is not a (2^k+1)-square grid tiled as the scene: no terrain quadtree"
    );
    println!("terrain quadtree preprocessed in {:.2} s", t0.elapsed().as_secs_f64());
    let poses = trompe_bench::default_poses(&renderer);
    let jobs = trompe_bench::jobs_from(&renderer, &poses, width, height);
    let r = trompe_bench::terrain_lod(&mut renderer, &jobs);
    println!(
        "{} tile impostors from {} poses at {width}x{height}; jobs per level (0 = full grid): {:?}",
        r.tiles,
        poses.len(),
        r.per_level
    );
    println!("{:<12} {:>10} {:>9}", "terrain", "triangles", "seconds");
    for (name, s) in [("full grid", r.full), ("simplified", r.simplified)] {
        println!("{:<12} {:>10} {:>9.3}", name, s.triangles, s.seconds);
    }
    println!(
        "ratio        {:>10.3} {:>9.3}",
        r.simplified.triangles as f64 / r.full.triangles as f64,
        r.simplified.seconds / r.full.seconds
    );
    println!("RMS (0-255, RGBA) simplified against full grid: {:.3} over all texels, {:.3} worst impostor", r.rms, r.worst_rms);
    Ok(())
}

/// Progress of the import's long steps on stderr.
struct Bars {
    bar: std::sync::Mutex<Option<indicatif::ProgressBar>>,
}

impl importer::Progress for Bars {
    fn begin(&self, step: &str, total: Option<u64>) {
        let bar = match total {
            Some(n) => indicatif::ProgressBar::new(n).with_style(
                indicatif::ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len} {elapsed}")
                    .expect("a valid template")
                    .progress_chars("=> "),
            ),
            None => indicatif::ProgressBar::new_spinner()
                .with_style(indicatif::ProgressStyle::with_template("{spinner} {msg:28} {pos} {elapsed}").expect("a valid template")),
        };
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
        bar.set_message(step.to_owned());
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        *self.bar.lock().unwrap() = Some(bar);
    }
    fn advance(&self, units: u64) {
        if let Some(b) = &*self.bar.lock().unwrap() {
            b.inc(units);
        }
    }
    fn end(&self) {
        if let Some(b) = self.bar.lock().unwrap().take() {
            b.finish_and_clear();
            eprintln!("{} done in {:.2} s", b.message(), b.elapsed().as_secs_f64());
        }
    }
}

fn import(a: ImportArgs) -> Result<()> {
    let inputs = Inputs { elevation: a.elevation, osm: a.osm, orthophoto: a.orthophoto, name: a.name, lenient: a.lenient };
    let bars = Bars { bar: std::sync::Mutex::new(None) };
    let im = importer::import_to_file(&inputs, &a.out, &bars)?;
    for w in &im.warnings {
        eprintln!("warning: {w}");
    }
    let s = &im.source;
    let e = &s.elevation;
    let (w, h) = ((e.nx - 1) as f64 * e.spacing, (e.ny - 1) as f64 * e.spacing);
    println!("{}: \"{}\"", a.out.display(), s.name);
    println!(
        "  UTM zone {} (EPSG:{}), origin {:.0} E {:.0} N {:.0} m, at {:.6}, {:.6}",
        im.zone(),
        s.epsg,
        s.origin.x,
        s.origin.y,
        s.origin.z,
        s.latitude_deg,
        s.longitude_deg
    );
    println!(
        "  elevation {}x{} samples of {} m ({:.0} m x {:.0} m){}{}",
        e.nx,
        e.ny,
        e.spacing,
        w,
        h,
        if im.resampled { ", resampled" } else { "" },
        if im.filled > 0 { format!(", {} nodata filled", im.filled) } else { String::new() }
    );
    println!(
        "  {} buildings, {} trees, {} ways, {} ground areas ({} features off the elevation left out)",
        s.buildings.len(),
        s.trees.len(),
        s.ways.len(),
        s.ground.len(),
        im.outside
    );
    if let Some(o) = &s.orthophoto {
        println!("  orthophoto {}x{} pixels of {} m", o.width, o.height, o.pixel_size);
    }
    if !im.warnings.is_empty() {
        println!("  {} warnings", im.warnings.len());
    }
    Ok(())
}

fn bench_gpu(opts: &trompe_bench::gpu::Options) -> Result<()> {
    let report = trompe_bench::gpu::run(opts)?;
    println!(
        "{:<40} {:>8} {:>12} {:>8} {:>8} {:>12} {:>8}",
        "device", "max α ns", "max β ns/px", "max RMS", "add α ns", "add β ns/px", "add RMS"
    );
    for d in &report.devices {
        let (m, a) = (&d.max_model, &d.additive_model);
        println!(
            "{:<40} {:>8.1} {:>12.3} {:>7.1}% {:>8.1} {:>12.3} {:>7.1}%",
            d.device,
            m.alpha_s * 1e9,
            m.beta_s * 1e9,
            100.0 * m.rms_relative,
            a.alpha_s * 1e9,
            a.beta_s * 1e9,
            100.0 * a.rms_relative
        );
    }
    println!("wrote {}", opts.out_dir.join("gpu_model.md").display());
    Ok(())
}

fn bench_composite(frame: &std::path::Path, out: &std::path::Path, against: Option<&std::path::Path>, scene: SceneArgs) -> Result<()> {
    use trompe_bench::composite::{read_png, Compositor, ExportedFrame};
    let scene = scene.scene()?;
    let f = ExportedFrame::read(frame)?;
    let cam = f.camera().with_context(|| format!("{}: pose", frame.display()))?;
    let quads = f.quads()?;
    let mut c = Compositor::new(f.width, f.height, &scene.sky, scene.tiles)?;
    let img = c.draw(&cam, &quads)?;
    img.write_png(out)?;
    let rms = match against {
        Some(p) => {
            let b = read_png(p)?;
            anyhow::ensure!(
                (b.width, b.height) == (img.width, img.height),
                "{}: {}x{}, the frame is {}x{}",
                p.display(),
                b.width,
                b.height,
                img.width,
                img.height
            );
            Some(trompe_bench::measure::rms(&img, &b))
        }
        None => None,
    };
    println!("{}", serde_json::json!({"out": out.display().to_string(), "quads": quads.len(), "adapter": c.adapter(), "rms": rms}));
    Ok(())
}

fn bench_suite(b: BenchArgs) -> Result<()> {
    use trompe_bench::suite::Profile;
    let profile = match (b.quick, b.full, b.smoke) {
        (true, _, _) => Profile::quick(),
        (_, true, _) => Profile::full(),
        (_, _, true) => Profile::smoke(),
        _ => anyhow::bail!("give --quick, --full or --smoke (or a subcommand: path, throughput)"),
    };
    anyhow::ensure!(b.workers >= 1, "--workers must be at least 1");
    let renderer = b.scene.load()?;
    let opts = trompe_bench::suite::Options {
        profile,
        out_dir: b.out.clone(),
        paths_dir: b.paths,
        workers: b.workers,
        gpu_browser: b.gpu_browser,
    };
    let s = trompe_bench::suite::run(&renderer, &opts)?;
    println!(
        "walk at 1 px: mean RMS {:.3}; screen shipping needs {:.1}x the server render time and {:.1}x the bytes at equal error; tables 1 and 2 match: {}",
        s["mean_rms_walk_1px"].as_f64().unwrap_or(f64::NAN),
        s["render_time_ratio_vs_screen_shipping"].as_f64().unwrap_or(f64::NAN),
        s["bytes_ratio_vs_screen_shipping"].as_f64().unwrap_or(f64::NAN),
        s["tables_1_2_match"]
    );
    println!("wrote {}", b.out.join("summary.md").display());
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn bench_path(
    which: &str,
    workers: usize,
    ms_per_mtexel: f64,
    threshold: f64,
    paths_dir: &std::path::Path,
    store: bool,
    occlusion_culling: bool,
    out_dir: &std::path::Path,
    scene: SceneArgs,
) -> Result<()> {
    use trompe_bench::path::{run, CameraPath};
    use trompe_bench::sim::Server;
    let renderer = scene.load()?;
    let scene = renderer.scene();
    let names: Vec<&str> = trompe_bench::suite::PATHS.iter().copied().filter(|p| which == "all" || *p == which).collect();
    anyhow::ensure!(!names.is_empty(), "--path {which}: no such path (walk, drive, fly, pan, all)");
    if store {
        std::fs::create_dir_all(paths_dir).with_context(|| format!("creating {}", paths_dir.display()))?;
        for p in CameraPath::standard(scene) {
            p.write(paths_dir)?;
        }
    }
    let paths = CameraPath::read_dir(paths_dir, &names)?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let server = Server { workers, fixed_ms: 0.2, ms_per_mtexel };
    let mut csv = String::from("path,near_field,predict,threshold_px,frames,renders,patches,renders_per_frame,mpix_rendered,mean_error_px,stale_fraction,stale_tile_fraction,missing_fraction,cancelled,culled_per_frame,occluded_per_frame,mean_lifetime_s,mean_expected_lifetime_s\n");
    println!(
        "{:<6} {:>5} {:>7} {:>8} {:>7} {:>9} {:>8} {:>10} {:>7} {:>7} {:>8} {:>9} {:>10} {:>10} {:>8} {:>8}",
        "path",
        "near",
        "predict",
        "renders",
        "patches",
        "/frame",
        "Mpix",
        "error px",
        "stale",
        "tiles",
        "missing",
        "cancelled",
        "life s",
        "eq.4 s",
        "culled",
        "hidden"
    );
    for p in &paths {
        // The near field off first: the same director drawing every tile as an impostor.
        for (near_field, predict) in [(false, false), (false, true), (true, false), (true, true)] {
            let settings = Settings { threshold_px: threshold, predict, near_field, occlusion_culling, ..Settings::default() };
            let s = run(scene, p, &settings, &server, 0.03);
            println!(
                "{:<6} {:>5} {:>7} {:>8} {:>7} {:>9.2} {:>8.2} {:>10.3} {:>6.1}% {:>6.1}% {:>7.1}% {:>9} {:>10.2} {:>10.2} {:>8.1} {:>8.1}",
                s.path,
                near_field,
                predict,
                s.renders,
                s.patches,
                s.renders_per_frame,
                s.mpix_rendered,
                s.mean_error_px,
                100.0 * s.stale_fraction,
                100.0 * s.stale_tile_fraction,
                100.0 * s.missing_fraction,
                s.cancelled,
                s.mean_lifetime_s,
                s.mean_expected_lifetime_s,
                s.culled_per_frame,
                s.occluded_per_frame
            );
            csv += &format!(
                "{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{:.1},{:.1},{:.4},{:.4}\n",
                s.path,
                near_field,
                s.predict,
                s.threshold_px,
                s.frames,
                s.renders,
                s.patches,
                s.renders_per_frame,
                s.mpix_rendered,
                s.mean_error_px,
                s.stale_fraction,
                s.stale_tile_fraction,
                s.missing_fraction,
                s.cancelled,
                s.culled_per_frame,
                s.occluded_per_frame,
                s.mean_lifetime_s,
                s.mean_expected_lifetime_s
            );
        }
    }
    let out = out_dir.join("paths.csv");
    std::fs::write(&out, csv).with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}
