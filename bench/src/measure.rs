//! Run time against error with real pixels: a path replayed with the real
//! director and the real renderer under the simulated clock
//! ([`crate::sim`]), the client's frame composited natively
//! ([`crate::composite`]) at sampled frames and compared with the full
//! reference render of the same camera (RMS on the 0..255 scale, PSNR);
//! and the baselines on the same scene and renderer: screen shipping
//! (whole frames rendered within the same server budget, the client showing
//! the latest) and a full re-render of every frame.

use crate::codecs::wire_bytes;
use crate::composite::{Compositor, Layer, Quad};
use crate::order::DrawOrder;
use crate::path::CameraPath;
use crate::sim::{target_area, ClientEntry, Job, Network, Priority, Rendered, Server, Shown, Simulation, DISPLAY_HZ};
use anyhow::Result;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use trompe_core::camera::Camera;
use trompe_core::scene::Scene;
use trompe_core::target::RenderTarget;
use trompe_director::{settled, Settings, View};
use trompe_render::embree::census;
use trompe_render::{Image, Quality, Renderer};

/// The longest a run waits at its first pose for everything to arrive.
pub const SETTLE_MAX_S: f64 = 60.0;

/// RMS difference of the colour channels, 0..255.
pub fn rms(a: &Image, b: &Image) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height), "images of different sizes");
    let sum: f64 = a
        .rgba
        .chunks_exact(4)
        .zip(b.rgba.chunks_exact(4))
        .map(|(p, q)| (0..3).map(|c| (p[c] as f64 - q[c] as f64).powi(2)).sum::<f64>())
        .sum();
    (sum / (3.0 * (a.width * a.height) as f64)).sqrt()
}

/// A pixel shows a hole where less than half of it is covered by
/// impostors (the compositor's alpha) and its colour is this far from the
/// reference's in some channel (0..255): the sky showing where the
/// reference has something else. Sky against sky differs by noise only.
pub const HOLE_DIFFERENCE: u8 = 32;

/// The fraction of the frame that shows holes (see [`HOLE_DIFFERENCE`]).
pub fn missing_area(shown: &Image, reference: &Image) -> f64 {
    assert_eq!((shown.width, shown.height), (reference.width, reference.height), "images of different sizes");
    let holes = shown
        .rgba
        .chunks_exact(4)
        .zip(reference.rgba.chunks_exact(4))
        .filter(|(p, q)| p[3] < 128 && (0..3).any(|c| p[c].abs_diff(q[c]) > HOLE_DIFFERENCE))
        .count();
    holes as f64 / (shown.width * shown.height).max(1) as f64
}

/// PSNR in dB for an RMS error on the 0..255 scale (capped at 99 for identical images).
pub fn psnr(rms: f64) -> f64 {
    if rms <= 0.0 {
        99.0
    } else {
        (20.0 * (255.0 / rms).log10()).min(99.0)
    }
}

/// Everything runs on one path share: the renderer, the compositor, the
/// reference frames at the sampled frames, and the impostors rendered so
/// far (the same job in two runs is the same image, rendered once).
pub struct Bench<'a> {
    pub renderer: &'a Renderer,
    pub compositor: Compositor,
    /// Every `sample_every`-th frame is composited and compared.
    pub sample_every: usize,
    /// The quality of the reference frames (more samples than the
    /// renderer's own, which impostors and shipped frames get).
    pub reference_quality: Quality,
    references: HashMap<(String, usize), Arc<Image>>,
    /// Frames rendered from a camera at an instant (screen shipping), with
    /// the Embree queries each took.
    shipped: HashMap<(String, u64), (Arc<Image>, u64)>,
    impostors: Mutex<HashMap<PlaneKey, Rendered>>,
    /// Real seconds spent rendering, for the log.
    pub real_render_s: f64,
    /// Where to write each compared frame of the impostor runs, shown and
    /// reference side by side as PNGs (`TROMPE_BENCH_FRAMES`), to look at
    /// what an error figure is made of.
    pub frames_dir: Option<std::path::PathBuf>,
}

/// A render's identity: an impostor by its plane; a ground patch, which
/// is the same image whenever it is asked for, by its tile and level.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum PlaneKey {
    Impostor {
        object: u32,
        corners: [u64; 12],
        size: (u32, u32),
        strata: Option<u32>,
    },
    /// A tile's patch at a level.
    Ground(u32, u32),
}

