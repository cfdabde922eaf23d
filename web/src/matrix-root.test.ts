// Tests for the principal roots of 2D affine maps (matrix-root.ts): closed
// forms for translations, rotations and scalings, root^n = M on general maps,
// and no real root for half turns and reflections. scipy's
// fractional_matrix_power checks the same code from outside
// (cluster/tests/oracles/matrix_root_scipy.py).
import fc from "fast-check";
import { describe, expect, it } from "vitest";
import {
  apply,
  compose,
  distance,
  hasNoRealRoot,
  IDENTITY,
  invert,
  isPowerOfTwo,
  power,
  rootAffine,
  sqrtAffine,
  type Affine2,
} from "./matrix-root";

const rotation = (deg: number, e = 0, f = 0): Affine2 => {
  const t = (deg * Math.PI) / 180;
  return { a: Math.cos(t), b: -Math.sin(t), c: Math.sin(t), d: Math.cos(t), e, f };
};

describe("affine maps", () => {
  it("apply moves known points: a quarter turn about (10, 20), then a shift", () => {
    // x' = 10 - (y - 20) + 3, y' = 20 + (x - 10) - 4.
    const m = rotation(90, 10 + 20 + 3, 20 - 10 - 4);
    const p = apply(m, 15, 22);
    expect(p.x).toBeCloseTo(11, 12);
    expect(p.y).toBeCloseTo(21, 12);
    const q = apply({ a: 2, b: 3, c: 5, d: 7, e: 11, f: 13 }, 1, 10);
    expect(q).toEqual({ x: 2 + 30 + 11, y: 5 + 70 + 13 });
  });

  it("compose applies the right-hand map first, and invert undoes a map", () => {
    const p = rotation(35, 4, -9);
    const q = { a: 1.2, b: 0.4, c: -0.3, d: 0.9, e: 7, f: 2 };
    for (const [x, y] of [
      [0, 0],
      [13, -4],
      [-250, 1e3],
    ]) {
      const viaBoth = apply(compose(p, q), x, y);
      const inner = apply(q, x, y);
      const stepwise = apply(p, inner.x, inner.y);
      expect(Math.hypot(viaBoth.x - stepwise.x, viaBoth.y - stepwise.y)).toBeLessThan(1e-9);
      const back = apply(invert(q)!, inner.x, inner.y);
      expect(Math.hypot(back.x - x, back.y - y)).toBeLessThan(1e-9);
    }
    expect(distance(compose(q, invert(q)!), IDENTITY)).toBeLessThan(1e-12);
  });

  it("has no inverse for a collapse or a map with infinite coefficients", () => {
    expect(invert({ a: 1, b: 2, c: 2, d: 4, e: 1, f: 1 })).toBeUndefined();
    expect(invert({ ...IDENTITY, d: 0 })).toBeUndefined();
    expect(invert({ ...IDENTITY, a: Infinity })).toBeUndefined();
    expect(invert({ ...IDENTITY, a: Number.NaN })).toBeUndefined();
  });

  it("measures distance as the largest coefficient difference", () => {
    const p = { a: 1, b: 0.5, c: -2, d: 1, e: 300, f: -4 };
    expect(distance(p, p)).toBe(0);
    expect(distance(p, { ...p, e: 303 })).toBe(3);
    expect(distance(p, { ...p, b: 0.25, f: -10 })).toBe(6);
    expect(distance({ ...p, c: -1 }, p)).toBe(1);
  });

  it("knows the powers of two", () => {
    for (const n of [1, 2, 4, 64, 1024, 2 ** 30]) expect(isPowerOfTwo(n), `${n}`).toBe(true);
    for (const n of [0, 3, 6, 12, -2, -4, 0.5, 2.5, 4.000001, Number.NaN, Infinity]) expect(isPowerOfTwo(n), `${n}`).toBe(false);
  });
});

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
    expect(() => rootAffine(IDENTITY, 0)).toThrow(/power of two, got 0/);
  });

  it("finds the root of a nearly singular map, whose eigenvalues are 2 and 5e-9", () => {
    // A root exists (both eigenvalues positive); the iteration must not give up on it.
    const m = { a: 1, b: 1, c: 1, d: 1 + 1e-8, e: 1, f: 2 };
    for (const n of [2, 16]) {
      const r = rootAffine(m, n);
      expect(r, `n = ${n}`).toBeDefined();
      expect(distance(power(r!, n), m), `n = ${n}`).toBeLessThan(1e-9);
    }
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

describe("the matrix root over random maps (fast-check)", () => {
  // Rotations up to 1e-6 degrees short of a half turn, scales from nearly
  // singular (1e-4) to large zoom (1e3), shears, translations of 10 km:
  // M^(1/n) raised to the n is M again, to rounding scaled by M's size
  // and, near a half turn or a singular axis, by how ill-conditioned the
  // root is there.
  const map = fc
    .record({
      deg: fc.oneof(fc.double({ min: -179.999999, max: 179.999999, noNaN: true }), fc.constantFrom(0, 1e-9, -1e-9, 179.999999)),
      sx: fc.oneof(fc.double({ min: 1e-4, max: 1e3, noNaN: true }), fc.constantFrom(1, 1 + 1e-12)),
      sy: fc.double({ min: 1e-4, max: 1e3, noNaN: true }),
      shear: fc.double({ min: -0.5, max: 0.5, noNaN: true }),
      e: fc.double({ min: -1e4, max: 1e4, noNaN: true }),
      f: fc.double({ min: -1e4, max: 1e4, noNaN: true }),
    })
    .map(({ deg, sx, sy, shear, e, f }) => {
      const r = rotation(deg);
      return compose(r, { a: sx, b: shear * sx, c: 0, d: sy, e: 0, f: 0 }, e, f);
    });
  function composeShift(m: Affine2, e: number, f: number): Affine2 {
    return { ...m, e: m.e + e, f: m.f + f };
  }
  function compose(p: Affine2, q: Affine2, e: number, f: number): Affine2 {
    return composeShift(
      { a: p.a * q.a + p.b * q.c, b: p.a * q.b + p.b * q.d, c: p.c * q.a + p.d * q.c, d: p.c * q.b + p.d * q.d, e: 0, f: 0 },
      e,
      f,
    );
  }
  it("M^(1/n) to the n is M", () => {
    fc.assert(
      fc.property(map, fc.constantFrom(2, 4, 16, 64), (m, n) => {
        const root = rootAffine(m, n);
        if (hasNoRealRoot(m)) return root === undefined;
        expect(root).toBeDefined();
        const size = Math.max(1, Math.abs(m.a), Math.abs(m.b), Math.abs(m.c), Math.abs(m.d), Math.abs(m.e), Math.abs(m.f));
        const det = m.a * m.d - m.b * m.c;
        const condition = Math.max(1, (m.a * m.a + m.b * m.b + m.c * m.c + m.d * m.d) / Math.abs(det));
        // Distance from a half turn: the root's rotation nears 180/n degrees there.
        const turn = Math.max(1e-6, Math.PI - Math.abs(Math.atan2(m.c - m.b, m.a + m.d)));
        expect(distance(power(root!, n), m)).toBeLessThan((1e-9 * size * condition * n) / turn);
        return true;
      }),
      { numRuns: 400, seed: 18 },
    );
  });
});
