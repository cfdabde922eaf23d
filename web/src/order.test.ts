// Tests for the back-to-front order (order.ts): the quadtree traversal is a
// permutation of the tiles, and no tile is drawn before a tile it hides.
import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";
import { backToFront, tileOrder, tileRanks, type TileGridLike } from "./order";
import { rng } from "./rng";

const grids: TileGridLike[] = [
  { minX: -1280, minY: -1280, tileSize: 160, nx: 16, ny: 16 },
  { minX: 0, minY: 0, tileSize: 1, nx: 7, ny: 5 },
  { minX: -3, minY: 2, tileSize: 2.5, nx: 1, ny: 9 },
  { minX: 10, minY: -4, tileSize: 3, nx: 6, ny: 1 },
  { minX: 0, minY: 0, tileSize: 10, nx: 1, ny: 1 },
  { minX: -50, minY: -30, tileSize: 10, nx: 13, ny: 6 },
];

/** Every tile that the segment from the eye to p passes through, in xy. */
function tilesOnSegment(g: TileGridLike, ex: number, ey: number, px: number, py: number): Set<number> {
  const seen = new Set<number>();
  const len = Math.hypot(px - ex, py - ey) / g.tileSize;
  const steps = Math.max(2, Math.ceil(len * 200));
  for (let s = 0; s <= steps; s++) {
    const t = s / steps;
    const tx = Math.floor((ex + (px - ex) * t - g.minX) / g.tileSize);
    const ty = Math.floor((ey + (py - ey) * t - g.minY) / g.tileSize);
    if (tx >= 0 && tx < g.nx && ty >= 0 && ty < g.ny) seen.add(ty * g.nx + tx);
  }
  return seen;
}

describe("tileOrder", () => {
  it("visits every tile exactly once", () => {
    const r = rng(1);
    for (const g of grids) {
      for (let k = 0; k < 20; k++) {
        const eye = {
          x: g.minX + (r() * 3 - 1) * g.nx * g.tileSize,
          y: g.minY + (r() * 3 - 1) * g.ny * g.tileSize,
        };
        const order = Array.from(tileOrder(eye, g)).sort((a, b) => a - b);
        expect(order).toEqual(Array.from({ length: g.nx * g.ny }, (_, i) => i));
      }
    }
  });

  it("draws every tile before any tile on its line of sight from the eye", () => {
    const r = rng(2);
    let checked = 0;
    for (const g of grids) {
      const w = g.nx * g.tileSize;
      const h = g.ny * g.tileSize;
      for (let k = 0; k < 40; k++) {
        // Eyes inside the grid, just outside, and far away on every side.
        const spread = k < 20 ? 1 : 4;
        const eye = {
          x: g.minX + w / 2 + (r() - 0.5) * w * spread,
          y: g.minY + h / 2 + (r() - 0.5) * h * spread,
        };
        const rank = tileRanks(eye, g);
        for (let b = 0; b < g.nx * g.ny; b++) {
          const bx = b % g.nx;
          const by = Math.floor(b / g.nx);
          for (let s = 0; s < 6; s++) {
            const px = g.minX + (bx + 0.01 + 0.98 * r()) * g.tileSize;
            const py = g.minY + (by + 0.01 + 0.98 * r()) * g.tileSize;
            for (const a of tilesOnSegment(g, eye.x, eye.y, px, py)) {
              if (a === b) continue;
              // a lies between the eye and b: b must be drawn first.
              if (!(rank[a] > rank[b])) {
                throw new Error(`grid ${g.nx}x${g.ny} eye (${eye.x}, ${eye.y}): tile ${a} hides ${b} but ranks ${rank[a]} <= ${rank[b]}`);
              }
              checked++;
            }
          }
        }
      }
    }
    expect(checked).toBeGreaterThan(10000);
  });

  it("puts the eye's own tile last and the farthest corner tile first", () => {
    const g: TileGridLike = { minX: 0, minY: 0, tileSize: 1, nx: 8, ny: 8 };
    const order = tileOrder({ x: 6.5, y: 1.5 }, g);
    expect(order[order.length - 1]).toBe(1 * 8 + 6);
    expect(order[0]).toBe(7 * 8 + 0);
  });

  it("handles an empty grid", () => {
    expect(tileOrder({ x: 0, y: 0 }, { minX: 0, minY: 0, tileSize: 1, nx: 0, ny: 3 }).length).toBe(0);
  });

  it("gives no order for a grid without rows or without a tile size, as the native compositor does", () => {
    const eye = { x: 5, y: 5 };
    expect(tileOrder(eye, { minX: 0, minY: 0, tileSize: 1, nx: 3, ny: 0 }).length).toBe(0);
    for (const tileSize of [0, -2, Number.NaN]) {
      const g = { minX: 0, minY: 0, tileSize, nx: 3, ny: 2 };
      expect(tileOrder(eye, g).length, `tile size ${tileSize}`).toBe(0);
      // Every tile then ranks alike: nothing is drawn before another for its tile.
      expect(Array.from(tileRanks(eye, g))).toEqual([0, 0, 0, 0, 0, 0]);
    }
  });
});