impl PlaneKey {
    fn new(j: &Job) -> Self {
        let plane = match &j.target {
            RenderTarget::Impostor(plane) => plane,
            RenderTarget::Ground(patch) => return PlaneKey::Ground(j.object, patch.level),
        };
        let mut corners = [0u64; 12];
        for (k, c) in plane.corners.iter().enumerate() {
            corners[3 * k] = c.x.to_bits();
            corners[3 * k + 1] = c.y.to_bits();
            corners[3 * k + 2] = c.z.to_bits();
        }
        PlaneKey::Impostor { object: j.object, corners, size: (plane.width, plane.height), strata: j.strata }
    }
}

/// One sampled frame of a run.
#[derive(Clone, Debug, Serialize)]
pub struct FrameRow {
    pub frame: usize,
    pub t_s: f64,
    pub rms: f64,
    pub psnr_db: f64,
    /// The fraction of the frame showing holes ([`missing_area`]).
    pub missing: f64,
    /// Impostors (or frames) the client had.
    pub shown: usize,
    /// Server render time and bytes sent so far.
    pub render_s: f64,
    pub bytes: u64,
}

/// A whole run.
#[derive(Clone, Debug, Serialize)]
pub struct Run {
    pub method: String,
    pub path: String,
    pub threshold_px: f64,
    pub predict: bool,
    /// Whether the director asked ahead for what turns bring into view.
    pub predict_turns: bool,
    pub priority: String,
    pub workers: usize,
    pub mbit_s: f64,
    pub latency_s: f64,
    pub frames: usize,
    pub sampled: usize,
    pub mean_rms: f64,
    pub max_rms: f64,
    pub mean_psnr_db: f64,
    /// Mean fraction of the sampled frames showing holes ([`missing_area`]).
    pub missing_area: f64,
    /// Server render time in worker-seconds (the measured cost model's).
    pub render_s: f64,
    pub bytes: u64,
    pub renders: usize,
    /// Of the renders, upgrades of good-enough impostors to more samples
    /// (`trompe_director::Settings::upgrade_strata`), and ground patches.
    pub upgrades: usize,
    pub patches: usize,
    /// Of the render time, upgrades' and ground patches'.
    pub upgrade_render_s: f64,
    pub patch_render_s: f64,
    pub mtexels: f64,
    /// Frames of reuse per render: impostors on screen summed over frames, per render.
    pub reuse_frames: f64,
    /// Achieved against eq. 4's expected lifetime of replaced impostors, seconds.
    pub mean_lifetime_s: f64,
    pub mean_expected_lifetime_s: f64,
    /// Mean quad area on screen over the viewport (D of eq. 5).
    pub depth_complexity: f64,
    /// Seconds the client held the first pose before the path started.
    pub settle_s: f64,
    /// Median over the path's viewpoints that asked for renders of the time
    /// to the first update on screen that answers them, milliseconds
    /// (simulated: the cost model, the queue, the link).
    pub viewpoint_to_screen_ms_median: f64,
    #[serde(skip)]
    pub rows: Vec<FrameRow>,
}

impl<'a> Bench<'a> {
    pub fn new(renderer: &'a Renderer, width: u32, height: u32, sample_every: usize, reference_quality: Quality) -> Result<Self> {
        let scene = renderer.scene();
        let compositor = Compositor::new(width, height, &scene.sky, scene.tiles)?;
        Ok(Bench {
            renderer,
            compositor,
            sample_every: sample_every.max(1),
            reference_quality,
            references: HashMap::new(),
            shipped: HashMap::new(),
            impostors: Mutex::new(HashMap::new()),
            real_render_s: 0.0,
            frames_dir: std::env::var_os("TROMPE_BENCH_FRAMES").map(Into::into),
        })
    }

    /// The frames of `path` that are composited and compared.
    pub fn samples(&self, path: &CameraPath) -> Vec<usize> {
        (0..path.frames()).step_by(self.sample_every).collect()
    }

    /// The reference render of `path` at frame `f`, at the reference
    /// quality.
    pub fn reference(&mut self, path: &CameraPath, f: usize) -> Arc<Image> {
        let key = (path.name.clone(), f);
        if let Some(r) = self.references.get(&key) {
            return r.clone();
        }
        let t0 = std::time::Instant::now();
        let img = Arc::new(self.renderer.render_frame_at(&path.camera_at(f as f64 / DISPLAY_HZ), self.reference_quality));
        self.real_render_s += t0.elapsed().as_secs_f64();
        self.references.insert(key, img.clone());
        img
    }

    /// The full render of `path`'s camera at time `t`, at the renderer's
    /// quality (a shipped frame).
    fn frame_at(&mut self, path: &CameraPath, t: f64) -> Arc<Image> {
        self.traced_frame_at(path, t).0
    }

