//! The embedded default scene, generated from a seed: rolling terrain that
//! rises into hills towards the edges (so distant impostors exist), a flat
//! quad in the middle, and box buildings around it. Same seed, same scene,
//! on every machine (ChaCha and Perlin noise are platform independent).
//! The sun and sky are those of a real place and time: by default the
//! University of Illinois' campus on a June afternoon.

use super::{HeightField, Scene, SceneObject, TileGrid};
use crate::camera::Pose;
use crate::geometry::{Aabb, Material, Mesh};
use crate::sky::{MapSettings, SkyParams, UtcTime};
use glam::{DVec3, Vec3};
use noise::{Fbm, MultiFractal, NoiseFn, Perlin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of the synthetic scene.
#[derive(Clone, Debug)]
pub struct Params {
    pub seed: u64,
    /// Side of the square terrain in metres.
    pub size: f64,
    /// Height sample spacing in metres.
    pub spacing: f64,
    /// Tiles along each side.
    pub tiles: u32,
    pub buildings: usize,
    /// Where and when the sun is, and the sky made with it.
    pub sky: SkyParams,
}

/// The default sky: Urbana-Champaign, 21 June 2025, 16:30 local (CDT), the
/// sun in the west at about 42 degrees.
pub fn campus_sky() -> SkyParams {
    SkyParams {
        time: UtcTime { year: 2025, month: 6, day: 21, hour: 21, minute: 30, second: 0.0 },
        latitude_deg: 40.11,
        longitude_deg: -88.23,
        turbidity: 2.0,
        map: MapSettings { altitude_m: 220.0, ..MapSettings::default() },
    }
}

impl Default for Params {
    fn default() -> Self {
        Params { seed: 1, size: 2560.0, spacing: 5.0, tiles: 16, buildings: 36, sky: campus_sky() }
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn heightfield(p: &Params) -> HeightField {
    let n = (p.size / p.spacing).round() as usize + 1;
    let fbm = Fbm::<Perlin>::new(p.seed as u32).set_octaves(5).set_frequency(1.0 / 700.0).set_persistence(0.45);
    let half = 0.5 * p.size;
    let mut heights = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (-half + i as f64 * p.spacing, -half + j as f64 * p.spacing);
            let r = (x * x + y * y).sqrt();
            // Flat quad in the middle, rolling land beyond, hills at the rim.
            let roll = 22.0 * fbm.get([x, y]) * (0.15 + 0.85 * smoothstep(250.0, 700.0, r));
            let hills = 70.0 * smoothstep(750.0, 1250.0, r) * (0.6 + 0.4 * fbm.get([y * 1.7, x * 1.7]));
            heights.push((roll + hills) as f32);
        }
    }
    HeightField { min_x: -half, min_y: -half, spacing: p.spacing, nx: n, ny: n, heights }
}

/// A terrain tile: the grid cells it covers, each quad split along the
/// diagonal whose end points differ less in height (the flatter fold).
fn tile_mesh(h: &HeightField, i0: usize, j0: usize, cells: usize) -> Mesh {
    let mut m = Mesh::default();
    let side = cells + 1;
    for j in 0..side {
        for i in 0..side {
            let (gi, gj) = (i0 + i, j0 + j);
            let x = h.min_x + gi as f64 * h.spacing;
            let y = h.min_y + gj as f64 * h.spacing;
            m.vertices.push(Vec3::new(x as f32, y as f32, h.at(gi, gj)));
        }
    }
    for j in 0..cells {
        for i in 0..cells {
            let v = |di: usize, dj: usize| ((j + dj) * side + i + di) as u32;
            let (a, b, c, d) = (v(0, 0), v(1, 0), v(1, 1), v(0, 1));
            let z = |k: u32| m.vertices[k as usize].z;
            if (z(a) - z(c)).abs() <= (z(b) - z(d)).abs() {
                m.push_triangle([a, b, c], Material::Terrain);
                m.push_triangle([a, c, d], Material::Terrain);
            } else {
                m.push_triangle([a, b, d], Material::Terrain);
                m.push_triangle([b, c, d], Material::Terrain);
            }
        }
    }
    m
}

/// The scene for `p`; fails only where the sun's position cannot be
/// computed (a time outside SPA's years -2000..6000).
pub fn generate(p: &Params) -> Scene {
    try_generate(p).expect("the synthetic scene's sun")
}

pub fn try_generate(p: &Params) -> Result<Scene, crate::sky::SunError> {
    let terrain = heightfield(p);
    let cells_per_tile = (terrain.nx - 1) / p.tiles as usize;
    assert_eq!(cells_per_tile * p.tiles as usize, terrain.nx - 1, "tiles must divide the height grid evenly");
    let tiles = TileGrid {
        min_x: terrain.min_x,
        min_y: terrain.min_y,
        tile_size: cells_per_tile as f64 * p.spacing,
        nx: p.tiles,
        ny: p.tiles,
    };
    let mut objects = Vec::new();
    for ty in 0..p.tiles {
        for tx in 0..p.tiles {
            let mesh = tile_mesh(&terrain, tx as usize * cells_per_tile, ty as usize * cells_per_tile, cells_per_tile);
            objects.push(SceneObject {
                id: objects.len() as u32,
                name: format!("terrain tile {tx},{ty}"),
                bounds: mesh.bounds(),
                tile: ty * p.tiles + tx,
                layer: 0,
                mesh,
            });
        }
    }

    // Buildings in a ring around the central quad, each inside one tile.
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed ^ 0x6275_696c_6469_6e67);
    let mut placed: Vec<Aabb> = Vec::new();
    let mut attempts = 0;
    while placed.len() < p.buildings && attempts < p.buildings * 200 {
        attempts += 1;
        let angle = rng.gen_range(0.0..std::f64::consts::TAU);
        let r = rng.gen_range(110.0..420.0);
        let (cx, cy) = (r * angle.cos(), r * angle.sin());
        let (w, d) = (rng.gen_range(14.0..46.0), rng.gen_range(12.0..34.0));
        let height = rng.gen_range(8.0..26.0);
        let (x0, y0, x1, y1) = (cx - 0.5 * w, cy - 0.5 * d, cx + 0.5 * w, cy + 0.5 * d);
        let (Some(t0), Some(t1)) = (tiles.tile_at(x0, y0), tiles.tile_at(x1, y1)) else { continue };
        if t0 != t1 || tiles.tile_at(x0, y1) != Some(t0) {
            continue;
        }
        let footprint = Aabb::new(DVec3::new(x0 - 6.0, y0 - 6.0, 0.0), DVec3::new(x1 + 6.0, y1 + 6.0, 0.0));
        if placed.iter().any(|b| b.min.x < footprint.max.x && footprint.min.x < b.max.x && b.min.y < footprint.max.y && footprint.min.y < b.max.y) {
            continue;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..=8 {
            for l in 0..=8 {
                let z = terrain.sample(x0 + (x1 - x0) * k as f64 / 8.0, y0 + (y1 - y0) * l as f64 / 8.0);
                lo = lo.min(z);
                hi = hi.max(z);
            }
        }
        // The base sinks below the lowest ground so no gap shows on slopes.
        let b = Aabb::new(DVec3::new(x0, y0, lo - 1.5), DVec3::new(x1, y1, hi + height));
        let mut mesh = Mesh::default();
        mesh.push_box(b, Material::Brick, Material::Roof);
        placed.push(footprint);
        objects.push(SceneObject {
            id: objects.len() as u32,
            name: format!("building {}", placed.len()),
            bounds: mesh.bounds(),
            tile: t0,
            layer: 1,
            mesh,
        });
    }

    let mut bounds = Aabb::EMPTY;
    for o in &objects {
        bounds.grow(o.bounds.min);
        bounds.grow(o.bounds.max);
    }
    let (sun, sky) = p.sky.build()?;
    let start_z = terrain.sample(-60.0, -300.0) + 1.7;
    Ok(Scene {
        id: format!("synthetic-{}", p.seed),
        name: "Synthetic campus".into(),
        origin: DVec3::ZERO,
        bounds,
        terrain,
        tiles,
        objects,
        sun: sun.direction(),
        sky: std::sync::Arc::new(sky),
        start: Pose { eye: DVec3::new(-60.0, -300.0, start_z), yaw_deg: 80.0, pitch_deg: 2.0 },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_scene_is_large_tiled_and_reproducible() {
        let a = generate(&Params::default());
        let b = generate(&Params::default());
        assert!(a.bounds.size().x >= 2000.0 && a.bounds.size().y >= 2000.0);
        assert_eq!(a.tiles.nx * a.tiles.ny, 256);
        let buildings = a.objects.iter().filter(|o| o.layer == 1).count();
        assert!(buildings >= 20, "only {buildings} buildings placed");
        assert_eq!(a.triangle_count(), b.triangle_count());
        assert_eq!(a.terrain.heights, b.terrain.heights);
        for (i, o) in a.objects.iter().enumerate() {
            assert_eq!(o.id as usize, i);
        }
    }

    #[test]
    fn neighbouring_tiles_share_their_edge_vertices() {
        let s = generate(&Params { tiles: 4, size: 640.0, ..Params::default() });
        let edge = |o: &SceneObject, x: f32| {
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
    fn a_different_seed_gives_different_terrain() {
        let a = generate(&Params { seed: 1, ..Params::default() });
        let b = generate(&Params { seed: 2, ..Params::default() });
        assert_ne!(a.terrain.heights, b.terrain.heights);
    }
}
