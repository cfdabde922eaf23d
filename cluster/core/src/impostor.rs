//! Impostor geometry: where an object's image lies in space, how many texels
//! it needs, and how wrong it has become for a later camera.
//!
//! An impostor is a planar quad through the object's bounding-box centre,
//! facing the camera that rendered it (sec. 3): parallel to its image
//! plane, so the texel grid is the screen's pixel grid, shifted by whole
//! pixels. A fresh impostor then holds exactly the samples a full frame
//! would take for those pixels, and compositing it resamples nothing.
//! Objects the eye is inside or next to (the ground under one's feet) have
//! corners behind the eye; their quad covers the view frustum with a margin.
//!
//! The update test (sec. 3.3) reprojects key points: for each point X of the
//! object, the impostor shows it where the render eye's ray through X meets
//! the plane; the screen distance between the two projections under the
//! current camera is the parallax error in pixels (eq. 3 is its special case
//! for sideways motion).

use crate::camera::Camera;
use crate::geometry::Aabb;
use glam::DVec3;

/// How much larger than the view frustum an impostor is made, in tangent
/// space, so that small turns do not uncover its edge.
pub const FRUSTUM_MARGIN: f64 = 1.15;

/// Texels added around every impostor's projected bounds.
pub const EDGE_TEXELS: u32 = 2;

/// An object is "near" when some corner lies closer to the eye's plane than
/// this fraction of the centre's distance: its projection then grows
/// without bound, and the quad covers the widened frustum instead.
const NEAR_FRACTION: f64 = 0.3;

/// The nearest an impostor plane may lie to the eye, in metres.
const MIN_PLANE_DEPTH: f64 = 1.0;

/// Limits on an impostor's texture. Within them a texel is a screen pixel;
/// beyond them a texel spans a whole number of pixels.
#[derive(Clone, Copy, Debug)]
pub struct Resolution {
    pub max_side: u32,
    pub max_texels: u32,
}

impl Default for Resolution {
    fn default() -> Self {
        Resolution { max_side: 2048, max_texels: 2048 * 1536 }
    }
}

/// A rectangle in a plane's (u, v) coordinates.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Rect {
    lo: [f64; 2],
    hi: [f64; 2],
}

impl Rect {
    fn around(points: impl IntoIterator<Item = [f64; 2]>) -> Rect {
        let mut r = Rect { lo: [f64::INFINITY; 2], hi: [f64::NEG_INFINITY; 2] };
        for p in points {
            for k in 0..2 {
                r.lo[k] = r.lo[k].min(p[k]);
                r.hi[k] = r.hi[k].max(p[k]);
            }
        }
        r
    }

    fn is_empty(&self) -> bool {
        !(self.lo[0] < self.hi[0] && self.lo[1] < self.hi[1])
    }

    fn union(&self, o: &Rect) -> Rect {
        Rect { lo: [self.lo[0].min(o.lo[0]), self.lo[1].min(o.lo[1])], hi: [self.hi[0].max(o.hi[0]), self.hi[1].max(o.hi[1])] }
    }

    /// This rect grown to hold `o` too, but no larger than `max` on either
    /// axis (never smaller than itself): what is cut is taken from the
    /// growth on each side in proportion.
    fn extended(&self, o: &Rect, max: [f64; 2]) -> Rect {
        let u = self.union(o);
        let mut r = u;
        for k in 0..2 {
            let excess = (u.hi[k] - u.lo[k]) - max[k].max(self.hi[k] - self.lo[k]);
            let (below, above) = (self.lo[k] - u.lo[k], u.hi[k] - self.hi[k]);
            if excess > 0.0 && below + above > 0.0 {
                r.lo[k] += excess * below / (below + above);
                r.hi[k] -= excess * above / (below + above);
            }
        }
        r
    }

    fn inside(&self, o: &Rect, tol: [f64; 2]) -> bool {
        (0..2).all(|k| self.lo[k] >= o.lo[k] - tol[k] && self.hi[k] <= o.hi[k] + tol[k])
    }
}