    /// [`Bench::frame_at`] and the Embree queries it took.
    fn traced_frame_at(&mut self, path: &CameraPath, t: f64) -> (Arc<Image>, u64) {
        let key = (path.name.clone(), t.to_bits());
        if let Some(r) = self.shipped.get(&key) {
            return r.clone();
        }
        let t0 = std::time::Instant::now();
        let (img, rays) = census::counted(|| self.renderer.render_frame(&path.camera_at(t)));
        self.real_render_s += t0.elapsed().as_secs_f64();
        let made = (Arc::new(img), rays.total());
        self.shipped.insert(key, made.clone());
        made
    }

    /// The mean Embree queries of a whole frame of `path` at the
    /// renderer's quality, over its sampled frames: what every frame of
    /// screen shipping and full re-render is charged.
    fn frame_rays(&mut self, path: &CameraPath) -> f64 {
        let rays: Vec<u64> = self.samples(path).into_iter().map(|f| self.traced_frame_at(path, f as f64 / DISPLAY_HZ).1).collect();
        rays.iter().sum::<u64>() as f64 / rays.len().max(1) as f64
    }

    /// The first `n` display frames of `path` (at most its length),
    /// rendered whole at the renderer's quality: what video shipping streams.
    pub fn display_frames(&mut self, path: &CameraPath, n: usize) -> Vec<Arc<Image>> {
        (0..n.min(path.frames()).max(1)).map(|f| self.frame_at(path, f as f64 / DISPLAY_HZ)).collect()
    }

    /// Every impostor and ground patch rendered so far, once each, in a
    /// fixed order (by size, then content).
    pub fn rendered(&self) -> Vec<Arc<Image>> {
        let mut all: Vec<Arc<Image>> = self.impostors.lock().unwrap().values().filter_map(|r| r.image.clone()).collect();
        all.sort_by(|a, b| (a.width, a.height, &a.rgba).cmp(&(b.width, b.height, &b.rgba)));
        all
    }

    /// Renders jobs in parallel, each at most once over every run.
    fn render(&self, jobs: &[Job]) -> Vec<Rendered> {
        jobs.par_iter()
            .map(|j| {
                let key = PlaneKey::new(j);
                if let Some(r) = self.impostors.lock().unwrap().get(&key) {
                    return r.clone();
                }
                let r = render_one(self.renderer, j);
                self.impostors.lock().unwrap().insert(key, r.clone());
                r
            })
            .collect()
    }

    /// Start-up as a visitor sees it: the scene's start pose at
    /// `width` x `height` with the standard paths' field of view, held
    /// until everything asked for has arrived, with the renders real (for
    /// their bytes) and the clock the cost model's on `server`.
    pub fn startup(renderer: &Renderer, width: u32, height: u32, server: Server, network: Network) -> crate::sim::Settled {
        let scene = renderer.scene().clone();
        let s = &scene.start;
        let pose = [s.eye.x, s.eye.y, s.eye.z, s.yaw_deg, s.pitch_deg];
        let fov_y = 2.0 * ((45f64.to_radians()).tan() * height as f64 / width as f64).atan().to_degrees();
        let still = CameraPath { name: "start".into(), fov_y_deg: fov_y, width, height, keys: vec![(0.0, pose), (1.0, pose)] };
        let mut sim = Simulation::new(&scene, &still, Settings::default(), server, network, Priority::Director);
        let mut render = |jobs: &[Job]| render_jobs(renderer, jobs);
        sim.settle(&mut render, SETTLE_MAX_S)
    }

