// Tests for the principal roots of 2D affine maps (matrix-root.ts): closed
// forms for translations, rotations and scalings, root^n = M on general maps,
// and no real root for half turns and reflections. scipy's
// fractional_matrix_power checks the same code from outside
// (cluster/tests/oracles/matrix_root_scipy.py).
import { describe, expect, it } from "vitest";
import { compose, distance, hasNoRealRoot, IDENTITY, invert, power, rootAffine, sqrtAffine, type Affine2 } from "./matrix-root";

const rotation = (deg: number, e = 0, f = 0): Affine2 => {
  const t = (deg * Math.PI) / 180;
  return { a: Math.cos(t), b: -Math.sin(t), c: Math.sin(t), d: Math.cos(t), e, f };
};

describe("rootAffine", () => {
  it("divides a translation by n", () => {
    const r = rootAffine({ ...IDENTITY, e: 48, f: -16 }, 16)!;
    expect(distance(r, { ...IDENTITY, e: 3, f: -1 })).toBeLessThan(1e-12);
  });

  it("divides a rotation's angle by n", () => {
    for (const deg of [1, 30, 90, 150, 179, -120]) {
      expect(distance(rootAffine(rotation(deg), 8)!, rotation(deg / 8))).toBeLessThan(1e-12);
    }
  });

  it("takes the n-th root of a scaling about a point", () => {
    // Scale by 4 about (100, 50): x' = 4 x - 300.
    const m = { a: 4, b: 0, c: 0, d: 4, e: -300, f: -150 };
    const r = rootAffine(m, 4)!;
    const s = Math.SQRT2;
    expect(distance(r, { a: s, b: 0, c: 0, d: s, e: 100 * (1 - s), f: 50 * (1 - s) })).toBeLessThan(1e-12);
  });

  it("gives a root whose n-th power is the map, for rotation, scale, shear and translation together", () => {
    const m = compose({ a: 1.3, b: 0.2, c: -0.1, d: 0.8, e: 12, f: -7 }, rotation(70, 300, 200));
    for (const n of [1, 2, 4, 16, 64, 256]) {
      const r = rootAffine(m, n)!;
      expect(distance(power(r, n), m), `n = ${n}`).toBeLessThan(1e-9);
    }
  });

  it("is the inverse of the root of the inverse", () => {
    const m = compose({ a: 0.9, b: 0.1, c: 0, d: 1.1, e: 5, f: 3 }, rotation(-40, 10, -20));
    expect(distance(invert(rootAffine(m, 8)!)!, rootAffine(invert(m)!, 8)!)).toBeLessThan(1e-12);
  });

  it("rejects n that is not a power of two", () => {
    expect(() => rootAffine(IDENTITY, 12)).toThrow(/power of two, got 12/);
  });
});

describe("maps with no real root", () => {
  it("finds none for a half turn, a reflection, a negative scale or a collapse", () => {
    expect(hasNoRealRoot(rotation(180, 5, 5))).toBe(true);
    expect(hasNoRealRoot({ ...IDENTITY, d: -1 })).toBe(true);
    expect(hasNoRealRoot({ ...IDENTITY, a: -2, d: -0.5 })).toBe(true);
    expect(hasNoRealRoot({ ...IDENTITY, d: 0 })).toBe(true);
    expect(sqrtAffine(rotation(180))).toBeUndefined();
    expect(rootAffine({ ...IDENTITY, a: -1 }, 16)).toBeUndefined();
  });

  it("still finds one just short of a half turn, and for a shear", () => {
    expect(hasNoRealRoot(rotation(179.9))).toBe(false);
    expect(distance(rootAffine(rotation(179.9), 2)!, rotation(89.95))).toBeLessThan(1e-9);
    const shear = { ...IDENTITY, b: 3 };
    expect(distance(rootAffine(shear, 4)!, { ...IDENTITY, b: 0.75 })).toBeLessThan(1e-12);
  });
});
