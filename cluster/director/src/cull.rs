//! Occlusion culling (sec. 5.4, "Culling"): which of a view's objects the
//! terrain, or a large building, certainly hides, so the director makes no
//! jobs for them.
//!
//! An [`Occlusion`] is an angular horizon around the eye, built per view
//! from solid columns: terrain squares up to their lowest sample
//! ([`trompe_core::terrain::Column`], read from the preprocessed quadtree) and
//! the largest square inside each building's footprint up to its eaves.
//! For each of [`BINS`] azimuth sectors and each range ring it keeps the
//! steepest elevation (as a tangent) below which every line of sight in the
//! sector passes under some column nearer than the ring: such a line meets
//! the column's surface, as the eye is above the ground. An object is
//! hidden when, over every sector its box spans, its steepest line of sight
//! stays below the horizon of the columns nearer than its nearest point.
//! Only lines certainly blocked count, so culling is conservative: what any
//! ray from the eye could reach is never culled.

use glam::{DVec2, DVec3};
use std::f64::consts::TAU;
use trompe_core::geometry::Aabb;
use trompe_core::scene::{NodeKind, Scene};
use trompe_core::terrain::Column;

/// Azimuth sectors around the eye.
pub const BINS: usize = 1024;
/// Terrain columns are at most this wide seen from the eye (radians):
/// measured on the campus, about 2700 columns a view, the horizon built in
/// 1.3 ms, hiding as many objects as columns a third as wide (which take
/// six times as long); twice as wide misses hills' tops.
pub const COLUMN_ANGLE: f64 = 0.15;
/// Range rings: ring k ends `RING_0_M * RING_RATIO^k` metres from the eye.
const RING_0_M: f64 = 1.0;
const RING_RATIO: f64 = 1.2;
const RINGS: usize = 60;
/// Buildings whose inner square is smaller than this a side are not used
/// as occluders.
const MIN_BUILDING_SQUARE_M: f64 = 4.0;
/// Slack on the tangent comparison, for rounding in the ray caster.
const MARGIN: f64 = 1e-4;

/// The horizon of one eye.
pub struct Occlusion {
    eye: DVec3,
    /// `tan[bin * RINGS + ring]`: the blocked tangent for lines of sight in
    /// `bin` that reach past ring `ring`, after `finish` (a running maximum
    /// over nearer rings).
    tan: Vec<f64>,
}

fn ring_end(k: usize) -> f64 {
    RING_0_M * RING_RATIO.powi(k as i32)
}

/// The azimuth span of a rectangle seen from `eye` (outside it), as
/// (first angle, last angle) with first <= last, in radians from +x,
/// first in [0, 2π).
fn span(eye: DVec2, lo: DVec2, hi: DVec2) -> (f64, f64) {
    let c = 0.5 * (lo + hi) - eye;
    let mid = c.y.atan2(c.x);
    let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in [lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)] {
        let q = p - eye;
        let mut d = q.y.atan2(q.x) - mid;
        d -= TAU * (d / TAU).round();
        a = a.min(d);
        b = b.max(d);
    }
    let first = (mid + a).rem_euclid(TAU);
    (first, first + (b - a))
}

/// Nearest and furthest horizontal distance from `eye` to a rectangle.
fn ranges(eye: DVec2, lo: DVec2, hi: DVec2) -> (f64, f64) {
    let near = eye.clamp(lo, hi).distance(eye);
    let far = [lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)].iter().map(|p| p.distance(eye)).fold(0.0, f64::max);
    (near, far)
}

impl Occlusion {
    /// The horizon of `eye` over `scene`, or `None` when the scene has no
    /// terrain quadtree or the eye is not above its ground (then nothing is
    /// certainly hidden).
    pub fn new(scene: &Scene, eye: DVec3) -> Option<Self> {
        let tree = scene.terrain_tree()?;
        if !tree.over_ground(eye) {
            return None;
        }
        let mut o = Occlusion { eye, tan: vec![f64::NEG_INFINITY; BINS * RINGS] };
        tree.columns(eye, COLUMN_ANGLE, &mut |c| o.add(c));
        for b in building_columns(scene, eye) {
            o.add(b);
        }
        o.finish();
        Some(o)
    }