    /// The impostor pipeline on `path`.
    pub fn impostors(
        &mut self,
        path: &CameraPath,
        settings: Settings,
        server: Server,
        network: Network,
        priority: Priority,
    ) -> Result<Run> {
        let scene = self.renderer.scene().clone();
        let mut sim = Simulation::new(&scene, path, settings, server, network, priority);
        let samples = self.samples(path);
        let mut rows = Vec::new();
        let (mut on_screen, mut area, mut area_frames) = (0usize, 0.0, 0usize);
        let t_real = std::time::Instant::now();
        let this = &*self;
        let mut render = |jobs: &[Job]| this.render(jobs);
        let settle_s = sim.settle(&mut render, SETTLE_MAX_S).seconds;
        let mut cams = Vec::new();
        for f in 0..sim.frames() {
            let cam = sim.step(f as i64, &mut render);
            on_screen +=
                sim.client.keys().filter(|o| trompe_core::target::bounds_of(&scene, **o).is_some_and(|b| cam.may_see(&b, 1.0))).count();
            if !samples.contains(&f) {
                continue;
            }
            let t = f as f64 / DISPLAY_HZ;
            area +=
                sim.client.values().map(|e| target_area(&scene, &e.current.target, &cam)).sum::<f64>() / (cam.width * cam.height) as f64;
            area_frames += 1;
            cams.push((f, cam, client_quads(&scene, &sim.client, t), sim.totals));
        }
        for (f, cam, quads, totals) in cams {
            let shown = self.compositor.draw(&cam, &quads)?;
            let reference = self.reference(path, f);
            if let Some(dir) = &self.frames_dir {
                std::fs::create_dir_all(dir)?;
                let stem =
                    format!("{}-{}-t{}-{f:05}", path.name, if settings.predict { "predict" } else { "nopredict" }, settings.threshold_px);
                shown.write_png(&dir.join(format!("{stem}-shown.png")))?;
                reference.write_png(&dir.join(format!("{stem}-reference.png")))?;
            }
            let e = rms(&shown, &reference);
            rows.push(FrameRow {
                frame: f,
                t_s: f as f64 / DISPLAY_HZ,
                rms: e,
                psnr_db: psnr(e),
                missing: missing_area(&shown, &reference),
                shown: quads.len(),
                render_s: totals.render_s,
                bytes: totals.bytes,
            });
        }
        self.real_render_s += t_real.elapsed().as_secs_f64();
        let r = sim.cache().reuse;
        let totals = sim.totals;
        Ok(finish(
            Run {
                method: "impostors".into(),
                path: path.name.clone(),
                threshold_px: settings.threshold_px,
                predict: settings.predict,
                predict_turns: settings.predict_turns,
                priority: priority.name().into(),
                workers: server.workers,
                mbit_s: network.mbit_s,
                latency_s: network.latency_s,
                frames: sim.frames(),
                render_s: totals.render_s,
                bytes: totals.bytes,
                renders: totals.renders,
                upgrades: totals.upgrades,
                patches: totals.patches,
                upgrade_render_s: totals.upgrade_render_s,
                patch_render_s: totals.patch_render_s,
                mtexels: totals.texels as f64 * 1e-6,
                reuse_frames: on_screen as f64 / totals.renders.max(1) as f64,
                mean_lifetime_s: if r.replaced > 0 { r.achieved_s / r.replaced as f64 } else { 0.0 },
                mean_expected_lifetime_s: if r.bounded > 0 { r.expected_s / r.bounded as f64 } else { 0.0 },
                depth_complexity: area / area_frames.max(1) as f64,
                settle_s,
                viewpoint_to_screen_ms_median: median(&sim.viewpoint_to_screen_s) * 1e3,
                ..Run::empty()
            },
            rows,
        ))
    }

    /// Screen shipping: the server renders whole frames with all P workers
    /// on each (a frame takes the cost model's time over P), back to back
    /// but no faster than the display, each from the camera when it starts;
    /// the link sends each compressed frame; the client shows the latest
    /// that has arrived (R = 1); before the first, the frame of the first
    /// pose, which a settled client has (as the impostor runs settle).
    pub fn screen_shipping(&mut self, path: &CameraPath, server: Server, network: Network) -> Result<Run> {
        let texels = (path.width * path.height) as f64;
        let frame_cost_s = server.frame_s(texels, 1.0, Some(self.frame_rays(path)));
        let wall = frame_cost_s / server.workers.max(1) as f64;
        let duration = path.duration();
        // Bytes of a frame: the compressed size of the frames this run shows.
        let mut measured: Vec<u64> = Vec::new();
        let mut starts = Vec::new();
        let mut t = 0.0;
        while t <= duration {
            starts.push(t);
            t += wall.max(1.0 / DISPLAY_HZ);
        }
        let bytes_of = |sizes: &[u64]| if sizes.is_empty() { 4 * texels as u64 } else { sizes.iter().sum::<u64>() / sizes.len() as u64 };
        // First pass: arrival times with the bytes of the first frame, then
        // again with the mean of the frames shown (frames differ little).
        let first = self.frame_at(path, 0.0);
        measured.push(wire_bytes(&first));
        let mut rows = Vec::new();
        let mut shown_frames = std::collections::BTreeSet::new();
        for pass in 0..2 {
            let frame_bytes = bytes_of(&measured);
            let mut link_free: f64 = 0.0;
            let arrivals: Vec<f64> = starts
                .iter()
                .map(|s| {
                    link_free = link_free.max(s + wall) + frame_bytes as f64 * 8.0 / (network.mbit_s * 1e6);
                    link_free + network.latency_s
                })
                .collect();
            rows.clear();
            for f in self.samples(path) {
                let t = f as f64 / DISPLAY_HZ;
                let latest = arrivals.iter().rposition(|a| *a <= t);
                let reference = self.reference(path, f);
                let e = match latest {
                    None => rms(&first, &reference),
                    Some(k) => {
                        let img = self.frame_at(path, starts[k]);
                        if pass == 0 && shown_frames.insert(k) {
                            measured.push(wire_bytes(&img));
                        }
                        rms(&img, &reference)
                    }
                };
                let sent = arrivals.iter().filter(|a| **a <= t).count();
                rows.push(FrameRow {
                    frame: f,
                    t_s: t,
                    rms: e,
                    psnr_db: psnr(e),
                    missing: 0.0,
                    shown: latest.map_or(0, |_| 1),
                    render_s: sent as f64 * frame_cost_s,
                    bytes: sent as u64 * frame_bytes,
                });
            }
        }
        let frame_bytes = bytes_of(&measured);
        Ok(finish(
            Run {
                method: "screen-shipping".into(),
                path: path.name.clone(),
                workers: server.workers,
                mbit_s: network.mbit_s,
                latency_s: network.latency_s,
                frames: path.frames(),
                render_s: starts.len() as f64 * frame_cost_s,
                bytes: starts.len() as u64 * frame_bytes,
                renders: starts.len(),
                mtexels: starts.len() as f64 * texels * 1e-6,
                reuse_frames: path.frames() as f64 / starts.len() as f64,
                depth_complexity: 1.0,
                ..Run::empty()
            },
            rows,
        ))
    }

