//! Terrain level of detail (paper sec. 5.1-5.2): the scene's height map as a
//! quadtree that is refined top down by screen-space error and read out in
//! strict back-to-front order, one tile at a time, for the terrain impostors.
//!
//! [`TerrainTree::new`] preprocesses a (2^k+1)-square height grid once, in
//! the manner of Lindstrom and Pascucci ("Terrain simplification
//! simplified", 2002): every grid vertex gets an object-space error and a
//! bounding-sphere radius, each saturated bottom up (a vertex's error is at
//! least its descendants', its sphere contains theirs), so the per-vertex
//! refinement test of any viewpoint selects a set of vertices that is closed
//! under "parent of", which is exactly the condition for a crack-free,
//! T-junction-free triangulation. Unlike LP02, the mesh is treated as quads,
//! each split along the diagonal that better fits the samples it covers
//! (fig. 7). The grid is cut into square tiles; each tile is a subtree, and
//! tiles agree along shared edges because they read one global error field.
//!
//! [`TerrainTree::tile_mesh_within`] gives a tile simplified to a vertical
//! error, view-independent, which tile impostors trace
//! (`render::terrain_lod`); [`TerrainTree::columns`] reads the squares' lowest
//! samples out as solid columns for occlusion culling (`cull`).
//!
//! [`TerrainTree::tile_mesh`] gives the triangles of one tile for a camera
//! and a threshold in pixels (fig. 6: 16, 4, 1, 0), back to front from the
//! camera (figs. 8-9), with subtrees outside the view frustum left unexpanded.
//!
//! ```no_run
//! use trompe_core::{camera::Camera, scene::synthetic, terrain::TerrainTree};
//!
//! let scene = synthetic::generate(&synthetic::Params::default());
//! let tree = TerrainTree::for_tiles(&scene.terrain, &scene.tiles).unwrap();
//! let cam = Camera::from_pose(&scene.start, 60.0, 1024, 768).unwrap();
//! let mesh = tree.tile_mesh(0, &cam, 1.0).unwrap(); // back to front
//! println!("{} triangles", mesh.triangles.len());
//! ```

mod columns;
mod grid;
mod preprocess;
mod traverse;

pub use columns::Column;
pub use preprocess::Diagonals;
pub use traverse::{Refinement, Stats};

mod height;
pub use height::{HeightField, TileGrid};

/// The preprocessed height map: heights, and per vertex the saturated
/// object-space error and nested bounding-sphere radius of LP02, plus per
/// quad the diagonal it is split along and its height range (for culling).
#[derive(Clone, Debug)]
pub struct TerrainTree {
    min_x: f64,
    min_y: f64,
    spacing: f64,
    /// Cells per side of the whole grid: a power of two.
    cells: usize,
    /// Cells per side of one tile: a power of two dividing `cells`.
    tile_cells: usize,
    heights: Vec<f32>,
    /// Saturated vertical error (metres) of each vertex: the largest vertical
    /// distance between a grid sample and the surface while this vertex, or
    /// any descendant, is left out; rounded up to f32.
    error: Vec<f32>,
    /// Radius (metres) of a sphere about the vertex that holds the spheres
    /// of all its descendants (LP02's nested spheres); rounded up.
    radius: Vec<f32>,
    /// Per square with a centre vertex (indexed by that vertex): the
    /// diagonal it is split along, 0 = south-west to north-east, 1 = south-east
    /// to north-west.
    diagonal: Vec<u8>,
    /// The same for single cells, indexed `j * cells + i`.
    cell_diagonal: Vec<u8>,
    /// Lowest and highest sample in the square, indexed by its centre.
    z_min: Vec<f32>,
    z_max: Vec<f32>,
}

/// Why a terrain tree could not be built or read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TerrainError {
    #[error("height map is {nx}x{ny} samples; the terrain quadtree needs a square grid of 2^k+1 samples a side (such as 513x513)")]
    GridShape { nx: usize, ny: usize },
    #[error("height map has {len} heights for {nx}x{ny} samples")]
    HeightCount { len: usize, nx: usize, ny: usize },
    #[error("height map sample ({i}, {j}) is {value}, which is not a finite height")]
    NotFinite { i: usize, j: usize, value: f32 },
    #[error("height map spacing is {0} m; it must be a positive, finite number")]
    Spacing(f64),
    #[error("tile size of {tile_cells} cells must be a power of two no larger than the grid's {grid_cells} cells")]
    TileSize { tile_cells: usize, grid_cells: usize },
    #[error("scene tile size {tile_size} m is not a power-of-two number of {spacing} m height cells")]
    SceneTileSize { tile_size: f64, spacing: f64 },
    #[error("scene tile grid starts at ({tile_x}, {tile_y}) but its height map at ({map_x}, {map_y})")]
    SceneTileOrigin { tile_x: f64, tile_y: f64, map_x: f64, map_y: f64 },
    #[error("terrain refinement {field} is {value}; it must be a finite number, 0 or more")]
    Threshold { field: &'static str, value: f64 },
    #[error("tile {tile} does not exist: the terrain has {count} tiles")]
    NoSuchTile { tile: u32, count: u32 },
}

