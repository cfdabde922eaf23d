//! Light per region (sec. 4.4.3): the scene's penumbra limit maps and
//! sky-light grids, one per terrain tile (maps also per level of detail),
//! each built the first time a sample in that tile needs it and kept. A
//! worker rendering one impostor builds only the tiles its samples fall
//! in; nothing is built where the sun is down (no maps) or where no
//! geometry stands within reach (no grid: open sky).

use super::embree::SceneHit;
use super::penumbra::{LightFrame, PenumbraLimitMap, Window};
use super::skylight::{ColumnHit, GridSpec, SkyLightGrid, Voxels, LAYER};
use super::Renderer;
use crate::embree::census;
use glam::{DVec3, Vec3};
use std::sync::OnceLock;
use trompe_core::geometry::{Aabb, Material};
use trompe_core::scene::{NodeKind, Scene};

/// Texel size of the finest penumbra limit map, metres; level `k` has
/// texels `2^k` times larger, for samples whose footprint is that large.
const FINEST_TEXEL: f64 = 0.05;
/// Levels of detail of the penumbra limit maps.
const LEVELS: usize = 9;
/// At level 0 a tile's penumbra limit maps cover `2^SPLIT` x `2^SPLIT`
/// regions of it, at level `k` `2^(SPLIT - k)` a side: each map about 200
/// texels across.
const SPLIT: usize = 4;
/// Voxel width of the finest sky-light grid, metres; level `k` has
/// voxels `2^k` times wider, for samples whose footprint is that large.
const FINEST_CELL: f64 = 2.0;
const SKY_LEVELS: usize = 4;
/// Angular diameter of the sun, degrees.
pub const SUN_DIAMETER_DEG: f64 = 2.0 * trompe_core::sky::SUN_RADIUS_DEG;
/// How far around a tile the sky-light grid reaches for occluders whose
/// shade spreads into it, metres (four standard deviations of the spread
/// under a 40 m building).
const SKY_MARGIN: f64 = 16.0;
/// Surfaces a sky-light grid's vertical ray records before it goes
/// straight to the ground.
const COLUMN_HITS: usize = 12;

/// The scene's light, region by region.
pub struct Lighting {
    /// The sun's frame; none when the sun is down.
    frame: Option<LightFrame>,
    /// Per tile: the box holding everything standing on it or reaching
    /// over it.
    columns: Vec<Aabb>,
    /// Per tile: the boxes of what stands on it or reaches over it.
    standing: Vec<Vec<Aabb>>,
    /// Per tile: the height of its highest ground.
    ground_top: Vec<f64>,
    /// Per level, per region of each tile (tile by tile).
    maps: Vec<Vec<OnceLock<PenumbraLimitMap>>>,
    /// Per tile and level; `None` where nothing stands within reach.
    grids: Vec<OnceLock<Option<SkyLightGrid>>>,
    /// Light falling on a horizontal surface from the open sky.
    sky_top: Vec3,
}

impl Lighting {
    pub fn new(scene: &Scene) -> Lighting {
        let t = &scene.tiles;
        let n = (t.nx * t.ny) as usize;
        let mut columns: Vec<Aabb> = (0..n as u32)
            .map(|k| {
                let (tx, ty) = ((k % t.nx) as f64, (k / t.nx) as f64);
                let (x0, y0) = (t.min_x + tx * t.tile_size, t.min_y + ty * t.tile_size);
                Aabb::new(DVec3::new(x0, y0, f64::INFINITY), DVec3::new(x0 + t.tile_size, y0 + t.tile_size, f64::NEG_INFINITY))
            })
            .collect();
        let mut standing = vec![Vec::new(); n];
        let mut ground_top = vec![f64::NEG_INFINITY; n];
        for o in scene.objects.iter().filter(|o| o.children.is_empty() && scene.has_geometry(o.id)) {
            let tiles = if o.kind == NodeKind::Tile { std::slice::from_ref(&o.tile) } else { &o.tiles[..] };
            for k in tiles.iter().chain(std::iter::once(&o.tile)) {
                let c = &mut columns[*k as usize];
                c.min.z = c.min.z.min(o.bounds.min.z);
                c.max.z = c.max.z.max(o.bounds.max.z);
                if o.kind == NodeKind::Tile {
                    ground_top[*k as usize] = o.bounds.max.z;
                } else {
                    standing[*k as usize].push(o.bounds);
                }
            }
        }
        let frame = (scene.sun.z > 0.0).then(|| LightFrame::new(scene.sun, SUN_DIAMETER_DEG, &scene.bounds));
        Lighting {
            frame,
            columns,
            standing,
            ground_top,
            maps: (0..LEVELS).map(|k| (0..n << (2 * SPLIT.saturating_sub(k))).map(|_| OnceLock::new()).collect()).collect(),
            grids: (0..n * SKY_LEVELS).map(|_| OnceLock::new()).collect(),
            sky_top: scene.sky.irradiance(Vec3::Z),
        }
    }