    /// The impostor approximation alone on `path`: at each sampled frame,
    /// a fresh impostor (or finest ground patch) of every node of that camera's
    /// cut, rendered from that very camera and composited as the browser
    /// does; the mean RMS against the reference. What it adds over a full
    /// render's sampling noise is resampling, seams, the ground patch's
    /// magnification and parallax within an object; what the shown frames
    /// add over it is reuse.
    pub fn fresh_impostors_rms(&mut self, path: &CameraPath, settings: Settings) -> Result<f64> {
        let samples = self.samples(path);
        self.impostors_turned_rms(path, settings, &samples, 0.0)
    }

    /// [`Bench::fresh_impostors_rms`] over `frames`, with every impostor
    /// rendered for the frame's camera turned `turn_px` pixels to the left
    /// about its eye and shown at the frame's own camera. A turn about the
    /// eye has no parallax, so what this adds over `turn_px` = 0 is the
    /// resampling a reused impostor goes through: its texels land between
    /// the pixels and are filtered there.
    pub fn impostors_turned_rms(&mut self, path: &CameraPath, settings: Settings, frames: &[usize], turn_px: f64) -> Result<f64> {
        let scene = self.renderer.scene().clone();
        let mut sum = 0.0;
        for &f in frames {
            let t = f as f64 / DISPLAY_HZ;
            let cam = path.camera_at(t);
            let view = View { time_s: t, ..View::still(turned(&cam, turn_px)) };
            let jobs: Vec<Job> =
                settled(&scene, &view, &settings).into_iter().map(|(object, target)| Job { object, target, strata: None }).collect();
            let rendered = self.render(&jobs);
            let client: HashMap<u32, ClientEntry> = jobs
                .iter()
                .zip(rendered)
                .map(|(j, r)| {
                    let current = Shown { generation: 1, target: j.target, image: r.image, arrived_s: f64::NEG_INFINITY, viewpoint_seq: 0 };
                    (j.object, ClientEntry { current, outgoing: None })
                })
                .collect();
            let shown = self.compositor.draw(&cam, &client_quads(&scene, &client, t))?;
            sum += rms(&shown, &self.reference(path, f));
        }
        Ok(sum / frames.len().max(1) as f64)
    }

    /// A full render of every displayed frame, shown at once: the most
    /// server time, and the least error any method rendering at the
    /// renderer's quality can show (its sampling noise against the
    /// converged reference).
    /// Full re-render at `strata` per pixel side instead of the renderer's
    /// own (its refinement as the renderer's): what screen shipping costs
    /// when it spends more samples to reach a lower error, the curve's end
    /// past plain full re-render. Costed per sample as the impostors'
    /// upgrades are (the cost model's time times the samples over the
    /// renderer's).
    pub fn full_rerender_at(&mut self, path: &CameraPath, server: Server, strata: u32) -> Run {
        self.full_rerender_with(path, server, Some(strata))
    }

