//! The terrain as solid columns, for occlusion culling (sec. 5.4,
//! "Culling"): every quadtree square holds, from preprocessing, the lowest
//! sample under it (its `z_min`, propagated bottom up with the errors), so
//! the ground is solid up to that height over the whole square. A view
//! reads out squares as coarse as their angular size from the eye allows:
//! fine near the eye, where a hill's shape matters, and large far away.

use super::TerrainTree;
use glam::{DVec2, DVec3};

/// A square of terrain whose surface lies at `z_min` or higher everywhere
/// over `lo..hi` (scene metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Column {
    pub lo: DVec2,
    pub hi: DVec2,
    pub z_min: f64,
}

impl TerrainTree {
    /// Whether `eye` lies over the grid and on or above its surface: only
    /// then does a line from it that passes under the surface meet it.
    pub fn over_ground(&self, eye: DVec3) -> bool {
        let extent = self.cells as f64 * self.spacing;
        let (u, v) = ((eye.x - self.min_x) / self.spacing, (eye.y - self.min_y) / self.spacing);
        if !(u >= 0.0 && v >= 0.0 && u * self.spacing <= extent && v * self.spacing <= extent) {
            return false;
        }
        let (i, j) = ((u as usize).min(self.cells - 1), (v as usize).min(self.cells - 1));
        // Above the cell's highest corner is above its surface, whichever fold.
        let top = [(0, 0), (1, 0), (0, 1), (1, 1)].iter().map(|(a, b)| self.height(i + a, j + b)).fold(f32::NEG_INFINITY, f32::max);
        eye.z >= top as f64
    }

    /// Every square a view from `eye` needs as an occluder, each no wider
    /// than `max_angle` radians seen from the eye (down to single cells),
    /// leaving out the cell under the eye.
    pub fn columns(&self, eye: DVec3, max_angle: f64, emit: &mut dyn FnMut(Column)) {
        self.column(0, 0, self.cells, eye, max_angle, emit);
    }

    fn column(&self, i0: usize, j0: usize, size: usize, eye: DVec3, max_angle: f64, emit: &mut dyn FnMut(Column)) {
        let lo = DVec2::new(self.min_x + i0 as f64 * self.spacing, self.min_y + j0 as f64 * self.spacing);
        let hi = lo + DVec2::splat(size as f64 * self.spacing);
        let near = eye.truncate().clamp(lo, hi).distance(eye.truncate());
        if size > 1 && size as f64 * self.spacing > max_angle * near {
            let h = size / 2;
            for (di, dj) in [(0, 0), (h, 0), (0, h), (h, h)] {
                self.column(i0 + di, j0 + dj, h, eye, max_angle, emit);
            }
            return;
        }
        if near <= 0.0 {
            return;
        }
        let z_min = if size == 1 {
            [(0, 0), (1, 0), (0, 1), (1, 1)].iter().map(|(a, b)| self.height(i0 + a, j0 + b)).fold(f32::INFINITY, f32::min)
        } else {
            self.z_min[self.vertex(i0 + size / 2, j0 + size / 2)]
        };
        emit(Column { lo, hi, z_min: z_min as f64 });
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::rough;
    use super::super::{Diagonals, TerrainTree};
    use super::*;

    #[test]
    fn columns_tile_the_grid_and_lie_under_its_samples() {
        let t = TerrainTree::new(&rough(129, 4.0, 7), 32, Diagonals::BestFit).unwrap();
        let eye = DVec3::new(t.min_x + 101.0, t.min_y + 203.0, 100.0);
        let mut cols = Vec::new();
        t.columns(eye, 0.1, &mut |c| cols.push(c));
        let area: f64 = cols.iter().map(|c| (c.hi - c.lo).x * (c.hi - c.lo).y).sum();
        // All but the cell under the eye.
        assert!((area - (512.0 * 512.0 - 16.0)).abs() < 1e-6, "area {area}");
        // Cells near the eye, growing with distance: 2853 here, of 16384 cells.
        assert!(cols.len() < 4000, "{} columns", cols.len());
        for c in &cols {
            let (i0, j0) = (((c.lo.x - t.min_x) / 4.0) as usize, ((c.lo.y - t.min_y) / 4.0) as usize);
            let (i1, j1) = (((c.hi.x - t.min_x) / 4.0) as usize, ((c.hi.y - t.min_y) / 4.0) as usize);
            let lowest = (j0..=j1).flat_map(|j| (i0..=i1).map(move |i| (i, j))).map(|(i, j)| t.height(i, j)).fold(f32::INFINITY, f32::min);
            assert_eq!(c.z_min, lowest as f64);
            let width = c.hi.x - c.lo.x;
            let near = eye.truncate().clamp(c.lo, c.hi).distance(eye.truncate());
            assert!(width <= 4.0 || width <= 0.1 * near, "a {width} m column {near} m away");
        }
        assert!(t.over_ground(eye) && !t.over_ground(DVec3::new(eye.x, eye.y, -100.0)));
        assert!(!t.over_ground(DVec3::new(t.min_x - 1.0, t.min_y, 100.0)));
    }
}
