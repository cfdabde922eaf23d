// The near field's geometry: a terrain tile's ground patch (an ImpostorUpdate
// with a `drape` height grid, cluster/src/nearfield.rs) is drawn as the
// heightfield it is, its top-down texture draped over it, instead of a quad.
// The cache builds it in place of the quad; the compositor draws it with a
// depth test against itself only (no other layer writes depth), so a rise in
// the ground hides what lies behind it within the tile.
import * as THREE from "three";
import type { HeightGridLike } from "./ground";
import type { V3 } from "./pose";

/**
 * The grid's cells as triangles, each split along the diagonal whose end
 * heights differ less (the renderer's tile mesh does the same), with texture
 * coordinates from the xy of the corners TL, TR, BR, BL: (s, t) at TL + s (TR
 * - TL) + t (BL - TL).
 */
export function makeDrapeGeometry(grid: HeightGridLike, corners: V3[]): THREE.BufferGeometry {
  const { nx, ny, spacing } = grid;
  if (corners.length !== 4) throw new Error(`a ground patch needs 4 corners, got ${corners.length}`);
  if (nx < 2 || ny < 2 || !(spacing > 0) || grid.heights.length !== nx * ny) {
    throw new Error(`a ground patch's height grid is malformed: ${nx} x ${ny} at ${spacing} m with ${grid.heights.length} heights`);
  }
  const [tl, tr, , bl] = corners;
  const sx = tr.x - tl.x;
  const ty = bl.y - tl.y;
  if (sx === 0 || ty === 0) throw new Error("a ground patch's corners span no area");
  const position = new Float32Array(nx * ny * 3);
  const uv = new Float32Array(nx * ny * 2);
  for (let j = 0; j < ny; j++) {
    for (let i = 0; i < nx; i++) {
      const k = j * nx + i;
      const x = grid.minX + i * spacing;
      const y = grid.minY + j * spacing;
      position.set([x, y, grid.heights[k]], 3 * k);
      uv.set([(x - tl.x) / sx, (y - tl.y) / ty], 2 * k);
    }
  }
  const index: number[] = [];
  const h = (k: number) => grid.heights[k];
  for (let j = 0; j + 1 < ny; j++) {
    for (let i = 0; i + 1 < nx; i++) {
      const a = j * nx + i;
      const b = a + 1;
      const c = a + nx + 1;
      const d = a + nx;
      if (Math.abs(h(a) - h(c)) <= Math.abs(h(b) - h(d))) index.push(a, b, c, a, c, d);
      else index.push(a, b, d, b, c, d);
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.BufferAttribute(position, 3));
  g.setAttribute("uv", new THREE.BufferAttribute(uv, 2));
  g.setIndex(index);
  g.computeBoundingBox();
  g.computeBoundingSphere();
  return g;
}
