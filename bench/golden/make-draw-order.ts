// Writes bench/golden/draw-order.json: draw-order vectors computed by the
// browser's order (web/src/order.ts), which the bench's native compositor
// (bench/src/order.rs) must reproduce. Run: npm run golden:order
import { writeFileSync } from "node:fs";
import { backToFront, tileOrder, type DrawOrderLike, type TileGridLike } from "../../web/src/order";
import { rng } from "../../web/src/rng";

const cases: Array<{ name: string; grid: TileGridLike; eye: [number, number, number]; yawDeg: number; seed: number }> = [
  { name: "campus grid, eye inside", grid: { minX: -1280, minY: -1280, tileSize: 160, nx: 16, ny: 16 }, eye: [-60, -140, 230], yawDeg: 60, seed: 1 },
  { name: "campus grid, eye outside", grid: { minX: -1280, minY: -1280, tileSize: 160, nx: 16, ny: 16 }, eye: [-1500, 900, 400], yawDeg: -30, seed: 2 },
  { name: "odd grid", grid: { minX: 0, minY: 0, tileSize: 1, nx: 7, ny: 5 }, eye: [3.5, 1.2, 2], yawDeg: 200, seed: 3 },
  { name: "one row", grid: { minX: -10, minY: 0, tileSize: 5, nx: 9, ny: 1 }, eye: [12, -3, 1], yawDeg: 90, seed: 4 },
  { name: "eye on a split line", grid: { minX: 0, minY: 0, tileSize: 10, nx: 8, ny: 8 }, eye: [40, 40, 5], yawDeg: 135, seed: 5 },
];

/** The BSP rectangles of more than one tile (the scene's blocks), as tile lists. */
function blocks(grid: TileGridLike): number[][] {
  const out: number[][] = [];
  const halves = (a0: number, a1: number): Array<[number, number]> =>
    a1 - a0 <= 1 ? [[a0, a1]] : [[a0, a0 + Math.floor((a1 - a0) / 2)], [a0 + Math.floor((a1 - a0) / 2), a1]];
  const visit = (x0: number, x1: number, y0: number, y1: number): void => {
    if (x1 - x0 === 1 && y1 - y0 === 1) return;
    const tiles: number[] = [];
    for (let y = y0; y < y1; y++) for (let x = x0; x < x1; x++) tiles.push(y * grid.nx + x);
    out.push(tiles);
    for (const [ya, yb] of halves(y0, y1)) for (const [xa, xb] of halves(x0, x1)) visit(xa, xb, ya, yb);
  };
  visit(0, grid.nx, 0, grid.ny);
  return out;
}

const vectors = cases.map(({ name, grid, eye, yawDeg, seed }) => {
  const r = rng(seed);
  const n = grid.nx * grid.ny;
  const items: Array<{ id: number; order: { tile: number; layer: number; anchor: [number, number, number]; tiles: number[] } }> = [];
  for (let id = 0; id < 60; id++) {
    // Tiles, objects on them, some spanning tiles, a few off the grid, and
    // pairs with equal keys so the tie-break decides.
    const tile = id % 17 === 16 ? n + 3 : Math.floor(r() * n);
    const layer = id < n && id % 3 === 0 ? 0 : 1;
    const x = grid.minX + (tile % grid.nx + r()) * grid.tileSize;
    const y = grid.minY + (Math.floor(tile / grid.nx) + r()) * grid.tileSize;
    const anchor: [number, number, number] = id % 11 === 5 && items.length > 0 ? items[items.length - 1].order.anchor : [x, y, r() * 20];
    const tiles = id % 5 === 2 ? [tile, Math.floor(r() * n), Math.floor(r() * n)] : [];
    items.push({ id: 1000 - id * 7, order: { tile, layer, anchor, tiles } });
  }
  // Blocks: a whole BSP rectangle's tiles, drawn where the last of them is.
  const bsp = blocks(grid);
  for (let k = 0; k < 6 && bsp.length > 0; k++) {
    const tiles = bsp[Math.floor(r() * bsp.length)];
    const x = grid.minX + ((tiles[0] % grid.nx) + 1) * grid.tileSize;
    const y = grid.minY + (Math.floor(tiles[0] / grid.nx) + 1) * grid.tileSize;
    items.push({ id: 2000 + k, order: { tile: tiles[0], layer: 0, anchor: [x, y, r() * 20], tiles } });
  }
  const yaw = (yawDeg * Math.PI) / 180;
  const forward = { x: Math.cos(yaw) * Math.cos(-0.1), y: Math.sin(yaw) * Math.cos(-0.1), z: Math.sin(-0.1) };
  const e = { x: eye[0], y: eye[1], z: eye[2] };
  const orderOf = (i: (typeof items)[number]): DrawOrderLike => ({
    tile: i.order.tile,
    layer: i.order.layer,
    anchor: { x: i.order.anchor[0], y: i.order.anchor[1], z: i.order.anchor[2] },
    tiles: i.order.tiles,
  });
  const sorted = backToFront(items, orderOf, (i) => i.id, e, forward, grid).map((i) => i.id);
  return { name, grid, eye, forward: [forward.x, forward.y, forward.z], tileOrder: Array.from(tileOrder(e, grid)), items, sorted };
});

writeFileSync(new URL("./draw-order.json", import.meta.url), JSON.stringify(vectors, null, 1) + "\n");
