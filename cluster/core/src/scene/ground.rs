//! The classified ground (sec. 5.4): which class (grass, sidewalk, road,
//! parking, water, building footprint) the terrain is at any point, evaluated
//! exactly from the source polygons and ways, so class boundaries are crisp
//! at 10 cm and antialiased by the renderer's supersampling. A bucket grid
//! keeps each lookup to the few features near the point.

use super::source::{GroundClass, SceneSource, WayEnd};
use crate::geometry::Aabb;
use glam::DVec2;

/// Side of a bucket, in metres.
const BUCKET: f64 = 16.0;

/// Buckets along each side at most: a larger scene gets larger buckets, so
/// that the map's memory is bounded whatever the extent (1024 x 1024
/// buckets, 16 km across at 16 m).
const MAX_BUCKETS_PER_SIDE: usize = 1024;

#[derive(Clone, Debug)]
enum Shape {
    /// An outer ring less its holes.
    Polygon(Vec<DVec2>, Vec<Vec<DVec2>>),
    /// A polyline of half-width `r`, rounded at its inner corners, each
    /// end round or cut flat across it (square ends are flat ones moved
    /// out by `r`).
    Way(Vec<DVec2>, f64, [bool; 2]),
}

#[derive(Clone, Debug)]
struct Feature {
    class: GroundClass,
    shape: Shape,
}

#[derive(Clone, Debug, Default)]
pub struct GroundMap {
    features: Vec<Feature>,
    min: DVec2,
    /// The side of a bucket, metres: [`BUCKET`], or more for a scene over
    /// [`MAX_BUCKETS_PER_SIDE`] of them across.
    bucket: f64,
    nx: usize,
    ny: usize,
    /// Feature indices per bucket, in painting order.
    buckets: Vec<Vec<u32>>,
}

/// Whether `p` lies inside the ring `poly` (even-odd rule).
pub fn inside(poly: &[DVec2], p: DVec2) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + n - 1) % n]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            c = !c;
        }
    }
    c
}

/// Whether `p` lies within `r` of the polyline `pts`: the union of its
/// segments' rectangles and discs of radius `r` at its inner points, and
/// at its two ends where `round` says so (else the end is cut flat across
/// the segment there).
fn near_polyline(pts: &[DVec2], r: f64, round: [bool; 2], p: DVec2) -> bool {
    let last = pts.len().saturating_sub(2);
    pts.windows(2).enumerate().any(|(k, w)| {
        let (a, b) = (w[0], w[1]);
        let ab = b - a;
        let t = if ab.length_squared() > 0.0 { (p - a).dot(ab) / ab.length_squared() } else { 0.0 };
        if (t < 0.0 && k == 0 && !round[0]) || (t > 1.0 && k == last && !round[1]) {
            return false;
        }
        (a + ab * t.clamp(0.0, 1.0)).distance_squared(p) <= r * r
    })
}

/// A way's centreline and end shapes as [`Shape::Way`] holds them: a square
/// end becomes a flat one half the width further out along its segment.
fn way_shape(points: &[DVec2], width: f64, ends: [WayEnd; 2]) -> Shape {
    let r = 0.5 * width;
    let mut pts = points.to_vec();
    pts.dedup();
    let n = pts.len();
    if n >= 2 {
        for (end, (at, from)) in [(ends[0], (0, 1)), (ends[1], (n - 1, n - 2))] {
            if end == WayEnd::Square {
                let out = (pts[at] - pts[from]).normalize_or_zero() * r;
                pts[at] += out;
            }
        }
    }
    Shape::Way(pts, r, ends.map(|e| e == WayEnd::Round))
}

impl GroundMap {
    /// Areas first, then ways, then building footprints: later features
    /// paint over earlier ones.
    pub fn new(src: &SceneSource, bounds: &Aabb) -> Self {
        let mut features: Vec<Feature> = Vec::new();
        for a in &src.ground {
            features.push(Feature { class: a.class, shape: Shape::Polygon(a.polygon.clone(), a.holes.clone()) });
        }
        for w in &src.ways {
            features.push(Feature { class: w.class, shape: way_shape(&w.points, w.width, w.ends) });
        }
        for b in &src.buildings {
            features.push(Feature { class: GroundClass::Footprint, shape: Shape::Polygon(b.footprint.clone(), b.holes.clone()) });
        }
        let min = DVec2::new(bounds.min.x, bounds.min.y);
        let size = DVec2::new(bounds.max.x - bounds.min.x, bounds.max.y - bounds.min.y);
        // Bounds that are not finite get one bucket for everything.
        let bucket = if size.is_finite() { BUCKET.max(size.max_element() / MAX_BUCKETS_PER_SIDE as f64) } else { f64::INFINITY };
        let side = |s: f64| if bucket.is_finite() { ((s / bucket).ceil() as usize).clamp(1, MAX_BUCKETS_PER_SIDE) } else { 1 };
        let (nx, ny) = (side(size.x), side(size.y));
        let mut buckets = vec![Vec::new(); nx * ny];
        for (k, f) in features.iter().enumerate() {
            let (pts, pad) = match &f.shape {
                Shape::Polygon(p, _) => (p, 0.0),
                Shape::Way(p, r, _) => (p, *r),
            };
            let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
            for p in pts {
                lo = lo.min(*p - pad);
                hi = hi.max(*p + pad);
            }
            if pts.is_empty() {
                continue;
            }
            let cell = |v: f64, m: f64, n: usize| (((v - m) / bucket).floor().max(0.0) as usize).min(n - 1);
            for j in cell(lo.y, min.y, ny)..=cell(hi.y, min.y, ny) {
                for i in cell(lo.x, min.x, nx)..=cell(hi.x, min.x, nx) {
                    buckets[j * nx + i].push(k as u32);
                }
            }
        }
        GroundMap { features, min, bucket, nx, ny, buckets }
    }