    /// Adds a solid column to the horizon: in every sector it spans whole,
    /// lines of sight below its tangent pass under its top.
    fn add(&mut self, c: Column) {
        let eye = self.eye.truncate();
        let (near, far) = ranges(eye, c.lo, c.hi);
        if near <= 0.0 {
            return;
        }
        let rise = c.z_min - self.eye.z;
        // Under the top over all of [near, far]: at the far side when the
        // top is above the eye, at the near side when below.
        let tan = if rise >= 0.0 { rise / far } else { rise / near };
        let Some(ring) = (0..RINGS).find(|&k| ring_end(k) >= far) else { return };
        let (a0, a1) = span(eye, c.lo, c.hi);
        let w = TAU / BINS as f64;
        let (first, last) = ((a0 / w).ceil() as i64, (a1 / w).floor() as i64 - 1);
        for b in first..=last {
            let cell = &mut self.tan[b.rem_euclid(BINS as i64) as usize * RINGS + ring];
            *cell = cell.max(tan);
        }
    }

    fn finish(&mut self) {
        for bin in self.tan.chunks_exact_mut(RINGS) {
            for k in 1..RINGS {
                bin[k] = bin[k].max(bin[k - 1]);
            }
        }
    }

    /// Whether every line of sight from the eye into `b` is blocked.
    pub fn hides(&self, b: &Aabb) -> bool {
        let eye = self.eye.truncate();
        let (lo, hi) = (b.min.truncate(), b.max.truncate());
        let (near, far) = ranges(eye, lo, hi);
        if near <= 0.0 {
            return false;
        }
        let rise = b.max.z - self.eye.z;
        let tan = if rise >= 0.0 { rise / near } else { rise / far };
        // Columns that end before the box begins.
        let Some(ring) = (0..RINGS).rev().find(|&k| ring_end(k) <= near) else { return false };
        let (a0, a1) = span(eye, lo, hi);
        let w = TAU / BINS as f64;
        ((a0 / w).floor() as i64..=(a1 / w).floor() as i64)
            .all(|bin| self.tan[bin.rem_euclid(BINS as i64) as usize * RINGS + ring] > tan + MARGIN)
    }
}

