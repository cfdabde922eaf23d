//! The pinhole camera shared by the director (projection of key points), the
//! renderer (primary rays) and the reference render. Its pixel convention is
//! the one `Viewpoint` documents in `proto/trompe.proto`, which is also what
//! three.js rasterizes, so a reference pixel and a browser pixel look along
//! the same ray.

use crate::geometry::Aabb;
use glam::DVec3;
use std::fmt;
use std::str::FromStr;
use trompe_proto::v1 as pb;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Camera {
    pub eye: DVec3,
    pub forward: DVec3,
    pub up: DVec3,
    pub right: DVec3,
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
}

/// Why a camera could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("camera \"{0}\" must be five numbers x,y,z,yaw,pitch (metres, degrees)")]
    Syntax(String),
    #[error("camera field {field} is {value}, which is not a finite number")]
    NotFinite { field: &'static str, value: f64 },
    #[error("field of view {0} degrees is outside (1, 170)")]
    FieldOfView(f64),
    #[error("viewport {0}x{1} is outside 1x1 .. 8192x8192")]
    Viewport(u32, u32),
    #[error("camera forward {0:?} and up {1:?} are not two independent directions")]
    Degenerate(DVec3, DVec3),
}

impl Camera {
    /// A camera from a position, a direction and an approximate up vector
    /// (re-orthogonalized).
    pub fn look(eye: DVec3, forward: DVec3, up_hint: DVec3, fov_y_deg: f64, width: u32, height: u32) -> Result<Self, CameraError> {
        for (field, v) in [("position", eye), ("forward", forward), ("up", up_hint)] {
            for c in v.to_array() {
                if !c.is_finite() {
                    return Err(CameraError::NotFinite { field, value: c });
                }
            }
        }
        if !(fov_y_deg > 1.0 && fov_y_deg < 170.0) {
            return Err(CameraError::FieldOfView(fov_y_deg));
        }
        if width == 0 || height == 0 || width > 8192 || height > 8192 {
            return Err(CameraError::Viewport(width, height));
        }
        let f = forward.normalize_or_zero();
        let r = f.cross(up_hint.normalize_or_zero());
        if f == DVec3::ZERO || r.length() < 1e-6 {
            return Err(CameraError::Degenerate(forward, up_hint));
        }
        let r = r.normalize();
        Ok(Camera { eye, forward: f, up: r.cross(f), right: r, fov_y_deg, width, height })
    }

    /// A camera from the command-line form `x,y,z,yaw,pitch`: yaw in degrees
    /// counter-clockwise from +x (east), pitch in degrees up from level.
    /// Straight down (or up) the yaw still says which way the top of the
    /// picture faces.
    pub fn from_pose(pose: &Pose, fov_y_deg: f64, width: u32, height: u32) -> Result<Self, CameraError> {
        let (y, p) = (pose.yaw_deg.to_radians(), pose.pitch_deg.to_radians());
        let forward = DVec3::new(p.cos() * y.cos(), p.cos() * y.sin(), p.sin());
        // Near the vertical, world up is (nearly) the forward direction: the
        // pitched frame's own up is used instead. Elsewhere world up, so
        // every other pose keeps its exact frame.
        let up = if p.cos().abs() < 1e-3 { DVec3::new(-p.sin() * y.cos(), -p.sin() * y.sin(), p.cos()) } else { DVec3::Z };
        Camera::look(pose.eye, forward, up, fov_y_deg, width, height)
    }

    pub fn from_viewpoint(v: &pb::Viewpoint) -> Result<Self, CameraError> {
        let vec = |v: &Option<pb::Vec3>| v.as_ref().map_or(DVec3::ZERO, |v| DVec3::new(v.x, v.y, v.z));
        Camera::look(vec(&v.position), vec(&v.forward), vec(&v.up), v.fov_y_deg, v.width, v.height)
    }

    pub fn to_viewpoint(&self, seq: u64) -> pb::Viewpoint {
        pb::Viewpoint {
            seq,
            position: Some(vec3(self.eye)),
            forward: Some(vec3(self.forward)),
            up: Some(vec3(self.up)),
            fov_y_deg: self.fov_y_deg,
            width: self.width,
            height: self.height,
            client_time_ms: 0.0,
            velocity: Some(vec3(DVec3::ZERO)),
        }
    }

    /// Focal length in pixels: `k` of the paper's eq. 3.
    pub fn focal_px(&self) -> f64 {
        0.5 * self.height as f64 / (0.5 * self.fov_y_deg.to_radians()).tan()
    }

    /// Depth of a point along the view direction.
    pub fn depth(&self, p: DVec3) -> f64 {
        (p - self.eye).dot(self.forward)
    }

