//! The bottom-up preprocessing pass of sec. 5.1 (after Lindstrom and
//! Pascucci 2002): per square the diagonal that fits best (fig. 7), per
//! vertex the vertical error of leaving it out and a bounding radius, both
//! saturated from the finest level up so that refinement never cracks.

use super::grid::{self, bintree_diagonal, quad_triangles, Deviation};
use super::{TerrainError, TerrainTree};
use crate::terrain::HeightField;

/// How quads are split into triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Diagonals {
    /// Along the diagonal that better fits the samples the quad covers
    /// (sec. 5.1, fig. 7): for a quad of two or more cells, the one with
    /// the smaller largest vertical deviation; for a single cell, the one
    /// whose midpoint is nearer the cubic estimate of the surface there.
    BestFit,
    /// Along the fixed diagonals of LP02's triangle bintree (the pattern
    /// `@mapbox/martini` uses too); kept for comparison.
    Bintree,
}

/// Rounds a non-negative number up to an f32, so stored bounds stay bounds.
fn up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x {
        f32::from_bits(f.to_bits() + 1)
    } else {
        f
    }
}

pub(super) fn build(map: &HeightField, tile_cells: usize, diagonals: Diagonals) -> Result<TerrainTree, TerrainError> {
    let (nx, ny) = (map.nx, map.ny);
    let cells = nx.wrapping_sub(1);
    if nx != ny || cells < 2 || !cells.is_power_of_two() {
        return Err(TerrainError::GridShape { nx, ny });
    }
    if map.heights.len() != nx * ny {
        return Err(TerrainError::HeightCount { len: map.heights.len(), nx, ny });
    }
    if !(map.spacing > 0.0 && map.spacing.is_finite()) {
        return Err(TerrainError::Spacing(map.spacing));
    }
    if let Some(k) = map.heights.iter().position(|h| !h.is_finite()) {
        return Err(TerrainError::NotFinite { i: k % nx, j: k / nx, value: map.heights[k] });
    }
    if tile_cells == 0 || !tile_cells.is_power_of_two() || tile_cells > cells {
        return Err(TerrainError::TileSize { tile_cells, grid_cells: cells });
    }
    let n = nx * ny;
    let mut t = TerrainTree {
        min_x: map.min_x,
        min_y: map.min_y,
        spacing: map.spacing,
        cells,
        tile_cells,
        heights: map.heights.clone(),
        error: vec![0.0; n],
        radius: vec![0.0; n],
        diagonal: vec![0; n],
        cell_diagonal: vec![0; cells * cells],
        z_min: vec![0.0; n],
        z_max: vec![0.0; n],
    };
    for j in 0..cells {
        for i in 0..cells {
            t.cell_diagonal[j * cells + i] = match diagonals {
                Diagonals::BestFit => t.best_cell_diagonal(i, j),
                Diagonals::Bintree => bintree_diagonal(i, j, 1),
            };
        }
    }
    let mut half = 1;
    while half < cells {
        // Midpoints first: their children are the centres one level down.
        for (i, j, along_x) in midpoints(cells, half) {
            t.finish_midpoint(i, j, half, along_x, diagonals);
        }
        for j in (half..cells).step_by(2 * half) {
            for i in (half..cells).step_by(2 * half) {
                t.finish_center(i, j, half, diagonals);
            }
        }
        half *= 2;
    }
    Ok(t)
}

/// Every edge midpoint of edges `2 * half` cells long: (i, j, along_x).
fn midpoints(cells: usize, half: usize) -> impl Iterator<Item = (usize, usize, bool)> {
    let odd = move || (half..cells).step_by(2 * half);
    let even = move || (0..=cells).step_by(2 * half);
    let along_x = even().flat_map(move |j| odd().map(move |i| (i, j, true)));
    let along_y = odd().flat_map(move |j| even().map(move |i| (i, j, false)));
    along_x.chain(along_y)
}

