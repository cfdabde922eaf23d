// Tests for the near field's draped heightfield (nearfield.ts): vertices on
// the grid, texture coordinates from the patch corners, the renderer's
// choice of diagonal, and clear errors for malformed grids.
import { describe, expect, it } from "vitest";
import { makeDrapeGeometry } from "./nearfield";

const corners = [
  { x: 100, y: 20, z: 0 },
  { x: 120, y: 20, z: 0 },
  { x: 120, y: 0, z: 0 },
  { x: 100, y: 0, z: 0 },
];

describe("makeDrapeGeometry", () => {
  it("puts grid points at their heights with (s, t) from the corners, t down from the north edge", () => {
    const grid = { minX: 100, minY: 0, spacing: 10, nx: 3, ny: 3, heights: [1, 2, 3, 4, 5, 6, 7, 8, 9] };
    const g = makeDrapeGeometry(grid, corners);
    const p = g.getAttribute("position");
    const uv = g.getAttribute("uv");
    expect(p.count).toBe(9);
    // Grid point (i, j) = (2, 0): x = 120, y = 0 (south-east), height 3.
    expect([p.getX(2), p.getY(2), p.getZ(2)]).toEqual([120, 0, 3]);
    expect([uv.getX(2), uv.getY(2)]).toEqual([1, 1]);
    // (0, 2): the north-west corner, texture origin.
    expect([p.getX(6), p.getY(6), uv.getX(6) + 0, uv.getY(6) + 0]).toEqual([100, 20, 0, 0]);
    expect(g.index!.count).toBe(4 * 6);
  });

  it("splits each cell along the diagonal whose ends differ less in height", () => {
    // One cell: a (0,0)=0, b (1,0)=0, c (1,1)=0, d (0,1)=5: a-c is flat, so a-b-c and a-c-d.
    const flatAc = makeDrapeGeometry({ minX: 100, minY: 0, spacing: 20, nx: 2, ny: 2, heights: [0, 0, 5, 0] }, corners);
    expect(Array.from(flatAc.index!.array)).toEqual([0, 1, 3, 0, 3, 2]);
    // c (1,1) = 5: b-d is now the flatter diagonal, so a-b-d and b-c-d.
    const flatBd = makeDrapeGeometry({ minX: 100, minY: 0, spacing: 20, nx: 2, ny: 2, heights: [0, 0, 0, 5] }, corners);
    expect(Array.from(flatBd.index!.array)).toEqual([0, 1, 2, 1, 3, 2]);
  });

  it("names what is wrong with a malformed grid", () => {
    expect(() => makeDrapeGeometry({ minX: 0, minY: 0, spacing: 1, nx: 2, ny: 2, heights: [0, 0, 0] }, corners)).toThrow(/2 x 2 .* 3 heights/);
    expect(() => makeDrapeGeometry({ minX: 0, minY: 0, spacing: 1, nx: 2, ny: 2, heights: [0, 0, 0, 0] }, corners.slice(0, 3))).toThrow(/4 corners/);
  });
});
