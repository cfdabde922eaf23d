//! `trompe bench --standard|--quick|--smoke|--full --out DIR`: the whole suite. Measures the
//! render cost on this machine, replays the stored paths with real renders
//! under the simulated clock for every sweep (threshold, prioritization,
//! prediction, P, bandwidth), runs screen shipping and full re-render on
//! the same scene and renderer, checks the paper's model, and writes a CSV
//! per run, `runs.csv`, SVG plots, `summary.md` and `summary.json`.

use crate::codecs::{codec_table, CodecRow};
use crate::composite::DrawStats;
use crate::measure::{Bench, Run};
use crate::model::{tables_1_2, Pipeline};
use crate::path::CameraPath;
use crate::plot::{chart, Series};
use crate::sim::{Network, Priority, RayCost, Server, DISPLAY_HZ};
use crate::video::{video_shipping, VideoShipping};
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use trompe_core::camera::Camera;
use trompe_core::target::{GroundPatch, RenderTarget};
use trompe_director::{decide, ImpostorCache, Settings, View};
use trompe_render::embree::census;
use trompe_render::{Image, Quality, Renderer};

pub struct Options {
    pub profile: Profile,
    pub out_dir: PathBuf,
    /// Where the stored camera paths are (`bench/paths`).
    pub paths_dir: PathBuf,
    /// P of the headline runs.
    pub workers: usize,
    /// WebGL2 measurements for the GPU model (`npm run bench:gpu-web`), fitted beside the native ones.
    pub gpu_browser: Option<PathBuf>,
    /// The render cost model (fixed ms, ms per Mtexel, and ns per Embree
    /// query by kind where given) instead of one measured here: the
    /// simulated schedule follows it, so two builds compare exactly on a
    /// busy machine.
    pub cost: Option<(f64, f64, Option<RayCost>)>,
    /// What the browser measured (`bench/web/latency.mjs --json`), or why nothing was.
    pub browser: std::result::Result<BrowserMeasure, String>,
}

/// The browser's own figures (`bench/web/latency.mjs --json`): start-up,
/// viewpoint to screen on loopback, and the frame rate with injected latency.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BrowserMeasure {
    pub width: u32,
    pub height: u32,
    pub startup_s: f64,
    pub startup_bytes: u64,
    pub startup_impostors: u64,
    pub viewpoint_to_screen_ms: Vec<f64>,
    pub viewpoint_to_screen_ms_median: f64,
    pub fps_0ms: f64,
    pub fps_200ms: f64,
    pub fps_ratio_200ms_latency: f64,
    pub latency_injected_ms: f64,
}

/// What a profile measures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Profile {
    pub name: &'static str,
    pub width: u32,
    pub height: u32,
    /// Paths cut to their first this many seconds (None: whole).
    pub seconds: Option<f64>,
    pub sample_every: usize,
    pub thresholds: Vec<f64>,
    pub workers: Vec<usize>,
    pub mbit_s: Vec<f64>,
    pub shipping_workers: Vec<usize>,
    /// Impostor jobs timed for the cost model.
    pub calibration_jobs: usize,
    /// Reference frames take `reference_strata^2` samples per pixel...
    pub reference_strata: u32,
    /// ...and, where those disagree, `(2 reference_strata)^2` more (the
    /// renderer's refinement): converged where it shows, at a fraction of
    /// the cost of taking them everywhere.
    pub reference_refine: bool,
    /// The walk is also fully re-rendered at each of these strata per
    /// pixel side (more samples than the renderer's own), so screen
    /// shipping's error-against-cost curve reaches below plain full
    /// re-render's sampling noise, where impostors with upgrades are.
    pub finer_full_rerender: Vec<u32>,
    /// Whether the side runs are made: the walk without prediction and
    /// with FIFO priority, every other path without prediction (the
    /// look-around's run without turn prediction is always made).
    pub side_runs: bool,
    /// The stored paths it runs, the walk first ([`PATHS`] has them all).
    pub paths: Vec<&'static str>,
    /// Whether the look-around is also run without turn prediction.
    pub lookaround_without_turns: bool,
}