impl TerrainTree {
    /// Preprocesses `map` into tiles of `tile_cells` x `tile_cells` cells.
    pub fn new(map: &HeightField, tile_cells: usize, diagonals: Diagonals) -> Result<Self, TerrainError> {
        preprocess::build(map, tile_cells, diagonals)
    }

    /// The tree of a scene's terrain `map`, tiled as the scene's `tiles`
    /// are, so tile `t` here is terrain object `t` there.
    pub fn for_tiles(map: &HeightField, tiles: &TileGrid) -> Result<Self, TerrainError> {
        let cells = tiles.tile_size / map.spacing;
        if !(cells >= 1.0 && cells.fract() == 0.0) {
            return Err(TerrainError::SceneTileSize { tile_size: tiles.tile_size, spacing: map.spacing });
        }
        if tiles.min_x != map.min_x || tiles.min_y != map.min_y {
            return Err(TerrainError::SceneTileOrigin { tile_x: tiles.min_x, tile_y: tiles.min_y, map_x: map.min_x, map_y: map.min_y });
        }
        TerrainTree::new(map, cells as usize, Diagonals::BestFit)
    }

    /// Tiles per side.
    pub fn tiles_per_side(&self) -> u32 {
        (self.cells / self.tile_cells) as u32
    }

    /// Grid samples per side (2^k + 1).
    pub fn samples_per_side(&self) -> usize {
        self.cells + 1
    }

    /// Height of grid sample (i, j).
    pub fn height(&self, i: usize, j: usize) -> f32 {
        self.heights[j * (self.cells + 1) + i]
    }

    /// Scene position of the grid vertex with index `v` (`j * samples + i`),
    /// computed as the scene's own tile meshes compute theirs.
    pub fn position(&self, v: u32) -> glam::Vec3 {
        let (i, j) = self.ij(v as usize);
        glam::Vec3::new((self.min_x + i as f64 * self.spacing) as f32, (self.min_y + j as f64 * self.spacing) as f32, self.height(i, j))
    }

    /// The saturated object-space error of vertex (i, j), metres.
    pub fn vertex_error(&self, i: usize, j: usize) -> f32 {
        self.error[j * (self.cells + 1) + i]
    }

    fn ij(&self, v: usize) -> (usize, usize) {
        (v % (self.cells + 1), v / (self.cells + 1))
    }

    fn vertex(&self, i: usize, j: usize) -> usize {
        j * (self.cells + 1) + i
    }

    /// The largest vertical distance between any grid sample and the
    /// surface of `triangles` (grid vertex indices) over it: what the
    /// view-independent bound promises, measured.
    pub fn max_vertical_error(&self, triangles: &[[u32; 3]]) -> f64 {
        triangles.iter().map(|t| grid::deviation(self, t.map(|v| self.ij(v as usize))).max).fold(0.0, f64::max)
    }
}

/// A cone standing in a plane, the test surface of fig. 7: `samples` a side
/// (2^k + 1), `spacing` metres apart, centred on the grid, rising `height`
/// metres over a base of `radius` metres.
pub fn cone_in_plane(samples: usize, spacing: f64, height: f64, radius: f64) -> HeightField {
    let half = 0.5 * (samples - 1) as f64 * spacing;
    let mut heights = Vec::with_capacity(samples * samples);
    for j in 0..samples {
        for i in 0..samples {
            let (x, y) = (i as f64 * spacing - half, j as f64 * spacing - half);
            heights.push((height * (1.0 - (x * x + y * y).sqrt() / radius)).max(0.0) as f32);
        }
    }
    HeightField { min_x: -half, min_y: -half, spacing, nx: samples, ny: samples, heights }
}

#[cfg(test)]
pub(crate) mod fixtures {
    //! Height maps the tests share.
    use super::HeightField;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Rough terrain: a few random waves, a ridge and white noise, so every
    /// level of the tree has real error and both diagonals get chosen.
    pub fn rough(samples: usize, spacing: f64, seed: u64) -> HeightField {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let waves: Vec<(f64, f64, f64, f64)> = (0..6)
            .map(|_| (rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), rng.gen_range(0.0..6.3), rng.gen_range(1.0..12.0)))
            .collect();
        let mut heights = Vec::with_capacity(samples * samples);
        for j in 0..samples {
            for i in 0..samples {
                let (x, y) = (i as f64, j as f64);
                let mut z: f64 = waves.iter().map(|&(kx, ky, ph, a)| a * (kx * x + ky * y + ph).sin()).sum();
                z += 20.0 * (-((x - y) * 0.1).powi(2)).exp() + rng.gen_range(-0.8..0.8);
                heights.push(z as f32);
            }
        }
        let half = 0.5 * (samples - 1) as f64 * spacing;
        HeightField { min_x: -half + 7.0, min_y: -half - 3.0, spacing, nx: samples, ny: samples, heights }
    }
}