    pub fn full_rerender(&mut self, path: &CameraPath, server: Server) -> Run {
        self.full_rerender_with(path, server, None)
    }

    /// Every frame of `path` rendered whole at `strata` (none: the
    /// renderer's own, the frames screen shipping sends).
    fn full_rerender_with(&mut self, path: &CameraPath, server: Server, strata: Option<u32>) -> Run {
        let base = self.renderer.quality();
        let quality = Quality { strata: strata.unwrap_or(base.strata), ..base };
        let factor = (quality.strata as f64 / base.strata as f64).powi(2);
        let frame = |bench: &mut Self, f: usize| match strata {
            None => bench.traced_frame_at(path, f as f64 / DISPLAY_HZ),
            Some(_) => {
                let (img, rays) = census::counted(|| bench.renderer.render_frame_at(&path.camera_at(f as f64 / DISPLAY_HZ), quality));
                (Arc::new(img), rays.total())
            }
        };
        let texels = (path.width * path.height) as f64;
        let frames = path.frames();
        let frame_bytes = wire_bytes(&frame(self, 0).0);
        let errors: Vec<(usize, f64, u64)> = self
            .samples(path)
            .into_iter()
            .map(|f| {
                let (img, rays) = frame(self, f);
                (f, rms(&img, &self.reference(path, f)), rays)
            })
            .collect();
        let mean_rays = errors.iter().map(|e| e.2).sum::<u64>() as f64 / errors.len().max(1) as f64;
        let cost = server.frame_s(texels, factor, Some(mean_rays));
        let rows = errors
            .into_iter()
            .map(|(f, e, _)| FrameRow {
                frame: f,
                t_s: f as f64 / DISPLAY_HZ,
                rms: e,
                psnr_db: psnr(e),
                missing: 0.0,
                shown: 1,
                render_s: (f + 1) as f64 * cost,
                bytes: (f + 1) as u64 * frame_bytes,
            })
            .collect();
        finish(
            Run {
                method: strata.map_or("full-rerender".into(), |s| format!("full-rerender-{}spp", s * s)),
                path: path.name.clone(),
                workers: server.workers,
                frames,
                render_s: frames as f64 * cost,
                bytes: frames as u64 * frame_bytes,
                renders: frames,
                mtexels: frames as f64 * texels * 1e-6,
                reuse_frames: 1.0,
                depth_complexity: 1.0,
                ..Run::empty()
            },
            rows,
        )
    }
}

impl Run {
    fn empty() -> Run {
        Run {
            method: String::new(),
            path: String::new(),
            threshold_px: 0.0,
            predict: false,
            predict_turns: false,
            priority: String::new(),
            workers: 0,
            mbit_s: f64::INFINITY,
            latency_s: 0.0,
            frames: 0,
            sampled: 0,
            mean_rms: 0.0,
            max_rms: 0.0,
            mean_psnr_db: 0.0,
            missing_area: 0.0,
            render_s: 0.0,
            bytes: 0,
            renders: 0,
            upgrades: 0,
            patches: 0,
            upgrade_render_s: 0.0,
            patch_render_s: 0.0,
            mtexels: 0.0,
            reuse_frames: 0.0,
            mean_lifetime_s: 0.0,
            mean_expected_lifetime_s: 0.0,
            depth_complexity: 0.0,
            settle_s: 0.0,
            viewpoint_to_screen_ms_median: f64::NAN,
            rows: Vec::new(),
        }
    }
}

/// Renders one job as the worker does, and its size on the wire (the
/// glass reflectance travels with the texels where there is glass).
fn render_one(renderer: &Renderer, j: &Job) -> Rendered {
    let t = renderer.render_target_traced(j.object, &j.target, j.strata).expect("a target the director planned renders");
    let bytes = wire_bytes(&t.image);
    Rendered { bytes, image: Some(Arc::new(t.image)), rays: Some(t.rays.total()) }
}

/// `cam` turned `px` pixels (at the image centre) to the left about its
/// eye and its up axis.
pub fn turned(cam: &Camera, px: f64) -> Camera {
    if px == 0.0 {
        return *cam;
    }
    let a = (px / cam.focal_px()).atan();
    let forward = cam.forward * a.cos() - cam.right * a.sin();
    Camera::look(cam.eye, forward, cam.up, cam.fov_y_deg, cam.width, cam.height).expect("a turned camera is a camera")
}

/// Renders jobs in parallel.
fn render_jobs(renderer: &Renderer, jobs: &[Job]) -> Vec<Rendered> {
    jobs.par_iter().map(|j| render_one(renderer, j)).collect()
}

