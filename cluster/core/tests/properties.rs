//! Properties of the camera and the key-point test over random poses
//! (vertical and rolled ones included) and random boxes.

use glam::DVec3;
use proptest::prelude::*;
use trompe_core::camera::{Camera, Pose};
use trompe_core::geometry::Aabb;
use trompe_core::impostor::{ImpostorPlane, Resolution};

fn pitch() -> impl Strategy<Value = f64> {
    prop_oneof![Just(-90.0), Just(90.0), -90.0..90.0f64, (0u32..12).prop_map(|k| 90.0 - 10f64.powi(-(k as i32)))]
}

proptest! {
    /// Any yaw and pitch (straight down and up included), any field of
    /// view and viewport within the limits, the eye 58 km from the scene
    /// origin (a 100 km scene's corner): an orthonormal frame, and the ray
    /// through a pixel projects back to it.
    #[test]
    fn a_pixel_round_trips(yaw in -720.0..720.0f64, pitch in pitch(), fov in 1.001..169.999f64, w in 1u32..=8192, h in 1u32..=8192, x in 0.0..1.0f64, y in 0.0..1.0f64) {
        let c = Camera::from_pose(&Pose { eye: DVec3::new(5e4, -3e4, 200.0), yaw_deg: yaw, pitch_deg: pitch }, fov, w, h).unwrap();
        prop_assert!(c.forward.dot(c.up).abs() < 1e-12 && (c.right.cross(c.up) + c.forward).length() < 1e-12);
        let (px, py) = (x * w as f64, y * h as f64);
        let (qx, qy) = c.project(c.eye + c.ray_dir(px, py) * 10.0, 1e-12).unwrap();
        // Relative to the focal length: at 170 degrees a pixel at the edge
        // is tens of thousands of focal lengths off the axis.
        let scale = 1.0 + (px.abs() + py.abs()) / c.focal_px();
        prop_assert!((qx - px).abs() < 1e-6 * scale && (qy - py).abs() < 1e-6 * scale, "{px},{py} -> {qx},{qy}");
    }

    /// Eq. 3 is the key-point error's special case: a cube straight ahead,
    /// the camera stepping sideways, shows k f r / (z (z - r)).
    #[test]
    fn sideways_key_points_match_equation_3(z in 2.0..500.0f64, r_frac in 1e-6..0.45f64, f in 1e-3..5.0f64) {
        let r = r_frac * z;
        let pose = |y: f64| Pose { eye: DVec3::new(0.0, y, 0.0), yaw_deg: 0.0, pitch_deg: 0.0 };
        let (cam, moved) = (Camera::from_pose(&pose(0.0), 90.0, 1024, 1024).unwrap(), Camera::from_pose(&pose(f), 90.0, 1024, 1024).unwrap());
        let b = Aabb::new(DVec3::new(z - r, -r, -r), DVec3::new(z + r, r, r));
        let plane = ImpostorPlane::plan(&b, &cam, &Resolution::default()).unwrap();
        let want = cam.focal_px() * f * r / (z * (z - r));
        let got = plane.parallax_px(&b, &moved);
        prop_assert!((got - want).abs() <= 1e-9 * want.max(1.0), "{got} px, eq. 3 says {want}");
    }
}
