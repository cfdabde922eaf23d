//! Terrain level of detail for tile impostors (sec. 5.1): a tile's
//! impostor traces the LP02 mesh simplified as far as its view allows,
//! instead of the full grid.
//!
//! The policy: an impostor of a tile seen from `d` metres at `a` radians per
//! texel may show a vertical error of `ERROR_TEXELS * a * d` metres (a
//! vertical offset of e moves a point by at most e across the line of
//! sight). Levels are fixed vertical bounds, doubling from
//! [`FINEST_ERROR_M`]; the impostor takes the coarsest level within its
//! allowance, level 0 being the full grid. Each level is one BVH over the
//! whole terrain, every tile meshed with the same bound, so the tiles of a
//! level meet without cracks and a tile's seam (the neighbours' texels just
//! past its edge) comes from the same watertight surface. A level is built
//! the first time an impostor needs it and kept: a few levels at most, each
//! smaller than the full grid.
//!
//! The simplified surface only decides where a ray stops; the hit is shaded
//! as the full-resolution surface under it (its height and normal), so a
//! coarse tile keeps the full grid's shading and its shadow rays start on
//! the surface the shadow rays of every other object see.

use super::embree::{BuildQuality, Bvh, Device, EmbreeError};
use glam::DVec3;
use std::sync::OnceLock;
use trompe_core::geometry::{Aabb, Mesh};
use trompe_core::terrain::TerrainTree;

/// The vertical error bound of level 1, metres; each level above doubles it.
pub const FINEST_ERROR_M: f64 = 0.02;
/// Simplified levels above the full grid (level 9: 5.12 m).
pub const LEVELS: usize = 9;
/// The largest displacement, in texels, that simplification may cause in a
/// tile impostor.
pub const ERROR_TEXELS: f64 = 0.25;

/// The vertical error bound of `level`, metres (0 for the full grid).
pub fn max_error_m(level: usize) -> f64 {
    if level == 0 {
        0.0
    } else {
        FINEST_ERROR_M * (1u64 << (level - 1)) as f64
    }
}

/// The coarsest level whose error stays within [`ERROR_TEXELS`] for
/// anything in `bounds` seen from `eye` at `texel_angle` radians per texel.
pub fn level_for(bounds: &Aabb, eye: DVec3, texel_angle: f64) -> usize {
    let nearest = eye.clamp(bounds.min, bounds.max);
    let allowed = ERROR_TEXELS * texel_angle * eye.distance(nearest);
    (0..LEVELS).take_while(|&l| max_error_m(l + 1) <= allowed).count()
}

/// One simplified level of the whole terrain.
pub struct Level {
    /// Geometry k is the tile of the renderer's terrain geometry k.
    pub bvh: Bvh,
    /// Triangles of each tile at this level.
    pub triangles: Vec<usize>,
}

/// The simplified levels, each built on first use.
pub struct TerrainLod {
    levels: Vec<OnceLock<Level>>,
}

impl Default for TerrainLod {
    fn default() -> Self {
        TerrainLod { levels: (0..LEVELS).map(|_| OnceLock::new()).collect() }
    }
}

impl TerrainLod {
    /// Level `level` (1..=LEVELS) of `tree`, meshing `tiles[k]` (tree tile
    /// numbers) as geometry k.
    pub fn level(&self, device: &Device, tree: &TerrainTree, tiles: &[u32], level: usize) -> Result<&Level, EmbreeError> {
        let cell = &self.levels[level - 1];
        if let Some(l) = cell.get() {
            return Ok(l);
        }
        let bound = max_error_m(level);
        let meshes: Vec<Mesh> = tiles.iter().map(|&t| tree.tile_mesh_within(t, bound).expect("scene tiles are the tree's tiles")).collect();
        let bvh = device.build(meshes.iter(), BuildQuality::Medium)?;
        let triangles = meshes.iter().map(|m| m.triangles.len()).collect();
        Ok(cell.get_or_init(|| Level { bvh, triangles }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_or_finer_impostors_get_finer_levels() {
        let tile = Aabb::new(DVec3::new(0.0, 0.0, 0.0), DVec3::new(160.0, 160.0, 20.0));
        let texel = 1.0 / 900.0;
        // Standing on the tile: the full grid.
        assert_eq!(level_for(&tile, DVec3::new(80.0, 80.0, 1.7), texel), 0);
        // 2 km away, 0.25 * 2000 / 900 = 0.56 m allowed: 0.32 m, level 5.
        let far = level_for(&tile, DVec3::new(80.0, 2160.0, 21.0), texel);
        assert_eq!(far, 5);
        assert!(max_error_m(far) <= 0.56 && max_error_m(far + 1) > 0.56);
        // Twice the texels: one level finer.
        assert_eq!(level_for(&tile, DVec3::new(80.0, 2160.0, 21.0), 0.5 * texel), 4);
        assert_eq!(level_for(&tile, DVec3::new(80.0, 1e7, 0.0), texel), LEVELS);
    }
}
