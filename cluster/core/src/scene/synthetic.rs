//! The embedded default scene, generated from a seed: a campus in the
//! spirit of a large university quad. A central lawn crossed by diagonal
//! paths, brick buildings in rows around it, a street grid beyond with more
//! buildings and parking in its blocks, street trees, groves and woods,
//! rolling terrain rising into hills at the rim (so distant impostors
//! exist). Same seed, same campus, on every machine (ChaCha and Perlin noise
//! are platform independent). The layout is a [`SceneSource`], built into a
//! scene like any imported one; its sun and sky are those of the real
//! campus's place at [`Params::sky`]'s time (a June afternoon by default).

use super::build::{from_source, BuildError, BuildParams};
use super::source::{Building, Elevation, GroundArea, GroundClass, RoofShape, SceneSource, Species, Tree, Way};
use super::Scene;
use crate::camera::Pose;
use crate::sky::SkyConditions;
use glam::{DVec2, DVec3};
use noise::{Fbm, MultiFractal, NoiseFn, Perlin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of the synthetic campus.
#[derive(Clone, Debug)]
pub struct Params {
    pub seed: u64,
    /// Side of the square terrain in metres.
    pub size: f64,
    /// Height sample spacing in metres.
    pub spacing: f64,
    /// Terrain tiles along each side.
    pub tiles: u32,
    /// At most this many buildings (the layout has room for about 100).
    pub buildings: usize,
    /// At most this many trees.
    pub trees: usize,
    /// When the sky is seen and how hazy (the place is the campus's:
    /// latitude 40.107, longitude -88.227).
    pub sky: SkyConditions,
}

impl Default for Params {
    fn default() -> Self {
        Params { seed: 1, size: 2560.0, spacing: 5.0, tiles: 16, buildings: 1000, trees: 12_000, sky: SkyConditions::default() }
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn elevation(p: &Params) -> Elevation {
    let n = (p.size / p.spacing).round() as usize + 1;
    let fbm = Fbm::<Perlin>::new(p.seed as u32).set_octaves(5).set_frequency(1.0 / 700.0).set_persistence(0.45);
    let half = 0.5 * p.size;
    let mut heights = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (-half + i as f64 * p.spacing, -half + j as f64 * p.spacing);
            let r = (x * x + y * y).sqrt();
            // A nearly flat campus core, rolling land beyond, hills at the rim.
            let roll = 22.0 * fbm.get([x, y]) * (0.12 + 0.88 * smoothstep(350.0, 800.0, r));
            let hills = 70.0 * smoothstep(750.0, 1250.0, r) * (0.6 + 0.4 * fbm.get([y * 1.7, x * 1.7]));
            heights.push((roll + hills) as f32);
        }
    }
    Elevation { min: DVec2::splat(-half), spacing: p.spacing, nx: n, ny: n, heights }
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<DVec2> {
    vec![DVec2::new(x0, y0), DVec2::new(x1, y0), DVec2::new(x1, y1), DVec2::new(x0, y1)]
}

/// The quad: one block each way from the centre (`q` metres), a lawn with
/// diagonal paths and a path around it, trees along the diagonals.
fn quad(q: f64, ground: &mut Vec<GroundArea>, ways: &mut Vec<Way>, trees: &mut Vec<(DVec2, Species)>) {
    ground.push(GroundArea { class: GroundClass::Grass, polygon: rect(-q, -q, q, q), holes: vec![] });
    let path = |a: DVec2, b: DVec2| Way::new(GroundClass::Sidewalk, vec![a, b], 4.0);
    let c = q - 8.0;
    ways.push(path(DVec2::new(-c, -c), DVec2::new(c, c)));
    ways.push(path(DVec2::new(-c, c), DVec2::new(c, -c)));
    ways.push(Way::new(
        GroundClass::Sidewalk,
        vec![DVec2::new(-c, -c), DVec2::new(c, -c), DVec2::new(c, c), DVec2::new(-c, c), DVec2::new(-c, -c)],
        4.0,
    ));
    // Trees along the diagonals and the lawn's edge.
    for k in 1..24 {
        let t = k as f64 / 24.0;
        for (a, b) in [(DVec2::new(-c, -c), DVec2::new(c, c)), (DVec2::new(-c, c), DVec2::new(c, -c))] {
            let at = a.lerp(b, t);
            let side = (b - a).perp().normalize() * 6.0;
            if at.length() > 20.0 {
                trees.push((at + side, Species::Broadleaf));
                trees.push((at - side, Species::Broadleaf));
            }
        }
    }
}

/// Town blocks outside the ring around the quad: a building footprint
/// (some L-shaped halls) or a parking lot, inset from the streets.
fn town_blocks(rng: &mut ChaCha8Rng, tile: f64, ring: f64, ground: &mut Vec<GroundArea>, candidates: &mut Vec<Vec<DVec2>>) {
    for bx in -5..5 {
        for by in -5..5 {
            let (x0, y0) = (bx as f64 * tile, by as f64 * tile);
            if x0 >= -ring && x0 + tile <= ring && y0 >= -ring && y0 + tile <= ring {
                continue;
            }
            let inset = 16.0;
            let (x0, y0, x1, y1) = (x0 + inset, y0 + inset, x0 + tile - inset, y0 + tile - inset);
            if rng.gen_bool(0.25) {
                ground.push(GroundArea { class: GroundClass::Parking, polygon: rect(x0, y0, x1, y1), holes: vec![] });
                continue;
            }
            let (w, d) = (rng.gen_range(0.3..0.7) * (x1 - x0), rng.gen_range(0.3..0.7) * (y1 - y0));
            let (cx, cy) = (rng.gen_range(x0 + 0.5 * w..x1 - 0.5 * w), rng.gen_range(y0 + 0.5 * d..y1 - 0.5 * d));
            if rng.gen_bool(0.3) {
                // An L-shaped hall.
                let (ax, ay) = (cx - 0.5 * w, cy - 0.5 * d);
                let (bx2, by2) = (cx + 0.5 * w, cy + 0.5 * d);
                let (mx, my) = (ax + 0.45 * w, ay + 0.45 * d);
                candidates.push(vec![
                    DVec2::new(ax, ay),
                    DVec2::new(bx2, ay),
                    DVec2::new(bx2, my),
                    DVec2::new(mx, my),
                    DVec2::new(mx, by2),
                    DVec2::new(ax, by2),
                ]);
            } else {
                candidates.push(rect(cx - 0.5 * w, cy - 0.5 * d, cx + 0.5 * w, cy + 0.5 * d));
            }
        }
    }
}

/// The campus layout on a grid of `tile` metre blocks aligned with the
/// terrain tiles, so streets run along tile edges and buildings sit inside
/// one tile each.
pub fn layout(p: &Params) -> SceneSource {
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed ^ 0x6361_6d70_7573);
    let half = 0.5 * p.size;
    let tile = p.size / p.tiles as f64;
    let elevation = elevation(p);
    let mut buildings = Vec::new();
    let mut ground = Vec::new();
    let mut ways = Vec::new();
    let mut trees = Vec::new();

    let q = tile;
    quad(q, &mut ground, &mut ways, &mut trees);

    // Buildings: two rows facing the quad on each side, inside the ring of
    // blocks around it (never across a block edge).
    let margin = 8.0;
    let ring = 2.0 * tile;
    let mut candidates: Vec<Vec<DVec2>> = Vec::new();
    for bx in -2..2 {
        for by in -2..2 {
            let (x0, y0) = (bx as f64 * tile, by as f64 * tile);
            let (x1, y1) = (x0 + tile, y0 + tile);
            if x1 <= q && x0 >= -q && y1 <= q && y0 >= -q {
                continue; // the quad itself
            }
            // Two buildings per block, split along the longer side of the ring.
            let along_x = y0 >= q || y1 <= -q;
            for k in 0..2 {
                let (w, d) = (rng.gen_range(0.32..0.44) * tile, rng.gen_range(0.22..0.36) * tile);
                let (cx, cy) = if along_x {
                    (x0 + (0.25 + 0.5 * k as f64) * tile, if y0 >= q { y0 + margin + 0.5 * d } else { y1 - margin - 0.5 * d })
                } else {
                    (if x0 >= q { x0 + margin + 0.5 * d } else { x1 - margin - 0.5 * d }, y0 + (0.25 + 0.5 * k as f64) * tile)
                };
                let (hx, hy) = if along_x { (0.5 * w, 0.5 * d) } else { (0.5 * d, 0.5 * w) };
                let (hx, hy) = (hx.min(0.5 * tile - margin), hy.min(0.5 * tile - margin));
                candidates.push(rect(cx - hx, cy - hy, cx + hx, cy + hy));
                // A second row behind the first, where the block is deep enough.
                let behind = if along_x {
                    DVec2::new(0.0, if y0 >= q { 1.0 } else { -1.0 })
                } else {
                    DVec2::new(if x0 >= q { 1.0 } else { -1.0 }, 0.0)
                };
                let off = behind * (2.0 * if along_x { hy } else { hx } + 14.0);
                let back: Vec<DVec2> = rect(cx - hx, cy - hy, cx + hx, cy + hy).iter().map(|v| *v + off).collect();
                let inside = back.iter().all(|v| v.x > x0 + margin && v.x < x1 - margin && v.y > y0 + margin && v.y < y1 - margin);
                if inside {
                    candidates.push(back);
                }
            }
        }
    }
    // The street grid along block edges beyond the ring, out to the woods.
    let town = 5.0 * tile;
    let lines: Vec<f64> = (-5..=5).map(|k| k as f64 * tile).filter(|v| v.abs() >= ring).collect();
    for &v in &lines {
        ways.push(Way::new(GroundClass::Road, vec![DVec2::new(v, -town), DVec2::new(v, town)], 12.0));
        ways.push(Way::new(GroundClass::Road, vec![DVec2::new(-town, v), DVec2::new(town, v)], 12.0));
        for s in [-8.5, 8.5] {
            ways.push(Way::new(GroundClass::Sidewalk, vec![DVec2::new(v + s, -town), DVec2::new(v + s, town)], 3.0));
            ways.push(Way::new(GroundClass::Sidewalk, vec![DVec2::new(-town, v + s), DVec2::new(town, v + s)], 3.0));
        }
        // Street trees on both sides, every 16 m.
        let mut t = -town + 8.0;
        while t < town {
            if !lines.iter().any(|l| (t - l).abs() < 14.0) {
                for s in [-11.5, 11.5] {
                    trees.push((DVec2::new(v + s, t), Species::Columnar));
                    trees.push((DVec2::new(t, v + s), Species::Columnar));
                }
            }
            t += 16.0;
        }
    }
    town_blocks(&mut rng, tile, ring, &mut ground, &mut candidates);
    let extent = half - 2.0 * p.spacing;
    for (k, fp) in candidates.into_iter().enumerate() {
        if buildings.len() >= p.buildings {
            break;
        }
        if fp.iter().any(|v| v.x.abs() > extent || v.y.abs() > extent) {
            continue;
        }
        let roof = if fp.len() == 4 && rng.gen_bool(0.5) { RoofShape::Hipped } else { RoofShape::Flat };
        let (name, height) = (format!("Hall {}", k + 1), rng.gen_range(9.0..24.0));
        buildings.push(Building { name, footprint: fp, holes: vec![], height, min_height: 0.0, roof });
    }

    // Woods beyond the town and groves inside it: rejection-sample places
    // clear of buildings, roads and the quad's paths.
    let clear = |v: DVec2, buildings: &[Building]| {
        let on_road =
            lines.iter().any(|l| (v.x - l).abs() < 10.0 || (v.y - l).abs() < 10.0) && v.x.abs() < town + 10.0 && v.y.abs() < town + 10.0;
        let in_building = buildings.iter().any(|b| {
            let (lo, hi) = b
                .footprint
                .iter()
                .fold((DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
            v.x > lo.x - 6.0 && v.x < hi.x + 6.0 && v.y > lo.y - 6.0 && v.y < hi.y + 6.0
        });
        !on_road && !in_building && v.x.abs() < extent - 10.0 && v.y.abs() < extent - 10.0 && !(v.x.abs() < q && v.y.abs() < q)
    };
    let mut attempts = 0;
    while trees.len() < p.trees && attempts < 40 * p.trees {
        attempts += 1;
        let v = DVec2::new(rng.gen_range(-half..half), rng.gen_range(-half..half));
        let r = v.length();
        // Dense woods past the town, sparse groves inside it.
        let density = if r > town + 60.0 {
            1.0
        } else if r > ring {
            0.04
        } else {
            0.0
        };
        if rng.gen::<f64>() < density && clear(v, &buildings) {
            let species = if rng.gen_bool(0.35) { Species::Conifer } else { Species::Broadleaf };
            trees.push((v, species));
        }
    }
    trees.truncate(p.trees);
    let trees = trees
        .into_iter()
        .map(|(position, species)| {
            let height = match species {
                Species::Broadleaf => rng.gen_range(8.0..20.0),
                Species::Conifer => rng.gen_range(10.0..25.0),
                Species::Columnar => rng.gen_range(6.0..12.0),
            };
            Tree { position, species, height, seed: rng.gen() }
        })
        .collect();

    SceneSource {
        name: "Synthetic campus".into(),
        origin: DVec3::ZERO,
        epsg: 0,
        latitude_deg: 40.107,
        longitude_deg: -88.227,
        elevation,
        buildings,
        trees,
        ground,
        ways,
        orthophoto: None,
    }
}

/// The synthetic campus, built.
pub fn generate(p: &Params) -> Scene {
    try_generate(p).expect("the synthetic campus is valid")
}

/// The same; fails only where the sun cannot be placed (a time outside
/// SPA's years -2000..6000).
pub fn try_generate(p: &Params) -> Result<Scene, BuildError> {
    let src = layout(p);
    let cells = (src.elevation.nx - 1) / p.tiles as usize;
    let start_z = {
        let e = &src.elevation;
        let (i, j) = (((0.0 - e.min.x) / e.spacing) as usize, ((-140.0 - e.min.y) / e.spacing).max(0.0) as usize);
        e.heights[j.min(e.ny - 1) * e.nx + i.min(e.nx - 1)] as f64 + 1.7
    };
    let params = BuildParams {
        cells_per_tile: cells.max(1),
        start: Some(Pose { eye: DVec3::new(0.0, -140.0, start_z), yaw_deg: 90.0, pitch_deg: 2.0 }),
        sky: p.sky.clone(),
        ..BuildParams::default()
    };
    let mut scene = from_source(&src, &params)?;
    scene.id = format!("synthetic-{}", p.seed);
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::NodeKind;

    #[test]
    fn the_default_campus_is_large_and_full() {
        let src = layout(&Params::default());
        let e = &src.elevation;
        let side = (e.nx - 1) as f64 * e.spacing;
        assert!(side * side >= 4.0e6, "at least 4 square kilometres");
        assert!(src.buildings.len() >= 30, "{} buildings", src.buildings.len());
        assert!(src.trees.len() >= 10_000, "{} trees", src.trees.len());
        assert!(src.ways.iter().any(|w| w.class == GroundClass::Road));
        assert!(src.ways.iter().any(|w| w.class == GroundClass::Sidewalk));
        assert!(src.ground.iter().any(|g| g.class == GroundClass::Parking));
        // Distant hills: the rim stands well above the core.
        let h = |x: f64, y: f64| e.heights[(((y - e.min.y) / e.spacing) as usize) * e.nx + ((x - e.min.x) / e.spacing) as usize];
        assert!(h(1200.0, 0.0) - h(0.0, 0.0) > 30.0);
    }

    #[test]
    fn buildings_stay_inside_one_tile_and_the_layout_is_reproducible() {
        let s = generate(&Params::default());
        let again = generate(&Params::default());
        assert_eq!(s.triangle_count(), again.triangle_count());
        assert_eq!(s.terrain.heights, again.terrain.heights);
        for o in s.objects.iter().filter(|o| o.kind == NodeKind::Building) {
            assert_eq!(o.tiles, vec![o.tile], "{} spans tiles", o.name);
        }
        for (i, o) in s.objects.iter().enumerate() {
            assert_eq!(o.id as usize, i);
        }
    }

    #[test]
    fn neighbouring_tiles_share_their_edge_vertices() {
        let s = generate(&Params { tiles: 4, size: 640.0, buildings: 0, trees: 0, ..Params::default() });
        let edge = |o: &super::super::SceneObject, x: f32| {
            let mut v: Vec<_> = o.mesh.vertices.iter().filter(|v| v.x == x).map(|v| (v.y.to_bits(), v.z.to_bits())).collect();
            v.sort();
            v
        };
        let (a, b) = (&s.objects[0], &s.objects[1]);
        let x = a.bounds.max.x as f32;
        assert!(!edge(a, x).is_empty());
        assert_eq!(edge(a, x), edge(b, x));
    }

    #[test]
    fn a_different_seed_gives_a_different_campus() {
        let a = layout(&Params { seed: 1, ..Params::default() });
        let b = layout(&Params { seed: 2, ..Params::default() });
        assert_ne!(a.elevation.heights, b.elevation.heights);
        assert_ne!(a.buildings, b.buildings);
    }
}
