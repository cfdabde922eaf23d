// Back-to-front draw order for the compositor (painter's algorithm): tiles by
// quadtree BSP over the tile grid, far side of every split first; objects on a
// tile follow it, farthest along the view first. Pure, called every frame.

export interface TileGridLike {
  minX: number;
  minY: number;
  tileSize: number;
  nx: number;
  ny: number;
}

export interface DrawOrderLike {
  tile: number;
  layer: number;
  anchor?: { x: number; y: number; z: number };
  /** All tiles an object stands on or overhangs: it follows the last of them. */
  tiles?: readonly number[];
}

interface XY {
  x: number;
  y: number;
}

/**
 * Tile indices (ty * nx + tx) back to front as seen from `eye` (only x and y
 * matter). The index rectangle [x0,x1) x [y0,y1) is split at its middle tile
 * on each axis that is more than one tile wide; the children on the far side
 * of each split line from the eye are visited first, the eye's own last.
 */
export function tileOrder(eye: XY, grid: TileGridLike): Uint32Array {
  const { nx, ny } = grid;
  // An empty or sizeless grid has no order, as in the native compositor (bench/src/order.rs).
  if (nx <= 0 || ny <= 0 || !(grid.tileSize > 0)) return new Uint32Array(0);
  const out = new Uint32Array(nx * ny);
  const ex = (eye.x - grid.minX) / grid.tileSize;
  const ey = (eye.y - grid.minY) / grid.tileSize;
  let k = 0;
  const halves = (a0: number, a1: number, e: number): Array<[number, number]> => {
    if (a1 - a0 <= 1) return [[a0, a1]];
    const m = a0 + Math.floor((a1 - a0) / 2);
    return e >= m
      ? [
          [a0, m],
          [m, a1],
        ]
      : [
          [m, a1],
          [a0, m],
        ];
  };
  const visit = (x0: number, x1: number, y0: number, y1: number): void => {
    if (x1 - x0 === 1 && y1 - y0 === 1) {
      out[k++] = y0 * nx + x0;
      return;
    }
    const xs = halves(x0, x1, ex);
    const ys = halves(y0, y1, ey);
    // (far x, far y), (near x, far y), (far x, near y), (near x, near y).
    for (const [ya, yb] of ys) for (const [xa, xb] of xs) visit(xa, xb, ya, yb);
  };
  visit(0, nx, 0, ny);
  return out;
}

/** rank[tile] = the tile's position in tileOrder, for each of the nx * ny tiles (all 0 where the grid has no order). */
export function tileRanks(eye: XY, grid: TileGridLike): Uint32Array {
  const rank = new Uint32Array(Math.max(0, grid.nx * grid.ny));
  tileOrder(eye, grid).forEach((tile, i) => (rank[tile] = i));
  return rank;
}

/**
 * Sorts items back to front: by tile rank (an object spanning several tiles
 * takes the latest of them; tiles outside the grid after all tiles), then layer (0 = the tile itself first), then distance of the anchor
 * along the view direction, farthest first; ties by `tieBreak` ascending.
 */
export function backToFront<T>(
  items: readonly T[],
  orderOf: (item: T) => DrawOrderLike | undefined,
  tieBreak: (item: T) => number,
  eye: { x: number; y: number; z: number },
  forward: { x: number; y: number; z: number },
  grid: TileGridLike | undefined,
): T[] {
  const rank = grid ? tileRanks(eye, grid) : new Uint32Array(0);
  const nTiles = rank.length;
  const keyed = items.map((item) => {
    const o = orderOf(item);
    const inGrid = (t: number) => Number.isInteger(t) && t >= 0 && t < nTiles;
    const tile = o?.tile ?? -1;
    let r = inGrid(tile) ? rank[tile] : nTiles;
    for (const t of o?.tiles ?? []) if (inGrid(t)) r = Math.max(r, rank[t]);
    const a = o?.anchor;
    const dist = a ? (a.x - eye.x) * forward.x + (a.y - eye.y) * forward.y + (a.z - eye.z) * forward.z : 0;
    return { item, r, layer: o?.layer ?? 0, dist, tie: tieBreak(item) };
  });
  keyed.sort((p, q) => p.r - q.r || p.layer - q.layer || q.dist - p.dist || p.tie - q.tie);
  return keyed.map((k) => k.item);
}
