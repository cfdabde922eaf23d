//! Camera-path runs of the director under a simulated clock: a stored path
//! is replayed at 60 Hz, viewpoints go to the director at 20 Hz, and a
//! server of P workers finishes the queued renders highest priority first,
//! each taking the cost model's time, arriving one network latency later.
//! Per frame it records what the display shows and how wrong that is (the
//! key-point error of every impostor on screen, area weighted), so runs
//! with prediction on and off, or other thresholds, compare side by side.
//! No pixels are rendered: the director's decisions and the error model are
//! what is measured.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::BinaryHeap;
use trompe_cluster::camera::{Camera, Pose};
use trompe_cluster::director::{decide, ImpostorCache, Settings, View};
use trompe_cluster::impostor::screen_area;
use trompe_cluster::scene::Scene;

/// A stored camera path: poses at fixed times, linearly interpolated.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CameraPath {
    pub name: String,
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
    /// (seconds, pose as x,y,z,yaw,pitch).
    pub keys: Vec<(f64, [f64; 5])>,
}

impl CameraPath {
    pub fn duration(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.0)
    }

    pub fn pose_at(&self, t: f64) -> Pose {
        let k = &self.keys;
        let i = k.iter().rposition(|(kt, _)| *kt <= t).unwrap_or(0).min(k.len().saturating_sub(2));
        let (t0, a) = k[i];
        let (t1, b) = k[(i + 1).min(k.len() - 1)];
        let s = if t1 > t0 { ((t - t0) / (t1 - t0)).clamp(0.0, 1.0) } else { 0.0 };
        let v: Vec<f64> = (0..5).map(|c| a[c] + (b[c] - a[c]) * s).collect();
        Pose { eye: DVec3::new(v[0], v[1], v[2]), yaw_deg: v[3], pitch_deg: v[4] }
    }

    /// The four paths of the paper's settings (1024x768, 90 degree
    /// horizontal field of view): a walk across the quad at 1.5 m/s at eye
    /// height, a drive at 20 km/h, a fly-over at 100 m, a 90 degree per
    /// second pan.
    pub fn standard(scene: &Scene) -> Vec<CameraPath> {
        let fov_y = 2.0 * ((45f64.to_radians()).tan() * 768.0 / 1024.0).atan().to_degrees();
        let ground = |x: f64, y: f64| scene.terrain.sample(x, y);
        let line = |name: &str, from: (f64, f64), heading: f64, speed: f64, secs: f64, height: f64, pitch: f64| {
            let n = 20;
            let keys = (0..=n)
                .map(|k| {
                    let t = secs * k as f64 / n as f64;
                    let (x, y) = (from.0 + speed * t * heading.to_radians().cos(), from.1 + speed * t * heading.to_radians().sin());
                    (t, [x, y, ground(x, y) + height, heading, pitch])
                })
                .collect();
            CameraPath { name: name.into(), fov_y_deg: fov_y, width: 1024, height: 768, keys }
        };
        let pan = {
            let z = ground(0.0, -100.0) + 1.7;
            let keys = (0..=20).map(|k| {
                let t = 4.0 * k as f64 / 20.0;
                (t, [0.0, -100.0, z, 90.0 + 90.0 * t, 0.0])
            });
            CameraPath { name: "pan".into(), fov_y_deg: fov_y, width: 1024, height: 768, keys: keys.collect() }
        };
        vec![
            line("walk", (-60.0, -140.0), 60.0, 1.5, 10.0, 1.7, 0.0),
            line("drive", (-400.0, -328.5), 0.0, 20.0 / 3.6, 10.0, 1.5, 0.0),
            line("fly", (-600.0, -600.0), 45.0, 15.0, 10.0, 100.0, -15.0),
            pan,
        ]
    }
}

/// The simulated server and network.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Server {
    pub workers: usize,
    /// Milliseconds per million texels per worker (measured: `trompe bench throughput`).
    pub ms_per_mtexel: f64,
    pub latency_s: f64,
}

