//! The pixel-free replay of a stored camera path against the session
//! ([`crate::sim`]): per frame, what the display shows and how wrong that
//! is by the key-point error of every impostor on screen, area weighted,
//! whatever cut it belongs to, so runs with prediction on and off, or other
//! thresholds, compare side by side in seconds.

use crate::path::CameraPath;
use crate::sim::{target_area, Job, Network, Priority, Rendered, Server, Simulation};
use serde::Serialize;
use std::sync::Arc;
use trompe_core::scene::{NodeKind, Scene};
use trompe_director::Settings;

#[derive(Clone, Debug, Default, Serialize)]
pub struct PathStats {
    pub path: String,
    pub predict: bool,
    pub threshold_px: f64,
    /// Tiles under the eye drawn as ground patches (director Settings.near_field).
    pub near_field: bool,
    pub frames: usize,
    pub renders: usize,
    /// Of the renders, near-field ground patches.
    pub patches: usize,
    pub renders_per_frame: f64,
    pub mpix_rendered: f64,
    /// Area-weighted mean key-point error of what is on screen, pixels
    /// (each impostor's capped at 100).
    pub mean_error_px: f64,
    /// Fraction of on-screen area whose impostor was over the threshold.
    pub stale_fraction: f64,
    /// The part of `stale_fraction` that is terrain tiles and blocks.
    pub stale_tile_fraction: f64,
    /// Fraction of visible tiles and objects on them with nothing on the
    /// display for them yet (neither themselves, nor what they merge or
    /// split into).
    pub missing_fraction: f64,
    pub cancelled: usize,
    /// Objects culled per viewpoint: out of view, or hidden.
    pub culled_per_frame: f64,
    /// Of those, hidden by terrain or buildings ([`trompe_director::cull`]).
    pub occluded_per_frame: f64,
    pub mean_lifetime_s: f64,
    pub mean_expected_lifetime_s: f64,
}

/// Whether the display has something for node `id`: itself, a group it
/// belongs to, or any of its parts.
fn covered(scene: &Scene, id: u32, has: impl Fn(u32) -> bool) -> bool {
    std::iter::once(id).chain(scene.ancestors(id)).chain(scene.descendants(id)).any(has)
}