/// The quads the client draws at `t`: every object's image (and the one it
/// is replacing, while the crossfade runs) with its place in the order.
pub fn client_quads(scene: &Scene, client: &HashMap<u32, ClientEntry>, t: f64) -> Vec<Quad> {
    let layer = |s: &crate::sim::Shown, opacity: f32| {
        let image = s.image.clone()?;
        Some(match &s.target {
            RenderTarget::Impostor(plane) => Layer { corners: plane.corners, image, opacity, drape: None },
            RenderTarget::Ground(patch) => {
                Layer { corners: patch.corners(scene), image, opacity, drape: Some(Arc::new(patch.drape(scene))) }
            }
        })
    };
    let mut quads: Vec<Quad> = client
        .iter()
        .filter_map(|(id, e)| {
            let (w_out, w_cur) = e.weights(t);
            let order = DrawOrder::from_wire(&trompe_core::target::draw_order(scene, *id)?);
            Some(Quad {
                object: *id,
                order,
                current: layer(&e.current, w_cur)?,
                outgoing: e.outgoing.as_ref().and_then(|s| layer(s, w_out)),
            })
        })
        .collect();
    // Map order is arbitrary; the draw order's tie-break wants a fixed input.
    quads.sort_by_key(|q| q.object);
    quads
}

/// The median of `v` (NaN when empty).
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