/// The plane an impostor lies in, seen from the eye that rendered it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Plane {
    eye: DVec3,
    /// Unit normal, pointing away from the eye.
    n: DVec3,
    /// Distance from the eye.
    dist: f64,
    u: DVec3,
    v: DVec3,
}

impl Plane {
    fn origin(&self) -> DVec3 {
        self.eye + self.n * self.dist
    }

    /// Where the ray from `from` along `dir` meets the plane, in (u, v).
    fn hit(&self, from: DVec3, dir: DVec3) -> Option<[f64; 2]> {
        let denom = dir.dot(self.n);
        if denom <= 1e-9 {
            return None;
        }
        let t = (self.origin() - from).dot(self.n) / denom;
        if t <= 0.0 {
            return None;
        }
        let p = from + dir * t - self.origin();
        Some([p.dot(self.u), p.dot(self.v)])
    }

    fn point(&self, uv: [f64; 2]) -> DVec3 {
        self.origin() + self.u * uv[0] + self.v * uv[1]
    }

    fn corners(&self, r: &Rect) -> [DVec3; 4] {
        [[r.lo[0], r.hi[1]], [r.hi[0], r.hi[1]], [r.hi[0], r.lo[1]], [r.lo[0], r.lo[1]]].map(|uv| self.point(uv))
    }

    fn rect_of(&self, points: &[DVec3]) -> Rect {
        Rect::around(points.iter().map(|p| {
            let d = *p - self.origin();
            [d.dot(self.u), d.dot(self.v)]
        }))
    }

    /// The part of `r` that `cam` (widened by `margin`) can see, as a
    /// polygon on the plane and its bounding rectangle.
    fn visible(&self, r: &Rect, cam: &Camera, margin: f64) -> Option<(Vec<DVec3>, Rect)> {
        let poly = clip_to_frustum(&self.corners(r), cam, margin);
        if poly.len() < 3 {
            return None;
        }
        let rect = self.rect_of(&poly);
        (!rect.is_empty()).then_some((poly, rect))
    }

    /// The bounds of the object's projection from the render eye, if every
    /// corner is far enough in front for that to be meaningful.
    fn object_rect(&self, bounds: &Aabb) -> Option<Rect> {
        let corners = bounds.corners();
        if corners.iter().any(|c| (*c - self.eye).dot(self.n) < NEAR_FRACTION * self.dist) {
            return None;
        }
        corners.iter().map(|c| self.hit(self.eye, *c - self.eye)).collect::<Option<Vec<_>>>().map(Rect::around)
    }

    /// Where `cam`'s view frustum, widened by `margin`, cuts the plane.
    fn frustum_rect(&self, cam: &Camera, margin: f64) -> Option<Rect> {
        let ty = (0.5 * cam.fov_y_deg.to_radians()).tan() * margin;
        let tx = ty * cam.width as f64 / cam.height as f64;
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|(sx, sy)| self.hit(cam.eye, cam.forward + cam.right * (sx * tx) + cam.up * (sy * ty)))
            .collect::<Option<Vec<_>>>()
            .map(Rect::around)
    }
}

/// Clips a convex polygon to `cam`'s view frustum widened by `margin` in
/// tangent space (and to a near plane), Sutherland-Hodgman style.
fn clip_to_frustum(poly: &[DVec3], cam: &Camera, margin: f64) -> Vec<DVec3> {
    let ty = (0.5 * cam.fov_y_deg.to_radians()).tan() * margin;
    let tx = ty * cam.width as f64 / cam.height as f64;
    let planes = [
        (cam.forward * tx + cam.right, 0.0),
        (cam.forward * tx - cam.right, 0.0),
        (cam.forward * ty + cam.up, 0.0),
        (cam.forward * ty - cam.up, 0.0),
        (cam.forward, 0.01),
    ];
    let mut out: Vec<DVec3> = poly.to_vec();
    for (n, offset) in planes {
        if out.is_empty() {
            break;
        }
        let f = |p: DVec3| (p - cam.eye).dot(n) - offset;
        let input = std::mem::take(&mut out);
        for i in 0..input.len() {
            let (a, b) = (input[i], input[(i + 1) % input.len()]);
            let (fa, fb) = (f(a), f(b));
            if fa >= 0.0 {
                out.push(a);
            }
            if (fa >= 0.0) != (fb >= 0.0) {
                out.push(a.lerp(b, fa / (fa - fb)));
            }
        }
    }
    out
}

