//! The penumbra limit map (sec. 6.4.1): soft sun shadows from a shadow map
//! that stores two depths per light-space ray, `c`, the depth of the
//! active occluder, and `p`, the signed depth at which the penumbra
//! begins. Inside the penumbra the visible fraction of the light is a
//! function of `s = (c - p) / (c - z)` alone: the paper's
//! `L(z) = 0.5 + 0.5 s` for a light that is uniform across the edge, and
//! for the round sun the area of the part of its disk on the lit side of
//! an edge at `s` radii from its centre ([`disk_fraction`]). Either is
//! exact for a half-infinite plane occluder under a distant light, because
//! `p - c` is the ray's signed distance to the occluder's edge divided by
//! the tangent of the light's angular radius.
//!
//! A map is built in software in two passes: one Embree ray per texel from
//! above the scene along the light gives the depth of the first surface;
//! then each texel takes, of the nearby texels that lie in front of it,
//! the one whose shadow reaches it first (its outer penumbra), or keeps
//! its own surface as the occluder, with the distance to where that
//! surface ends (its inner penumbra). A texel in a gap also keeps the
//! first occluder on the gap's other side (its [`Limits`]' second pair).
//! Lookups interpolate `c` and `p`
//! across texels that share an occluder, so straight shadow edges stay
//! sharp however coarse the map; elsewhere they blend the visible
//! fractions of the four nearest texels.

use super::embree::Bvh;
use glam::{DVec2, DVec3};
use trompe_core::geometry::Aabb;

/// A surface counts as ending where the depth beyond it grows faster
/// than this per metre sideways (a face closer to parallel with the light
/// than about 76 degrees is an edge, not the same surface).
const EDGE_SLOPE: f64 = 4.0;

/// Visible fraction of a uniform disk whose centre lies `s` radii on the
/// lit side of a straight edge (negative: the occluded side).
pub fn disk_fraction(s: f64) -> f64 {
    let s = s.clamp(-1.0, 1.0);
    0.5 + (s * (1.0 - s * s).sqrt() + s.asin()) / std::f64::consts::PI
}

/// The light's orthographic frame: unit `sun` towards the light, `u` and
/// `v` across it, and depth measured along the light from a plane above
/// everything in `bounds`.
#[derive(Clone, Copy, Debug)]
pub struct LightFrame {
    pub sun: DVec3,
    pub u: DVec3,
    pub v: DVec3,
    /// `sun . x` of the plane depths start from.
    top: f64,
    /// Tangent of the light's angular radius.
    pub tan_radius: f64,
}

impl LightFrame {
    /// A light along unit `sun` of angular diameter `diameter_deg` (0.53
    /// for the sun) over the scene in `bounds`.
    pub fn new(sun: DVec3, diameter_deg: f64, bounds: &Aabb) -> LightFrame {
        let sun = sun.normalize();
        let side = if sun.z.abs() > 0.999 { DVec3::X } else { DVec3::Z.cross(sun).normalize() };
        let v = sun.cross(side);
        let top = bounds.corners().iter().map(|c| c.dot(sun)).fold(f64::NEG_INFINITY, f64::max) + 1.0;
        LightFrame { sun, u: side, v, top, tan_radius: (0.5 * diameter_deg).to_radians().tan() }
    }

    /// Light-space (u, v, depth) of a point.
    pub fn project(&self, p: DVec3) -> DVec3 {
        DVec3::new(p.dot(self.u), p.dot(self.v), self.top - p.dot(self.sun))
    }

    /// The (u, v) rectangle that a box covers in light space.
    pub fn footprint(&self, b: &Aabb) -> ([f64; 2], [f64; 2]) {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in b.corners() {
            let q = self.project(c);
            lo = [lo[0].min(q.x), lo[1].min(q.y)];
            hi = [hi[0].max(q.x), hi[1].max(q.y)];
        }
        (lo, hi)
    }
}

/// Texel `(i, j)` of a map has its centre at `(u0 + (i + 0.5) texel,
/// v0 + (j + 0.5) texel)` in light space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    pub u0: f64,
    pub v0: f64,
    pub texel: f64,
    pub nu: usize,
    pub nv: usize,
}

