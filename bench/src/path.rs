//! Stored camera paths (`bench/paths/*.path.json`): keyed poses,
//! interpolated at the display's rate, and the standard paths of a scene.

use anyhow::{Context, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;
use trompe_core::camera::{Camera, Pose};
use trompe_core::scene::Scene;

/// A stored camera path: poses at fixed times, linearly interpolated.
/// The display's rate, frames per second, that paths are sampled at.
pub const DISPLAY_HZ: f64 = 60.0;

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

    /// Frames at the display's 60 Hz, both ends included.
    pub fn frames(&self) -> usize {
        (self.duration() * DISPLAY_HZ + 1e-9).floor() as usize + 1
    }

    pub fn camera_at(&self, t: f64) -> Camera {
        Camera::from_pose(&self.pose_at(t), self.fov_y_deg, self.width, self.height).expect("path poses are valid")
    }

    /// The first `seconds` of the path at `width` x `height` with the same
    /// field of view (the quick profile's shorter, smaller runs).
    pub fn shortened(&self, seconds: f64, width: u32, height: u32) -> CameraPath {
        let mut keys: Vec<(f64, [f64; 5])> = self.keys.iter().copied().filter(|k| k.0 < seconds).collect();
        let end = self.pose_at(seconds);
        keys.push((seconds.min(self.duration()), [end.eye.x, end.eye.y, end.eye.z, end.yaw_deg, end.pitch_deg]));
        CameraPath { keys, width, height, ..self.clone() }
    }

    pub fn read(file: &Path) -> Result<CameraPath> {
        let text = std::fs::read_to_string(file).with_context(|| format!("reading camera path {}", file.display()))?;
        let p: CameraPath = serde_json::from_str(&text).with_context(|| format!("{}: not a camera path", file.display()))?;
        anyhow::ensure!(p.keys.len() >= 2, "{}: a camera path needs at least two keys, it has {}", file.display(), p.keys.len());
        anyhow::ensure!(p.keys.windows(2).all(|w| w[1].0 > w[0].0), "{}: key times must increase", file.display());
        Camera::from_pose(&p.pose_at(0.0), p.fov_y_deg, p.width, p.height).with_context(|| format!("{}: first key", file.display()))?;
        Ok(p)
    }

    /// The stored paths, by name, from `dir` (`bench/paths` in the repository).
    pub fn read_dir(dir: &Path, names: &[&str]) -> Result<Vec<CameraPath>> {
        names.iter().map(|n| CameraPath::read(&dir.join(format!("{n}.path.json")))).collect()
    }

    pub fn write(&self, dir: &Path) -> Result<()> {
        let file = dir.join(format!("{}.path.json", self.name));
        std::fs::write(&file, serde_json::to_string_pretty(self)? + "\n").with_context(|| format!("writing {}", file.display()))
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

    /// The standard paths at the paper's settings (1024x768, 90 degree
    /// horizontal field of view), each a minute long: a walk across the
    /// quad at 1.5 m/s at eye height, a drive at 20 km/h, a fly-over at
    /// 100 m, a walk that looks around (pans of 90 degrees per second to
    /// either side and back, as a visitor does), and a 4 s pan on the spot.
    pub fn standard(scene: &Scene) -> Vec<CameraPath> {
        let fov_y = 2.0 * ((45f64.to_radians()).tan() * 768.0 / 1024.0).atan().to_degrees();
        let ground = |x: f64, y: f64| scene.terrain.sample(x, y);
        // A straight line at `speed`, `height` over the ground, looking
        // `heading + look(t)`; keys every `step` seconds.
        let line =
            |name: &str, from: (f64, f64), heading: f64, speed: f64, height: f64, pitch: f64, step: f64, look: &dyn Fn(f64) -> f64| {
                let n = (PATH_S / step).round() as usize;
                let keys = (0..=n)
                    .map(|k| {
                        let t = PATH_S * k as f64 / n as f64;
                        let (x, y) = (from.0 + speed * t * heading.to_radians().cos(), from.1 + speed * t * heading.to_radians().sin());
                        (t, [x, y, ground(x, y) + height, heading + look(t), pitch])
                    })
                    .collect();
                CameraPath { name: name.into(), fov_y_deg: fov_y, width: 1024, height: 768, keys }
            };
        let ahead = |_: f64| 0.0;
        let pan = {
            let z = ground(0.0, -100.0) + 1.7;
            let keys = (0..=20).map(|k| {
                let t = 4.0 * k as f64 / 20.0;
                (t, [0.0, -100.0, z, 90.0 + 90.0 * t, 0.0])
            });
            CameraPath { name: "pan".into(), fov_y_deg: fov_y, width: 1024, height: 768, keys: keys.collect() }
        };
        vec![
            line("walk", (-60.0, -140.0), 60.0, 1.5, 1.7, 0.0, 1.0, &ahead),
            line("drive", (-400.0, -328.5), 0.0, 20.0 / 3.6, 1.5, 0.0, 1.0, &ahead),
            line("fly", (-600.0, -600.0), 45.0, 15.0, 100.0, -15.0, 1.0, &ahead),
            line("lookaround", (0.0, -140.0), 90.0, 1.5, 1.7, 0.0, 0.25, &look_around),
            pan,
        ]
    }
}

/// How long each standard path lasts (the pan aside), seconds.
pub const PATH_S: f64 = 60.0;

/// The look-around path's head turn at `t`, degrees from the walking
/// direction (positive to the left): every 10 s, half a second ahead, a
/// 90 degree per second pan to the left, half a second there, back; two
/// seconds ahead, the same to the right; then ahead.
pub fn look_around(t: f64) -> f64 {
    // (time within the cycle, turn), linear between.
    const KNOTS: [(f64, f64); 10] =
        [(0.0, 0.0), (0.5, 0.0), (1.5, 90.0), (2.0, 90.0), (3.0, 0.0), (5.0, 0.0), (6.0, -90.0), (6.5, -90.0), (7.5, 0.0), (10.0, 0.0)];
    let c = t.rem_euclid(KNOTS[KNOTS.len() - 1].0);
    let k = KNOTS.iter().rposition(|k| k.0 <= c).unwrap_or(0).min(KNOTS.len() - 2);
    let ((t0, a), (t1, b)) = (KNOTS[k], KNOTS[k + 1]);
    a + (b - a) * ((c - t0) / (t1 - t0)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::scene::synthetic;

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

    /// The standard paths last a minute (the pan aside), keep the eye out
    /// of every building and above the ground, and the look-around path
    /// turns at 90 degrees per second and no faster.
    #[test]
    fn the_standard_paths_are_a_minute_long_and_clear_of_buildings() {
        let scene = synthetic::generate(&synthetic::Params::default());
        let buildings: Vec<_> = scene.objects.iter().filter(|o| o.kind == trompe_core::scene::NodeKind::Building).collect();
        assert!(!buildings.is_empty());
        for p in CameraPath::standard(&scene) {
            if p.name != "pan" {
                assert_eq!(p.duration(), PATH_S, "{}", p.name);
            }
            for f in 0..p.frames() {
                let e = p.pose_at(f as f64 / DISPLAY_HZ).eye;
                assert!(e.z > scene.terrain.sample(e.x, e.y) + 1.0, "{} frame {f} below eye height", p.name);
                let inside = buildings.iter().find(|b| {
                    let (lo, hi) = (b.bounds.min, b.bounds.max);
                    e.x > lo.x - 1.0 && e.x < hi.x + 1.0 && e.y > lo.y - 1.0 && e.y < hi.y + 1.0 && e.z < hi.z + 1.0
                });
                assert!(inside.is_none(), "{} frame {f} at {e} is inside {}", p.name, inside.unwrap().name);
            }
        }
        let fastest = (1..600).map(|k| (look_around(k as f64 * 0.1) - look_around((k - 1) as f64 * 0.1)).abs() / 0.1).fold(0.0, f64::max);
        assert!((fastest - 90.0).abs() < 1e-6, "{fastest} degrees per second");
        assert_eq!((look_around(1.75), look_around(6.25), look_around(9.0)), (90.0, -90.0, 0.0));
    }
}