/// On-screen width and height in pixels of the bounding box of points in
/// front of `cam`.
fn screen_extent(points: &[DVec3], cam: &Camera) -> Option<(f64, f64)> {
    let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in points {
        let (x, y) = cam.project(*p, 1e-6)?;
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    (x1 >= x0).then_some((x1 - x0, y1 - y0))
}

/// Where an impostor's image lies and how many texels it has.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImpostorPlane {
    plane: Plane,
    /// The camera it was planned for: texel (i, j) covers that camera's
    /// pixels from `pixel_origin + (i, j) * texel_px`.
    camera: Camera,
    pixel_origin: (i64, i64),
    texel_px: u32,
    rect: Rect,
    /// Top-left, top-right, bottom-right, bottom-left (the wire order).
    pub corners: [DVec3; 4],
    pub width: u32,
    pub height: u32,
}

impl ImpostorPlane {
    /// The impostor of an object with `bounds` as `cam` should see it, or
    /// `None` when no part of it can be in view.
    pub fn plan(bounds: &Aabb, cam: &Camera, res: &Resolution) -> Option<ImpostorPlane> {
        ImpostorPlane::plan_turning(bounds, cam, None, res)
    }

    /// [`ImpostorPlane::plan`] for a camera that is turning towards
    /// `turned` (the same eye, looking where the turn will have taken it):
    /// the plane faces `cam`, and the quad also holds what `turned` will
    /// see of the object, so the image is not uncovered before it has
    /// arrived. (For an object around the eye, the quad holds both
    /// frustums where the turned one meets `cam`'s plane; either way, it
    /// is kept within twice the widened frustum.)
    pub fn plan_turning(bounds: &Aabb, cam: &Camera, turned: Option<&Camera>, res: &Resolution) -> Option<ImpostorPlane> {
        if !cam.may_see(bounds, FRUSTUM_MARGIN) {
            return None;
        }
        // Through the middle of what the widened frustum sees of the object
        // (the paper's plane through its centre, for an object wholly in
        // view): a long building beside the path, its centre level with
        // the eye and its visible end far ahead, is not drawn on a plane
        // at arm's length, whose parallax would be all wrong.
        let visible = cam.visible_depths(bounds, FRUSTUM_MARGIN);
        let dist = visible.map_or_else(|| cam.depth(bounds.center()), |(lo, hi)| 0.5 * (lo + hi)).max(MIN_PLANE_DEPTH);
        let plane = Plane { eye: cam.eye, n: cam.forward, dist, u: cam.right, v: cam.up };
        // The part of the object's projection the widened frustum can see;
        // for a near object, the widened frustum itself.
        // What the turn adds is kept within twice the widened frustum, so
        // the image costs at most a few times the screen's texels.
        let most = plane.frustum_rect(cam, FRUSTUM_MARGIN).map_or([0.0; 2], |f| [2.0 * (f.hi[0] - f.lo[0]), 2.0 * (f.hi[1] - f.lo[1])]);
        let rect = match plane.object_rect(bounds).filter(|_| !bounds.contains(cam.eye)) {
            Some(o) => {
                let now = plane.visible(&o, cam, FRUSTUM_MARGIN)?.1;
                match turned.and_then(|t| plane.visible(&o, t, FRUSTUM_MARGIN)) {
                    Some((_, then)) => now.extended(&then, most),
                    None => now,
                }
            }
            // Around the eye, the widened frustum, and while turning the
            // turned one's too (within the same bound): a building beside
            // the path that fills the view is otherwise uncovered by the
            // first degrees of the turn.
            None => {
                let now = plane.frustum_rect(cam, FRUSTUM_MARGIN)?;
                match turned.and_then(|t| plane.frustum_rect(t, FRUSTUM_MARGIN)) {
                    Some(then) => now.extended(&then, most),
                    None => now,
                }
            }
        };
        // Snap to whole pixels, with EDGE_TEXELS to spare on every side for
        // antialiased edges and terrain seams.
        let k = cam.focal_px() / dist;
        let (cx, cy) = (0.5 * cam.width as f64, 0.5 * cam.height as f64);
        let e = EDGE_TEXELS as i64;
        let x0 = (rect.lo[0] * k + cx).floor() as i64 - e;
        let x1 = (rect.hi[0] * k + cx).ceil() as i64 + e;
        let y0 = (cy - rect.hi[1] * k).floor() as i64 - e;
        let y1 = (cy - rect.lo[1] * k).ceil() as i64 + e;
        let (w_px, h_px) = ((x1 - x0) as f64, (y1 - y0) as f64);
        let mut step = 1u32;
        while w_px / step as f64 > res.max_side as f64
            || h_px / step as f64 > res.max_side as f64
            || (w_px / step as f64) * (h_px / step as f64) > res.max_texels as f64
        {
            step += 1;
        }
        let width = (w_px / step as f64).ceil() as u32;
        let height = (h_px / step as f64).ceil() as u32;
        let (x1, y1) = (x0 + (width * step) as i64, y0 + (height * step) as i64);
        let rect = Rect { lo: [(x0 as f64 - cx) / k, (cy - y1 as f64) / k], hi: [(x1 as f64 - cx) / k, (cy - y0 as f64) / k] };
        Some(ImpostorPlane {
            plane,
            camera: *cam,
            pixel_origin: (x0, y0),
            texel_px: step,
            rect,
            corners: plane.corners(&rect),
            width,
            height,
        })
    }