fn finish(mut run: Run, rows: Vec<FrameRow>) -> Run {
    let n = rows.len().max(1) as f64;
    run.sampled = rows.len();
    run.mean_rms = rows.iter().map(|r| r.rms).sum::<f64>() / n;
    run.max_rms = rows.iter().map(|r| r.rms).fold(0.0, f64::max);
    run.mean_psnr_db = rows.iter().map(|r| r.psnr_db).sum::<f64>() / n;
    run.missing_area = rows.iter().map(|r| r.missing).sum::<f64>() / n;
    run.rows = rows;
    run
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::RayCost;
    use trompe_core::scene::synthetic;

    /// Rates of the order measured here.
    const RAY_COST: RayCost = RayCost { impostor_ns: 250.0, ground_ns: 600.0, frame_ns: 700.0 };

    fn small() -> Renderer {
        let scene = synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 6, trees: 40, ..Default::default() });
        Renderer::new(Arc::new(scene), Quality::uniform(1)).unwrap()
    }

    fn still_path(r: &Renderer, seconds: f64) -> CameraPath {
        let s = r.scene();
        let z = s.terrain.sample(-150.0, -150.0) + 30.0;
        CameraPath {
            name: "still".into(),
            fov_y_deg: 60.0,
            width: 160,
            height: 120,
            keys: vec![(0.0, [-150.0, -150.0, z, 45.0, -10.0]), (seconds, [-150.0, -150.0, z, 45.0, -10.0])],
        }
    }

    /// Once every impostor has arrived, a still view's composite is its
    /// reference frame up to resampling (the frame tests' bound).
    #[test]
    fn a_settled_still_view_composites_to_its_reference() {
        let r = small();
        let mut bench = Bench::new(&r, 160, 120, 30, r.quality()).unwrap();
        let path = still_path(&r, 2.0);
        let server = Server { workers: 2, fixed_ms: 0.2, ms_per_mtexel: 700.0, per_ray: Some(RAY_COST) };
        let plain = Settings { upgrade_strata: None, ..Settings::default() };
        let run = bench.impostors(&path, plain, server, Network::default(), Priority::Director).unwrap();
        assert!(run.settle_s > 0.0, "the first view takes time to arrive");
        for row in &run.rows {
            assert!(row.shown > 0);
            assert!(row.rms < 6.0, "settled RMS {}", row.rms);
            assert!(row.missing < 0.002, "settled holes {}", row.missing);
        }
        assert_eq!(run.renders, 0, "a still camera needs nothing more once settled");
        // With upgrades, it asks only for the upgrades of what it shows,
        // each once (at more samples than the reference's, which is the
        // renderer's own: so no longer that frame).
        let upgraded = bench.impostors(&path, Settings::default(), server, Network::default(), Priority::Director).unwrap();
        assert_eq!(upgraded.renders, upgraded.upgrades, "a still camera needs nothing more than upgrades once settled");
        assert!(
            upgraded.upgrades > 0 && upgraded.upgrades <= upgraded.rows[0].shown,
            "{} upgrades of {} impostors",
            upgraded.upgrades,
            upgraded.rows[0].shown
        );
    }

    /// A client with nothing shows the sky wherever the reference has the
    /// ground and the trees: holes, and none where the sky is.
    #[test]
    fn an_empty_client_frame_is_all_holes_below_the_horizon() {
        let r = small();
        let mut bench = Bench::new(&r, 160, 120, 30, r.quality()).unwrap();
        let path = still_path(&r, 1.0);
        let cam = path.camera_at(0.0);
        let empty = bench.compositor.draw(&cam, &[]).unwrap();
        let reference = bench.reference(&path, 0);
        let m = missing_area(&empty, &reference);
        assert!(m > 0.4 && m < 1.0, "looking 10 degrees down from 30 m: {m} of the frame missing");
        assert_eq!(missing_area(&reference, &reference), 0.0, "a full render has no holes");
    }

    /// Screen shipping of a still view is the reference itself when the
    /// reference is rendered as the frames are.
    #[test]
    fn screen_shipping_of_a_still_view_is_exact() {
        let r = small();
        let mut bench = Bench::new(&r, 160, 120, 30, r.quality()).unwrap();
        let path = still_path(&r, 2.0);
        let server = Server { workers: 4, fixed_ms: 0.2, ms_per_mtexel: 700.0, per_ray: Some(RAY_COST) };
        let run = bench.screen_shipping(&path, server, Network::default()).unwrap();
        assert!(run.rows.iter().all(|r| r.rms == 0.0));
        let full = bench.full_rerender(&path, server);
        assert!(full.render_s >= run.render_s, "{} vs {}", full.render_s, run.render_s);
        assert_eq!(full.mean_rms, 0.0);
        // Each frame is charged its Embree queries: a still view's are the
        // same in every frame, and at least a ray a sample.
        let rays = bench.frame_rays(&path);
        let (_, one) = census::counted(|| r.render_frame(&path.camera_at(0.0)));
        assert_eq!(rays, one.total() as f64);
        assert!(rays >= (160 * 120 * r.quality().strata.pow(2)) as f64, "{rays} queries");
        let per_frame = full.render_s / full.frames as f64;
        assert!((per_frame - rays * RAY_COST.frame_ns * 1e-9).abs() < 1e-12, "{per_frame} s a frame for {rays} queries");
        let finer = bench.full_rerender_at(&path, server, 2 * r.quality().strata);
        assert!(finer.render_s > 3.0 * full.render_s, "four times the samples: {} against {}", finer.render_s, full.render_s);
    }

    /// Against a converged reference, a full render of every frame shows
    /// its sampling noise, and a still view's shipped frames show the same.
    #[test]
    fn a_converged_reference_counts_the_sampling_noise() {
        let r = small();
        let mut bench = Bench::new(&r, 160, 120, 30, Quality::uniform(6)).unwrap();
        let path = still_path(&r, 1.0);
        let server = Server { workers: 4, fixed_ms: 0.2, ms_per_mtexel: 700.0, per_ray: None };
        let full = bench.full_rerender(&path, server);
        assert!(full.mean_rms > 0.1, "one sample per pixel against 36: RMS {}", full.mean_rms);
        let shipped = bench.screen_shipping(&path, server, Network::default()).unwrap();
        assert!((shipped.mean_rms - full.mean_rms).abs() < 1e-9, "{} against {}", shipped.mean_rms, full.mean_rms);
    }

    #[test]
    fn a_turned_camera_sees_the_picture_moved_by_that_many_pixels() {
        use glam::DVec3;
        let cam = Camera::look(DVec3::new(3.0, -2.0, 1.7), DVec3::new(1.0, 0.4, -0.2), DVec3::Z, 60.0, 640, 480).unwrap();
        for px in [0.5, -0.25, 3.0] {
            let t = super::turned(&cam, px);
            // A point seen at the centre, and one off it: a turn about the
            // eye moves the centre by exactly px, the rest by nearly as much.
            let centre = cam.eye + cam.forward * 100.0;
            let (x0, y0) = cam.project(centre, 0.1).unwrap();
            let (x1, y1) = t.project(centre, 0.1).unwrap();
            assert!((x1 - x0 - px).abs() < 1e-9 && (y1 - y0).abs() < 1e-9, "{px}: ({x0}, {y0}) to ({x1}, {y1})");
            let off = cam.eye + (cam.forward + 0.3 * cam.up) * 100.0;
            let ((a, _), (b, _)) = (cam.project(off, 0.1).unwrap(), t.project(off, 0.1).unwrap());
            assert!((b - a - px).abs() < 0.01 * px.abs(), "{px}: {a} to {b}");
            assert_eq!(t.eye, cam.eye);
        }
        assert_eq!(super::turned(&cam, 0.0), cam);
    }
}
