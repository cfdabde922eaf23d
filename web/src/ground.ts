// Ground height lookup over SceneInfo.ground (a coarse HeightGrid), used by
// the controls to keep the eye at a fixed height above the terrain in walk
// mode. Bilinear between grid points, clamped at the grid's edges.

export interface HeightGridLike {
  minX: number;
  minY: number;
  spacing: number;
  nx: number;
  ny: number;
  heights: ArrayLike<number>;
}

/** Height at (x, y), or undefined when the grid is empty or malformed. */
export function groundHeight(g: HeightGridLike | undefined, x: number, y: number): number | undefined {
  if (!g || g.nx < 1 || g.ny < 1 || g.heights.length < g.nx * g.ny || !(g.spacing > 0)) {
    return undefined;
  }
  const clamp = (v: number, hi: number) => Math.max(0, Math.min(hi, v));
  const fx = clamp((x - g.minX) / g.spacing, g.nx - 1);
  const fy = clamp((y - g.minY) / g.spacing, g.ny - 1);
  const i0 = Math.min(Math.floor(fx), Math.max(0, g.nx - 2));
  const j0 = Math.min(Math.floor(fy), Math.max(0, g.ny - 2));
  const i1 = Math.min(i0 + 1, g.nx - 1);
  const j1 = Math.min(j0 + 1, g.ny - 1);
  const tx = fx - i0;
  const ty = fy - j0;
  const h = (i: number, j: number) => g.heights[j * g.nx + i];
  const bottom = h(i0, j0) * (1 - tx) + h(i1, j0) * tx;
  const top = h(i0, j1) * (1 - tx) + h(i1, j1) * tx;
  return bottom * (1 - ty) + top * ty;
}