impl Window {
    /// The window of `texel`-sized texels on the lattice through the
    /// light-space origin that covers `lo`..`hi`, so that maps of
    /// neighbouring regions share texel centres.
    pub fn covering(lo: [f64; 2], hi: [f64; 2], texel: f64) -> Window {
        let (i0, j0) = ((lo[0] / texel).floor(), (lo[1] / texel).floor());
        let (i1, j1) = ((hi[0] / texel).ceil(), (hi[1] / texel).ceil());
        Window { u0: i0 * texel, v0: j0 * texel, texel, nu: (i1 - i0).max(1.0) as usize, nv: (j1 - j0).max(1.0) as usize }
    }

    fn grown(&self, margin: usize) -> Window {
        let m = margin as f64 * self.texel;
        Window { u0: self.u0 - m, v0: self.v0 - m, texel: self.texel, nu: self.nu + 2 * margin, nv: self.nv + 2 * margin }
    }
}

/// Limits of one light-space ray: the paper's `c` and `p`, and a second
/// pair for an occluder on the far side of a gap (the two edges of a
/// slit between leaves each hide part of the disk; the penumbra limit
/// map's one pair would let the whole gap shine).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub c: f32,
    pub p: f32,
    pub c2: f32,
    pub p2: f32,
}

impl Limits {
    const NONE: Limits = Limits { c: f32::INFINITY, p: f32::INFINITY, c2: f32::INFINITY, p2: f32::INFINITY };

    /// The visible fraction at depth `z` (slit: both edges hide their
    /// part of the disk).
    fn fraction(&self, z: f64, bias: f64) -> f64 {
        let one = |c: f32, p: f32| {
            let (c, p) = (c as f64, p as f64);
            if !(z > c + bias) {
                return 1.0; // in front of the occluder, on it, or no occluder
            }
            disk_fraction((c - p) / (c - z))
        };
        (one(self.c, self.p) + one(self.c2, self.p2) - 1.0).max(0.0)
    }
}

/// One region's penumbra limit map.
#[derive(Clone, Debug)]
pub struct PenumbraLimitMap {
    pub frame: LightFrame,
    pub window: Window,
    /// Per texel, row by row (`j * nu + i`); `c` is infinite where the
    /// ray meets nothing.
    limits: Vec<Limits>,
}

impl PenumbraLimitMap {
    /// The map over `window`, traced against `bvh`; shadows are found up
    /// to `reach` metres of depth behind their occluder (beyond it an
    /// inner penumbra that has not begun counts as umbra).
    pub fn build(bvh: &Bvh, frame: &LightFrame, window: Window, reach: f64) -> PenumbraLimitMap {
        let h = window.texel;
        let margin = ((frame.tan_radius * reach / h).ceil() as usize + 1).min(32);
        let outer = window.grown(margin);
        let dir = (-frame.sun).as_vec3();
        let mut depth = vec![f32::INFINITY; outer.nu * outer.nv];
        // Sequential, as is every build done on first need: maps are made
        // inside a OnceLock, often from a rayon task, and a parallel build
        // there could steal a task that waits on that very lock.
        depth.chunks_mut(outer.nu).enumerate().for_each(|(j, row)| {
            let v = outer.v0 + (j as f64 + 0.5) * h;
            for (i, d) in row.iter_mut().enumerate() {
                let u = outer.u0 + (i as f64 + 0.5) * h;
                let o = frame.u * u + frame.v * v + frame.sun * frame.top;
                if let Some(hit) = bvh.trace(o.as_vec3(), dir, 0.0, f32::INFINITY) {
                    *d = hit.t;
                }
            }
        });
        let limits = Neighbourhood::new(margin, h, frame.tan_radius).limits(&depth, outer.nu, &window, true);
        PenumbraLimitMap { frame: *frame, window, limits }
    }

    /// The limits of texel `(i, j)`.
    pub fn texel(&self, i: usize, j: usize) -> Limits {
        self.limits[j * self.window.nu + i]
    }

    /// Fraction of the light seen from `x` (a point lifted a little off
    /// its surface towards the light), with depths within `bias` of the
    /// occluder counted as on it.
    pub fn visible(&self, x: DVec3, bias: f64) -> f64 {
        self.visible_on(x, DVec2::ZERO, bias)
    }