    /// The direction of the render camera's ray through texel (i, j) at
    /// offset (sx, sy) in [0, 1)^2 within it, and the screen pixel the
    /// sample belongs to (which seeds its jitter, as in a full frame).
    pub fn sample(&self, i: u32, j: u32, sx: f64, sy: f64) -> DVec3 {
        self.sample_with(&self.camera.rays(), i, j, sx, sy)
    }

    /// [`ImpostorPlane::sample`] with the render camera's `rays` (its
    /// [`Camera::rays`]) worked out once for the whole image.
    #[inline]
    pub fn sample_with(&self, rays: &crate::camera::Rays, i: u32, j: u32, sx: f64, sy: f64) -> DVec3 {
        let step = self.texel_px as f64;
        let x = self.pixel_origin.0 as f64 + (i as f64 + sx) * step;
        let y = self.pixel_origin.1 as f64 + (j as f64 + sy) * step;
        rays.dir(x, y)
    }

    /// The render camera's rays ([`ImpostorPlane::sample_with`]).
    pub fn rays(&self) -> crate::camera::Rays {
        self.camera.rays()
    }

    /// The screen pixel of the render camera that texel (i, j) starts at.
    pub fn pixel(&self, i: u32, j: u32) -> (i64, i64) {
        (self.pixel_origin.0 + (i * self.texel_px) as i64, self.pixel_origin.1 + (j * self.texel_px) as i64)
    }

    /// The render eye.
    pub fn eye(&self) -> DVec3 {
        self.plane.eye
    }

    /// The angle one texel subtends at the render eye, at the plane's centre
    /// (radians): a length of `t * texel_angle()` at distance t is a texel.
    pub fn texel_angle(&self) -> f64 {
        let du = (self.rect.hi[0] - self.rect.lo[0]) / self.width as f64;
        let dv = (self.rect.hi[1] - self.rect.lo[1]) / self.height as f64;
        du.max(dv) / self.plane.dist
    }

    /// The point at texture coordinate (s, t), t down.
    pub fn point(&self, s: f64, t: f64) -> DVec3 {
        let [tl, tr, _, bl] = self.corners;
        tl + (tr - tl) * s + (bl - tl) * t
    }

