//! Benchmarks of the cluster: impostor render throughput (jobs/s and
//! finished Mpix/s) with N worker threads on a fixed set of real impostor
//! jobs from a few campus viewpoints, and camera-path runs of the director
//! under a simulated clock ([`path`]), and the GPU model of eq. 1 and
//! appendix A fitted to native wgpu and browser WebGL2 measurements ([`gpu`]).

pub mod gpu;
pub mod path;
pub mod wgpu_device;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use trompe_cluster::camera::{Camera, Pose};
use trompe_cluster::director::{decide, ImpostorCache, Settings, View};
use trompe_cluster::impostor::ImpostorPlane;
use trompe_cluster::render::{Image, Renderer};

/// A set of impostor jobs: what a new client at each pose would request.
pub fn jobs_from(renderer: &Renderer, poses: &[Pose], width: u32, height: u32) -> Vec<(u32, ImpostorPlane)> {
    let scene = renderer.scene();
    let mut jobs = Vec::new();
    for pose in poses {
        let cam = Camera::from_pose(pose, 60.0, width, height).expect("bench poses are valid");
        let d = decide(scene, &View::still(cam), &ImpostorCache::default(), &Settings::default());
        jobs.extend(d.requests.into_iter().map(|r| (r.object, r.plane)));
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
