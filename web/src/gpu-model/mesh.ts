// The right-triangle meshes of appendix A.2 for the WebGL2 GPU-model page:
// the same grid as the native bench (bench/src/gpu/mesh.rs) — squares of
// side L over the target, each cut along its diagonal into two right
// triangles with both short sides L, indexed row by row in strip order.

/** Most triangles in one mesh; a draw repeats the mesh as instances. */
export const MAX_TRIANGLES = 1 << 16;

export interface Mesh {
  /** Pixel coordinates, origin at the target's top left, x then y. */
  vertices: Float32Array;
  indices: Uint32Array;
  triangles: number;
}

export function rightTriangles(side: number, target: number): Mesh {
  const cols = Math.max(1, Math.floor(target / side));
  const rows = Math.min(cols, Math.max(1, Math.floor(MAX_TRIANGLES / (2 * cols))));
  const vertices = new Float32Array((rows + 1) * (cols + 1) * 2);
  for (let j = 0, k = 0; j <= rows; j++) {
    for (let i = 0; i <= cols; i++, k += 2) {
      vertices[k] = i * side;
      vertices[k + 1] = j * side;
    }
  }
  const indices = new Uint32Array(rows * cols * 6);
  for (let j = 0, k = 0; j < rows; j++) {
    for (let i = 0; i < cols; i++, k += 6) {
      const top = j * (cols + 1) + i;
      const bottom = top + cols + 1;
      indices.set([top, bottom, top + 1, top + 1, bottom, bottom + 1], k);
    }
  }
  return { vertices, indices, triangles: indices.length / 3 };
}
