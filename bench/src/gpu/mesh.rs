//! The right-triangle meshes of appendix A.2: a grid of squares of side `L`
//! pixels over the render target, each cut along its diagonal into two
//! right triangles whose short sides are both `L`, indexed row by row in
//! strip order so that each triangle brings about one new vertex (the
//! paper's 66% vertex reuse). The WebGL2 page (`web/src/gpu-model/mesh.ts`)
//! builds the same grid.

/// Most triangles in one mesh; a draw repeats the mesh as instances.
pub const MAX_TRIANGLES: u32 = 1 << 16;

pub struct Mesh {
    /// Pixel coordinates, origin at the target's top left.
    pub vertices: Vec<[f32; 2]>,
    pub indices: Vec<u32>,
}

impl Mesh {
    pub fn triangles(&self) -> u32 {
        self.indices.len() as u32 / 3
    }
}

/// Rows of squares of side `side` across a `target`-pixel-wide target, as
/// many rows as fit in the target and in [`MAX_TRIANGLES`].
pub fn right_triangles(side: u32, target: u32) -> Mesh {
    let cols = (target / side).max(1);
    let rows = cols.min((MAX_TRIANGLES / (2 * cols)).max(1));
    let vertices = (0..=rows).flat_map(|j| (0..=cols).map(move |i| [(i * side) as f32, (j * side) as f32])).collect();
    let mut indices = Vec::with_capacity((rows * cols * 6) as usize);
    for j in 0..rows {
        for i in 0..cols {
            let top = j * (cols + 1) + i;
            let bottom = top + cols + 1;
            indices.extend_from_slice(&[top, bottom, top + 1, top + 1, bottom, bottom + 1]);
        }
    }
    Mesh { vertices, indices }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_triangle_is_right_with_both_short_sides_the_side() {
        let m = right_triangles(8, 64);
        assert_eq!(m.triangles(), 2 * 8 * 8);
        for t in m.indices.chunks(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|k| m.vertices[k as usize]);
            let d2 = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            let mut sides = [d2(a, b), d2(b, c), d2(c, a)];
            sides.sort_by(f32::total_cmp);
            assert_eq!(sides, [64.0, 64.0, 128.0]);
        }
    }

    #[test]
    fn small_sides_stop_at_the_triangle_cap() {
        let m = right_triangles(1, 1024);
        assert_eq!(m.triangles(), MAX_TRIANGLES);
        assert_eq!(right_triangles(1024, 1024).triangles(), 2);
    }
}