    /// Penumbra limit maps and sky-light grids built so far.
    pub fn built(&self) -> (usize, usize) {
        (self.maps.iter().flatten().filter(|m| m.get().is_some()).count(), self.grids.iter().filter(|g| g.get().is_some()).count())
    }
}

impl Renderer {
    /// A penumbra limit map of the sun over `window` (for measuring the
    /// build); `None` when the sun is down.
    pub fn penumbra_map(&self, window: Window, reach: f64) -> Option<PenumbraLimitMap> {
        Some(PenumbraLimitMap::build(&self.world, self.light.frame.as_ref()?, window, reach))
    }

    /// The sky-light grid of a tile at the finest level, built afresh (for
    /// measuring the build); `None` where nothing stands near the tile.
    pub fn sky_light_grid(&self, tile: usize) -> Option<SkyLightGrid> {
        self.sky_grid(tile, FINEST_CELL)
    }
}

/// The level of detail whose texels are at most twice `footprint` (at
/// least `finest`).
fn level(footprint: f64, finest: f64, levels: usize) -> usize {
    ((2.0 * footprint).max(finest) / finest).log2().floor().min((levels - 1) as f64) as usize
}

/// The tile a point lies over, or the nearest one.
fn tile_of(scene: &Scene, p: DVec3) -> usize {
    let t = &scene.tiles;
    let i = ((p.x - t.min_x) / t.tile_size).floor().clamp(0.0, (t.nx - 1) as f64) as u32;
    let j = ((p.y - t.min_y) / t.tile_size).floor().clamp(0.0, (t.ny - 1) as f64) as u32;
    (j * t.nx + i) as usize
}

impl Renderer {
    /// Fraction of the sun's disk seen from `p` on a surface with unit
    /// normal `n` facing it, for a sample standing for `footprint` metres.
    pub(super) fn sun_visible(&self, p: DVec3, n: Vec3, footprint: f64) -> f32 {
        let Some(frame) = &self.light.frame else { return 0.0 };
        // Straight edges stay sharp across texels, as p is interpolated.
        let level = level(footprint, FINEST_TEXEL, LEVELS);
        let tile = tile_of(&self.scene, p);
        let split = SPLIT.saturating_sub(level);
        let column = &self.light.columns[tile];
        let side = self.scene.tiles.tile_size / (1u32 << split) as f64;
        let last = (1usize << split) - 1;
        let (si, sj) = (
            ((p.x - column.min.x) / side).clamp(0.0, last as f64) as usize,
            ((p.y - column.min.y) / side).clamp(0.0, last as f64) as usize,
        );
        let map = self.light.maps[level][((tile << split) + sj) << split | si].get_or_init(|| {
            // The region, from the ground up to the top of what stands
            // over it.
            let (x0, y0) = (column.min.x + si as f64 * side, column.min.y + sj as f64 * side);
            let mut region = Aabb::new(DVec3::new(x0, y0, column.min.z), DVec3::new(x0 + side, y0 + side, self.light.ground_top[tile]));
            for b in self.light.standing[tile].iter().filter(|b| b.max.x > x0 && b.min.x < x0 + side && b.max.y > y0 && b.min.y < y0 + side)
            {
                region.max.z = region.max.z.max(b.max.z);
            }
            let (lo, hi) = frame.footprint(&region);
            let texel = FINEST_TEXEL * (1u32 << level) as f64;
            // The deepest shadow in the region: from its top to its
            // bottom along the light.
            let reach = (region.max.z - region.min.z) / frame.sun.z.max(0.05);
            let t0 = std::time::Instant::now();
            // Built once for every render after, so charged to none.
            let (map, _) = census::counted(|| PenumbraLimitMap::build(&self.world, frame, Window::covering(lo, hi, texel), reach));
            tracing::debug!(
                "penumbra limit map: tile {tile} level {level}, {}x{} texels, {:.1} ms",
                map.window.nu,
                map.window.nv,
                t0.elapsed().as_secs_f64() * 1e3
            );
            map
        });
        let h = map.window.texel;
        let cos = (n.dot(frame.sun.as_vec3()) as f64).clamp(1e-3, 1.0);
        // A texel's depth stands for a slanted surface across the texel.
        let tan = ((1.0 - cos * cos).sqrt() / cos).min(8.0);
        // The receiver's own surface, in light space, for the texels blended.
        let nd = n.as_dvec3();
        let gradient = glam::DVec2::new(nd.dot(frame.u), nd.dot(frame.v)) / cos;
        map.visible_on(p + nd * (0.5 * h), gradient, h * (0.5 + 0.75 * tan)) as f32
    }