impl Profile {
    /// Quick: under 10 minutes on 2 cores. 3/8 of the paper's resolution
    /// (same field of view) and the first 3 s of each path, because a
    /// reference frame at 1024x768 costs about a second here.
    pub fn quick() -> Self {
        Profile {
            name: "quick",
            width: 384,
            height: 288,
            seconds: Some(3.0),
            sample_every: 10,
            thresholds: vec![0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
            workers: vec![2, 8, 32],
            mbit_s: vec![10.0, 100.0, 1000.0],
            shipping_workers: vec![1, 2, 4, 8, 16, 32, 64],
            calibration_jobs: 12,
            reference_strata: 8,
            reference_refine: false,
            finer_full_rerender: vec![3, 4],
            side_runs: true,
            paths: PATHS.to_vec(),
            lookaround_without_turns: true,
        }
    }

    /// Smoke: every part of the suite on a tiny budget (CI, about a
    /// minute): 256x192, the first second of each path.
    pub fn smoke() -> Self {
        Profile {
            name: "smoke",
            width: 256,
            height: 192,
            seconds: Some(1.0),
            sample_every: 15,
            thresholds: vec![1.0, 4.0],
            workers: vec![2],
            mbit_s: vec![100.0],
            shipping_workers: vec![1, 8, 64],
            calibration_jobs: 4,
            reference_strata: 4,
            reference_refine: false,
            finer_full_rerender: vec![3],
            side_runs: true,
            paths: PATHS.to_vec(),
            lookaround_without_turns: true,
        }
    }

    /// Standard, the headline: the paper's 1024x768 and field of view,
    /// the four minute-long paths (walk, drive, fly-over, look-around) at
    /// 1 px, P = 2 and 8, references every 6 s at 16 samples per pixel and
    /// 80 where those disagree (about 9 s a frame on 2 cores; 64 everywhere
    /// would cost 12 s). Every impostor job is rendered for real, and a
    /// minute of the walk at P = 8 keeps hundreds of worker-seconds busy,
    /// so the sweeps and side runs (the look-around without turn
    /// prediction among them) are left to `--quick`, and so is the 4 s pan,
    /// of which this profile would sample only the settled first frame.
    pub fn standard() -> Self {
        Profile {
            name: "standard",
            width: 1024,
            height: 768,
            seconds: None,
            sample_every: 360,
            thresholds: vec![1.0],
            workers: vec![2, 8],
            mbit_s: vec![100.0],
            shipping_workers: vec![1, 8, 64],
            calibration_jobs: 16,
            reference_strata: 4,
            reference_refine: true,
            finer_full_rerender: vec![3, 4],
            side_runs: false,
            paths: vec!["walk", "drive", "fly", "lookaround"],
            lookaround_without_turns: false,
        }
    }

    /// Full: the paper's settings, whole paths, P up to 64.
    pub fn full() -> Self {
        Profile {
            name: "full",
            width: 1024,
            height: 768,
            seconds: None,
            sample_every: 6,
            thresholds: vec![0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
            workers: vec![1, 2, 4, 8, 16, 32, 64],
            mbit_s: vec![10.0, 100.0, 1000.0],
            shipping_workers: vec![1, 2, 4, 8, 16, 32, 64],
            calibration_jobs: 32,
            reference_strata: 8,
            reference_refine: false,
            finer_full_rerender: vec![3, 4],
            side_runs: true,
            paths: PATHS.to_vec(),
            lookaround_without_turns: true,
        }
    }
}

pub const PATHS: [&str; 5] = ["walk", "drive", "fly", "pan", "lookaround"];

/// Measures one worker's render time on this machine, each render once
/// to build what it needs and then timed (best of three) on a pool of one
/// thread, its Embree queries counted, the kinds interleaved: real impostor jobs from the default
/// bench poses, fitted as `fixed + rate x texels` by least squares (the
/// director's model); and per kind, impostors, ground patches and whole
/// frames (at half the size: the rate per query does not depend on it),
/// the time per query, their total time over their total queries.
pub fn calibrate(renderer: &Renderer, width: u32, height: u32, jobs: usize) -> Server {
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a pool of one thread");
    let timed = |f: &(dyn Fn() + Sync)| -> (f64, u64) {
        one.install(|| {
            f();
            // The best of three: other work on the machine only ever adds time.
            (0..3).fold((f64::INFINITY, 0), |(best, _), _| {
                let t0 = Instant::now();
                let ((), rays) = census::counted(f);
                (best.min(t0.elapsed().as_secs_f64() * 1e3), rays.total())
            })
        })
    };
    // Every kind's renders spread evenly through one sequence, so that a
    // change in the machine's load falls on every kind alike and their
    // rates keep their ratios.
    let picked = calibration_jobs(renderer, width, height, jobs);
    let patches = calibration_patches(renderer, width, height, 3);
    let (fw, fh) = ((width / 2).max(16), (height / 2).max(12));
    let cams: Vec<Camera> =
        crate::default_poses(renderer).iter().map(|pose| Camera::from_pose(pose, 60.0, fw, fh).expect("bench poses are valid")).collect();
    let mut order: Vec<(f64, usize, usize)> = Vec::new();
    for (kind, n) in [picked.len(), patches.len(), cams.len()].into_iter().enumerate() {
        order.extend((0..n).map(|i| ((i as f64 + 0.5) / n as f64, kind, i)));
    }
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut timings: [Vec<(f64, u64)>; 3] = Default::default();
    for (_, kind, i) in order {
        timings[kind].push(match kind {
            0 => timed(&|| drop(renderer.render_impostor(picked[i].0, &picked[i].1).expect("a bench job renders"))),
            1 => timed(&|| drop(renderer.render_ground(&patches[i]))),
            _ => timed(&|| drop(renderer.render_frame(&cams[i]))),
        });
    }
    let [impostors, grounds, frames] = timings;
    // The texel model, in the impostors' order.
    let mut by_job = impostors.iter();
    let samples: Vec<(f64, f64)> =
        picked.iter().map(|(_, plane)| ((plane.width * plane.height) as f64 * 1e-6, by_job.next().unwrap().0)).collect();
    let n = samples.len() as f64;
    let (mx, my) = (samples.iter().map(|s| s.0).sum::<f64>() / n, samples.iter().map(|s| s.1).sum::<f64>() / n);
    let sxx: f64 = samples.iter().map(|s| (s.0 - mx).powi(2)).sum();
    let sxy: f64 = samples.iter().map(|s| (s.0 - mx) * (s.1 - my)).sum();
    let rate = if sxx > 0.0 { sxy / sxx } else { my / mx.max(1e-9) };
    let fixed = (my - rate * mx).max(0.0);
    let ns_per_ray = |v: &[(f64, u64)]| v.iter().map(|x| x.0).sum::<f64>() * 1e6 / v.iter().map(|x| x.1).sum::<u64>().max(1) as f64;
    let per_ray = RayCost { impostor_ns: ns_per_ray(&impostors), ground_ns: ns_per_ray(&grounds), frame_ns: ns_per_ray(&frames) };
    Server { workers: 1, fixed_ms: fixed, ms_per_mtexel: rate.max(1e-3), per_ray: Some(per_ray) }
}

/// Up to `n` of the ground patches the director asks for at the default
/// bench poses, the smallest first.
fn calibration_patches(renderer: &Renderer, width: u32, height: u32, n: usize) -> Vec<GroundPatch> {
    let scene = renderer.scene();
    let mut patches: Vec<GroundPatch> = Vec::new();
    for pose in crate::default_poses(renderer) {
        let cam = Camera::from_pose(&pose, 60.0, width, height).expect("bench poses are valid");
        let d = decide(scene, &View::still(cam), &ImpostorCache::default(), &Settings::default());
        for r in d.requests {
            if let RenderTarget::Ground(p) = r.target {
                if !patches.contains(&p) {
                    patches.push(p);
                }
            }
        }
    }
    patches.sort_by_key(|p| p.width * p.height);
    patches.truncate(n);
    patches
}

/// `jobs` real impostor jobs from the default bench poses, spread evenly
/// over all of them.
fn calibration_jobs(renderer: &Renderer, width: u32, height: u32, jobs: usize) -> Vec<(u32, trompe_core::impostor::ImpostorPlane)> {
    let poses = crate::default_poses(renderer);
    let all = crate::jobs_from(renderer, &poses, width, height);
    let step = (all.len() / jobs.max(1)).max(1);
    all.into_iter().step_by(step).take(jobs).collect()
}

/// Where screen shipping's error-against-cost curve reaches `error`:
/// (render s, bytes, whether `error` lies on the curve). The curve is the
/// shipping runs by budget, closed by full re-render (the least error a
/// render per frame shows: its sampling noise);
/// between points, cost is interpolated on a log scale.
pub fn equal_error(curve: &[(f64, f64, f64)], error: f64) -> Option<(f64, f64, bool)> {
    let first = curve.first()?;
    if error >= first.2 {
        return Some((first.0, first.1, false));
    }
    for w in curve.windows(2) {
        let (a, b) = (w[0], w[1]);
        if error <= a.2 && error >= b.2 && a.2 > b.2 {
            let s = (a.2 - error) / (a.2 - b.2);
            let lerp = |x: f64, y: f64| (x.ln() + (y.ln() - x.ln()) * s).exp();
            return Some((lerp(a.0, b.0), lerp(a.1, b.1), true));
        }
    }
    curve.last().map(|l| (l.0, l.1, error >= l.2))
}

fn label(r: &Run) -> String {
    match r.method.as_str() {
        "impostors" => format!(
            "impostors-{}-t{}-{}{}-{}-p{}-{}mbit",
            r.path,
            r.threshold_px,
            if r.predict { "predict" } else { "nopredict" },
            if r.predict_turns { "" } else { "-noturns" },
            r.priority,
            r.workers,
            r.mbit_s
        ),
        "screen-shipping" => format!("screen-shipping-{}-p{}-{}mbit", r.path, r.workers, r.mbit_s),
        m => format!("{m}-{}", r.path),
    }
}

fn write_csvs(dir: &Path, runs: &[Run]) -> Result<()> {
    let per_run = dir.join("runs");
    std::fs::create_dir_all(&per_run).with_context(|| format!("creating {}", per_run.display()))?;
    let mut all = String::from("label,method,path,threshold_px,predict,predict_turns,priority,workers,mbit_s,latency_s,frames,sampled,mean_rms,max_rms,mean_psnr_db,missing_area,render_s,bytes,renders,mtexels,reuse_frames,mean_lifetime_s,mean_expected_lifetime_s,depth_complexity,viewpoint_to_screen_ms_median,upgrades,upgrade_render_s,patches,patch_render_s\n");
    for r in runs {
        let l = label(r);
        writeln!(
            all,
            "{l},{},{},{},{},{},{},{},{},{},{},{},{:.4},{:.4},{:.3},{:.5},{:.4},{},{},{:.4},{:.2},{:.4},{:.4},{:.3},{:.1},{},{:.4},{},{:.4}",
            r.method,
            r.path,
            r.threshold_px,
            r.predict,
            r.predict_turns,
            r.priority,
            r.workers,
            r.mbit_s,
            r.latency_s,
            r.frames,
            r.sampled,
            r.mean_rms,
            r.max_rms,
            r.mean_psnr_db,
            r.missing_area,
            r.render_s,
            r.bytes,
            r.renders,
            r.mtexels,
            r.reuse_frames,
            r.mean_lifetime_s,
            r.mean_expected_lifetime_s,
            r.depth_complexity,
            r.viewpoint_to_screen_ms_median,
            r.upgrades,
            r.upgrade_render_s,
            r.patches,
            r.patch_render_s
        )?;
        let mut csv = String::from("frame,t_s,rms,psnr_db,missing,shown,render_s,bytes\n");
        for f in &r.rows {
            writeln!(
                csv,
                "{},{:.4},{:.4},{:.3},{:.5},{},{:.4},{}",
                f.frame, f.t_s, f.rms, f.psnr_db, f.missing, f.shown, f.render_s, f.bytes
            )?;
        }
        let file = per_run.join(format!("{l}.csv"));
        std::fs::write(&file, csv).with_context(|| format!("writing {}", file.display()))?;
    }
    let file = dir.join("runs.csv");
    std::fs::write(&file, all).with_context(|| format!("writing {}", file.display()))
}

/// Consecutive display frames of the walk the H.264 sweep encodes.
pub const VIDEO_WINDOW_FRAMES: usize = 30;

/// How many impostors the codec comparison encodes at most.
pub const CODEC_TABLE_IMAGES: usize = 300;

/// The suite's result, as `summary.json` holds it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub profile: Profile,
    pub workers: usize,
    pub network: Network,
    pub cost_model: CostModelUsed,
    pub compositor_adapter: String,
    pub samples_per_pixel: u32,
    pub reference_samples_per_pixel: u32,
    pub full_rerender_walk_rms: f64,
    pub sampled_frames_per_path: usize,
    pub render_time_ratio_vs_screen_shipping: f64,
    pub bytes_ratio_vs_screen_shipping: f64,
    pub equal_error_on_screen_shipping_curve: bool,
    pub mean_rms_walk_1px: f64,
    /// The look-around path at 1 px: mean RMS, and the mean fraction of
    /// the frame showing holes (the sky where the reference has something).
    pub mean_rms_lookaround_1px: f64,
    pub missing_area_lookaround: f64,
    /// The same without asking ahead for what turns bring into view
    /// (none where the profile does not run it).
    pub mean_rms_lookaround_1px_no_turn_prediction: Option<f64>,
    pub missing_area_lookaround_no_turn_prediction: Option<f64>,
    /// Time and bytes to the first settled frame at 1024x768 from the
    /// scene's start pose: the browser's where it was measured, else the
    /// simulation's on this machine's cores (`startup` has both).
    pub startup_s: f64,
    pub startup_bytes: u64,
    pub startup: Startup,
    /// Viewpoint change to the first updated impostor on screen, median ms:
    /// the browser's on loopback where measured, else the walk's simulated.
    pub viewpoint_to_screen_ms_median: f64,
    pub viewpoint_to_screen_sim_ms_median: f64,
    /// Display fps with 200 ms of injected latency over fps without (the
    /// browser's; null where no browser ran).
    pub fps_ratio_200ms_latency: Option<f64>,
    /// The browser's figures, or why there are none.
    pub browser: Option<BrowserMeasure>,
    pub browser_skipped: Option<String>,
    pub walk_1px: Headline,
    pub screen_shipping_at_equal_error: Shipping,
    #[serde(flatten)]
    pub wire: WireBaselines,
    pub targets: Targets,
    pub tables_1_2_match: bool,
    pub tables_1_2_mismatches: Vec<String>,
    pub reuse_against_eq4: Vec<ReuseRow>,
    /// Per path: where its error comes from.
    pub error_budget: Vec<ErrorBudget>,
    pub eq5: Pipeline,
    /// Finished impostor Mpix/s on one core (the calibration jobs), and
    /// its share of the Embree bound measured on the same rays.
    pub impostor_mpix_per_core_s: f64,
    pub embree_bound_fraction: f64,
    pub embree_bound: crate::EmbreeBound,
    pub compositor: DrawStats,
    pub gpu_model: crate::gpu::Report,
    pub real_seconds: f64,
}

/// Where one path's error comes from (mean RMS over its sampled frames,
/// 0..255): a full render's sampling noise, fresh impostors from each
/// frame's own camera, and what the client shows at 1 px. The parts add in
/// quadrature: `sampling`, then `approximation` (impostors over a full
/// render: seams, ground patch magnification, parallax within an object),
/// then `reuse` (showing impostors made for other cameras). Reuse splits
/// in turn into `resampling`, measured on a few frames as what fresh
/// impostors made for the camera turned by [`RESAMPLING_TURN_PX`] add (a
/// turn about the eye has no parallax, only texels landing between
/// pixels), and the rest, `parallax` (impostors seen from where they were
/// not made, and late).
#[derive(Clone, Debug, serde::Serialize)]
pub struct ErrorBudget {
    pub path: String,
    pub full_render_rms: f64,
    pub fresh_impostors_rms: f64,
    pub shown_rms: f64,
    pub sampling: f64,
    pub approximation: f64,
    pub reuse: f64,
    /// The frames the resampling part was measured on.
    pub resampling_frames: Vec<usize>,
    /// Fresh impostors on those frames, made for their own cameras and for
    /// the cameras turned by [`RESAMPLING_TURN_PX`].
    pub fresh_on_resampling_frames_rms: f64,
    pub turned_impostors_rms: f64,
    pub resampling: f64,
    pub parallax: f64,
}

/// The turn, in pixels, that measures resampling: half a pixel, where
/// bilinear filtering averages two texels equally (the most blur).
pub const RESAMPLING_TURN_PX: f64 = 0.5;

/// Sampled frames per path the resampling part is measured on.
const RESAMPLING_FRAMES: usize = 2;

/// RMS a over b in quadrature: what a adds to b.
fn over(a: f64, b: f64) -> f64 {
    (a * a - b * b).max(0.0).sqrt()
}

impl ErrorBudget {
    pub fn new(path: &str, full_render_rms: f64, fresh_impostors_rms: f64, shown_rms: f64) -> Self {
        let reuse = over(shown_rms, fresh_impostors_rms);
        ErrorBudget {
            path: path.to_owned(),
            full_render_rms,
            fresh_impostors_rms,
            shown_rms,
            sampling: full_render_rms,
            approximation: over(fresh_impostors_rms, full_render_rms),
            reuse,
            resampling_frames: Vec::new(),
            fresh_on_resampling_frames_rms: f64::NAN,
            turned_impostors_rms: f64::NAN,
            resampling: f64::NAN,
            parallax: f64::NAN,
        }
    }