impl TerrainTree {
    /// The diagonal of a single cell. Its four corners fit either fold
    /// exactly, so the choice looks one sample further along each diagonal:
    /// the cubic (four-point) estimate of the height at the cell centre,
    /// averaged over both diagonals, stands for the surface there, and the
    /// fold whose midpoint is nearer it wins. On a cone this folds along the
    /// radial line, which lies in the surface (fig. 7). At the grid border
    /// the flatter fold (end points nearer in height) is taken, as the
    /// scene's full-resolution tiles do.
    fn best_cell_diagonal(&self, i: usize, j: usize) -> u8 {
        let h = |i: usize, j: usize| self.height(i, j) as f64;
        let (sw, se, ne, nw) = (h(i, j), h(i + 1, j), h(i + 1, j + 1), h(i, j + 1));
        if i >= 1 && j >= 1 && i + 2 <= self.cells && j + 2 <= self.cells {
            let along0 = (-h(i - 1, j - 1) + 9.0 * (sw + ne) - h(i + 2, j + 2)) / 16.0;
            let along1 = (-h(i + 2, j - 1) + 9.0 * (se + nw) - h(i - 1, j + 2)) / 16.0;
            let centre = 0.5 * (along0 + along1);
            let (miss0, miss1) = ((0.5 * (sw + ne) - centre).abs(), (0.5 * (se + nw) - centre).abs());
            if miss0 != miss1 {
                return (miss1 < miss0) as u8;
            }
        }
        ((sw - ne).abs() > (se - nw).abs()) as u8
    }

    /// Vertical deviation of the samples in a square folded along `diagonal`.
    fn quad_deviation(&self, i0: usize, j0: usize, size: usize, diagonal: u8) -> Deviation {
        let [a, b] = quad_triangles(i0, j0, size, diagonal).map(|t| grid::deviation(self, t));
        Deviation { max: a.max.max(b.max), sum_sq: a.sum_sq + b.sum_sq }
    }

    /// Distance in metres between two grid vertices.
    fn distance(&self, a: (usize, usize), b: (usize, usize)) -> f64 {
        let dx = (a.0 as f64 - b.0 as f64) * self.spacing;
        let dy = (a.1 as f64 - b.1 as f64) * self.spacing;
        let dz = self.height(a.0, a.1) as f64 - self.height(b.0, b.1) as f64;
        (dx * dx + dy * dy + dz * dz).sqrt()
    }

    /// Stores a vertex's error and radius saturated over its children
    /// (LP02 eqs. for e_i and r_i): error = max(own, children's), radius =
    /// max over children of (distance + child radius). The radius gets a
    /// micrometre more than that, so rounding in the refinement test can
    /// never rank a child above its parent.
    fn saturate(&mut self, v: (usize, usize), own: f64, children: &[(usize, usize)]) {
        let (mut error, mut radius) = (own, 0.0f64);
        for &c in children {
            let k = self.vertex(c.0, c.1);
            error = error.max(self.error[k] as f64);
            radius = radius.max(self.distance(v, c) + self.radius[k] as f64);
        }
        let k = self.vertex(v.0, v.1);
        self.error[k] = up(error);
        self.radius[k] = if children.is_empty() { 0.0 } else { up(radius + 1e-6 * (1.0 + radius)) };
    }