    /// [`Renderer::sun_visible`] for measuring shadows (the numerics
    /// suite's acne and mask agreement): the fraction of the sun's disk
    /// that shading sees from `p` on a surface with unit normal `n`.
    pub fn sun_fraction(&self, p: DVec3, n: DVec3, footprint: f64) -> f64 {
        self.sun_visible(p, n.as_vec3(), footprint) as f64
    }

    /// Light from above at `p` on a surface with unit normal `n`, per
    /// channel as a multiple of the open sky's: how much of the sky and its
    /// first bounce the geometry above lets through.
    pub(super) fn sky_visible(&self, p: DVec3, n: Vec3, footprint: f64) -> Vec3 {
        let tile = tile_of(&self.scene, p);
        // Sky light varies slowly: voxels up to eight times the footprint.
        let level = level(4.0 * footprint, FINEST_CELL, SKY_LEVELS);
        let grid = self.light.grids[tile * SKY_LEVELS + level]
            .get_or_init(|| census::counted(|| self.sky_grid(tile, FINEST_CELL * (1u32 << level) as f64)).0);
        match grid {
            Some(g) => g.ratio(p + n.as_dvec3() * g.cell),
            None => Vec3::ONE,
        }
    }

    /// The sky-light grid over a tile and the margin around it, or `None`
    /// if nothing but ground lies there.
    fn sky_grid(&self, tile: usize, cell: f64) -> Option<SkyLightGrid> {
        let scene = &self.scene;
        let t = &scene.tiles;
        let margin = (SKY_MARGIN / cell).ceil() as usize;
        let (x0, y0) = (self.light.columns[tile].min.x - margin as f64 * cell, self.light.columns[tile].min.y - margin as f64 * cell);
        let cells = (t.tile_size / cell).ceil() as usize + 2 * margin;
        let (x1, y1) = (x0 + cells as f64 * cell, y0 + cells as f64 * cell);
        let over = |c: &Aabb| c.max.x > x0 && c.min.x < x1 && c.max.y > y0 && c.min.y < y1;
        let standing = scene
            .objects
            .iter()
            .filter(|o| o.kind != NodeKind::Tile && o.children.is_empty() && scene.has_geometry(o.id) && over(&o.bounds));
        let top = standing.map(|o| o.bounds.max.z).fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            return None;
        }
        let bottom = self.light.columns.iter().filter(|c| over(c)).map(|c| c.min.z).fold(f64::INFINITY, f64::min);
        let z_top = top + LAYER;
        let spec = GridSpec { x0, y0, cell, nx: cells, ny: cells, z_top, nz: ((z_top - bottom) / LAYER).ceil() as usize + 1 };
        let t0 = std::time::Instant::now();
        let voxels = Voxels::rasterize(spec, |x, y| self.column_hits(x, y, z_top));
        let grid = SkyLightGrid::build(&voxels, self.light.sky_top, margin);
        tracing::debug!(
            "sky-light grid: tile {tile}, {}x{}x{} voxels, {} planes kept, {:.1} ms",
            spec.nx,
            spec.ny,
            spec.nz,
            grid.stored_planes(),
            t0.elapsed().as_secs_f64() * 1e3
        );
        Some(grid)
    }

    /// What a vertical ray at (x, y) meets from `z_top` down to the ground:
    /// its first [`COLUMN_HITS`] surfaces (by then a canopy has taken
    /// nearly all the light), the first two of them sunlit where the sun
    /// reaches them (below those, leaves lie in their own canopy's shade).
    fn column_hits(&self, x: f64, y: f64, z_top: f64) -> Vec<ColumnHit> {
        let (down, origin) = (-Vec3::Z, DVec3::new(x, y, z_top).as_vec3());
        let mut hits = Vec::new();
        let mut t0 = 0.0;
        while hits.len() < COLUMN_HITS {
            let Some(hit) = self.world.trace(origin, down, t0, f32::INFINITY) else { return hits };
            t0 = hit.t + 1e-3;
            let z = z_top - hit.t as f64;
            let id = self.world_ids[hit.instance.unwrap_or(hit.geom) as usize];
            if self.scene.objects[id as usize].kind == NodeKind::Tile {
                hits.push(ColumnHit::Ground { z });
                return hits;
            }
            let emission = if hits.len() < 2 { self.bounce(&hit, id, DVec3::new(x, y, z)) } else { Vec3::ZERO };
            hits.push(ColumnHit::Surface { z, emission });
        }
        if let Some(g) = self.terrain.trace(origin, down, t0, f32::INFINITY) {
            hits.push(ColumnHit::Ground { z: z_top - g.t as f64 });
        }
        hits
    }

    /// The sunlight a surface hit reflects downwards per unit of
    /// horizontal area (its first bounce).
    fn bounce(&self, hit: &SceneHit, id: u32, p: DVec3) -> Vec3 {
        let surface = self.surface(hit, id, crate::PixelAngle::of(0.0));
        let mut n = hit.ng.normalize_or_zero();
        let Some(frame) = &self.light.frame else { return Vec3::ZERO };
        let sun = frame.sun.as_vec3();
        // Leaves are lit from whichever side faces the sun; solids from
        // the side the ray came from.
        if (surface.material == Material::Leaf && n.dot(sun) < 0.0) || (surface.material != Material::Leaf && n.z < 0.0) {
            n = -n;
        }
        let cos = n.dot(sun);
        if cos <= 0.0 || self.world.occluded((p + n.as_dvec3() * 0.02).as_vec3(), sun, 0.0, f32::INFINITY) {
            return Vec3::ZERO;
        }
        // A grid cell gathers the light of its whole area: detail averaged
        // out (an unbounded footprint).
        let albedo = surface.albedo.unwrap_or_else(|| super::shade::albedo(&self.scene, surface.material, p, n, f64::INFINITY));
        // Lambertian: of what it reflects, (1 - n.z) / 2 goes downwards;
        // per horizontal area its area is 1 / |n.z| times larger.
        albedo * self.scene.sky.sunlight * cos * (0.5 * (1.0 - n.z)) / n.z.abs().max(0.25)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Quality;
    use glam::DVec2;
    use std::sync::Arc;
    use trompe_core::scene::build::{from_source, BuildParams};
    use trompe_core::scene::source::{Building, Elevation, RoofShape, SceneSource, Species, Tree};

    /// Flat ground with one 15 m building and one 14 m tree, under the
    /// default June afternoon sun.
    fn renderer() -> Renderer {
        let rect =
            |x0: f64, y0: f64, x1: f64, y1: f64| vec![DVec2::new(x0, y0), DVec2::new(x1, y0), DVec2::new(x1, y1), DVec2::new(x0, y1)];
        let src = SceneSource {
            name: "light".into(),
            origin: DVec3::ZERO,
            epsg: 0,
            latitude_deg: 40.107,
            longitude_deg: -88.227,
            elevation: Elevation { min: DVec2::splat(-160.0), spacing: 5.0, nx: 65, ny: 65, heights: vec![0.0; 65 * 65] },
            buildings: vec![Building {
                name: "block".into(),
                footprint: rect(-10.0, -6.0, 10.0, 6.0),
                height: 15.0,
                min_height: 0.0,
                roof: RoofShape::Flat,
                holes: Vec::new(),
            }],
            trees: vec![Tree { position: DVec2::new(0.0, 50.0), species: Species::Broadleaf, height: 14.0, seed: 3 }],
            ground: vec![],
            ways: vec![],
            orthophoto: None,
        };
        let scene = Arc::new(from_source(&src, &BuildParams { tree_variants: 1, ..Default::default() }).unwrap());
        Renderer::new(scene, Quality::uniform(1)).unwrap()
    }

    /// Many-sample area-light reference: the fraction of `n x n` stratified
    /// directions across the sun's disk that reach `p`.
    fn reference(r: &Renderer, p: DVec3, n: usize) -> f64 {
        let frame = r.light.frame.as_ref().unwrap();
        let mut lit = 0;
        for k in 0..n * n {
            let (a, b) = (((k % n) as f64 + 0.5) / n as f64, ((k / n) as f64 + 0.5) / n as f64);
            let (rho, phi) = (frame.tan_radius * a.sqrt(), std::f64::consts::TAU * b);
            let dir = (frame.sun + (frame.u * phi.cos() + frame.v * phi.sin()) * rho).normalize();
            lit += !r.world.occluded((p + DVec3::Z * 0.02).as_vec3(), dir.as_vec3(), 0.0, f32::INFINITY) as usize;
        }
        lit as f64 / (n * n) as f64
    }

    /// RMS difference between the map and the reference on the ground
    /// around `at` and downwind of it along the shadow: over every sample,
    /// and over the samples in penumbra alone (where the reference, taken
    /// again with 48 x 48 rays, is strictly between dark and lit), with the
    /// number of those.
    fn shadow_rms(r: &Renderer, at: DVec2, size: f64) -> (f64, f64, usize) {
        let sun = r.scene.sun;
        let away = -DVec2::new(sun.x, sun.y).normalize();
        let (mut sum, mut n, mut soft_sum, mut soft) = (0.0, 0, 0.0, 0);
        let step = 0.25;
        let steps = (2.0 * size / step) as i32;
        for j in 0..steps {
            for i in 0..steps {
                let q = at + away * (size * 0.4) + DVec2::new(i as f64, j as f64) * step - DVec2::splat(size);
                let p = DVec3::new(q.x, q.y, 0.0);
                if r.scene.objects.iter().any(|o| o.kind == NodeKind::Wall && o.bounds.contains(p + DVec3::Z * 0.5)) {
                    continue; // inside the building
                }
                let mut want = reference(r, p, 12);
                let got = r.sun_visible(p, Vec3::Z, 0.01) as f64;
                if want > 0.0 && want < 1.0 {
                    want = reference(r, p, 48);
                    if want > 0.02 && want < 0.98 {
                        soft_sum += (got - want) * (got - want);
                        soft += 1;
                    }
                }
                sum += (got - want) * (got - want);
                n += 1;
            }
        }
        ((sum / n as f64).sqrt(), (soft_sum / soft.max(1) as f64).sqrt(), soft)
    }

    #[test]
    fn soft_shadows_match_an_area_light_reference() {
        let r = renderer();
        assert!(r.scene.sun.z > 0.5, "a high sun: {}", r.scene.sun);
        let (building, building_soft, soft_b) = shadow_rms(&r, DVec2::new(0.0, 0.0), 20.0);
        let (tree, tree_soft, soft_t) = shadow_rms(&r, DVec2::new(0.0, 50.0), 12.0);
        println!(
            "penumbra limit map vs area-light reference: building RMS {building:.4}, in penumbra {building_soft:.4} ({soft_b} samples); \
             tree RMS {tree:.4}, in penumbra {tree_soft:.4} ({soft_t})"
        );
        assert!(soft_b > 50 && soft_t > 50, "penumbrae were sampled");
        // Measured (deterministic: Embree's rays and the stratified
        // reference repeat exactly): building 0.0169, in penumbra 0.0694;
        // tree 0.0487, in penumbra 0.1067 (the leaves overlap in depth,
        // which one or two limits per ray only approximate). The paper's
        // straight-line profile 0.5 + 0.5 s in place of the disk's gives
        // 0.0187 and 0.0548, in the tree's penumbra 0.1241; the building's
        // penumbra, a texel or two wide, cannot tell them apart (0.0686).
        // The bounds sit 6-9% above the measured figures, under the wrong
        // profile's.
        assert!(building < 0.018, "building RMS {building}");
        assert!(tree < 0.052, "tree RMS {tree}");
        assert!(building_soft < 0.075, "building penumbra RMS {building_soft}");
        assert!(tree_soft < 0.116, "tree penumbra RMS {tree_soft}");
    }

    #[test]
    fn nothing_is_built_until_a_sample_needs_it() {
        let r = renderer();
        assert_eq!(r.lighting().built(), (0, 0));
        r.sun_visible(DVec3::new(5.0, 5.0, 0.0), Vec3::Z, 0.01);
        r.sky_visible(DVec3::new(5.0, 5.0, 0.0), Vec3::Z, 0.01);
        assert_eq!(r.lighting().built(), (1, 1), "one map and one grid, for the tile sampled");
    }
}