    /// Screen position in pixels (x right, y down) of a point at least
    /// `min_depth` in front of the eye.
    pub fn project(&self, p: DVec3, min_depth: f64) -> Option<(f64, f64)> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z < min_depth {
            return None;
        }
        let k = self.focal_px() / z;
        Some((0.5 * self.width as f64 + d.dot(self.right) * k, 0.5 * self.height as f64 - d.dot(self.up) * k))
    }

    /// The view frustum widened by `margin` in tangent space: the inward
    /// normals of its side planes and its near plane (all through the
    /// eye), and its half-extents in tangent space.
    fn frustum(&self, margin: f64) -> ([DVec3; 5], (f64, f64)) {
        let ty = (0.5 * self.fov_y_deg.to_radians()).tan() * margin;
        let tx = ty * self.width as f64 / self.height as f64;
        let planes = [
            self.forward * tx + self.right,
            self.forward * tx - self.right,
            self.forward * ty + self.up,
            self.forward * ty - self.up,
            self.forward,
        ];
        (planes, (tx, ty))
    }

    /// Whether any part of `b` may be inside the view frustum widened by
    /// `margin` in tangent space: false only when all eight corners lie
    /// outside one of its planes.
    pub fn may_see(&self, b: &Aabb, margin: f64) -> bool {
        let (planes, _) = self.frustum(margin);
        let corners = b.corners();
        planes.iter().all(|n| corners.iter().any(|c| (*c - self.eye).dot(*n) > 0.0))
    }

    /// The depths (along the view) that the part of `b` inside the view
    /// frustum widened by `margin` spans: the nearest and farthest
    /// vertices of the box clipped to the frustum (box corners inside it,
    /// box edges meeting its planes, its edge rays meeting the box's
    /// faces). `None` when no part of the box is in it. For a box wholly
    /// in view it is the box's own depth range, centred on its centre's.
    pub fn visible_depths(&self, b: &Aabb, margin: f64) -> Option<(f64, f64)> {
        let (planes, (tx, ty)) = self.frustum(margin);
        let scale = (b.max - b.min).length().max((b.center() - self.eye).length()).max(1.0);
        let eps = 1e-9 * scale;
        let in_frustum = |x: DVec3| planes.iter().all(|n| (x - self.eye).dot(*n) >= -eps * n.length());
        let in_box = |x: DVec3| (x.cmpge(b.min - eps) & x.cmple(b.max + eps)).all();
        let corners = b.corners();
        let mut points: Vec<DVec3> = corners.to_vec();
        // The box's edges: corners differing in one coordinate.
        for (i, p) in corners.iter().enumerate() {
            for q in corners.iter().skip(i + 1) {
                if (*p - *q).cmpne(DVec3::ZERO).bitmask().count_ones() != 1 {
                    continue;
                }
                for n in &planes {
                    let (s0, s1) = ((*p - self.eye).dot(*n), (*q - self.eye).dot(*n));
                    if s0 * s1 < 0.0 {
                        points.push(*p + (*q - *p) * (s0 / (s0 - s1)));
                    }
                }
            }
        }
        // The frustum's edge rays.
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let d = self.forward + self.right * (sx * tx) + self.up * (sy * ty);
            for a in 0..3 {
                if d[a].abs() < 1e-12 {
                    continue;
                }
                for v in [b.min[a], b.max[a]] {
                    let t = (v - self.eye[a]) / d[a];
                    if t > 0.0 {
                        points.push(self.eye + d * t);
                    }
                }
            }
        }
        points.into_iter().filter(|x| in_box(*x) && in_frustum(*x)).map(|x| self.depth(x)).fold(None, |r, z| match r {
            None => Some((z, z)),
            Some((lo, hi)) => Some((f64::min(lo, z), f64::max(hi, z))),
        })
    }

    /// Unnormalized direction of the ray through screen position (x, y).
    pub fn ray_dir(&self, x: f64, y: f64) -> DVec3 {
        self.rays().dir(x, y)
    }

    /// [`Camera::ray_dir`] for many rays, the focal length worked out once.
    pub fn rays(&self) -> Rays {
        Rays {
            forward: self.forward,
            right: self.right,
            up: self.up,
            inv_focal: 1.0 / self.focal_px(),
            centre: (0.5 * self.width as f64, 0.5 * self.height as f64),
        }
    }
}

/// A camera's rays through screen positions ([`Camera::rays`]).
#[derive(Clone, Copy, Debug)]
pub struct Rays {
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    inv_focal: f64,
    centre: (f64, f64),
}

impl Rays {
    /// Unnormalized direction of the ray through screen position (x, y).
    #[inline]
    pub fn dir(&self, x: f64, y: f64) -> DVec3 {
        let k = self.inv_focal;
        self.forward + self.right * ((x - self.centre.0) * k) - self.up * ((y - self.centre.1) * k)
    }
}

pub fn vec3(v: DVec3) -> pb::Vec3 {
    pb::Vec3 { x: v.x, y: v.y, z: v.z }
}

/// A camera pose as typed on a command line or in a page URL:
/// `x,y,z,yaw,pitch`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub eye: DVec3,
    pub yaw_deg: f64,
    pub pitch_deg: f64,
}

impl FromStr for Pose {
    type Err = CameraError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parts: Vec<f64> =
            s.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| CameraError::Syntax(s.to_string()))?;
        let [x, y, z, yaw, pitch] = parts[..] else { return Err(CameraError::Syntax(s.to_string())) };
        for (field, value) in [("x", x), ("y", y), ("z", z), ("yaw", yaw), ("pitch", pitch)] {
            if !value.is_finite() {
                return Err(CameraError::NotFinite { field, value });
            }
        }
        Ok(Pose { eye: DVec3::new(x, y, z), yaw_deg: yaw, pitch_deg: pitch })
    }
}