    /// [`PenumbraLimitMap::visible`] for a receiver on a surface whose
    /// depth along the light grows by `gradient` per metre of light-space
    /// (u, v) (receiver-plane depth bias): where the nearest texels stand
    /// for different surfaces and are blended, each is compared with the
    /// receiver's surface where that texel's ray meets it, not with the
    /// receiver's own depth. A surface at a grazing angle to the light
    /// spans many metres of depth within one texel; without this it
    /// shadows itself (acne).
    pub fn visible_on(&self, x: DVec3, gradient: DVec2, bias: f64) -> f64 {
        let w = &self.window;
        let q = self.frame.project(x);
        let fi = ((q.x - w.u0) / w.texel - 0.5).clamp(0.0, (w.nu - 1) as f64);
        let fj = ((q.y - w.v0) / w.texel - 0.5).clamp(0.0, (w.nv - 1) as f64);
        let (i0, j0) = ((fi as usize).min(w.nu.saturating_sub(2)), (fj as usize).min(w.nv.saturating_sub(2)));
        let (i1, j1) = ((i0 + 1).min(w.nu - 1), (j0 + 1).min(w.nv - 1));
        let (tx, ty) = (fi - i0 as f64, fj - j0 as f64);
        let texels = [self.texel(i0, j0), self.texel(i1, j0), self.texel(i0, j1), self.texel(i1, j1)];
        let weights = [(1.0 - tx) * (1.0 - ty), tx * (1.0 - ty), (1.0 - tx) * ty, tx * ty];
        let agree = |f: fn(&Limits) -> f32| {
            let (lo, hi) = texels.iter().map(f).fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), c| (lo.min(c), hi.max(c)));
            lo == hi || (hi - lo) as f64 <= EDGE_SLOPE * w.texel
        };
        if agree(|t| t.c) && agree(|t| t.c2) {
            // One occluder (or pair) under all four: its edge distance,
            // and so p, is linear across them.
            let mix = |f: fn(&Limits) -> f32| {
                let v: f64 = texels.iter().zip(weights).map(|(t, w)| w * f(t) as f64).sum();
                if v.is_finite() {
                    v as f32
                } else {
                    f32::INFINITY
                }
            };
            let l = Limits { c: mix(|t| t.c), p: mix(|t| t.p), c2: mix(|t| t.c2), p2: mix(|t| t.p2) };
            return l.fraction(q.z, bias);
        }
        let centre = |i: usize, j: usize| DVec2::new(w.u0 + (i as f64 + 0.5) * w.texel - q.x, w.v0 + (j as f64 + 0.5) * w.texel - q.y);
        let offsets = [centre(i0, j0), centre(i1, j0), centre(i0, j1), centre(i1, j1)];
        texels.iter().zip(weights).zip(offsets).map(|((t, w), d)| w * t.fraction(q.z + gradient.dot(d), bias)).sum()
    }
}

/// A texel's neighbours within `r` texels, nearest first, for the second
/// pass of a map's build. Each search over them is a minimum, so it stops
/// where no farther neighbour could beat what it has found: a shadow
/// starts `(d - h/2) / tan` behind its occluder, and no occluder in the
/// square lies nearer than the square's least depth. Equal candidates go
/// to the one first in row order, as an exhaustive scan would pick.
struct Neighbourhood {
    r: usize,
    h: f64,
    inv_tan: f64,
    /// (di, dj, distance in metres, row-order index), by distance then index.
    offsets: Vec<(isize, isize, f64, usize)>,
}

