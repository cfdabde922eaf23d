//! The classified ground (sec. 5.4): which class (grass, sidewalk, road,
//! parking, building footprint) the terrain is at any point, evaluated
//! exactly from the source polygons and ways, so class boundaries are crisp
//! at 10 cm and antialiased by the renderer's supersampling. A bucket grid
//! keeps each lookup to the few features near the point.

use super::source::{GroundClass, SceneSource};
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
    /// A polyline of half-width `r`.
    Way(Vec<DVec2>, f64),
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

fn near_polyline(pts: &[DVec2], r: f64, p: DVec2) -> bool {
    pts.windows(2).any(|w| {
        let (a, b) = (w[0], w[1]);
        let ab = b - a;
        let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
        (a + ab * t).distance_squared(p) <= r * r
    })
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
            features.push(Feature { class: w.class, shape: Shape::Way(w.points.clone(), 0.5 * w.width) });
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
                Shape::Way(p, r) => (p, *r),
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
                Shape::Way(pts, r) => near_polyline(pts, *r, p),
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

    #[test]
    fn classes_follow_polygons_holes_ways_and_painting_order() {
        let square =
            |x0: f64, y0: f64, s: f64| vec![DVec2::new(x0, y0), DVec2::new(x0 + s, y0), DVec2::new(x0 + s, y0 + s), DVec2::new(x0, y0 + s)];
        let src = SceneSource {
            name: "t".into(),
            origin: DVec3::ZERO,
            epsg: 0,
            latitude_deg: 0.0,
            longitude_deg: 0.0,
            elevation: Elevation { min: DVec2::ZERO, spacing: 1.0, nx: 2, ny: 2, heights: vec![0.0; 4] },
            buildings: vec![Building {
                name: "Court".into(),
                footprint: square(60.0, 10.0, 30.0),
                holes: vec![square(70.0, 20.0, 10.0)],
                height: 9.0,
                roof: RoofShape::Flat,
            }],
            trees: vec![],
            ground: vec![
                GroundArea { class: GroundClass::Parking, polygon: square(10.0, 10.0, 30.0), holes: vec![square(30.0, 30.0, 5.0)] },
                GroundArea { class: GroundClass::Sidewalk, polygon: square(20.0, 20.0, 5.0), holes: vec![] },
            ],
            ways: vec![Way { class: GroundClass::Road, points: vec![DVec2::new(0.0, 60.0), DVec2::new(100.0, 60.0)], width: 8.0 }],
            orthophoto: None,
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
}