    /// With the resampling part measured on `frames`: fresh impostors
    /// there at `fresh` RMS, and `turned` when made for the turned cameras.
    pub fn with_resampling(self, frames: Vec<usize>, fresh: f64, turned: f64) -> Self {
        let resampling = over(turned, fresh).min(self.reuse);
        ErrorBudget {
            resampling_frames: frames,
            fresh_on_resampling_frames_rms: fresh,
            turned_impostors_rms: turned,
            resampling,
            parallax: over(self.reuse, resampling),
            ..self
        }
    }
}

/// Start-up to the first settled frame.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Startup {
    pub width: u32,
    pub height: u32,
    /// The simulated server's workers: this machine's cores.
    pub workers: usize,
    pub simulated: crate::sim::Settled,
    /// Where the figures at the top come from: "browser" or "simulated".
    pub source: &'static str,
}

/// The render cost model the simulated server used (measured here): the
/// texel model the director plans with, and the time per Embree query by
/// kind of render that every rendered job and frame is charged.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct CostModelUsed {
    pub fixed_ms: f64,
    pub ms_per_mtexel: f64,
    pub ns_per_ray: Option<RayCost>,
}

/// The headline run: the walk at 1 px.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Headline {
    pub render_s: f64,
    pub bytes: u64,
    pub settle_s: f64,
    pub mean_psnr_db: f64,
    pub max_rms: f64,
}

