import { describe, expect, it } from "vitest";
import { MAX_TRIANGLES, rightTriangles } from "./mesh";

describe("rightTriangles", () => {
  it("makes right triangles whose short sides are both the side", () => {
    const m = rightTriangles(8, 64);
    expect(m.triangles).toBe(2 * 8 * 8);
    const at = (k: number) => [m.vertices[2 * k], m.vertices[2 * k + 1]];
    for (let t = 0; t < m.indices.length; t += 3) {
      const [a, b, c] = [0, 1, 2].map((j) => at(m.indices[t + j]));
      const d2 = (p: number[], q: number[]) => (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2;
      expect([d2(a, b), d2(b, c), d2(c, a)].sort((x, y) => x - y)).toEqual([64, 64, 128]);
    }
  });

  it("stops small sides at the triangle cap", () => {
    expect(rightTriangles(1, 1024).triangles).toBe(MAX_TRIANGLES);
    expect(rightTriangles(1024, 1024).triangles).toBe(2);
  });
});