/// Replays `path` against the director with `settings` on `server`, no
/// pixels rendered: the error is the key-point error of every impostor on
/// screen, area weighted.
pub fn run(scene: &Arc<Scene>, path: &CameraPath, settings: &Settings, server: &Server, latency_s: f64) -> PathStats {
    let network = Network { mbit_s: f64::INFINITY, latency_s };
    let mut sim = Simulation::new(scene, path, *settings, *server, network, Priority::Director);
    let frames = sim.frames();
    let mut st = PathStats {
        path: path.name.clone(),
        near_field: settings.near_field,
        predict: settings.predict,
        threshold_px: settings.threshold_px,
        frames,
        ..Default::default()
    };
    let (mut err_area, mut area, mut stale_area, mut stale_tiles, mut missing, mut visible) = (0.0, 0.0, 0.0, 0.0, 0usize, 0usize);
    let mut no_pixels = |jobs: &[Job]| jobs.iter().map(|_| Rendered { image: None, bytes: 0, rays: None }).collect();
    for f in 0..frames {
        let cam = sim.step(f as i64, &mut no_pixels);
        // What the display shows this frame, and how wrong it is; what
        // the ground hides is painted over, whatever its impostor.
        let hidden = if settings.occlusion_culling { trompe_director::cull::Occlusion::new(scene, cam.eye) } else { None };
        let seen =
            |o: &trompe_core::scene::SceneObject| cam.may_see(&o.bounds, 1.0) && !hidden.as_ref().is_some_and(|h| h.hides(&o.bounds));
        let mut shown: Vec<(&u32, &crate::sim::ClientEntry)> = sim.client.iter().collect();
        shown.sort_by_key(|(id, _)| **id);
        for (id, entry) in shown {
            // (Near-field detail lies on its tile's patch and shows no parallax.)
            let Some(o) = scene.object(*id).filter(|o| seen(o)) else {
                continue;
            };
            let a = target_area(scene, &entry.current.target, &cam);
            let e = sim.cache().shown(o.id).map_or(f64::INFINITY, |c| c.error_px(&o.bounds, &cam));
            // An uncovered or far-off impostor counts as 100 px, so a few
            // near-degenerate ones do not swamp the mean.
            let e = e.min(100.0);
            err_area += a * e;
            area += a;
            if e > settings.threshold_px {
                stale_area += a;
                if matches!(o.kind, NodeKind::Tile | NodeKind::Block) {
                    stale_tiles += a;
                }
            }
        }
        // Missing: a tile or what stands on it in view with nothing on the
        // display for it, neither itself nor what it merges into or splits
        // into.
        for o in scene.cut.iter().map(|id| &scene.objects[*id as usize]).filter(|o| seen(o)) {
            visible += 1;
            if !covered(scene, o.id, |n| sim.client.contains_key(&n)) {
                missing += 1;
            }
        }
    }
    let t = sim.totals;
    st.renders = t.renders;
    st.patches = t.patches;
    st.renders_per_frame = t.renders as f64 / frames as f64;
    st.mpix_rendered = t.texels as f64 * 1e-6;
    st.cancelled = t.cancelled;
    st.mean_error_px = if area > 0.0 { err_area / area } else { 0.0 };
    st.stale_fraction = if area > 0.0 { stale_area / area } else { 0.0 };
    st.stale_tile_fraction = if area > 0.0 { stale_tiles / area } else { 0.0 };
    st.missing_fraction = missing as f64 / visible.max(1) as f64;
    st.culled_per_frame = t.culled as f64 / t.viewpoints.max(1) as f64;
    st.occluded_per_frame = t.occluded as f64 / t.viewpoints.max(1) as f64;
    let r = sim.cache().reuse;
    st.mean_lifetime_s = if r.replaced > 0 { r.achieved_s / r.replaced as f64 } else { 0.0 };
    st.mean_expected_lifetime_s = if r.bounded > 0 { r.expected_s / r.bounded as f64 } else { 0.0 };
    st
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::camera::Camera;
    use trompe_core::scene::synthetic;
    use trompe_director::{decide, ImpostorCache, View};

    #[test]
    fn a_still_camera_settles_and_then_renders_nothing() {
        let scene = Arc::new(synthetic::generate(&synthetic::Params { trees: 200, ..Default::default() }));
        let z = scene.terrain.sample(0.0, -140.0) + 1.7;
        let still = CameraPath {
            name: "still".into(),
            fov_y_deg: 60.0,
            width: 320,
            height: 240,
            keys: vec![(0.0, [0.0, -140.0, z, 90.0, 0.0]), (3.0, [0.0, -140.0, z, 90.0, 0.0])],
        };
        let server = Server { workers: 2, fixed_ms: 0.2, ms_per_mtexel: 700.0, per_ray: None };
        // Without upgrades: a still camera then has nothing to render once settled.
        let s = run(&scene, &still, &Settings { upgrade_strata: None, ..Settings::default() }, &server, 0.03);
        let cam = Camera::from_pose(&still.pose_at(0.0), 60.0, 320, 240).unwrap();
        let first = decide(&scene, &View::still(cam), &ImpostorCache::default(), &Settings::default());
        let patches = first.requests.iter().filter(|r| r.target.is_ground()).count();
        assert!(patches > 0, "the walker stands on a near tile");
        // Each near tile's patch is followed by the detail at the feet.
        let settled = trompe_director::settled(&scene, &View::still(cam), &Settings::default());
        assert!(settled.len() > first.requests.len(), "detail follows the patches");
        assert_eq!(s.renders, settled.len(), "each thing a settled client has rendered once, and nothing more");
        assert!(s.mean_error_px < 1e-6);
        assert_eq!(s.stale_fraction, 0.0);
        println!("still camera: missing {:.4} of the visible objects' frames until they arrive", s.missing_fraction);
        // Nothing shows before its first render arrives, so some frames
        // miss objects; the simulation is deterministic and measured
        // 0.0288: the bound is a quarter over it (a slower first settle,
        // or objects never rendered, go past it).
        assert!(s.missing_fraction > 0.0 && s.missing_fraction < 0.036, "{s:?}");
    }
}
