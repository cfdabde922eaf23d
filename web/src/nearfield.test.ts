// Tests for the near field's draped heightfield (nearfield.ts): vertices on
// the grid's surface, texture coordinates from the patch corners, the
// renderer's choice of diagonal, the cut into small pieces, and clear errors
// for malformed grids.
import { describe, expect, it } from "vitest";
import { MAX_PIECE_M, makeDrapeGeometry } from "./nearfield";

const corners = [
  { x: 100, y: 20, z: 0 },
  { x: 120, y: 20, z: 0 },
  { x: 120, y: 0, z: 0 },
  { x: 100, y: 0, z: 0 },
];

/** The triangles of a geometry as vertex triples [x, y, z, s, t]. */
function triangles(g: ReturnType<typeof makeDrapeGeometry>): number[][][] {
  const p = g.getAttribute("position");
  const uv = g.getAttribute("uv");
  const out: number[][][] = [];
  // (+ 0 turns -0 into 0.)
  for (let k = 0; k < p.count; k += 3)
    out.push([0, 1, 2].map((v) => [p.getX(k + v), p.getY(k + v), p.getZ(k + v), uv.getX(k + v), uv.getY(k + v)].map((c) => c + 0)));
  return out;
}

describe("makeDrapeGeometry", () => {
  it("puts grid points at their heights with (s, t) from the corners, t down from the north edge", () => {
    const grid = { minX: 100, minY: 0, spacing: 10, nx: 3, ny: 3, heights: [1, 2, 3, 4, 5, 6, 7, 8, 9] };
    const g = makeDrapeGeometry(grid, corners);
    const n = Math.ceil(10 / MAX_PIECE_M);
    const tris = triangles(g);
    // 4 cells, 2 triangles each, each cut into n^2 pieces.
    expect(tris.length).toBe(4 * 2 * n * n);
    const vertices = tris.flat();
    // Grid point (i, j) = (2, 0): x = 120, y = 0 (south-east), height 3, texture (1, 1).
    expect(vertices).toContainEqual([120, 0, 3, 1, 1]);
    // (0, 2): the north-west corner, height 7, the texture's origin.
    expect(vertices).toContainEqual([100, 20, 7, 0, 0]);
    for (const [x, y, , s, t] of vertices) {
      expect(s).toBeCloseTo((x - 100) / 20, 6);
      expect(t).toBeCloseTo((20 - y) / 20, 6);
    }
  });

  it("cuts each cell's triangles into pieces of at most MAX_PIECE_M in their own plane", () => {
    // One 5 m cell, not planar: a (0,0) = 0, b (1,0) = 1, c (1,1) = 0.5, d (0,1) = 2, so a-c is the flatter diagonal.
    const g = makeDrapeGeometry({ minX: 100, minY: 0, spacing: 5, nx: 2, ny: 2, heights: [0, 1, 2, 0.5] }, corners);
    const onSurface = (x: number, y: number): number => {
      const [u, v] = [(x - 100) / 5, y / 5];
      // Triangle a-b-c where u >= v, a-c-d above.
      return u >= v ? u - 0.5 * v : 2 * v - 1.5 * u;
    };
    const tris = triangles(g);
    expect(tris.length).toBe(2 * 16);
    let area = 0;
    for (const tri of tris) {
      for (const [x, y, z] of tri) expect(z).toBeCloseTo(onSurface(x, y), 9);
      const legs = [0, 1, 2].map((k) => Math.hypot(tri[k][0] - tri[(k + 1) % 3][0], tri[k][1] - tri[(k + 1) % 3][1]));
      expect(Math.min(...legs)).toBeLessThanOrEqual(MAX_PIECE_M + 1e-9);
      legs.sort((a, b) => a - b);
      expect(legs[1]).toBeLessThanOrEqual(MAX_PIECE_M + 1e-9);
      const [p, q, r] = tri;
      area += Math.abs((q[0] - p[0]) * (r[1] - p[1]) - (r[0] - p[0]) * (q[1] - p[1])) / 2;
    }
    // The pieces tile the cell: no gap, no overlap.
    expect(area).toBeCloseTo(25, 9);
  });

  it("splits each cell along the diagonal whose ends differ less in height", () => {
    const cell = (heights: number[]) =>
      triangles(makeDrapeGeometry({ minX: 100, minY: 0, spacing: 1, nx: 2, ny: 2, heights }, corners)).map((t) =>
        t.map((v) => [v[0] - 100, v[1]]),
      );
    // a (0,0) = 0, b (1,0) = 0, c (1,1) = 0, d (0,1) = 5: a-c is flat, so a-b-c and a-c-d.
    expect(cell([0, 0, 5, 0])).toEqual([
      [
        [0, 0],
        [1, 0],
        [1, 1],
      ],
      [
        [0, 0],
        [1, 1],
        [0, 1],
      ],
    ]);
    // c (1,1) = 5: b-d is now the flatter diagonal, so a-b-d and b-c-d.
    expect(cell([0, 0, 0, 5])).toEqual([
      [
        [0, 0],
        [1, 0],
        [0, 1],
      ],
      [
        [1, 0],
        [1, 1],
        [0, 1],
      ],
    ]);
  });

  it("names what is wrong with a malformed grid", () => {
    expect(() => makeDrapeGeometry({ minX: 0, minY: 0, spacing: 1, nx: 2, ny: 2, heights: [0, 0, 0] }, corners)).toThrow(
      /2 x 2 .* 3 heights/,
    );
    expect(() => makeDrapeGeometry({ minX: 0, minY: 0, spacing: 1, nx: 2, ny: 2, heights: [0, 0, 0, 0] }, corners.slice(0, 3))).toThrow(
      /4 corners/,
    );
  });
});