    /// The ground class at (x, y); grass where nothing else is.
    pub fn class_at(&self, x: f64, y: f64) -> GroundClass {
        if self.buckets.is_empty() {
            return GroundClass::Grass;
        }
        let i = ((x - self.min.x) / self.bucket).floor();
        let j = ((y - self.min.y) / self.bucket).floor();
        if i < 0.0 || j < 0.0 || i >= self.nx as f64 || j >= self.ny as f64 {
            return GroundClass::Grass;
        }
        let p = DVec2::new(x, y);
        let mut class = GroundClass::Grass;
        for &k in &self.buckets[j as usize * self.nx + i as usize] {
            let f = &self.features[k as usize];
            let hit = match &f.shape {
                Shape::Polygon(poly, holes) => inside(poly, p) && !holes.iter().any(|h| inside(h, p)),
                Shape::Way(pts, r, round) => near_polyline(pts, *r, *round, p),
            };
            if hit {
                class = f.class;
            }
        }
        class
    }

    pub fn feature_count(&self) -> usize {
        self.features.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::source::{Building, Elevation, GroundArea, RoofShape, Way};
    use glam::DVec3;

    /// A source with a flat 2x2 elevation grid and nothing on it.
    fn flat() -> SceneSource {
        SceneSource {
            name: "t".into(),
            origin: DVec3::ZERO,
            epsg: 0,
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            elevation: Elevation { min: DVec2::ZERO, spacing: 1.0, nx: 2, ny: 2, heights: vec![0.0; 4] },
            buildings: vec![],
            trees: vec![],
            ground: vec![],
            ways: vec![],
            orthophoto: None,
        }
    }

    #[test]
    fn classes_follow_polygons_holes_ways_and_painting_order() {
        let square =
            |x0: f64, y0: f64, s: f64| vec![DVec2::new(x0, y0), DVec2::new(x0 + s, y0), DVec2::new(x0 + s, y0 + s), DVec2::new(x0, y0 + s)];
        let src = SceneSource {
            buildings: vec![Building {
                name: "Court".into(),
                footprint: square(60.0, 10.0, 30.0),
                holes: vec![square(70.0, 20.0, 10.0)],
                height: 9.0,
                min_height: 0.0,
                roof: RoofShape::Flat,
            }],
            ground: vec![
                GroundArea { class: GroundClass::Parking, polygon: square(10.0, 10.0, 30.0), holes: vec![square(30.0, 30.0, 5.0)] },
                GroundArea { class: GroundClass::Sidewalk, polygon: square(20.0, 20.0, 5.0), holes: vec![] },
            ],
            ways: vec![Way {
                class: GroundClass::Road,
                points: vec![DVec2::new(0.0, 60.0), DVec2::new(100.0, 60.0)],
                width: 8.0,
                ends: Default::default(),
            }],
            ..flat()
        };
        let g = GroundMap::new(&src, &Aabb::new(DVec3::ZERO, DVec3::new(100.0, 100.0, 1.0)));
        assert_eq!(g.class_at(5.0, 5.0), GroundClass::Grass);
        assert_eq!(g.class_at(15.0, 15.0), GroundClass::Parking);
        assert_eq!(g.class_at(22.0, 22.0), GroundClass::Sidewalk, "later areas paint over earlier");
        assert_eq!(g.class_at(32.0, 32.0), GroundClass::Grass, "a hole in the parking lot");
        assert_eq!(g.class_at(65.0, 15.0), GroundClass::Footprint);
        assert_eq!(g.class_at(75.0, 25.0), GroundClass::Grass, "a courtyard is open ground");
        assert_eq!(g.class_at(50.0, 63.9), GroundClass::Road);
        assert_eq!(g.class_at(50.0, 64.1), GroundClass::Grass, "the road's edge is exact");
        assert_eq!(g.class_at(-50.0, 60.0), GroundClass::Grass, "outside the map");
    }

    #[test]
    fn way_ends_are_flat_square_or_round_and_inner_corners_round() {
        // An L of 10 m wide steps: (0, 0) east to (20, 0), then north to
        // (20, 30); flat at its start, square at its end.
        let way = |ends| Way {
            class: GroundClass::Sidewalk,
            points: vec![DVec2::ZERO, DVec2::new(20.0, 0.0), DVec2::new(20.0, 30.0)],
            width: 10.0,
            ends,
        };
        let map = |ends| {
            let src = SceneSource { ways: vec![way(ends)], ..flat() };
            GroundMap::new(&src, &Aabb::new(DVec3::splat(-50.0), DVec3::splat(50.0)))
        };
        let g = map([WayEnd::Flat, WayEnd::Square]);
        let on = |x, y| g.class_at(x, y) == GroundClass::Sidewalk;
        assert!(on(0.1, 4.9) && on(0.1, -4.9), "the whole width at the flat start");
        assert!(!on(-0.1, 0.0) && !on(-0.1, 4.9), "nothing before the flat start");
        assert!(on(24.9, 34.9) && on(15.1, 34.9), "the square end reaches half the width past the end");
        assert!(!on(20.0, 35.1));
        assert!(on(24.0, -2.0) && !on(24.0, -4.0), "the outer corner is round: (24, -4) is 5.66 m from the corner point");
        let g = map([WayEnd::Round; 2]);
        assert!(g.class_at(-4.9, 0.0) == GroundClass::Sidewalk && g.class_at(-4.0, 4.0) == GroundClass::Grass, "a round start");
    }
}
