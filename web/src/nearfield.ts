// The near field's geometry: a terrain tile's ground patch (an ImpostorUpdate
// with a `drape` height grid, cluster/director/src/nearfield.rs) is drawn as the
// heightfield it is, its top-down texture draped over it, instead of a quad.
// The cache builds it in place of the quad; the compositor draws it with a
// depth test against itself only (no other layer writes depth), so a rise in
// the ground hides what lies behind it within the tile.
import * as THREE from "three";
import type { HeightGridLike } from "./ground";
import { detailOrigin, PERIOD_M } from "./ground-detail";
import type { V3 } from "./pose";

/**
 * The longest leg, in metres, of the right triangles a patch's cells are
 * cut into. Chromium's software rasterizer (SwiftShader) interpolates texture
 * coordinates wrongly, constant over the whole triangle, on a large
 * triangle that reaches far behind the eye, which every near-field patch
 * has under the walker; on the campus's 5 m grid the ground under the eye
 * showed one flat colour. Cut into pieces of at most this size (each in
 * its own triangle's plane, so the surface is unchanged) it draws right:
 * the bench's native compositor and the browser then agree to RMS 0.1
 * (e2e/composite.spec.ts).
 */
export const MAX_PIECE_M = 1.25;

/**
 * The grid's cells as triangles, each split along the diagonal whose end
 * heights differ less (the renderer's tile mesh does the same), with texture
 * coordinates from the xy of the corners TL, TR, BR, BL: (s, t) at TL + s (TR
 * - TL) + t (BL - TL); each triangle cut into pieces of at most
 * MAX_PIECE_M in its own plane; and each point's offset from the patch's
 * detail origin (ground-detail.ts) as attribute `ground`.
 */
export function makeDrapeGeometry(grid: HeightGridLike, corners: V3[], origin: V3 = { x: 0, y: 0, z: 0 }): THREE.BufferGeometry {
  const { nx, ny, spacing } = grid;
  if (corners.length !== 4) throw new Error(`a ground patch needs 4 corners, got ${corners.length}`);
  if (nx < 2 || ny < 2 || !(spacing > 0) || grid.heights.length !== nx * ny) {
    throw new Error(`a ground patch's height grid is malformed: ${nx} x ${ny} at ${spacing} m with ${grid.heights.length} heights`);
  }
  const [tl, tr, , bl] = corners;
  const sx = tr.x - tl.x;
  const ty = bl.y - tl.y;
  if (sx === 0 || ty === 0) throw new Error("a ground patch's corners span no area");
  // Each cell's two triangles, each cut into n^2 pieces in its own plane.
  const n = Math.max(1, Math.ceil(spacing / MAX_PIECE_M - 1e-9));
  const h = (i: number, j: number) => grid.heights[j * nx + i];
  const position: number[] = [];
  const uv: number[] = [];
  // Each point's xy less the patch's detail origin, for its detail texture.
  const ground: number[] = [];
  const [cx, cy] = detailOrigin(corners);
  const vertex = (x: number, y: number, z: number) => {
    position.push(x - origin.x, y - origin.y, z - origin.z);
    uv.push((x - tl.x) / sx, (y - tl.y) / ty);
    ground.push(x - cx * PERIOD_M, y - cy * PERIOD_M);
  };
  for (let j = 0; j + 1 < ny; j++) {
    for (let i = 0; i + 1 < nx; i++) {
      const x0 = grid.minX + i * spacing;
      const y0 = grid.minY + j * spacing;
      const c = [
        [x0, y0, h(i, j)],
        [x0 + spacing, y0, h(i + 1, j)],
        [x0 + spacing, y0 + spacing, h(i + 1, j + 1)],
        [x0, y0 + spacing, h(i, j + 1)],
      ];
      const tris =
        Math.abs(c[0][2] - c[2][2]) <= Math.abs(c[1][2] - c[3][2])
          ? [
              [0, 1, 2],
              [0, 2, 3],
            ]
          : [
              [0, 1, 3],
              [1, 2, 3],
            ];
      for (const [p, q, r] of tris) {
        const at = (s: number, t: number) =>
          vertex(
            ...([0, 1, 2].map((k) => c[p][k] + (s / n) * (c[q][k] - c[p][k]) + (t / n) * (c[r][k] - c[p][k])) as [number, number, number]),
          );
        for (let t = 0; t < n; t++) {
          for (let s = 0; s + t < n; s++) {
            at(s, t);
            at(s + 1, t);
            at(s, t + 1);
            if (s + t + 1 < n) {
              at(s + 1, t);
              at(s + 1, t + 1);
              at(s, t + 1);
            }
          }
        }
      }
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(position, 3));
  g.setAttribute("uv", new THREE.Float32BufferAttribute(uv, 2));
  g.setAttribute("ground", new THREE.Float32BufferAttribute(ground, 2));
  g.computeBoundingBox();
  g.computeBoundingSphere();
  return g;
}
