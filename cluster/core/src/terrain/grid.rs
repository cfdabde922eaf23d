//! Index arithmetic of the height grid seen as a quadtree of squares, used
//! by preprocessing and traversal alike: the level a vertex belongs to, which
//! diagonal Lindstrom-Pascucci would fold a square along, and the exact
//! vertical deviation of the grid samples under a triangle.

use super::TerrainTree;

/// The level of vertex (i, j): the largest power of two dividing both
/// (unbounded for the origin). A square of side `2 * half` cells has its
/// centre at odd multiples of `half` in both coordinates; the midpoint of an
/// edge `2 * half` long is an odd multiple of `half` along the edge and an
/// even one across it. Refining a square inserts its centre, then the
/// midpoints of its four edges (the 4-8 mesh of LP02). So a vertex at level
/// `half` is the centre or an edge midpoint of a square of side `2 * half`,
/// and vertices at or above tile level are the tiles' corners and coarser.
pub(super) fn level(i: usize, j: usize) -> usize {
    let bits = i | j;
    if bits == 0 {
        usize::MAX
    } else {
        1 << bits.trailing_zeros()
    }
}

/// The diagonal LP02's fixed triangle bintree folds the square with corner
/// (i0, j0) and side `size` along: the one through its parent square's
/// centre. 0 = south-west to north-east, 1 = south-east to north-west.
pub(super) fn bintree_diagonal(i0: usize, j0: usize, size: usize) -> u8 {
    (((i0 / size) + (j0 / size)) & 1) as u8
}

/// The two triangles (counter-clockwise from above) of the square with
/// corner (i0, j0) and side `size`, split along `diagonal`.
pub(super) fn quad_triangles(i0: usize, j0: usize, size: usize, diagonal: u8) -> [[(usize, usize); 3]; 2] {
    let (sw, se, ne, nw) = ((i0, j0), (i0 + size, j0), (i0 + size, j0 + size), (i0, j0 + size));
    if diagonal == 0 {
        [[sw, se, ne], [sw, ne, nw]]
    } else {
        [[sw, se, nw], [se, ne, nw]]
    }
}

/// How far the grid samples in a closed triangle lie from its plane.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Deviation {
    /// Largest vertical distance, metres.
    pub max: f64,
    /// Sum of squared vertical distances (to break ties between diagonals).
    pub sum_sq: f64,
}

/// The vertical deviation of every grid sample inside or on the triangle
/// `t` (grid coordinates) from the plane through its three vertices.
pub(super) fn deviation(tree: &TerrainTree, t: [(usize, usize); 3]) -> Deviation {
    let p = t.map(|(i, j)| (i as i64, j as i64));
    let z = t.map(|(i, j)| tree.height(i, j) as f64);
    let (ux, uy, vx, vy) = (p[1].0 - p[0].0, p[1].1 - p[0].1, p[2].0 - p[0].0, p[2].1 - p[0].1);
    let det = ux * vy - uy * vx;
    let mut d = Deviation::default();
    if det == 0 {
        return d;
    }
    // Plane z = z0 + gx (i - i0) + gy (j - j0) through the three vertices.
    let (du, dv) = (z[1] - z[0], z[2] - z[0]);
    let gx = (du * vy as f64 - dv * uy as f64) / det as f64;
    let gy = (dv * ux as f64 - du * vx as f64) / det as f64;
    let edge = |a: (i64, i64), b: (i64, i64), q: (i64, i64)| ((b.0 - a.0) * (q.1 - a.1) - (b.1 - a.1) * (q.0 - a.0)) * det.signum();
    let (lo_i, hi_i) = (p.iter().map(|q| q.0).min().unwrap(), p.iter().map(|q| q.0).max().unwrap());
    let (lo_j, hi_j) = (p.iter().map(|q| q.1).min().unwrap(), p.iter().map(|q| q.1).max().unwrap());
    for j in lo_j..=hi_j {
        for i in lo_i..=hi_i {
            let q = (i, j);
            if edge(p[0], p[1], q) < 0 || edge(p[1], p[2], q) < 0 || edge(p[2], p[0], q) < 0 {
                continue;
            }
            let plane = z[0] + gx * (i - p[0].0) as f64 + gy * (j - p[0].1) as f64;
            let e = (tree.height(i as usize, j as usize) as f64 - plane).abs();
            d.max = d.max.max(e);
            d.sum_sq += e * e;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vertex_level_is_the_largest_power_of_two_dividing_both_indices() {
        assert_eq!(level(1, 1), 1);
        assert_eq!(level(6, 2), 2);
        assert_eq!(level(12, 8), 4);
        assert_eq!(level(0, 16), 16);
        assert_eq!(level(0, 0), usize::MAX);
    }

    #[test]
    fn the_bintree_diagonal_passes_through_the_parent_centre() {
        // Parent square (0,0)-(4,4) has its centre at (2,2).
        assert_eq!(bintree_diagonal(0, 0, 2), 0); // (0,0)-(2,2)
        assert_eq!(bintree_diagonal(2, 2, 2), 0); // (2,2)-(4,4)
        assert_eq!(bintree_diagonal(2, 0, 2), 1); // (4,0)-(2,2)
        assert_eq!(bintree_diagonal(0, 2, 2), 1); // (2,2)-(0,4)
    }
}