impl Default for Server {
    fn default() -> Self {
        Server { workers: 2, ms_per_mtexel: 700.0, latency_s: 0.03 }
    }
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct PathStats {
    pub path: String,
    pub predict: bool,
    pub threshold_px: f64,
    pub frames: usize,
    pub renders: usize,
    pub renders_per_frame: f64,
    pub mpix_rendered: f64,
    /// Area-weighted mean key-point error of what is on screen, pixels
    /// (each impostor's capped at 100).
    pub mean_error_px: f64,
    /// Fraction of on-screen area whose impostor was over the threshold.
    pub stale_fraction: f64,
    /// Fraction of visible objects with nothing to show yet.
    pub missing_fraction: f64,
    pub cancelled: usize,
    /// Objects culled per viewpoint: out of view, or hidden.
    pub culled_per_frame: f64,
    /// Of those, hidden by terrain or buildings ([`trompe_cluster::cull`]).
    pub occluded_per_frame: f64,
    pub mean_lifetime_s: f64,
    pub mean_expected_lifetime_s: f64,
}

struct InFlight {
    done_s: f64,
    object: u32,
    generation: u64,
    plane: trompe_cluster::impostor::ImpostorPlane,
}

impl PartialEq for InFlight {
    fn eq(&self, o: &Self) -> bool {
        self.done_s == o.done_s
    }
}
impl Eq for InFlight {}
impl PartialOrd for InFlight {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for InFlight {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.done_s.total_cmp(&self.done_s)
    }
}

/// Replays `path` against the director with `settings` on `server`.
pub fn run(scene: &Scene, path: &CameraPath, settings: &Settings, server: &Server) -> PathStats {
    let frame_dt = 1.0 / 60.0;
    let frames = (path.duration() / frame_dt).floor() as usize + 1;
    let mut cache = ImpostorCache::default();
    cache.cost.ms_per_mtexel = server.ms_per_mtexel;
    // (priority, object, generation, plane)
    let mut queue: Vec<(f64, u32, u64, trompe_cluster::impostor::ImpostorPlane)> = Vec::new();
    let mut in_flight: BinaryHeap<InFlight> = BinaryHeap::new();
    let mut worker_free = vec![0.0f64; server.workers.max(1)];
    let mut st = PathStats { path: path.name.clone(), predict: settings.predict, threshold_px: settings.threshold_px, frames, ..Default::default() };
    let (mut err_area, mut area, mut stale_area, mut missing, mut visible, mut culled, mut occluded) = (0.0, 0.0, 0.0, 0usize, 0usize, 0usize, 0usize);
    let mut prev: Option<(f64, DVec3)> = None;
    for f in 0..frames {
        let t = f as f64 * frame_dt;
        let cam = Camera::from_pose(&path.pose_at(t), path.fov_y_deg, path.width, path.height).expect("path poses are valid");
        // Arrivals: renders finished and shipped by now.
        while in_flight.peek().is_some_and(|j| j.done_s <= t) {
            let j = in_flight.pop().unwrap();
            cache.deliver(j.object, j.generation, j.plane);
        }
        // A viewpoint every third frame (20 Hz), with the velocity seen.
        if f % 3 == 0 {
            let velocity = prev.map_or(DVec3::ZERO, |(pt, pe)| (cam.eye - pe) / (t - pt).max(1e-6));
            prev = Some((t, cam.eye));
            let d = decide(scene, &View { camera: cam, velocity, time_s: t }, &cache, settings);
            culled += d.culled;
            occluded += d.occluded;
            for o in &d.cancelled {
                cache.abandon(*o);
                queue.retain(|q| q.1 != *o);
                st.cancelled += 1;
            }
            for o in &d.retired {
                cache.retire(*o);
            }
            for (o, p) in &d.reprioritized {
                if let Some(q) = queue.iter_mut().find(|q| q.1 == *o) {
                    q.0 = *p;
                }
            }
            for r in &d.requests {
                let g = cache.request(r, t);
                queue.retain(|q| q.1 != r.object);
                queue.push((r.priority, r.object, g, r.plane));
            }
            queue.sort_by(|a, b| b.0.total_cmp(&a.0));
        }
        // Free workers take the best queued jobs.
        for free in worker_free.iter_mut() {
            while *free <= t + frame_dt && !queue.is_empty() {
                let (_, object, generation, plane) = queue.remove(0);
                let texels = (plane.width * plane.height) as f64;
                let start = free.max(t);
                *free = start + server.ms_per_mtexel * texels * 1e-9 + 0.0002;
                st.renders += 1;
                st.mpix_rendered += texels * 1e-6;
                in_flight.push(InFlight { done_s: *free + server.latency_s, object, generation, plane });
            }
        }
        // What the display shows this frame, and how wrong it is; what
        // the ground hides is painted over, whatever its impostor.
        let hidden = if settings.occlusion_culling { trompe_cluster::cull::Occlusion::new(scene, cam.eye) } else { None };
        for id in &scene.cut {
            let o = &scene.objects[*id as usize];
            if !cam.may_see(&o.bounds, 1.0) || hidden.as_ref().is_some_and(|h| h.hides(&o.bounds)) {
                continue;
            }
            visible += 1;
            match cache.shown(o.id) {
                None => missing += 1,
                Some(c) => {
                    let a = screen_area(&c.plane, &cam);
                    let e = c.plane.staleness(&o.bounds, &cam).error_px();
                    // An uncovered or far-off impostor counts as 100 px, so
                    // a few near-degenerate ones do not swamp the mean.
                    let e = e.min(100.0);
                    err_area += a * e;
                    area += a;
                    if e > settings.threshold_px {
                        stale_area += a;
                    }
                }
            }
        }
    }
    st.renders_per_frame = st.renders as f64 / frames as f64;
    st.mean_error_px = if area > 0.0 { err_area / area } else { 0.0 };
    st.stale_fraction = if area > 0.0 { stale_area / area } else { 0.0 };
    st.missing_fraction = missing as f64 / visible.max(1) as f64;
    let viewpoints = frames.div_ceil(3) as f64;
    st.culled_per_frame = culled as f64 / viewpoints;
    st.occluded_per_frame = occluded as f64 / viewpoints;
    let r = cache.reuse;
    st.mean_lifetime_s = if r.replaced > 0 { r.achieved_s / r.replaced as f64 } else { 0.0 };
    st.mean_expected_lifetime_s = if r.bounded > 0 { r.expected_s / r.bounded as f64 } else { 0.0 };
    st
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_cluster::scene::synthetic;

    #[test]
    fn paths_interpolate_their_keys_and_round_trip_as_json() {
        let scene = synthetic::generate(&synthetic::Params { trees: 0, ..Default::default() });
        let paths = CameraPath::standard(&scene);
        let walk = &paths[0];
        let p = walk.pose_at(5.0);
        let start = walk.pose_at(0.0);
        assert!(((p.eye - start.eye).truncate().length() - 7.5).abs() < 0.01, "1.5 m/s for 5 s");
        let text = serde_json::to_string(walk).unwrap();
        assert_eq!(&serde_json::from_str::<CameraPath>(&text).unwrap(), walk);
    }

    #[test]
    fn a_still_camera_settles_and_then_renders_nothing() {
        let scene = synthetic::generate(&synthetic::Params { trees: 200, ..Default::default() });
        let z = scene.terrain.sample(0.0, -140.0) + 1.7;
        let still = CameraPath { name: "still".into(), fov_y_deg: 60.0, width: 320, height: 240, keys: vec![(0.0, [0.0, -140.0, z, 90.0, 0.0]), (3.0, [0.0, -140.0, z, 90.0, 0.0])] };
        let s = run(&scene, &still, &Settings::default(), &Server::default());
        let cam = Camera::from_pose(&still.pose_at(0.0), 60.0, 320, 240).unwrap();
        let first = decide(&scene, &View::still(cam), &ImpostorCache::default(), &Settings::default()).requests.len();
        assert_eq!(s.renders, first, "nothing more after the first viewpoint's renders");
        assert!(s.mean_error_px < 1e-6);
        assert_eq!(s.stale_fraction, 0.0);
        assert!(s.missing_fraction < 0.5, "{s:?}");
    }
}