describe("backToFront", () => {
  const g: TileGridLike = { minX: 0, minY: 0, tileSize: 10, nx: 4, ny: 1 };
  const eye = { x: 45, y: 5, z: 2 };
  const forward = { x: -1, y: 0, z: 0 };
  interface Item {
    id: number;
    tile: number;
    layer: number;
    ax: number;
  }
  const items: Item[] = [
    { id: 1, tile: 3, layer: 0, ax: 35 },
    { id: 2, tile: 0, layer: 1, ax: 2 },
    { id: 3, tile: 0, layer: 0, ax: 5 },
    { id: 4, tile: 0, layer: 1, ax: 8 },
    { id: 5, tile: 99, layer: 1, ax: 30 },
    { id: 6, tile: 2, layer: 0, ax: 25 },
    { id: 7, tile: 99, layer: 1, ax: 10 },
    { id: 8, tile: 1, layer: 1, ax: 15 },
  ];
  // Sorted inside each test, not while the suite is collected: an error there
  // would fail no test (mutation testing counts it as a missed bug).
  const sortItems = () =>
    backToFront(
      items,
      (i) => ({ tile: i.tile, layer: i.layer, anchor: { x: i.ax, y: 5, z: 0 } }),
      (i) => i.id,
      eye,
      forward,
      g,
    ).map((i) => i.id);

  it("orders tiles far to near, layer 0 before layer 1, farthest object first", () => {
    const sorted = sortItems();
    // Tile 0 is farthest: its ground (3), then objects at x=2 (farther) and x=8.
    expect(sorted.slice(0, 3)).toEqual([3, 2, 4]);
    expect(sorted.slice(3, 6)).toEqual([8, 6, 1]);
  });

  it("puts objects outside the grid after all tiles, farthest first", () => {
    expect(sortItems().slice(6)).toEqual([7, 5]);
  });

  it("draws an object spanning several tiles after the last of them", () => {
    // Eye at x=45 looking -x: tile order is 0, 1, 2, 3. An object on tiles 1
    // and 2 follows tile 2's ground, not tile 1's.
    const spanning = backToFront(
      [
        { id: 1, tile: 1, layer: 0, tiles: [] as number[] },
        { id: 2, tile: 2, layer: 0, tiles: [] as number[] },
        { id: 3, tile: 1, layer: 1, tiles: [1, 2] },
        { id: 4, tile: 1, layer: 1, tiles: [] as number[] },
      ],
      (i) => ({ tile: i.tile, layer: i.layer, tiles: i.tiles, anchor: { x: 15, y: 5, z: 0 } }),
      (i) => i.id,
      eye,
      forward,
      g,
    ).map((i) => i.id);
    expect(spanning).toEqual([1, 4, 2, 3]);
  });

  it("ignores tiles outside the grid in an object's tile list", () => {
    // Ground of tiles 0..3 (drawn 0, 1, 2, 3 from this eye) and an object on
    // tile 1 whose list also names tiles that do not exist.
    const ground = [0, 1, 2, 3].map((t) => ({ id: 10 + t, tile: t, layer: 0, tiles: [] as number[] }));
    const sortWith = (tiles: number[]) =>
      backToFront(
        [...ground, { id: 1, tile: 1, layer: 1, tiles }],
        (i) => ({ tile: i.tile, layer: i.layer, tiles: i.tiles }),
        (i) => i.id,
        eye,
        forward,
        g,
      ).map((i) => i.id);
    expect(sortWith([1])).toEqual([10, 11, 1, 12, 13]);
    expect(sortWith([1, 99, -1, 2.5, 4])).toEqual([10, 11, 1, 12, 13]);
  });

  it("draws objects off the grid or without an order after every tile, by layer then distance", () => {
    // Off the grid: a negative, a fractional and a past-the-end tile, and no
    // order at all (layer 0, no anchor: distance 0). Each is drawn after the
    // layer-1 objects on the grid although its own layer is 0.
    const all: Array<{ id: number; order?: { tile: number; layer: number; anchor: { x: number; y: number; z: number } } }> = [
      { id: 1, order: { tile: 3, layer: 1, anchor: { x: 35, y: 5, z: 0 } } },
      { id: 2, order: { tile: -1, layer: 0, anchor: { x: -50, y: 5, z: 0 } } },
      { id: 3 },
      { id: 4, order: { tile: 1.5, layer: 0, anchor: { x: 0, y: 5, z: 0 } } },
      { id: 5, order: { tile: 4, layer: 0, anchor: { x: 20, y: 5, z: 0 } } },
      { id: 6, order: { tile: 0, layer: 1, anchor: { x: 2, y: 5, z: 0 } } },
    ];
    const sorted = backToFront(
      all,
      (i) => i.order,
      (i) => i.id,
      eye,
      forward,
      g,
    ).map((i) => i.id);
    // On the grid: tile 0 (farthest) then tile 3. Off it, along -x from x = 45:
    // x = -50 is 95 m away, x = 0 45 m, x = 20 25 m, no anchor 0 m.
    expect(sorted).toEqual([6, 1, 2, 4, 5, 3]);
  });

  it("sorts along any view direction, an object without an anchor as if at the eye", () => {
    const from = { x: 30, y: -40, z: 30 };
    const len = Math.hypot(0.3, 0.5, -0.8);
    const ahead = { x: 0.3 / len, y: 0.5 / len, z: -0.8 / len };
    // Anchors d metres along the view, moved sideways by k (0.5, -0.3, 0), which is across it.
    const at = (d: number, k: number) => ({
      x: from.x + d * ahead.x + 0.5 * k,
      y: from.y + d * ahead.y - 0.3 * k,
      z: from.z + d * ahead.z,
    });
    const objects = [
      { id: 1, anchor: at(20, 40) },
      { id: 2, anchor: undefined },
      { id: 3, anchor: at(-5, -7) },
      { id: 4, anchor: at(50, -90) },
    ];
    const sorted = backToFront(
      objects,
      (i) => ({ tile: 0, layer: 1, anchor: i.anchor }),
      (i) => i.id,
      from,
      ahead,
      undefined,
    );
    expect(sorted.map((i) => i.id)).toEqual([4, 1, 2, 3]);
  });

  it("breaks ties by the tie-break key, ascending", () => {
    const same = [5, 2, 9, 1, 7].map((id) => ({ id }));
    const order = { tile: 2, layer: 1, anchor: { x: 25, y: 5, z: 0 } };
    expect(
      backToFront(
        same,
        () => order,
        (i) => i.id,
        eye,
        forward,
        g,
      ).map((i) => i.id),
    ).toEqual([1, 2, 5, 7, 9]);
  });

  it("orders by distance alone over a grid without a tile size, as over no grid", () => {
    // The native compositor ranks every tile of such a grid alike; the eye is
    // off the grid's -x side, looking +x.
    const flat: TileGridLike = { ...g, tileSize: 0 };
    const from = { x: -5, y: 5, z: 2 };
    const ahead = { x: 1, y: 0, z: 0 };
    const objects = [
      { id: 1, tile: 0, ax: 30 },
      { id: 2, tile: 3, ax: 2 },
      { id: 3, tile: 1, ax: 20 },
    ];
    const sortOver = (grid: TileGridLike | undefined) =>
      backToFront(
        objects,
        (i) => ({ tile: i.tile, layer: 1, anchor: { x: i.ax, y: 5, z: 0 } }),
        (i) => i.id,
        from,
        ahead,
        grid,
      ).map((i) => i.id);
    expect(sortOver(flat)).toEqual([1, 3, 2]);
    expect(sortOver(undefined)).toEqual([1, 3, 2]);
  });
});