impl Neighbourhood {
    fn new(r: usize, h: f64, tan_radius: f64) -> Neighbourhood {
        let ri = r as isize;
        let side = 2 * ri + 1;
        let mut offsets: Vec<_> = (-ri..=ri)
            .flat_map(|dj| (-ri..=ri).map(move |di| (di, dj)))
            .filter(|o| *o != (0, 0))
            .map(|(di, dj)| (di, dj, ((di * di + dj * dj) as f64).sqrt() * h, ((dj + ri) * side + di + ri) as usize))
            .collect();
        offsets.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.3.cmp(&b.3)));
        Neighbourhood { r, h, inv_tan: 1.0 / tan_radius, offsets }
    }

    /// The limits of every texel of `window`, from the first surface's
    /// depth on each ray of `window` grown by `r` (rows of `outer_nu`).
    /// Without `prune`, every search scans the whole square.
    fn limits(&self, depth: &[f32], outer_nu: usize, window: &Window, prune: bool) -> Vec<Limits> {
        let (nu, nv, r) = (window.nu, window.nv, self.r);
        // The least depth of each texel's square, and its greatest finite one.
        let least = square_fold(depth, outer_nu, window, r, f32::INFINITY, f32::min);
        let finite: Vec<f32> = depth.iter().map(|&d| if d.is_finite() { d } else { f32::NEG_INFINITY }).collect();
        let deepest = square_fold(&finite, outer_nu, window, r, f32::NEG_INFINITY, f32::max);
        let mut limits = vec![Limits::NONE; nu * nv];
        for (k, out) in limits.iter_mut().enumerate() {
            let (i, j) = (k % nu, k / nu);
            let at = |di: isize, dj: isize| depth[(j + r).wrapping_add_signed(dj) * outer_nu + (i + r).wrapping_add_signed(di)] as f64;
            let floor = if prune { least[k] as f64 } else { f64::NEG_INFINITY };
            *out = self.texel(at, floor, deepest[k] as f64);
        }
        limits
    }

    /// One texel's limits: `at` gives the depth at an offset, `floor` is
    /// at most every depth of the square, `deepest` its deepest finite one.
    fn texel(&self, at: impl Fn(isize, isize) -> f64, floor: f64, deepest: f64) -> Limits {
        let own = at(0, 0);
        if !own.is_finite() {
            return Limits::NONE;
        }
        let (h, inv_tan) = (self.h, self.inv_tan);
        // Where the shadow of the nearer surface at an offset begins on
        // this ray: the edge is half a texel short of that surface's
        // texel centre; and the earliest such start could be, that far out.
        let start = |di: isize, dj: isize, d: f64| {
            let other = at(di, dj);
            (other < own).then_some((other + (d - 0.5 * h) * inv_tan, other))
        };
        let bound = |d: f64| floor + (d - 0.5 * h) * inv_tan;
        // Outer penumbra: the nearer surface whose shadow reaches this ray
        // first, if before its own surface...
        // (An equal start does not displace its own surface: index 0.)
        let (mut best, mut best_c, mut best_at) = ((own, 0), f64::INFINITY, (0, 0));
        for &(di, dj, d, idx) in &self.offsets {
            if bound(d) > best.0 {
                break;
            }
            if let Some((z, c)) = start(di, dj, d) {
                if (z, idx) < best {
                    (best, best_c, best_at) = ((z, idx), c, (di, dj));
                }
            }
        }
        if best_c.is_finite() {
            // ...and the first on the other side of the gap.
            let (bi, bj) = best_at;
            let (mut facing, mut facing_c) = ((f64::INFINITY, usize::MAX), f64::INFINITY);
            for &(di, dj, d, idx) in self.offsets.iter().filter(|(di, dj, ..)| di * bi + dj * bj < 0) {
                if bound(d) > facing.0 {
                    break;
                }
                if let Some((z, c)) = start(di, dj, d) {
                    if (z, idx) < facing {
                        (facing, facing_c) = ((z, idx), c);
                    }
                }
            }
            return Limits { c: best_c as f32, p: best.0 as f32, c2: facing_c as f32, p2: facing.0 as f32 };
        }
        // Inner penumbra: its own surface is the occluder, up to the
        // nearest texel beyond where that surface ends that meets the
        // deepest surface around (the receiver: a texel that meets a lower
        // leaf of the same crown is still shade).
        let reach = self.r as f64 * h;
        let ends = self.offsets.iter().take_while(|o| o.2 - 0.5 * h < reach).find(|&&(di, dj, d, _)| {
            let other = at(di, dj);
            other - own > EDGE_SLOPE * d && other > deepest - EDGE_SLOPE * reach
        });
        let inner = ends.map_or(reach, |&(.., d, _)| reach.min(d - 0.5 * h));
        Limits { c: own as f32, p: (own - inner * inv_tan) as f32, ..Limits::NONE }
    }
}