    /// How stale this impostor is for `cam`.
    pub fn staleness(&self, bounds: &Aabb, cam: &Camera) -> Staleness {
        let texel = [(self.rect.hi[0] - self.rect.lo[0]) / self.width as f64, (self.rect.hi[1] - self.rect.lo[1]) / self.height as f64];
        // Coverage: the part of the object the camera can now see must lie
        // inside the quad.
        let covered = match self.plane.object_rect(bounds) {
            Some(o) => self.plane.visible(&o, cam, 1.0).is_none_or(|(_, n)| n.inside(&self.rect, texel)),
            None => self.plane.frustum_rect(cam, 1.0).is_some_and(|n| n.inside(&self.rect, texel)),
        };
        let parallax_px = self.parallax_px(bounds, cam);
        // Screen pixels per texel over the part of the quad now in view.
        let magnification = match self.plane.visible(&self.rect, cam, 1.0) {
            None => 0.0,
            Some((poly, seen)) => screen_extent(&poly, cam).map_or(f64::INFINITY, |(w, h)| {
                let tu = (seen.hi[0] - seen.lo[0]) / texel[0];
                let tv = (seen.hi[1] - seen.lo[1]) / texel[1];
                (w / tu.max(1e-9)).max(h / tv.max(1e-9))
            }),
        };
        Staleness { parallax_px, covered, magnification }
    }

    /// The largest key-point error in pixels. Key points are the box edges,
    /// clipped to what lies in front of both the render eye's plane and the
    /// current camera; for distant objects those are the eight corners.
    pub fn parallax_px(&self, bounds: &Aabb, cam: &Camera) -> f64 {
        let p = &self.plane;
        let before_plane = |x: DVec3| (x - p.eye).dot(p.n) - 0.05 * p.dist;
        let before_camera = |x: DVec3| cam.depth(x) - 0.05;
        let corners = bounds.corners();
        let mut worst: f64 = 0.0;
        for (a, b) in Aabb::EDGES {
            let Some((a, b)) = clip(corners[a], corners[b], &[&before_plane, &before_camera]) else { continue };
            for x in [a, b] {
                let along = (x - p.eye).dot(p.n);
                let y = p.eye + (x - p.eye) * (p.dist / along);
                match (cam.project(x, 1e-6), cam.project(y, 1e-6)) {
                    (Some(px), Some(py)) => worst = worst.max(((px.0 - py.0).powi(2) + (px.1 - py.1).powi(2)).sqrt()),
                    _ => return f64::INFINITY,
                }
            }
        }
        worst
    }
}

/// Clips segment ab to where every affine function in `fs` is
/// non-negative: an interval of the segment, or nothing.
fn clip(a: DVec3, b: DVec3, fs: &[&dyn Fn(DVec3) -> f64]) -> Option<(DVec3, DVec3)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for f in fs {
        let (fa, fb) = (f(a), f(b));
        match (fa >= 0.0, fb >= 0.0) {
            (true, true) => {}
            (false, false) => return None,
            (true, false) => t1 = t1.min(fa / (fa - fb)),
            (false, true) => t0 = t0.max(fa / (fa - fb)),
        }
    }
    (t0 <= t1).then(|| (a.lerp(b, t0), a.lerp(b, t1)))
}

/// Why an impostor may need a new image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Staleness {
    pub parallax_px: f64,
    /// Whether the quad still covers what the camera can see of the object.
    pub covered: bool,
    /// Screen pixels per texel, at the worst axis.
    pub magnification: f64,
}

impl Staleness {
    pub const MAX_MAGNIFICATION: f64 = 1.6;

    /// The error that the threshold is compared with: parallax, or infinity
    /// when the image no longer covers the view or is magnified too much.
    pub fn error_px(&self) -> f64 {
        if !self.covered || self.magnification > Self::MAX_MAGNIFICATION {
            f64::INFINITY
        } else {
            self.parallax_px
        }
    }
}

