//! Benchmarks of the cluster: impostor render throughput (jobs/s and
//! finished Mpix/s) with N worker threads on a fixed set of real impostor
//! jobs from a few campus viewpoints; and run time against error on stored
//! camera paths ([`suite`], `trompe bench --quick`): a session replayed
//! under a simulated clock with the real director and renderer ([`sim`],
//! [`measure`]), composited as the browser composites ([`composite`],
//! [`order`]) and compared with reference frames, against screen shipping
//! and full re-render, with the paper's model checked ([`model`]); and the
//! GPU model of eq. 1 and appendix A fitted to native wgpu and browser WebGL2
//! measurements ([`gpu`]).

pub mod codecs;
pub mod composite;
pub mod gpu;
pub mod measure;
pub mod model;
pub mod numerics;
pub mod order;
pub mod path;
pub mod plot;
pub mod replay;
pub mod sim;
pub mod suite;
pub mod video;
pub mod wgpu_device;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use trompe_core::camera::{Camera, Pose};
use trompe_core::impostor::ImpostorPlane;
use trompe_core::target::RenderTarget;
use trompe_director::{decide, ImpostorCache, Settings, View};
use trompe_render::{Image, Renderer};

/// A set of impostor jobs: what a new client at each pose would request,
/// a near-field tile's ground patch as the tile's impostor.
pub fn jobs_from(renderer: &Renderer, poses: &[Pose], width: u32, height: u32) -> Vec<(u32, ImpostorPlane)> {
    let scene = renderer.scene();
    let mut jobs = Vec::new();
    for pose in poses {
        let cam = Camera::from_pose(pose, 60.0, width, height).expect("bench poses are valid");
        let d = decide(scene, &View::still(cam), &ImpostorCache::default(), &Settings::default());
        jobs.extend(d.requests.into_iter().filter_map(|r| {
            let plane = match r.target {
                RenderTarget::Impostor(p) => p,
                RenderTarget::Ground(patch) => ImpostorPlane::plan(&patch.bounds(scene), &cam, &Default::default())?,
            };
            Some((r.object, plane))
        }));
    }
    jobs
}

/// The default bench poses: the start pose, a view across the quad from
/// eye height, and one from above.
pub fn default_poses(renderer: &Renderer) -> Vec<Pose> {
    let s = renderer.scene();
    let at = |x: f64, y: f64, dz: f64, yaw: f64, pitch: f64| Pose {
        eye: glam::DVec3::new(x, y, s.terrain.sample(x, y) + dz),
        yaw_deg: yaw,
        pitch_deg: pitch,
    };
    vec![s.start, at(250.0, 150.0, 1.7, 200.0, 0.0), at(-300.0, -300.0, 120.0, 45.0, -15.0)]
}

#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Throughput {
    pub workers: usize,
    pub jobs: usize,
    pub seconds: f64,
    pub texels: u64,
    pub jobs_per_s: f64,
    pub mpix_per_s: f64,
}

/// Renders every job once with `workers` threads pulling from a shared
/// list, calling `each` on every image.
pub fn throughput(renderer: &Renderer, jobs: &[(u32, ImpostorPlane)], workers: usize, each: &(dyn Fn(&Image) + Sync)) -> Throughput {
    let next = AtomicUsize::new(0);
    let texels = AtomicUsize::new(0);
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..workers.max(1) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some((id, plane)) = jobs.get(k) else { break };
                let img = renderer.render_impostor(*id, plane).expect("render");
                texels.fetch_add((img.width * img.height) as usize, Ordering::Relaxed);
                each(&img);
            });
        }
    });
    let seconds = t0.elapsed().as_secs_f64();
    let texels = texels.into_inner() as u64;
    Throughput {
        workers,
        jobs: jobs.len(),
        seconds,
        texels,
        jobs_per_s: jobs.len() as f64 / seconds,
        mpix_per_s: texels as f64 / seconds / 1e6,
    }
}

/// The renderer's finished rate on one core against what Embree alone
/// makes of the same rays: the rate of a renderer that only traced.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct EmbreeBound {
    pub jobs: usize,
    pub texels: u64,
    pub seconds: f64,
    /// Finished impostor texels per second on this one thread, in millions.
    pub mpix_per_core_s: f64,
    /// Embree queries per finished texel: closest hits (primary rays, a
    /// block's trees and terrain) and any-hit tests (terrain holdout).
    pub closest_per_pixel: f64,
    pub any_per_pixel: f64,
    /// Queries replayed from the run, and Embree's rate for them one at a
    /// time and in packets of 8 (a pixel's samples are consecutive).
    pub replayed_rays: u64,
    pub embree_rays_per_s: f64,
    pub embree_packet8_rays_per_s: f64,
    /// The replay's single-ray rate over the queries a texel needs, in
    /// millions of texels per second: the most this renderer could
    /// finish if shading, sampling and packing took no time.
    pub bound_mpix_per_core_s: f64,
    /// `mpix_per_core_s / bound_mpix_per_core_s`: the share of a render
    /// that is Embree's.
    pub fraction: f64,
}