impl fmt::Display for Pose {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{},{},{}", self.eye.x, self.eye.y, self.eye.z, self.yaw_deg, self.pitch_deg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::from_pose(&"10,20,5,30,-10".parse().unwrap(), 60.0, 640, 480).unwrap()
    }

    #[test]
    fn the_ray_through_a_pixel_projects_back_to_it() {
        let c = cam();
        for (x, y) in [(0.5, 0.5), (320.0, 240.0), (639.5, 13.25), (100.0, 479.5)] {
            let p = c.eye + c.ray_dir(x, y) * 37.0;
            let (px, py) = c.project(p, 1e-9).unwrap();
            assert!((px - x).abs() < 1e-9 && (py - y).abs() < 1e-9, "{x},{y} -> {px},{py}");
        }
    }

    #[test]
    fn straight_down_and_up_keep_the_yaw_as_the_top_of_the_picture() {
        for (pitch, top) in [(-90.0, DVec3::Y), (90.0, -DVec3::Y)] {
            let c = Camera::from_pose(&Pose { eye: DVec3::new(0.0, 0.0, 50.0), yaw_deg: 90.0, pitch_deg: pitch }, 60.0, 64, 48).unwrap();
            assert!((c.forward - DVec3::Z * pitch.signum()).length() < 1e-9, "{pitch}: {:?}", c.forward);
            assert!((c.up - top).length() < 1e-9, "{pitch}: up {:?}", c.up);
        }
        // A pose off the vertical keeps the frame world up gives it.
        let tilted = Camera::from_pose(&"0,0,5,30,-89".parse().unwrap(), 60.0, 64, 48).unwrap();
        let level = Camera::look(tilted.eye, tilted.forward, DVec3::Z, 60.0, 64, 48).unwrap();
        assert_eq!((tilted.up, tilted.right), (level.up, level.right));
    }

    #[test]
    fn the_frame_is_orthonormal_and_right_handed() {
        let c = cam();
        assert!(c.forward.dot(c.up).abs() < 1e-12 && c.forward.dot(c.right).abs() < 1e-12);
        assert!((c.right.cross(c.up) - (-c.forward)).length() < 1e-12);
        assert!(c.up.z > 0.0);
    }

    #[test]
    fn points_behind_the_eye_do_not_project() {
        let c = cam();
        assert!(c.project(c.eye - c.forward, 0.01).is_none());
    }

    #[test]
    fn the_frustum_test_keeps_what_is_in_view_and_drops_what_is_not() {
        let c = Camera::from_pose(&"0,0,0,0,0".parse().unwrap(), 60.0, 400, 300).unwrap();
        let at = |x: f64, y: f64, z: f64| Aabb::new(DVec3::new(x - 1.0, y - 1.0, z - 1.0), DVec3::new(x + 1.0, y + 1.0, z + 1.0));
        assert!(c.may_see(&at(50.0, 0.0, 0.0), 1.0));
        assert!(c.may_see(&at(0.0, 0.0, 0.0), 1.0), "a box around the eye");
        assert!(!c.may_see(&at(-50.0, 0.0, 0.0), 1.0), "behind");
        assert!(!c.may_see(&at(50.0, 60.0, 0.0), 1.0), "left of the frustum");
        assert!(!c.may_see(&at(50.0, 0.0, 40.0), 1.0), "above the frustum");
        assert!(c.may_see(&at(50.0, 0.0, 29.5), 1.0), "just inside the top edge");
    }

    #[test]
    fn bad_poses_say_what_is_wrong() {
        assert!(matches!("1,2,3".parse::<Pose>(), Err(CameraError::Syntax(_))));
        assert!(matches!("1,2,x,4,5".parse::<Pose>(), Err(CameraError::Syntax(_))));
        assert_eq!("1,2,inf,4,5".parse::<Pose>(), Err(CameraError::NotFinite { field: "z", value: f64::INFINITY }));
        // A pose straight up is a camera (its yaw gives the picture's top);
        // a forward along the up hint is not.
        assert!(Camera::from_pose(&"0,0,0,0,90".parse().unwrap(), 60.0, 10, 10).is_ok());
        assert!(matches!(Camera::look(DVec3::ZERO, DVec3::Z, DVec3::Z, 60.0, 10, 10), Err(CameraError::Degenerate(..))));
        let p: Pose = "0,0,0,0,0".parse().unwrap();
        assert_eq!(Camera::from_pose(&p, 0.0, 10, 10), Err(CameraError::FieldOfView(0.0)));
        assert_eq!(Camera::from_pose(&p, 60.0, 0, 10), Err(CameraError::Viewport(0, 10)));
    }

    #[test]
    fn a_pose_round_trips_through_its_text_form() {
        let p: Pose = "-12.5,300,41.25,-135,7.5".parse().unwrap();
        assert_eq!(p.to_string().parse::<Pose>().unwrap(), p);
    }
}
