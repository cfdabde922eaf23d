//! The terrain's height samples and the tile grid laid over them.

use glam::DVec3;
use trompe_proto::v1 as pb;

/// The heightfield, sampled on a regular grid.
#[derive(Clone, Debug)]
pub struct HeightField {
    pub min_x: f64,
    pub min_y: f64,
    pub spacing: f64,
    pub nx: usize,
    pub ny: usize,
    pub heights: Vec<f32>,
}

impl HeightField {
    pub fn at(&self, i: usize, j: usize) -> f32 {
        self.heights[j * self.nx + i]
    }

    /// Bilinear height at (x, y), clamped to the grid.
    pub fn sample(&self, x: f64, y: f64) -> f64 {
        let fx = ((x - self.min_x) / self.spacing).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.min_y) / self.spacing).clamp(0.0, (self.ny - 1) as f64);
        let (i, j) = ((fx as usize).min(self.nx - 2), (fy as usize).min(self.ny - 2));
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let h = |i, j| self.at(i, j) as f64;
        (h(i, j) * (1.0 - tx) + h(i + 1, j) * tx) * (1.0 - ty) + (h(i, j + 1) * (1.0 - tx) + h(i + 1, j + 1) * tx) * ty
    }

    /// Whether the full-resolution mesh splits cell (i, j) along its
    /// south-west to north-east diagonal: the one whose end points differ
    /// less in height (the flatter fold); else south-east to north-west.
    pub fn folds_sw_ne(&self, i: usize, j: usize) -> bool {
        let (sw, se, ne, nw) = (self.at(i, j), self.at(i + 1, j), self.at(i + 1, j + 1), self.at(i, j + 1));
        (sw - ne).abs() <= (se - nw).abs()
    }

    /// The full-resolution surface at (x, y), clamped to the grid: its
    /// height and upward unit normal, on the triangle the scene's tile
    /// meshes put there.
    pub fn surface(&self, x: f64, y: f64) -> (f64, DVec3) {
        let fx = ((x - self.min_x) / self.spacing).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.min_y) / self.spacing).clamp(0.0, (self.ny - 1) as f64);
        let (i, j) = ((fx as usize).min(self.nx - 2), (fy as usize).min(self.ny - 2));
        let (u, v) = (fx - i as f64, fy - j as f64);
        let h = |di: usize, dj: usize| self.at(i + di, j + dj) as f64;
        let (sw, se, ne, nw) = (h(0, 0), h(1, 0), h(1, 1), h(0, 1));
        // The plane of the triangle holding (u, v), through its corner
        // `z0` at cell coordinates `at`, with slopes per cell along x and y.
        let (z0, at, gx, gy) = match (self.folds_sw_ne(i, j), u >= v, u + v <= 1.0) {
            (true, true, _) => (sw, (0.0, 0.0), se - sw, ne - se),
            (true, false, _) => (sw, (0.0, 0.0), ne - nw, nw - sw),
            (false, _, true) => (sw, (0.0, 0.0), se - sw, nw - sw),
            (false, _, false) => (ne, (1.0, 1.0), ne - nw, ne - se),
        };
        let z = z0 + gx * (u - at.0) + gy * (v - at.1);
        (z, DVec3::new(-gx / self.spacing, -gy / self.spacing, 1.0).normalize())
    }

    /// Every `step`-th sample, for the client's walking height.
    pub fn coarse(&self, step: usize) -> pb::HeightGrid {
        let (nx, ny) = ((self.nx - 1) / step + 1, (self.ny - 1) / step + 1);
        let mut heights = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                heights.push(self.at(i * step, j * step));
            }
        }
        pb::HeightGrid { min_x: self.min_x, min_y: self.min_y, spacing: self.spacing * step as f64, nx: nx as u32, ny: ny as u32, heights }
    }
}

#[derive(Clone, Copy, Debug)]
pub struct TileGrid {
    pub min_x: f64,
    pub min_y: f64,
    pub tile_size: f64,
    pub nx: u32,
    pub ny: u32,
}

impl TileGrid {
    /// The tile containing (x, y), if any.
    pub fn tile_at(&self, x: f64, y: f64) -> Option<u32> {
        let tx = ((x - self.min_x) / self.tile_size).floor();
        let ty = ((y - self.min_y) / self.tile_size).floor();
        if tx < 0.0 || ty < 0.0 || tx >= self.nx as f64 || ty >= self.ny as f64 {
            return None;
        }
        Some(ty as u32 * self.nx + tx as u32)
    }
}