    /// The midpoint m of the edge a-b (`2 * half` cells long). Leaving it out
    /// leaves the triangles (apex; a, b) of the squares on either side
    /// whole: its own error is their deviation. With best-fit diagonals it
    /// also answers for the sub-squares beside the edge when they are only
    /// half refined (the other midpoint of their parent is in, m is not):
    /// such a sub-square is then forced onto the bintree fold, whose half
    /// triangle no other absent vertex bounds.
    fn finish_midpoint(&mut self, i: usize, j: usize, half: usize, along_x: bool, diagonals: Diagonals) {
        let (s, c) = (half, self.cells);
        let (a, b) = if along_x { ((i - s, j), (i + s, j)) } else { ((i, j - s), (i, j + s)) };
        let mut apexes = Vec::with_capacity(2);
        if along_x {
            if j >= s {
                apexes.push((i, j - s));
            }
            if j + s <= c {
                apexes.push((i, j + s));
            }
        } else {
            if i >= s {
                apexes.push((i - s, j));
            }
            if i + s <= c {
                apexes.push((i + s, j));
            }
        }
        let mut own = 0.0f64;
        for &p in &apexes {
            own = own.max(grid::deviation(self, [a, b, p]).max);
            if diagonals == Diagonals::BestFit && s >= 2 {
                for q in [a, b] {
                    let other = (q.0 + p.0 - i, q.1 + p.1 - j);
                    let (i0, j0) = (q.0.min(p.0), q.1.min(p.1));
                    let centre = self.vertex(i0 + s / 2, j0 + s / 2);
                    if self.diagonal[centre] != bintree_diagonal(i0, j0, s) {
                        own = own.max(grid::deviation(self, [other, p, q]).max);
                    }
                }
            }
        }
        // Children: the centres of the sub-squares that have m as a corner.
        let mut children = Vec::with_capacity(4);
        if s >= 2 {
            let h = s / 2;
            for (di, dj) in [(-1i64, -1i64), (1, -1), (-1, 1), (1, 1)] {
                let (ci, cj) = (i as i64 + di * h as i64, j as i64 + dj * h as i64);
                if ci >= 0 && cj >= 0 && ci <= c as i64 && cj <= c as i64 {
                    children.push((ci as usize, cj as usize));
                }
            }
        }
        self.saturate((i, j), own, &children);
    }