describe("shared vectors with the bench's native compositor", () => {
  // bench/golden/draw-order.json; bench/src/order.rs checks the same file.
  interface Vector {
    name: string;
    grid: TileGridLike;
    eye: [number, number, number];
    forward: [number, number, number];
    tileOrder: number[];
    items: Array<{ id: number; order: { tile: number; layer: number; anchor: [number, number, number]; tiles: number[] } }>;
    sorted: number[];
  }
  const vectors: Vector[] = JSON.parse(readFileSync(new URL("../../bench/golden/draw-order.json", import.meta.url), "utf8"));

  it("has vectors", () => expect(vectors.length).toBeGreaterThanOrEqual(4));
  for (const v of vectors) {
    it(`orders ${v.name} as the native compositor does`, () => {
      const eye = { x: v.eye[0], y: v.eye[1], z: v.eye[2] };
      const forward = { x: v.forward[0], y: v.forward[1], z: v.forward[2] };
      expect(Array.from(tileOrder(eye, v.grid))).toEqual(v.tileOrder);
      const orderOf = (i: Vector["items"][number]) => ({
        tile: i.order.tile,
        layer: i.order.layer,
        anchor: { x: i.order.anchor[0], y: i.order.anchor[1], z: i.order.anchor[2] },
        tiles: i.order.tiles,
      });
      expect(backToFront(v.items, orderOf, (i) => i.id, eye, forward, v.grid).map((i) => i.id)).toEqual(v.sorted);
    });
  }
});