/// Per building, the largest axis-aligned square about its footprint's
/// centroid that fits inside the footprint, solid from the ground up to its
/// lowest wall top (its eaves): walls and roof close it, and below it lies
/// the ground.
/// Buildings the eye stands in or over are left out: a line from inside
/// need not cross their walls; so are parts floating over the ground
/// (min_height), which lines of sight may pass under.
fn building_columns(scene: &Scene, eye: DVec3) -> Vec<Column> {
    let mut out = Vec::new();
    for g in scene.objects.iter().filter(|o| o.kind == NodeKind::Building) {
        if eye.truncate().clamp(g.bounds.min.truncate(), g.bounds.max.truncate()) == eye.truncate() {
            continue;
        }
        let walls: Vec<[DVec2; 2]> = g
            .children
            .iter()
            .map(|c| &scene.objects[*c as usize])
            .filter(|w| w.kind == NodeKind::Wall && w.mesh.vertices.len() == 4)
            .map(|w| [w.mesh.vertices[0].truncate().as_dvec2(), w.mesh.vertices[1].truncate().as_dvec2()])
            .collect();
        let eaves = g
            .children
            .iter()
            .map(|c| &scene.objects[*c as usize])
            .filter(|w| w.kind == NodeKind::Wall)
            .map(|w| w.bounds.max.z)
            .fold(f64::INFINITY, f64::min);
        if walls.len() < 3 || !eaves.is_finite() {
            continue;
        }
        let centre = walls.iter().map(|w| w[0]).sum::<DVec2>() / walls.len() as f64;
        // A standing building's walls reach below the lowest ground under
        // it, into their foundation; a floating part's start above it.
        let foot = g.children.iter().map(|c| &scene.objects[*c as usize]).filter(|w| w.kind == NodeKind::Wall).map(|w| w.bounds.min.z);
        let ground = walls.iter().map(|w| w[0]).chain([centre]).map(|p| scene.terrain.sample(p.x, p.y)).fold(f64::INFINITY, f64::min);
        if foot.fold(f64::NEG_INFINITY, f64::max) > ground {
            continue;
        }
        // Inside: an odd number of edges cross the ray to +x.
        let crossings = walls
            .iter()
            .filter(|[p, q]| (p.y > centre.y) != (q.y > centre.y) && centre.x < p.x + (centre.y - p.y) / (q.y - p.y) * (q.x - p.x))
            .count();
        if crossings % 2 == 0 {
            continue;
        }
        let clearance = walls
            .iter()
            .map(|[p, q]| {
                let e = *q - *p;
                let t = ((centre - *p).dot(e) / e.length_squared()).clamp(0.0, 1.0);
                centre.distance(*p + e * t)
            })
            .fold(f64::INFINITY, f64::min);
        // The circle of that radius holds the square of half side r / sqrt 2.
        let half = clearance / std::f64::consts::SQRT_2;
        if 2.0 * half < MIN_BUILDING_SQUARE_M {
            continue;
        }
        out.push(Column { lo: centre - DVec2::splat(half), hi: centre + DVec2::splat(half), z_min: eaves });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use trompe_core::scene::build::{from_source, BuildParams};
    use trompe_core::scene::source::{Building, Elevation, RoofShape, SceneSource};
    use trompe_core::scene::synthetic;
    use trompe_core::terrain::cone_in_plane;
    use trompe_render::embree::{BuildQuality, Device};

    /// A 60 m cone 150 m in radius in a 640 m square plane.
    fn hill() -> Scene {
        hill_with(0.0)
    }

    /// [`hill`], its hall's walls starting `min_height` over the ground.
    fn hill_with(min_height: f64) -> Scene {
        let h = cone_in_plane(129, 5.0, 60.0, 150.0);
        let src = SceneSource {
            name: "Hill".into(),
            origin: DVec3::ZERO,
            epsg: 0,
            latitude_deg: 40.0,
            longitude_deg: -88.0,
            elevation: Elevation { min: DVec2::new(h.min_x, h.min_y), spacing: h.spacing, nx: h.nx, ny: h.ny, heights: h.heights },
            buildings: vec![Building {
                name: "Hall".into(),
                footprint: vec![DVec2::new(-250.0, 200.0), DVec2::new(-200.0, 200.0), DVec2::new(-200.0, 240.0), DVec2::new(-250.0, 240.0)],
                holes: vec![],
                height: 20.0,
                min_height,
                roof: RoofShape::Flat,
            }],
            trees: vec![],
            ground: vec![],
            ways: vec![],
            orthophoto: None,
        };
        from_source(&src, &BuildParams { tree_variants: 1, ..Default::default() }).unwrap()
    }

    fn boxed(lo: (f64, f64, f64), hi: (f64, f64, f64)) -> Aabb {
        Aabb::new(DVec3::new(lo.0, lo.1, lo.2), DVec3::new(hi.0, hi.1, hi.2))
    }

    #[test]
    fn an_object_behind_a_hill_is_culled_and_one_peeking_over_is_not() {
        let s = hill();
        let o = Occlusion::new(&s, DVec3::new(-280.0, 0.0, 2.0)).unwrap();
        // Seen over the 60 m top 280 m away, the hill hides what is below
        // about 100 m, 200 m beyond it.
        assert!(o.hides(&boxed((200.0, -5.0, 0.0), (210.0, 5.0, 10.0))));
        assert!(o.hides(&boxed((200.0, -5.0, 0.0), (210.0, 5.0, 80.0))));
        assert!(!o.hides(&boxed((200.0, -5.0, 0.0), (210.0, 5.0, 120.0))), "a mast peeks over the top");
        assert!(!o.hides(&boxed((200.0, 400.0, 0.0), (210.0, 410.0, 10.0))), "beside the hill");
        assert!(!o.hides(&boxed((-200.0, -5.0, 0.0), (-190.0, 5.0, 10.0))), "in front of the hill");
        // From above the top, nothing behind it is hidden.
        let high = Occlusion::new(&s, DVec3::new(-280.0, 0.0, 300.0)).unwrap();
        assert!(!high.hides(&boxed((200.0, -5.0, 0.0), (210.0, 5.0, 10.0))));
        // Under the ground, no horizon at all.
        assert!(Occlusion::new(&s, DVec3::new(0.0, 0.0, 10.0)).is_none());
    }

    #[test]
    fn a_building_hides_what_is_low_behind_it() {
        let s = hill();
        let o = Occlusion::new(&s, DVec3::new(-225.0, 100.0, 2.0)).unwrap();
        assert!(o.hides(&boxed((-228.0, 300.0, 0.0), (-222.0, 305.0, 5.0))));
        assert!(!o.hides(&boxed((-228.0, 300.0, 0.0), (-222.0, 305.0, 60.0))), "taller than the hall's shadow");
        assert!(!o.hides(&boxed((-160.0, 300.0, 0.0), (-154.0, 305.0, 5.0))), "past its corner");
        // The hall itself is not hidden by its own square.
        let hall = s.objects.iter().find(|o| o.kind == NodeKind::Building).unwrap();
        assert!(!o.hides(&hall.bounds));
    }

    #[test]
    fn a_part_floating_over_the_ground_hides_nothing() {
        let behind = boxed((-228.0, 300.0, 0.0), (-222.0, 305.0, 5.0));
        let eye = DVec3::new(-225.0, 100.0, 2.0);
        assert!(Occlusion::new(&hill_with(0.0), eye).unwrap().hides(&behind), "the hall on the ground hides it");
        // The same hall from 6 m up: lines of sight pass under it.
        assert!(!Occlusion::new(&hill_with(6.0), eye).unwrap().hides(&behind), "seen under the floating part");
    }

    /// Conservative: from random eyes over the campus, no object the
    /// horizon culls has a point of its box that a ray from the eye (Embree,
    /// against the terrain tiles and every building) reaches unblocked.
    #[test]
    fn nothing_culled_is_visible_from_random_viewpoints_on_the_campus() {
        let s = synthetic::generate(&synthetic::Params::default());
        let device = Device::new().unwrap();
        let blockers = s.objects.iter().filter(|o| matches!(o.kind, NodeKind::Tile | NodeKind::Wall | NodeKind::Roof)).map(|o| &o.mesh);
        let bvh = device.build(blockers, BuildQuality::Medium).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut views, mut culled, mut rays) = (0, 0, 0);
        while views < 60 {
            let (x, y) = (rng.gen_range(-1200.0..1200.0), rng.gen_range(-1200.0..1200.0));
            let ground = s.terrain.sample(x, y);
            let eye = DVec3::new(x, y, ground + [1.7, 1.7, 5.0, 30.0][views % 4] + rng.gen_range(0.0..2.0));
            if s.objects.iter().any(|o| o.kind == NodeKind::Building && o.bounds.contains(eye)) {
                continue;
            }
            let Some(o) = Occlusion::new(&s, eye) else { continue };
            views += 1;
            for id in &s.cut {
                let b = s.objects[*id as usize].bounds;
                if !o.hides(&b) {
                    continue;
                }
                culled += 1;
                for _ in 0..40 {
                    let p =
                        DVec3::new(rng.gen_range(b.min.x..=b.max.x), rng.gen_range(b.min.y..=b.max.y), rng.gen_range(b.min.z..=b.max.z));
                    let to = p - eye;
                    let dist = to.length();
                    rays += 1;
                    let dir = (to / dist).as_vec3();
                    assert!(
                        bvh.occluded(eye.as_vec3(), dir, 0.0, (dist - 0.01) as f32),
                        "{} culled from {eye:?}, but its point {p:?} is in sight",
                        s.objects[*id as usize].name
                    );
                }
            }
        }
        assert!(culled > 500 && rays > 20_000, "{culled} objects culled over {views} views, {rays} rays");
    }
}