/// Screen shipping interpolated to the headline's error.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Shipping {
    pub render_s: f64,
    pub bytes: f64,
}

/// The goals, met or not.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Targets {
    pub render_time_ratio_at_least_20: bool,
    pub bytes_ratio_at_least_20: bool,
    pub mean_rms_walk_1px_at_most_2: bool,
    pub mean_rms_lookaround_1px_at_most_4: bool,
    pub missing_area_lookaround_under_1_percent: bool,
    pub startup_under_5_s: bool,
    pub viewpoint_to_screen_under_50_ms: bool,
    /// None where no browser ran.
    pub fps_ratio_200ms_latency_at_least_0_95: Option<bool>,
}

/// Achieved reuse against eq. 4's bound on one path.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReuseRow {
    pub path: String,
    pub mean_lifetime_s: f64,
    pub eq4_expected_lifetime_s: f64,
    /// None where eq. 4 bounds nothing (a still or straight-on camera).
    pub achieved_over_bound: Option<f64>,
    pub reuse_frames: f64,
    pub mean_rms: f64,
    pub missing_area: f64,
    pub viewpoint_to_screen_sim_ms_median: f64,
}

/// The GPU model's fit (eq. 1, Appendix A) for the summary: the native
/// device's, and the browser's where its measurements are given.
fn gpu_model(opts: &Options) -> Result<crate::gpu::Report> {
    let gpu = crate::gpu::Options {
        quick: opts.profile.name != "full",
        out_dir: opts.out_dir.join("gpu"),
        browser: opts.gpu_browser.clone(),
        skip_native: false,
    };
    crate::gpu::run(&gpu)
}

/// One impostor run of the suite: which path, and how.
type Planned = (usize, Settings, Server, Network, Priority);

/// The impostor runs: the walk (path 0) with every sweep, the other paths
/// at 1 px (and, with the profile's side runs, without prediction), and
/// the look-around also without turn prediction.
fn plan(profile: &Profile, paths: &[CameraPath], server: &dyn Fn(usize) -> Server, p0: usize, net: Network) -> Vec<Planned> {
    let base = Settings::default();
    let mut plan: Vec<Planned> = Vec::new();
    for &t in &profile.thresholds {
        plan.push((0, Settings { threshold_px: t, ..base }, server(p0), net, Priority::Director));
    }
    if profile.side_runs {
        plan.push((0, Settings { predict: false, ..base }, server(p0), net, Priority::Director));
        plan.push((0, base, server(p0), net, Priority::Fifo));
    }
    for &w in profile.workers.iter().filter(|w| **w != p0) {
        plan.push((0, base, server(w), net, Priority::Director));
    }
    for &m in profile.mbit_s.iter().filter(|m| **m != net.mbit_s) {
        plan.push((0, base, server(p0), Network { mbit_s: m, ..net }, Priority::Director));
    }
    for (k, path) in paths.iter().enumerate().skip(1) {
        plan.push((k, base, server(p0), net, Priority::Director));
        if profile.side_runs {
            plan.push((k, Settings { predict: false, ..base }, server(p0), net, Priority::Director));
        }
        if path.name == "lookaround" && profile.lookaround_without_turns {
            plan.push((k, Settings { predict_turns: false, ..base }, server(p0), net, Priority::Director));
        }
    }
    plan
}

/// The stored paths, cut to the profile's length and viewport.
fn profile_paths(opts: &Options) -> Result<Vec<CameraPath>> {
    let profile = &opts.profile;
    anyhow::ensure!(
        profile.paths.first() == Some(&"walk") && profile.paths.contains(&"lookaround"),
        "profile {} must run the walk first and the look-around: {:?}",
        profile.name,
        profile.paths
    );
    let stored = CameraPath::read_dir(&opts.paths_dir, &profile.paths)?;
    Ok(stored
        .iter()
        .map(|p| match profile.seconds {
            Some(s) => p.shortened(s, profile.width, profile.height),
            None => CameraPath { width: profile.width, height: profile.height, ..p.clone() },
        })
        .collect())
}