    /// The centre of the square of side `2 * half` around (i, j): its
    /// height range, its diagonal, and the error of drawing it as two
    /// triangles.
    fn finish_center(&mut self, i: usize, j: usize, half: usize, diagonals: Diagonals) {
        let (s, k) = (half, self.vertex(i, j));
        let (i0, j0, size) = (i - s, j - s, 2 * s);
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        if s == 1 {
            for jj in j0..=j0 + 2 {
                for ii in i0..=i0 + 2 {
                    lo = lo.min(self.height(ii, jj));
                    hi = hi.max(self.height(ii, jj));
                }
            }
        } else {
            for (ci, cj) in [(i - s / 2, j - s / 2), (i + s / 2, j - s / 2), (i - s / 2, j + s / 2), (i + s / 2, j + s / 2)] {
                let q = self.vertex(ci, cj);
                lo = lo.min(self.z_min[q]);
                hi = hi.max(self.z_max[q]);
            }
        }
        self.z_min[k] = lo;
        self.z_max[k] = hi;
        let bintree = bintree_diagonal(i0, j0, size);
        let (diagonal, dev) = match diagonals {
            Diagonals::Bintree => (bintree, self.quad_deviation(i0, j0, size, bintree)),
            Diagonals::BestFit => {
                let (d0, d1) = (self.quad_deviation(i0, j0, size, 0), self.quad_deviation(i0, j0, size, 1));
                let pick = if d0.max != d1.max {
                    (d1.max < d0.max) as u8
                } else if d0.sum_sq != d1.sum_sq {
                    (d1.sum_sq < d0.sum_sq) as u8
                } else {
                    bintree
                };
                (pick, if pick == 0 { d0 } else { d1 })
            }
        };
        self.diagonal[k] = diagonal;
        self.saturate((i, j), dev.max, &[(i + s, j), (i, j + s), (i - s, j), (i, j - s)]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::rough;
    use super::super::{cone_in_plane, Refinement, TerrainTree};
    use super::*;

    /// The DAG edges of LP02's 4-8 hierarchy, parent to child.
    fn parent_child_pairs(cells: usize) -> Vec<((usize, usize), (usize, usize))> {
        let mut pairs = Vec::new();
        let mut half = 1;
        while half < cells {
            for j in (half..cells).step_by(2 * half) {
                for i in (half..cells).step_by(2 * half) {
                    for m in [(i + half, j), (i, j + half), (i - half, j), (i, j - half)] {
                        pairs.push(((i, j), m));
                    }
                }
            }
            if half >= 2 {
                for (i, j, _) in midpoints(cells, half) {
                    for (di, dj) in [(-1i64, -1i64), (1, -1), (-1, 1), (1, 1)] {
                        let (ci, cj) = (i as i64 + di * (half / 2) as i64, j as i64 + dj * (half / 2) as i64);
                        if ci >= 0 && cj >= 0 && ci <= cells as i64 && cj <= cells as i64 {
                            pairs.push(((i, j), (ci as usize, cj as usize)));
                        }
                    }
                }
            }
            half *= 2;
        }
        pairs
    }

    #[test]
    fn errors_are_saturated_and_spheres_nested() {
        let t = TerrainTree::new(&rough(65, 2.0, 3), 16, Diagonals::BestFit).unwrap();
        let pairs = parent_child_pairs(64);
        assert!(pairs.len() > 4000);
        for (p, c) in pairs {
            let (kp, kc) = (t.vertex(p.0, p.1), t.vertex(c.0, c.1));
            assert!(t.error[kp] >= t.error[kc], "error of {p:?} {} < child {c:?} {}", t.error[kp], t.error[kc]);
            let contains = t.radius[kp] as f64 - (t.distance(p, c) + t.radius[kc] as f64);
            assert!(contains > 0.0, "sphere of {p:?} does not hold child {c:?}'s: {contains}");
        }
    }

    #[test]
    fn the_vertical_bound_holds_for_every_sample() {
        let maps = [rough(65, 2.0, 1), rough(129, 5.0, 2), cone_in_plane(65, 5.0, 60.0, 120.0)];
        for (m, map) in maps.iter().enumerate() {
            for diagonals in [Diagonals::BestFit, Diagonals::Bintree] {
                let t = TerrainTree::new(map, map.nx - 1, diagonals).unwrap();
                for bound in [0.05, 0.3, 1.0, 2.5, 6.0] {
                    let mut tris = Vec::new();
                    t.traverse(0, Refinement::Vertical { max_error_m: bound }, false, &mut |x| tris.push(x)).unwrap();
                    let e = t.max_vertical_error(&tris);
                    assert!(e <= bound, "map {m}, {diagonals:?}, bound {bound}: a sample is {e} m off ({} triangles)", tris.len());
                }
            }
        }
    }

    #[test]
    fn on_a_cone_quads_fold_along_the_radius() {
        // Fig. 7: the cone's surface holds its radial lines, so a quad on a
        // diagonal ray from the apex folds along that ray.
        let t = TerrainTree::new(&cone_in_plane(129, 1.0, 40.0, 60.0), 128, Diagonals::BestFit).unwrap();
        let c = 64;
        let mut checked = 0;
        for size in [1usize, 2, 4] {
            for r in (4..40).step_by(size) {
                // North-east and south-west of the apex: the SW-NE diagonal is radial.
                for (i0, j0, radial) in
                    [(c + r, c + r, 0u8), (c - r - size, c - r - size, 0), (c + r, c - r - size, 1), (c - r - size, c + r, 1)]
                {
                    assert_eq!(t.quad_diagonal(i0, j0, size), radial, "quad ({i0},{j0}) size {size}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 100);
    }

    #[test]
    fn bad_height_maps_say_what_is_wrong() {
        let mut m = rough(17, 1.0, 0);
        assert_eq!(TerrainTree::new(&m, 32, Diagonals::BestFit).unwrap_err(), TerrainError::TileSize { tile_cells: 32, grid_cells: 16 });
        assert_eq!(TerrainTree::new(&m, 3, Diagonals::BestFit).unwrap_err(), TerrainError::TileSize { tile_cells: 3, grid_cells: 16 });
        m.heights[17 * 2 + 5] = f32::NAN;
        assert!(matches!(TerrainTree::new(&m, 4, Diagonals::BestFit), Err(TerrainError::NotFinite { i: 5, j: 2, .. })));
        let mut m = rough(17, 1.0, 0);
        m.spacing = 0.0;
        assert_eq!(TerrainTree::new(&m, 4, Diagonals::BestFit).unwrap_err(), TerrainError::Spacing(0.0));
        let m = rough(18, 1.0, 0);
        assert_eq!(TerrainTree::new(&m, 4, Diagonals::BestFit).unwrap_err(), TerrainError::GridShape { nx: 18, ny: 18 });
        let e = TerrainTree::new(&m, 4, Diagonals::BestFit).unwrap_err().to_string();
        assert!(e.contains("18x18") && e.contains("2^k+1"), "{e}");
    }
}