/// `fold` of `values` over the `(2r + 1)`-texel square around each texel
/// of `window`, from the values of that window grown by `r` on every side
/// (rows of `outer_nu`), row pass then column pass.
fn square_fold(values: &[f32], outer_nu: usize, window: &Window, r: usize, init: f32, fold: fn(f32, f32) -> f32) -> Vec<f32> {
    let (nu, nv) = (window.nu, window.nv);
    let mut rows = vec![init; nu * (nv + 2 * r)];
    for (row, out) in values.chunks(outer_nu).zip(rows.chunks_mut(nu)) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = row[i..=i + 2 * r].iter().copied().fold(init, fold);
        }
    }
    (0..nu * nv).map(|k| (0..=2 * r).map(|dj| rows[(k / nu + dj) * nu + k % nu]).fold(init, &fold)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embree::{BuildQuality, Device};
    use trompe_core::geometry::{Material, Mesh};

    /// The unit vector towards a light at this elevation and azimuth.
    fn sun_at(elevation_deg: f64, azimuth_deg: f64) -> DVec3 {
        let (e, a) = (elevation_deg.to_radians(), azimuth_deg.to_radians());
        DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    }

    fn quad(m: &mut Mesh, corners: [DVec3; 4]) {
        m.push_quad(corners.map(|c| c.as_vec3()), Material::Roof);
    }

    /// The lit fraction of a unit disk whose centre lies `s` radii on the
    /// lit side of a straight edge, by midpoint quadrature of the disk's
    /// chord lengths: an oracle that shares no formula with
    /// [`disk_fraction`].
    fn disk_fraction_by_quadrature(s: f64) -> f64 {
        let n = 100_000;
        let (lo, hi) = (-1.0, s.clamp(-1.0, 1.0));
        let h = (hi - lo) / n as f64;
        let chords: f64 = (0..n).map(|k| lo + (k as f64 + 0.5) * h).map(|x| 2.0 * (1.0 - x * x).max(0.0).sqrt()).sum();
        chords * h / std::f64::consts::PI
    }

    #[test]
    fn the_disk_fraction_runs_from_dark_to_lit() {
        assert_eq!(disk_fraction(-1.0), 0.0);
        assert_eq!(disk_fraction(-3.0), 0.0);
        assert!((disk_fraction(0.0) - 0.5).abs() < 1e-12);
        assert!((disk_fraction(1.0) - 1.0).abs() < 1e-12);
        assert!((disk_fraction(3.0) - 1.0).abs() < 1e-12);
        assert!((disk_fraction(0.3) + disk_fraction(-0.3) - 1.0).abs() < 1e-12);
    }

    /// The round sun's profile, not the paper's uniform-edge line
    /// 0.5 + 0.5 s: a quarter of a radius into the disk already shows
    /// 0.6575 of it, half a radius 0.8045 (the line gives 0.625 and 0.75).
    #[test]
    fn the_disk_fraction_is_the_area_of_a_circular_segment() {
        for (s, want) in [(0.25, 0.657_481), (0.5, 0.804_499), (-0.5, 0.195_501), (0.9, 0.981_307)] {
            assert!((disk_fraction(s) - want).abs() < 1e-6, "s = {s}: {} against {want}", disk_fraction(s));
        }
        let worst =
            (-60..=60).map(|k| k as f64 / 50.0).map(|s| (disk_fraction(s) - disk_fraction_by_quadrature(s)).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-6, "worst difference from quadrature {worst}");
    }

    /// A half-infinite plane perpendicular to the light, over a receiver
    /// plane perpendicular to it further along: at every texel centre the
    /// map gives the visible fraction of the disk exactly (its analytic
    /// value from the edge's distance and the two depths).
    #[test]
    fn a_half_plane_shadow_is_exact() {
        let dev = Device::new().unwrap();
        let sun = sun_at(50.0, 30.0);
        let bounds = Aabb::new(DVec3::splat(-200.0), DVec3::splat(200.0));
        // A 3 degree light, as in the paper's figure 15, so the penumbra
        // spans many texels.
        let frame = LightFrame::new(sun, 3.0, &bounds);
        let (u, v, s) = (frame.u, frame.v, frame.sun);
        // The occluder: every u < 0 at depth 20 m; the receiver at 60 m.
        let (c0, z0): (f64, f64) = (20.0, 60.0);
        let (cd, zd) = (frame.top - c0, frame.top - z0);
        let mut m = Mesh::default();
        let big = 150.0;
        quad(&mut m, [u * -big - v * big, u * 0.0 - v * big, v * big, u * -big + v * big].map(|p| p + s * cd));
        quad(&mut m, [-u * big - v * big, u * big - v * big, u * big + v * big, -u * big + v * big].map(|p| p + s * zd));
        let bvh = dev.build([&m], BuildQuality::High).unwrap();
        let h = 0.05;
        let window = Window::covering([-8.0, -2.0], [8.0, 2.0], h);
        let map = PenumbraLimitMap::build(&bvh, &frame, window, 80.0);
        let mut worst: f64 = 0.0;
        let mut penumbra = 0;
        let vc = window.v0 + (window.nv / 2) as f64 * h + 0.5 * h;
        for i in 0..window.nu {
            // The receiver point on this texel's ray, 40 m behind the
            // occluder's plane and `uc` beside its edge.
            let uc = window.u0 + (i as f64 + 0.5) * h;
            let x = u * uc + v * vc + s * zd;
            let want = disk_fraction_by_quadrature(uc / ((z0 - c0).abs() * frame.tan_radius));
            let got = map.visible(x, 0.01);
            if want > 0.0 && want < 1.0 {
                penumbra += 1;
            }
            worst = worst.max((got - want).abs());
        }
        assert!(penumbra > 40, "the penumbra spans {penumbra} texels");
        assert!(worst < 1e-4, "worst error {worst}");
    }
    /// The second pass by its definition: every search scans the whole
    /// square in row order, keeping the first of equal candidates.
    fn limits_by_scan(depth: &[f32], outer_nu: usize, window: &Window, r: usize, tan_radius: f64) -> Vec<Limits> {
        let (h, ri, inv_tan) = (window.texel, r as isize, 1.0 / tan_radius);
        let square = || (-ri..=ri).flat_map(move |dj| (-ri..=ri).map(move |di| (di, dj))).filter(|o| *o != (0, 0));
        let dist = |di: isize, dj: isize| ((di * di + dj * dj) as f64).sqrt() * h;
        let mut out = vec![Limits::NONE; window.nu * window.nv];
        for j in 0..window.nv {
            for i in 0..window.nu {
                let at = |di: isize, dj: isize| depth[(j as isize + ri + dj) as usize * outer_nu + (i as isize + ri + di) as usize] as f64;
                let own = at(0, 0);
                if !own.is_finite() {
                    continue;
                }
                let start = |di, dj| (at(di, dj) < own).then(|| (at(di, dj) + (dist(di, dj) - 0.5 * h) * inv_tan, at(di, dj)));
                let first = |side: &dyn Fn(isize, isize) -> bool| {
                    let mut best = (f64::INFINITY, f64::INFINITY, (0, 0));
                    for (di, dj) in square().filter(|&(di, dj)| side(di, dj)) {
                        if let Some((z, c)) = start(di, dj).filter(|s| s.0 < best.0) {
                            best = (z, c, (di, dj));
                        }
                    }
                    best
                };
                let best = first(&|_, _| true);
                out[j * window.nu + i] = if best.0 < own {
                    let (bi, bj) = best.2;
                    let facing = first(&|di, dj| di * bi + dj * bj < 0);
                    Limits { c: best.1 as f32, p: best.0 as f32, c2: facing.1 as f32, p2: facing.0 as f32 }
                } else {
                    let deepest = square().map(|(di, dj)| at(di, dj)).filter(|d| d.is_finite()).fold(own, f64::max);
                    let reach = r as f64 * h;
                    let edge = |(di, dj): (isize, isize)| {
                        let d = dist(di, dj);
                        (at(di, dj) - own > EDGE_SLOPE * d && at(di, dj) > deepest - EDGE_SLOPE * reach).then_some(d - 0.5 * h)
                    };
                    let inner = square().filter_map(edge).fold(reach, f64::min);
                    Limits { c: own as f32, p: (own - inner * inv_tan) as f32, ..Limits::NONE }
                };
            }
        }
        out
    }

    /// The pruned searches find exactly what scanning the whole square
    /// finds, on depths with sky gaps, cliffs, thin slits and many exact
    /// ties (depths on a coarse grid), at several reaches.
    #[test]
    fn the_pruned_second_pass_equals_the_exhaustive_scan() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (r, tan_radius, h) in [(1, 0.00465, 0.05), (4, 0.00465, 0.05), (9, 0.0262, 0.1), (16, 0.00465, 0.4)] {
            let window = Window { u0: 0.0, v0: 0.0, texel: h, nu: 37, nv: 29 };
            let outer = window.grown(r);
            let depth: Vec<f32> = (0..outer.nu * outer.nv)
                .map(|_| match rng.gen_range(0..10) {
                    0 => f32::INFINITY,
                    1..=3 => 40.0,
                    4..=6 => 40.0 - rng.gen_range(0..8) as f32 * 2.5,
                    _ => rng.gen_range(0.0..40.0),
                })
                .collect();
            let n = Neighbourhood::new(r, h, tan_radius);
            let want = limits_by_scan(&depth, outer.nu, &window, r, tan_radius);
            assert_eq!(n.limits(&depth, outer.nu, &window, false), want, "unpruned, r = {r}");
            assert_eq!(n.limits(&depth, outer.nu, &window, true), want, "pruned, r = {r}");
        }
    }
}