/// The suite's progress on stderr.
fn progress_bar(steps: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(steps as u64).with_style(
        indicatif::ProgressStyle::with_template("{msg:48} [{bar:32}] {pos}/{len} {elapsed}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    bar
}

/// Each path's error budget: its full re-render, fresh impostors from
/// each sampled frame's camera, and its 1 px impostor run (`headline`
/// picks that run by path).
fn error_budgets(
    bench: &mut Bench,
    paths: &[CameraPath],
    runs: &[Run],
    headline: &dyn Fn(&Run, &str, f64) -> bool,
) -> Result<Vec<ErrorBudget>> {
    let mut budgets = Vec::new();
    for p in paths {
        eprintln!("error budget {}: fresh impostors at every sampled frame", p.name);
        let full = runs.iter().find(|r| r.method == "full-rerender" && r.path == p.name).map_or(f64::NAN, |r| r.mean_rms);
        let shown = runs.iter().find(|r| headline(r, &p.name, 1.0)).map_or(f64::NAN, |r| r.mean_rms);
        let fresh = bench.fresh_impostors_rms(p, Settings::default())?;
        let samples = bench.samples(p);
        let step = samples.len().div_ceil(RESAMPLING_FRAMES).max(1);
        let frames: Vec<usize> = samples.iter().skip(step / 2).step_by(step).copied().collect();
        eprintln!("error budget {}: fresh impostors for turned cameras at frames {frames:?}", p.name);
        let fresh_there = bench.impostors_turned_rms(p, Settings::default(), &frames, 0.0)?;
        let turned = bench.impostors_turned_rms(p, Settings::default(), &frames, RESAMPLING_TURN_PX)?;
        budgets.push(ErrorBudget::new(&p.name, full, fresh, shown).with_resampling(frames, fresh_there, turned));
    }
    Ok(budgets)
}

/// The render cost model of the simulated server: the one given, or one
/// measured here.
fn cost_model(renderer: &Renderer, opts: &Options) -> Server {
    let p = &opts.profile;
    match opts.cost {
        Some((fixed_ms, ms_per_mtexel, per_ray)) => Server { workers: 1, fixed_ms, ms_per_mtexel, per_ray },
        None => {
            eprintln!("measuring the render cost ({} jobs)...", p.calibration_jobs);
            calibrate(renderer, p.width, p.height, p.calibration_jobs)
        }
    }
}

/// The renderer against the Embree bound on the profile's calibration jobs.
fn embree_bound(renderer: &Renderer, p: &Profile) -> crate::EmbreeBound {
    eprintln!("measuring the renderer against the Embree bound ({} jobs)...", p.calibration_jobs);
    crate::embree_bound(renderer, &calibration_jobs(renderer, p.width, p.height, p.calibration_jobs), false)
}

/// Eq. 5's terms on the headline run.
fn eq5(bench: &Bench, headline: &Run, net: Network, p0: usize, profile: &Profile) -> Pipeline {
    let stats = bench.compositor.stats;
    let texel_bytes = headline.bytes as f64 / (headline.mtexels * 1e6).max(1.0);
    let viewport = (profile.width * profile.height) as f64;
    Pipeline::new(
        // A worker's texels a second, as the run was charged.
        headline.mtexels * 1e6 / headline.render_s.max(1e-12),
        p0,
        headline.reuse_frames,
        net.mbit_s * 1e6 / 8.0 / texel_bytes.max(1e-9),
        stats.uploaded_texels as f64 / stats.upload_s.max(1e-9),
        stats.frames as f64 * viewport * headline.depth_complexity / (stats.draw_s - stats.upload_s).max(1e-9),
        headline.depth_complexity,
    )
}

/// Runs the suite; returns the summary it wrote.
pub fn run(renderer: &Renderer, opts: &Options) -> Result<Summary> {
    let started = Instant::now();
    let profile = opts.profile.clone();
    std::fs::create_dir_all(&opts.out_dir).with_context(|| format!("creating {}", opts.out_dir.display()))?;
    let paths = profile_paths(opts)?;
    let walk = &paths[0];

    let cost = cost_model(renderer, opts);
    let embree_bound = embree_bound(renderer, &profile);
    let server = |workers: usize| Server { workers, ..cost };
    let net = Network::default();
    let p0 = opts.workers;

    let plan = plan(&profile, &paths, &server, p0, net);
    let reference = Quality { strata: profile.reference_strata, refine: profile.reference_refine, stream: 0 }.independent();
    let mut bench = Bench::new(renderer, profile.width, profile.height, profile.sample_every, reference)?;
    let bar = progress_bar(plan.len() + profile.shipping_workers.len() + 2 * paths.len() + profile.finer_full_rerender.len());
    // Off a terminal the bar hides itself; say each step on a line instead.
    let step = |msg: String| {
        if bar.is_hidden() {
            eprintln!("[{:>4.0} s] {msg}", started.elapsed().as_secs_f64());
        }
        bar.set_message(msg);
    };
    let mut runs: Vec<Run> = Vec::new();
    for (k, settings, srv, network, priority) in &plan {
        step(format!("{} {} px P={} {}", paths[*k].name, settings.threshold_px, srv.workers, priority.name()));
        runs.push(bench.impostors(&paths[*k], *settings, *srv, *network, *priority)?);
        bar.inc(1);
    }
    for &w in &profile.shipping_workers {
        step(format!("screen shipping walk P={w}"));
        runs.push(bench.screen_shipping(walk, server(w), net)?);
        bar.inc(1);
    }
    for p in &paths {
        step(format!("baselines {}", p.name));
        if p.name != walk.name {
            runs.push(bench.screen_shipping(p, server(p0), net)?);
        }
        bar.inc(1);
        runs.push(bench.full_rerender(p, server(p0)));
        bar.inc(1);
    }
    for &strata in &profile.finer_full_rerender {
        step(format!("full re-render walk at {} samples per pixel", strata * strata));
        runs.push(bench.full_rerender_at(walk, server(p0), strata));
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_csvs(&opts.out_dir, &runs)?;

    // The headline: the walk at 1 px, P0, default network and priority.
    let is = |r: &Run, path: &str, t: f64| {
        r.method == "impostors"
            && r.path == path
            && r.threshold_px == t
            && r.predict
            && r.predict_turns
            && r.priority == "director"
            && r.workers == p0
            && r.mbit_s == net.mbit_s
    };
    let headline = runs.iter().find(|r| is(r, "walk", 1.0)).context("the headline run")?.clone();
    let full_walk = runs.iter().find(|r| r.method == "full-rerender" && r.path == "walk").context("full re-render of the walk")?;
    let full_walk_rms = full_walk.mean_rms;
    let curve = shipping_curve(&runs, full_walk);
    let (ship_s, ship_bytes, on_curve) = equal_error(&curve, headline.mean_rms).context("no screen shipping runs")?;
    let time_ratio = ship_s / headline.render_s.max(1e-12);
    let bytes_ratio = ship_bytes / (headline.bytes as f64).max(1.0);

    let pipeline = eq5(&bench, &headline, net, p0, &profile);
    let tables = tables_1_2();
    let reuse = reuse_rows(runs.iter().filter(|r| is(r, &r.path, 1.0)));
    let lookaround = runs.iter().find(|r| is(r, "lookaround", 1.0)).context("the look-around run")?;
    let no_turns = runs.iter().find(|r| r.method == "impostors" && r.path == "lookaround" && !r.predict_turns);
    let browser = opts.browser.as_ref().ok().cloned();
    let (startup, startup_s, startup_bytes) = startup(renderer, cost, net, browser.as_ref());
    let vts = browser.as_ref().map_or(headline.viewpoint_to_screen_ms_median, |b| b.viewpoint_to_screen_ms_median);
    let fps_ratio = browser.as_ref().map(|b| b.fps_ratio_200ms_latency);
    let error_budget = error_budgets(&mut bench, &paths, &runs, &is)?;

    plots(&opts.out_dir, &runs, p0, &headline)?;
    let summary = Summary {
        reference_samples_per_pixel: profile.reference_strata.pow(2),
        profile,
        workers: p0,
        network: net,
        cost_model: CostModelUsed { fixed_ms: cost.fixed_ms, ms_per_mtexel: cost.ms_per_mtexel, ns_per_ray: cost.per_ray },
        compositor_adapter: bench.compositor.adapter().to_string(),
        samples_per_pixel: renderer.quality().strata.pow(2),
        full_rerender_walk_rms: full_walk_rms,
        sampled_frames_per_path: bench.samples(walk).len(),
        render_time_ratio_vs_screen_shipping: time_ratio,
        bytes_ratio_vs_screen_shipping: bytes_ratio,
        equal_error_on_screen_shipping_curve: on_curve,
        mean_rms_walk_1px: headline.mean_rms,
        mean_rms_lookaround_1px: lookaround.mean_rms,
        missing_area_lookaround: lookaround.missing_area,
        mean_rms_lookaround_1px_no_turn_prediction: no_turns.map(|r| r.mean_rms),
        missing_area_lookaround_no_turn_prediction: no_turns.map(|r| r.missing_area),
        startup_s,
        startup_bytes,
        startup,
        viewpoint_to_screen_ms_median: vts,
        viewpoint_to_screen_sim_ms_median: headline.viewpoint_to_screen_ms_median,
        fps_ratio_200ms_latency: fps_ratio,
        browser_skipped: opts.browser.as_ref().err().cloned(),
        browser,
        walk_1px: Headline {
            render_s: headline.render_s,
            bytes: headline.bytes,
            settle_s: headline.settle_s,
            mean_psnr_db: headline.mean_psnr_db,
            max_rms: headline.max_rms,
        },
        screen_shipping_at_equal_error: Shipping { render_s: ship_s, bytes: ship_bytes },
        wire: wire_baselines(&mut bench, walk, full_walk, &headline)?,
        targets: Targets {
            render_time_ratio_at_least_20: time_ratio >= 20.0,
            bytes_ratio_at_least_20: bytes_ratio >= 20.0,
            mean_rms_walk_1px_at_most_2: headline.mean_rms <= 2.0,
            mean_rms_lookaround_1px_at_most_4: lookaround.mean_rms <= 4.0,
            missing_area_lookaround_under_1_percent: lookaround.missing_area < 0.01,
            startup_under_5_s: startup_s < 5.0,
            viewpoint_to_screen_under_50_ms: vts < 50.0,
            fps_ratio_200ms_latency_at_least_0_95: fps_ratio.map(|r| r >= 0.95),
        },
        tables_1_2_match: tables.matches,
        tables_1_2_mismatches: tables.mismatches,
        reuse_against_eq4: reuse,
        error_budget,
        eq5: pipeline,
        impostor_mpix_per_core_s: embree_bound.mpix_per_core_s,
        embree_bound_fraction: embree_bound.fraction,
        embree_bound,
        compositor: bench.compositor.stats,
        gpu_model: gpu_model(opts)?,
        real_seconds: started.elapsed().as_secs_f64(),
    };
    std::fs::write(opts.out_dir.join("summary.json"), serde_json::to_string_pretty(&summary)? + "\n").context("writing summary.json")?;
    std::fs::write(opts.out_dir.join("summary.md"), markdown(&summary, &runs, &headline)).context("writing summary.md")?;
    Ok(summary)
}

/// What the wire costs beside the impostors: the codecs, and video.
#[derive(Clone, Debug, serde::Serialize)]
pub struct WireBaselines {
    /// The codecs of the paper's sec. 4.4.2 over up to
    /// [`CODEC_TABLE_IMAGES`] of the run's impostors and ground patches
    /// (evenly spaced in size): bytes per impostor, added RMS, encode ms.
    pub codec_table: Vec<CodecRow>,
    /// H.264 video shipping of the walk ([`crate::video`]): the bytes of
    /// every display frame of the path at the bitrate giving the walk's
    /// impostors' mean RMS (or the sweep's nearest end), over the
    /// impostors' bytes; and the render time of every display frame (full
    /// re-render's) over the impostors'.
    pub bytes_ratio_vs_h264: f64,
    pub render_time_ratio_vs_h264: f64,
    pub h264_bytes: f64,
    pub video_shipping: VideoShipping,
}

/// The codec comparison over (a sample of) the impostors rendered, and
/// H.264 video shipping of the walk against the headline run.
fn wire_baselines(bench: &mut Bench, walk: &CameraPath, full_walk: &Run, headline: &Run) -> Result<WireBaselines> {
    eprintln!("codec comparison over the rendered impostors...");
    let rendered = bench.rendered();
    let sample: Vec<&Image> = rendered.iter().step_by(rendered.len().div_ceil(CODEC_TABLE_IMAGES).max(1)).map(|i| i.as_ref()).collect();
    let codec_table = codec_table(&sample);
    eprintln!("H.264 video shipping of the walk: {VIDEO_WINDOW_FRAMES} display frames, bitrate sweep...");
    let window = bench.display_frames(walk, VIDEO_WINDOW_FRAMES);
    let window: Vec<&Image> = window.iter().map(|i| i.as_ref()).collect();
    let video_shipping = video_shipping(&window, DISPLAY_HZ, full_walk.mean_rms, headline.mean_rms)?;
    // What the encoder wrote per frame, at every display frame of the walk.
    let h264_bytes = video_shipping.bytes_per_frame_at_equal_error * walk.frames() as f64;
    Ok(WireBaselines {
        codec_table,
        bytes_ratio_vs_h264: h264_bytes / (headline.bytes as f64).max(1.0),
        render_time_ratio_vs_h264: full_walk.render_s / headline.render_s.max(1e-12),
        h264_bytes,
        video_shipping,
    })
}

/// Screen shipping's (render s, bytes, mean RMS) on the walk by render
/// time, closed by full re-render.
fn shipping_curve(runs: &[Run], full_walk: &Run) -> Vec<(f64, f64, f64)> {
    let mut curve: Vec<(f64, f64, f64)> = runs
        .iter()
        .filter(|r| r.method == "screen-shipping" && r.path == "walk")
        .map(|r| (r.render_s, r.bytes as f64, r.mean_rms))
        .collect();
    curve.sort_by(|a, b| a.0.total_cmp(&b.0));
    curve.push((full_walk.render_s, full_walk.bytes as f64, full_walk.mean_rms));
    // Past it, full re-render at more samples (costlier, less noise).
    let mut finer: Vec<(f64, f64, f64)> = runs
        .iter()
        .filter(|r| r.method.starts_with("full-rerender-") && r.path == "walk")
        .map(|r| (r.render_s, r.bytes as f64, r.mean_rms))
        .collect();
    finer.sort_by(|a, b| a.0.total_cmp(&b.0));
    curve.extend(finer);
    curve
}

/// Start-up at 1024x768 simulated on this machine's cores, and the
/// figures the summary leads with: the browser's where it ran.
fn startup(renderer: &Renderer, cost: Server, net: Network, browser: Option<&BrowserMeasure>) -> (Startup, f64, u64) {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!("start-up: the start pose at 1024x768 on {cores} simulated workers");
    let settled = Bench::startup(renderer, 1024, 768, Server { workers: cores, ..cost }, net);
    let startup = Startup {
        width: 1024,
        height: 768,
        workers: cores,
        simulated: settled,
        source: if browser.is_some() { "browser" } else { "simulated" },
    };
    let seconds = browser.map_or(settled.seconds, |b| b.startup_s);
    let bytes = browser.map_or(settled.bytes, |b| b.startup_bytes);
    (startup, seconds, bytes)
}

/// Each path's reuse against eq. 4's bound, with its error and holes.
fn reuse_rows<'a>(runs: impl Iterator<Item = &'a Run>) -> Vec<ReuseRow> {
    runs.map(|r| ReuseRow {
        path: r.path.clone(),
        mean_lifetime_s: r.mean_lifetime_s,
        eq4_expected_lifetime_s: r.mean_expected_lifetime_s,
        achieved_over_bound: (r.mean_expected_lifetime_s > 1e-3).then(|| r.mean_lifetime_s / r.mean_expected_lifetime_s),
        reuse_frames: r.reuse_frames,
        mean_rms: r.mean_rms,
        missing_area: r.missing_area,
        viewpoint_to_screen_sim_ms_median: r.viewpoint_to_screen_ms_median,
    })
    .collect()
}

fn plots(dir: &Path, runs: &[Run], p0: usize, headline: &Run) -> Result<()> {
    let walk = |r: &&Run| r.path == "walk";
    let thresholds: Vec<&Run> = runs
        .iter()
        .filter(walk)
        .filter(|r| r.method == "impostors" && r.predict && r.priority == "director" && r.workers == p0 && r.mbit_s == headline.mbit_s)
        .collect();
    let shipping: Vec<&Run> = runs.iter().filter(walk).filter(|r| r.method == "screen-shipping").collect();
    let full: Vec<&Run> = runs.iter().filter(walk).filter(|r| r.method == "full-rerender").collect();
    let workers: Vec<&Run> = runs
        .iter()
        .filter(walk)
        .filter(|r| {
            r.method == "impostors" && r.threshold_px == 1.0 && r.predict && r.priority == "director" && r.mbit_s == headline.mbit_s
        })
        .collect();
    let series = |pick: &dyn Fn(&Run) -> f64| {
        let line = |name: &str, rs: &[&Run]| {
            let mut p: Vec<(f64, f64)> = rs.iter().map(|r| (pick(r), r.mean_rms)).collect();
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series { name: name.into(), points: p, line: true }
        };
        vec![
            line(&format!("impostors, threshold 0.25..8 px, P = {p0}"), &thresholds),
            line("impostors, 1 px, P = 1..64", &workers),
            line("screen shipping, P = 1..64", &shipping),
            Series { name: "full re-render".into(), points: full.iter().map(|r| (pick(r), r.mean_rms)).collect(), line: false },
        ]
    };
    chart(
        &dir.join("pareto.svg"),
        "Walk: error against server render time",
        "server render time, worker-seconds (log)",
        "mean RMS error (0..255)",
        true,
        &series(&|r| r.render_s),
    )?;
    chart(
        &dir.join("bytes.svg"),
        "Walk: error against bytes on the wire",
        "bytes sent (log)",
        "mean RMS error (0..255)",
        true,
        &series(&|r| r.bytes as f64),
    )?;
    let over_time = |r: &Run, name: String| Series { name, points: r.rows.iter().map(|f| (f.t_s, f.rms)).collect(), line: true };
    let mut lines = vec![over_time(headline, format!("impostors, 1 px, P = {p0}"))];
    if let Some(s) = shipping.iter().find(|r| r.workers == p0) {
        lines.push(over_time(s, format!("screen shipping, P = {p0}")));
    }
    if let Some(s) = shipping.iter().max_by_key(|r| r.workers) {
        lines.push(over_time(s, format!("screen shipping, P = {}", s.workers)));
    }
    chart(&dir.join("error-over-time.svg"), "Walk: per-frame error", "time, s", "RMS error (0..255)", false, &lines)
}

/// The codec comparison and the H.264 baseline, for summary.md.
fn codecs_markdown(m: &mut String, s: &Summary) {
    let _ = writeln!(
        m,
        "## Codecs (sec. 4.4.2), over {} of the run's impostors and patches\n",
        s.wire.codec_table.first().map_or(0, |r| r.impostors)
    );
    let _ =
        writeln!(m, "| codec | bytes per impostor | raw / codec | added RMS mean | added RMS max | encode ms |\n|---|---|---|---|---|---|");
    for r in &s.wire.codec_table {
        let _ = writeln!(
            m,
            "| {} | {:.0} | {:.2} | {:.3} | {:.3} | {:.2} |",
            r.codec, r.bytes_per_impostor, r.compression_ratio, r.added_rms_mean, r.added_rms_max, r.encode_ms_per_impostor
        );
    }
    let _ = writeln!(m, "\nBrowser decode times: not measured here (e2e/codec.spec.ts logs the network worker's).\n");
    let v = &s.wire.video_shipping;
    let _ = writeln!(
        m,
        "## H.264 video shipping of the walk\n\nEvery display frame rendered and streamed as H.264 (OpenH264, constant bitrate; {} frames of {}x{} at {} Hz encoded, the codec's added error in quadrature with the sampling noise {:.3}). At the impostors' mean RMS {:.3}: **{:.3} Mbit/s** (RMS {:.3}{}), {:.0} bytes over the walk at the bytes per frame the encoder wrote there; impostors send **{:.2}x** fewer bytes and render **{:.2}x** less.\n",
        v.frames, v.width, v.height, v.fps, s.full_rerender_walk_rms, v.target_rms, v.mbit_s_at_equal_error, v.rms_at_equal_error,
        if v.equal_error_on_curve { "" } else { ", off the sweep: its nearest end" },
        s.wire.h264_bytes, s.wire.bytes_ratio_vs_h264, s.wire.render_time_ratio_vs_h264
    );
    let _ = writeln!(m, "| Mbit/s | bytes per frame | codec RMS | shipped RMS |\n|---|---|---|---|");
    for p in &v.sweep {
        let _ = writeln!(m, "| {:.3} | {:.0} | {:.3} | {:.3} |", p.mbit_s, p.bytes_per_frame, p.codec_rms, p.rms);
    }
    let _ = writeln!(m);
}

fn markdown(s: &Summary, runs: &[Run], headline: &Run) -> String {
    let p = &s.profile;
    let mut m = String::new();
    let _ = writeln!(m, "# Bench: run time against error, impostors against screen shipping\n");
    let _ = writeln!(
        m,
        "Profile **{}**: {}x{} (90 degree horizontal field of view), {}, every {}th frame at 60 Hz composited and compared ({} frames per path) once the client has settled at the first pose (start-up is left out of error, time and bytes alike), P = {} workers for the headline, network {} Mbit/s with {} ms latency. Scene: the synthetic campus.\n",
        p.name,
        p.width,
        p.height,
        match p.seconds { Some(x) => format!("the first {x} s of each path"), None => "whole paths".into() },
        p.sample_every,
        s.sampled_frames_per_path,
        s.workers,
        s.network.mbit_s,
        s.network.latency_s * 1e3,
    );
    if p.width < 1024 {
        let _ = writeln!(m, "This profile lowers the paper's 1024x768 and shortens the paths so that it finishes in minutes on 2 cores; `--standard` and `--full` run the paper's settings.\n");
    } else if !p.side_runs {
        let _ = writeln!(m, "This profile makes the headline runs only (1 px, prediction on, P = {:?}); `--quick` and `--full` add the threshold, priority, prediction and bandwidth sweeps.\n", p.workers);
    }
    let _ = writeln!(m, "## Headline (walk, 1 px)\n");
    let _ = writeln!(m, "| measure | value | target |\n|---|---|---|");
    let _ = writeln!(
        m,
        "| server render time, screen shipping / impostors at equal mean RMS | {:.2}x | at least 20x |",
        s.render_time_ratio_vs_screen_shipping
    );
    let _ =
        writeln!(m, "| bytes, screen shipping / impostors at equal mean RMS | {:.2}x | at least 20x |", s.bytes_ratio_vs_screen_shipping);
    let _ = writeln!(m, "| mean per-frame RMS, impostors (0..255) | {:.3} | at most 2 |", s.mean_rms_walk_1px);
    let _ = writeln!(m, "| mean PSNR | {:.2} dB | |", headline.mean_psnr_db);
    let _ = writeln!(
        m,
        "| look-around at 1 px: mean RMS, holes | {:.3}, {:.2}% of the frame | at most 4, under 1% |",
        s.mean_rms_lookaround_1px,
        100.0 * s.missing_area_lookaround
    );
    if let (Some(rms), Some(holes)) = (s.mean_rms_lookaround_1px_no_turn_prediction, s.missing_area_lookaround_no_turn_prediction) {
        let _ = writeln!(m, "| the same without turn prediction | {rms:.3}, {:.2}% of the frame | |", 100.0 * holes);
    }
    let _ = writeln!(
        m,
        "| start-up to the first settled frame at 1024x768 ({}) | {:.2} s, {} bytes | under 5 s |",
        s.startup.source, s.startup_s, s.startup_bytes
    );
    let _ = writeln!(
        m,
        "| simulated start-up on {} workers | {:.2} s, {} renders, {:.2} Mtexels | |",
        s.startup.workers,
        s.startup.simulated.seconds,
        s.startup.simulated.renders,
        s.startup.simulated.texels as f64 * 1e-6
    );
    let _ = writeln!(
        m,
        "| viewpoint to updated impostor on screen, median ({}) | {:.1} ms (simulated walk: {:.1} ms) | under 50 ms |",
        if s.browser.is_some() { "browser, loopback" } else { "simulated" },
        s.viewpoint_to_screen_ms_median,
        s.viewpoint_to_screen_sim_ms_median
    );
    match (&s.browser, &s.browser_skipped) {
        (Some(b), _) => {
            let _ = writeln!(
                m,
                "| display fps with {:.0} ms injected latency over without | {:.3} ({:.1} / {:.1} fps) | at least 0.95 |",
                b.latency_injected_ms, b.fps_ratio_200ms_latency, b.fps_200ms, b.fps_0ms
            );
        }
        (None, why) => {
            let _ = writeln!(
                m,
                "| display fps with 200 ms injected latency over without | not measured: {} | at least 0.95 |",
                why.as_deref().unwrap_or("-")
            );
        }
    }
    let _ = writeln!(m, "| impostor server render time, bytes | {:.2} worker-s, {} bytes | |", headline.render_s, headline.bytes);
    let _ = writeln!(
        m,
        "| screen shipping at that error (interpolated) | {:.2} worker-s, {:.0} bytes | |\n",
        s.screen_shipping_at_equal_error.render_s, s.screen_shipping_at_equal_error.bytes
    );
    if !s.equal_error_on_screen_shipping_curve {
        let _ = writeln!(m, "The impostors' mean RMS lies outside screen shipping's measured curve (closed by full re-render, whose error is the sampling noise of one render per frame: RMS {:.3}), so the ratios compare with the curve's nearest end and are bounds, not equal-error figures.\n", s.full_rerender_walk_rms);
    }
    let charged = match s.cost_model.ns_per_ray {
        Some(c) => format!("every render and frame is charged its Embree queries at the time per query measured here for its kind, {:.0} ns for an impostor, {:.0} for a ground patch and {:.0} for a whole frame (whose rays meet the whole scene); the director plans with {:.3} ms + {:.1} ms per Mtexel", c.impostor_ns, c.ground_ns, c.frame_ns, s.cost_model.fixed_ms, s.cost_model.ms_per_mtexel),
        None => format!("{:.3} ms + {:.1} ms per Mtexel per worker; screen shipping frames cost the same per texel", s.cost_model.fixed_ms, s.cost_model.ms_per_mtexel),
    };
    let _ = writeln!(m, "Render cost, one worker of this machine, with the renderer behind `trompe render` at {} samples per pixel: {charged}. Every frame is compared with a reference rendered at {} samples per pixel{}, so the errors include each method's sampling noise. Bytes are the gateway's default codec for impostors and frames alike (per image the smallest of zlib and WebP within {} RMS added, `trompe serve --codec auto`; the composites use the exact texels). Composited with wgpu on `{}`.\n", s.samples_per_pixel, s.reference_samples_per_pixel, if p.reference_refine { format!(" ({} where they disagree)", s.reference_samples_per_pixel * 5) } else { String::new() }, trompe_gateway::codec::DEFAULT_MAX_RMS, s.compositor_adapter);
    codecs_markdown(&mut m, s);
    let _ = writeln!(m, "## The paper's model\n");
    let _ =
        writeln!(m, "- `tables_1_2_match`: **{}** (eq. 3 and 4 of the director against Tables 1 and 2, cell by cell).", s.tables_1_2_match);
    let _ = writeln!(m, "- Achieved reuse against eq. 4's bound (1 px, P = {}):\n", s.workers);
    let _ = writeln!(m, "| path | mean lifetime s | eq. 4 lifetime s | achieved / bound | frames of reuse per render | mean RMS | holes | viewpoint to screen ms (simulated) |\n|---|---|---|---|---|---|---|---|");
    for r in &s.reuse_against_eq4 {
        let ratio = r.achieved_over_bound.map_or("-".to_string(), |x| format!("{x:.2}"));
        let _ = writeln!(
            m,
            "| {} | {:.3} | {:.3} | {ratio} | {:.1} | {:.3} | {:.2}% | {:.1} |",
            r.path,
            r.mean_lifetime_s,
            r.eq4_expected_lifetime_s,
            r.reuse_frames,
            r.mean_rms,
            100.0 * r.missing_area,
            r.viewpoint_to_screen_sim_ms_median
        );
    }
    let _ = writeln!(m, "\n- Where the error comes from (mean RMS 0..255; the parts add in quadrature): sampling is a full render's noise against the reference, approximation what fresh impostors from each frame's own camera add to it, reuse what showing impostors made for other cameras adds. Reuse splits into resampling (fresh impostors made for the camera turned {RESAMPLING_TURN_PX} px, on {RESAMPLING_FRAMES} frames: no parallax, texels between pixels) and parallax (the rest: seen from elsewhere, and late):\n");
    let _ = writeln!(
        m,
        "| path | full render | fresh impostors | shown at 1 px | sampling | approximation | reuse | resampling | parallax |\n|---|---|---|---|---|---|---|---|---|"
    );
    for b in &s.error_budget {
        let _ = writeln!(
            m,
            "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            b.path, b.full_render_rms, b.fresh_impostors_rms, b.shown_rms, b.sampling, b.approximation, b.reuse, b.resampling, b.parallax
        );
    }
    let b = &s.embree_bound;
    let _ = writeln!(m, "\n- The renderer against Embree (one core, {} calibration jobs, {:.2} Mtexel): **{:.3} finished Mpix/s**; each texel asks Embree {:.2} closest hits and {:.2} any-hit tests. Replayed through Embree alone ({} queries), they trace at {:.2} Mrays/s one by one and {:.2} Mrays/s in packets of 8: a bound of {:.3} Mpix/s, of which the renderer reaches **{:.0}%**; the rest of a render is shading, sampling and packing.", b.jobs, b.texels as f64 * 1e-6, b.mpix_per_core_s, b.closest_per_pixel, b.any_per_pixel, b.replayed_rays, b.embree_rays_per_s * 1e-6, b.embree_packet8_rays_per_s * 1e-6, b.bound_mpix_per_core_s, 100.0 * b.fraction);
    let e = &s.eq5;
    let _ = writeln!(m, "\n- Eq. 5 on this machine (walk, 1 px): B = min(B_R P R, B_N C_N R, B_U C_U R, B_C) / D, in pixels per second:\n");
    let _ = writeln!(m, "| term | value |\n|---|---|");
    let _ = writeln!(m, "| B_R (one worker) | {:.3e} |\n| P | {} |\n| R (frames of reuse) | {:.1} |\n| B_N C_N | {:.3e} |\n| B_U C_U | {:.3e} |\n| B_C | {:.3e} |\n| D | {:.2} |", e.b_r, e.workers, e.r, e.b_n_c_n, e.b_u_c_u, e.b_c, e.d);
    for (name, value) in &e.terms {
        let _ = writeln!(m, "| {name} | {value:.3e} |");
    }
    let _ = writeln!(m, "| **B** | {:.3e} |\n\nBottleneck: **{}**. B_U C_U is the compositor's upload with mip chains, B_C its frame rate without uploads (sky, quads, readback) on `{}`.\n", e.b, e.bottleneck, s.compositor_adapter);
    let _ = writeln!(m, "## Runs\n\n| run | mean RMS | max RMS | render worker-s | bytes | renders |\n|---|---|---|---|---|---|");
    for r in runs {
        let _ = writeln!(m, "| {} | {:.3} | {:.3} | {:.3} | {} | {} |", label(r), r.mean_rms, r.max_rms, r.render_s, r.bytes, r.renders);
    }
    let _ = writeln!(m, "\nPlots: `pareto.svg` (error against server render time), `bytes.svg` (error against bytes), `error-over-time.svg`. Per-run CSVs in `runs/`, all runs in `runs.csv`.\n\nThe GPU model (eq. 1, appendix A): the table with both models' alpha and beta per device, and the fill-rate plots, are in `gpu/gpu_model.md` and `gpu/*.svg`.");
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_error_interpolates_on_the_curve_and_flags_the_ends() {
        let curve = [(1.0, 10.0, 8.0), (10.0, 100.0, 4.0), (100.0, 1000.0, 0.0)];
        let (s, b, on) = equal_error(&curve, 6.0).unwrap();
        assert!(on);
        assert!((s - 10f64.sqrt()).abs() < 1e-9 && (b - 10.0 * 10f64.sqrt()).abs() < 1e-9);
        let (s, _, on) = equal_error(&curve, 9.0).unwrap();
        assert!(!on && s == 1.0, "above the cheapest point");
        let (s, _, on) = equal_error(&curve, 0.0).unwrap();
        assert!(on && (s - 100.0).abs() < 1e-9, "{s}");
    }
}