/// Queries a bound's replay keeps at most (80 bytes each).
const REPLAY_RAYS: usize = 1 << 20;

/// Renders every job once on this thread, timed and its Embree queries
/// counted, after one untimed pass that builds what they need unless
/// `warm` says an earlier render of the jobs did; then renders them again
/// recording an even spread of their queries (runs of consecutive ones,
/// [`REPLAY_RAYS`] in all) and replays those through Embree alone.
pub fn embree_bound(renderer: &Renderer, jobs: &[(u32, ImpostorPlane)], warm: bool) -> EmbreeBound {
    use trompe_render::embree::census;
    let render_all = || -> u64 {
        let mut texels = 0u64;
        for (id, plane) in jobs {
            let img = renderer.render_impostor(*id, plane).expect("a bench job renders");
            texels += (img.width * img.height) as u64;
        }
        texels
    };
    if !warm {
        render_all();
    }
    census::take();
    let t0 = Instant::now();
    let texels = render_all();
    let seconds = t0.elapsed().as_secs_f64();
    let rays = census::take();
    census::record(REPLAY_RAYS, rays.total().div_ceil(REPLAY_RAYS as u64));
    render_all();
    let log = census::stop();
    census::take();
    let replay = log.replay(3);
    let per_pixel = |n: u64| n as f64 / texels.max(1) as f64;
    let mpix_per_core_s = texels as f64 / seconds / 1e6;
    let bound_mpix_per_core_s = replay.single_rate() / per_pixel(rays.total()).max(1e-9) / 1e6;
    EmbreeBound {
        jobs: jobs.len(),
        texels,
        seconds,
        mpix_per_core_s,
        closest_per_pixel: per_pixel(rays.closest),
        any_per_pixel: per_pixel(rays.any),
        replayed_rays: replay.rays,
        embree_rays_per_s: replay.single_rate(),
        embree_packet8_rays_per_s: replay.packet8_rate(),
        bound_mpix_per_core_s,
        fraction: mpix_per_core_s / bound_mpix_per_core_s,
    }
}

/// One side of the terrain level-of-detail comparison.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct TerrainSide {
    /// Triangles of the terrain meshes the tile impostors traced.
    pub triangles: usize,
    pub seconds: f64,
}

/// Tile impostors rendered with simplified terrain and with the full grid.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct TerrainLodReport {
    pub tiles: usize,
    pub simplified: TerrainSide,
    pub full: TerrainSide,
    /// Jobs per terrain level (index 0: the full grid).
    pub per_level: Vec<usize>,
    /// RMS difference (0-255, RGBA) over every texel of every tile impostor.
    pub rms: f64,
    /// The largest RMS of one tile impostor.
    pub worst_rms: f64,
}

/// Renders every tile job with simplified terrain and with the full grid,
/// the two interleaved job by job on one thread so they share the
/// machine's load; the simplified levels are built before timing.
pub fn terrain_lod(renderer: &mut Renderer, jobs: &[(u32, ImpostorPlane)]) -> TerrainLodReport {
    let scene = renderer.scene().clone();
    let tiles: Vec<&(u32, ImpostorPlane)> =
        jobs.iter().filter(|(id, _)| scene.objects[*id as usize].kind == trompe_core::scene::NodeKind::Tile).collect();
    let mut r = TerrainLodReport { tiles: tiles.len(), per_level: vec![0; trompe_render::terrain_lod::LEVELS + 1], ..Default::default() };
    renderer.set_terrain_lod(true);
    for (id, plane) in &tiles {
        r.simplified.triangles += renderer.tile_triangles(*id, plane).expect("a tile");
        r.per_level[renderer.tile_level(*id, plane)] += 1;
    }
    let (mut sq, mut n) = (0.0, 0usize);
    for (k, (id, plane)) in tiles.iter().enumerate() {
        let mut timed = |on: bool, side: &mut TerrainSide| {
            renderer.set_terrain_lod(on);
            let t0 = Instant::now();
            let img = renderer.render_impostor(*id, plane).expect("render");
            side.seconds += t0.elapsed().as_secs_f64();
            img
        };
        // Each side goes first every other job: the first render of a
        // view warms the caches for the second.
        let (simplified, full) = if k % 2 == 0 {
            let s = timed(true, &mut r.simplified);
            (s, timed(false, &mut r.full))
        } else {
            let f = timed(false, &mut r.full);
            (timed(true, &mut r.simplified), f)
        };
        r.full.triangles += scene.objects[*id as usize].mesh.triangles.len();
        let e: f64 = simplified.rgba.iter().zip(&full.rgba).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum();
        r.worst_rms = r.worst_rms.max((e / full.rgba.len() as f64).sqrt());
        (sq, n) = (sq + e, n + full.rgba.len());
    }
    renderer.set_terrain_lod(true);
    r.rms = (sq / n.max(1) as f64).sqrt();
    r
}