/// Screen area in pixels of the quad, clipped to the viewport (an estimate
/// from the projected corners' bounding box).
pub fn screen_area(plane: &ImpostorPlane, cam: &Camera) -> f64 {
    let pts: Vec<(f64, f64)> = plane.corners.iter().filter_map(|c| cam.project(*c, 1e-3)).collect();
    if pts.len() < 4 {
        return cam.width as f64 * cam.height as f64;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (x, y) in pts {
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    let w = (x1.min(cam.width as f64) - x0.max(0.0)).max(0.0);
    let h = (y1.min(cam.height as f64) - y0.max(0.0)).max(0.0);
    w * h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pose;

    fn cam(pose: &str) -> Camera {
        Camera::from_pose(&pose.parse::<Pose>().unwrap(), 60.0, 1024, 768).unwrap()
    }

    fn unit_box_at(c: DVec3, half: DVec3) -> Aabb {
        Aabb::new(c - half, c + half)
    }

    #[test]
    fn a_fresh_impostor_has_no_error() {
        let b = unit_box_at(DVec3::new(100.0, 5.0, 3.0), DVec3::new(4.0, 3.0, 6.0));
        let c = cam("0,0,2,0,0");
        let p = ImpostorPlane::plan(&b, &c, &Resolution::default()).unwrap();
        let s = p.staleness(&b, &c);
        assert!(s.parallax_px < 1e-9, "{s:?}");
        assert!(s.covered);
        assert!((s.magnification - 1.0).abs() < 0.05, "{s:?}");
        // The quad faces the camera and passes through the centre.
        let n = c.forward;
        assert!((b.center() - p.corners[0]).dot(n).abs() < 1e-9);
        assert!(((p.corners[1] - p.corners[0]).normalize().dot(n)).abs() < 1e-9);
        assert!(((p.corners[3] - p.corners[0]).normalize().dot(n)).abs() < 1e-9);
    }

    /// A long building beside the path, its centre level with the eye and
    /// 64 m to the side, shows only its far end: the plane goes through
    /// the middle of that end's depths (by brute force over points of the
    /// box in the widened frustum), not through the centre at arm's
    /// length; moving on 1.4 m, that plane's parallax is a few pixels,
    /// the centre's would be tens of times that.
    #[test]
    fn a_plane_goes_through_what_the_frustum_sees_of_the_object() {
        let b = unit_box_at(DVec3::new(4.3, 64.0, 8.0), DVec3::new(80.0, 10.0, 8.0));
        let c = cam("0,0,1.2,0,0");
        let (lo, hi) = c.visible_depths(&b, FRUSTUM_MARGIN).unwrap();
        let (mut blo, mut bhi) = (f64::INFINITY, f64::NEG_INFINITY);
        let n = 60;
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let t = DVec3::new(i as f64, j as f64, k as f64) / n as f64;
                    let x = b.min + (b.max - b.min) * t;
                    if c.may_see(&Aabb::new(x, x), FRUSTUM_MARGIN) {
                        (blo, bhi) = (blo.min(c.depth(x)), bhi.max(c.depth(x)));
                    }
                }
            }
        }
        // (The lattice's step along the building is 2.7 m.)
        assert!(lo <= blo && blo - lo < 2.7 && (hi - bhi).abs() < 1e-9, "clipped depths {lo}..{hi}, sampled {blo}..{bhi}");
        assert!(lo > 40.0, "only the far end shows: from {lo} m");
        let p = ImpostorPlane::plan(&b, &c, &Resolution::default()).unwrap();
        assert!(((b.center() - p.corners[0]).dot(c.forward) + 0.5 * (lo + hi) - c.depth(b.center())).abs() < 1e-6);
        let moved = cam("1.4,0,1.2,0,0");
        let err = p.staleness(&b, &moved).parallax_px;
        let at_centre = Plane { dist: c.depth(b.center()), ..p.plane };
        let centre_err = ImpostorPlane { plane: at_centre, ..p }.parallax_px(&b, &moved);
        assert!(centre_err > 10.0 * err, "parallax {err} px on the plane chosen, {centre_err} px on the centre's");
        // Wholly in view, the depths are the box's own, about its centre.
        let inside = unit_box_at(DVec3::new(60.0, 2.0, 1.0), DVec3::splat(3.0));
        let (lo, hi) = c.visible_depths(&inside, FRUSTUM_MARGIN).unwrap();
        assert!((lo - 57.0).abs() < 1e-9 && (hi - 63.0).abs() < 1e-9);
        assert_eq!(c.visible_depths(&unit_box_at(DVec3::new(-50.0, 0.0, 0.0), DVec3::splat(3.0)), FRUSTUM_MARGIN), None, "behind the eye");
    }

    /// A building half out of view at the left edge, the view turning
    /// left: the plan for the turn holds what the turned view will see of
    /// it (the plan for now alone is uncovered by the turn), within twice
    /// the widened frustum, and still faces the camera of now.
    #[test]
    fn a_plan_for_a_turn_holds_what_the_turned_view_sees() {
        let b = unit_box_at(DVec3::new(60.0, 60.0, 5.0), DVec3::new(10.0, 10.0, 5.0));
        let (now, turned) = (cam("0,0,2,0,0"), cam("0,0,2,30,0"));
        let res = Resolution::default();
        let plain = ImpostorPlane::plan(&b, &now, &res).unwrap();
        let planned = ImpostorPlane::plan_turning(&b, &now, Some(&turned), &res).unwrap();
        assert!(!plain.staleness(&b, &turned).covered, "the turn uncovers the plan of now");
        assert!(planned.staleness(&b, &turned).covered && planned.staleness(&b, &now).covered);
        assert!(planned.width > plain.width && planned.width < 3 * now.width);
        assert_eq!(planned.plane.n, plain.plane.n);
    }

    /// A building around the eye, filling the view, the view turning
    /// left: the plan for the turn reaches into what the turned view sees
    /// (its quad is wider, towards the turn), within twice the widened
    /// frustum; a turn too far to meet the plane keeps the frustum of now.
    #[test]
    fn a_plan_for_a_turn_around_the_eye_reaches_towards_the_turn() {
        let b = unit_box_at(DVec3::new(15.0, 0.0, 5.0), DVec3::new(14.0, 40.0, 5.0));
        let (now, turned) = (cam("0,0,2,0,0"), cam("0,0,2,30,0"));
        let res = Resolution::default();
        let plain = ImpostorPlane::plan(&b, &now, &res).unwrap();
        let planned = ImpostorPlane::plan_turning(&b, &now, Some(&turned), &res).unwrap();
        let span = |p: &ImpostorPlane| p.rect.hi[0] - p.rect.lo[0];
        assert!(span(&planned) > 1.5 * span(&plain) && span(&planned) < 2.01 * span(&plain), "{} against {}", span(&planned), span(&plain));
        assert!((planned.rect.hi[0] - plain.rect.hi[0]).abs() < 0.01 * span(&plain), "it grows only towards the turn (left)");
        assert!(planned.rect.lo[0] < plain.rect.lo[0]);
        let away = ImpostorPlane::plan_turning(&b, &now, Some(&cam("0,0,2,120,0")), &res).unwrap();
        assert_eq!(away.rect, plain.rect);
    }

    /// Eq. 3 solved for the error: a sideways move of f metres shows a bar of
    /// depth d behind a plane at distance z with error k f d / (z (z - d)).
    #[test]
    fn sideways_motion_matches_equation_3() {
        let (z, d, f) = (100.0, 5.0, 2.0);
        // A thin box from depth z - d to z + d: the plane through its centre
        // sits at z, and its nearest corner is d in front of the plane.
        let b = Aabb::new(DVec3::new(z - d, -0.001, -0.001), DVec3::new(z + d, 0.001, 0.001));
        let c0 = cam("0,0,0,0,0");
        let p = ImpostorPlane::plan(&b, &c0, &Resolution::default()).unwrap();
        let c1 = cam(&format!("0,{f},0,0,0"));
        let k = c0.focal_px();
        let expected = k * f * d / (z * (z - d));
        let got = p.parallax_px(&b, &c1);
        assert!((got - expected).abs() / expected < 0.01, "got {got}, eq. 3 says {expected}");
    }

    #[test]
    fn the_ground_under_the_eye_gets_a_view_aligned_plane() {
        let tile = Aabb::new(DVec3::new(-80.0, -80.0, -3.0), DVec3::new(80.0, 80.0, 4.0));
        let c = cam("0,0,1.7,30,-5");
        let p = ImpostorPlane::plan(&tile, &c, &Resolution::default()).unwrap();
        let n = (p.corners[1] - p.corners[0]).cross(p.corners[3] - p.corners[0]).normalize();
        assert!(n.dot(c.forward).abs() > 0.999999);
        // It covers the frustum with the margin: about 1.15 x the viewport.
        assert!(p.width >= 1024 && p.width <= 1200 && p.height >= 768 && p.height <= 900, "{}x{}", p.width, p.height);
        let s = p.staleness(&tile, &c);
        assert!(s.covered && s.parallax_px < 1e-6, "{s:?}");
        // Turning a little stays covered; turning a lot does not.
        assert!(p.staleness(&tile, &cam("0,0,1.7,33,-5")).covered);
        assert!(!p.staleness(&tile, &cam("0,0,1.7,60,-5")).covered);
        // Turning in place has no parallax.
        assert!(p.parallax_px(&tile, &cam("0,0,1.7,33,-4")) < 1e-6);
        // Walking forward does.
        assert!(p.parallax_px(&tile, &cam("2,1,1.7,30,-5")) > 1.0);
    }

    #[test]
    fn objects_behind_the_camera_have_no_impostor() {
        let b = unit_box_at(DVec3::new(-100.0, 0.0, 0.0), DVec3::splat(2.0));
        assert!(ImpostorPlane::plan(&b, &cam("0,0,0,0,0"), &Resolution::default()).is_none());
    }

    #[test]
    fn resolution_follows_the_footprint_and_respects_limits() {
        let b = unit_box_at(DVec3::new(50.0, 0.0, 0.0), DVec3::new(1.0, 5.0, 5.0));
        let c = cam("0,0,0,0,0");
        let near = ImpostorPlane::plan(&b, &c, &Resolution::default()).unwrap();
        let b2 = unit_box_at(DVec3::new(200.0, 0.0, 0.0), DVec3::new(1.0, 5.0, 5.0));
        let far = ImpostorPlane::plan(&b2, &c, &Resolution::default()).unwrap();
        let e = 2 * EDGE_TEXELS;
        let ratio = (near.width - e) as f64 / (far.width - e) as f64;
        assert!((ratio - 4.0).abs() < 0.3, "{} vs {}", near.width, far.width);
        let tiny = Resolution { max_side: 16, max_texels: 100 };
        let p = ImpostorPlane::plan(&b, &c, &tiny).unwrap();
        assert!(p.width <= 16 && p.height <= 16 && p.width * p.height <= 100, "{}x{}", p.width, p.height);
        assert!(p.texel_px > 1);
    }

    #[test]
    fn texels_are_the_render_cameras_pixels() {
        let b = unit_box_at(DVec3::new(60.0, 7.0, -3.0), DVec3::new(2.0, 3.0, 4.0));
        let c = cam("0,0,0,10,5");
        let p = ImpostorPlane::plan(&b, &c, &Resolution::default()).unwrap();
        for (i, j) in [(0, 0), (3, 7), (p.width - 1, p.height - 1)] {
            let (x, y) = p.pixel(i, j);
            let d = p.sample(i, j, 0.25, 0.75);
            let r = c.ray_dir(x as f64 + 0.25, y as f64 + 0.75);
            assert!((d - r).length() < 1e-12);
            // And the plane point of that texel lies on that ray.
            let q = p.point((i as f64 + 0.25) / p.width as f64, (j as f64 + 0.75) / p.height as f64) - c.eye;
            assert!(q.normalize().dot(r.normalize()) > 1.0 - 1e-12);
        }
    }

    #[test]
    fn moving_closer_magnifies_until_the_impostor_is_due() {
        let b = unit_box_at(DVec3::new(400.0, 0.0, 0.0), DVec3::new(0.01, 5.0, 5.0));
        let p = ImpostorPlane::plan(&b, &cam("0,0,0,0,0"), &Resolution::default()).unwrap();
        let s = p.staleness(&b, &cam("200,0,0,0,0"));
        assert!(s.parallax_px < 1.0 && s.magnification > 1.9, "{s:?}");
        assert!(s.error_px().is_infinite());
    }
}
