// Tests for the fast exponentiation blur's plan (blur.ts): one sample per
// pixel of streak in powers of two, and a pass schedule whose product
// prod_j (1 + T^(2^j)) expands to exactly the n shifts sum_i T^i that the
// brute-force average draws.
import { describe, expect, it } from "vitest";
import { bruteSamples, passSchedule, sampleCount } from "./blur";
import { compose, distance, IDENTITY, power, rootAffine, type Affine2 } from "./matrix-root";

const pan: Affine2 = { a: Math.cos(0.05), b: -Math.sin(0.05), c: Math.sin(0.05), d: Math.cos(0.05), e: -40, f: 12 };

describe("sampleCount", () => {
  it("is 0 for a still camera and one per pixel, in powers of two, up to the limit", () => {
    expect(sampleCount(0, 64)).toBe(0);
    expect(sampleCount(0.49, 64)).toBe(0);
    expect(sampleCount(0.5, 64)).toBe(2);
    expect(sampleCount(2, 64)).toBe(2);
    expect(sampleCount(2.1, 64)).toBe(4);
    expect(sampleCount(16, 64)).toBe(16);
    expect(sampleCount(17, 64)).toBe(32);
    expect(sampleCount(500, 64)).toBe(64);
    expect(sampleCount(500, 1)).toBe(0);
    expect(sampleCount(Number.NaN, 64)).toBe(0);
  });
});

describe("passSchedule", () => {
  it("has lg n passes, each shift twice the last (the square of it), the first the n-th root", () => {
    const passes = passSchedule(pan, 16)!;
    expect(passes).toHaveLength(4);
    expect(distance(passes[0], rootAffine(pan, 16)!)).toBeLessThan(1e-15);
    for (let j = 1; j < passes.length; j++) {
      expect(distance(passes[j], compose(passes[j - 1], passes[j - 1]))).toBe(0);
    }
    // The last pass shifts by half the frame's motion.
    expect(distance(passes[3], rootAffine(pan, 2)!)).toBeLessThan(1e-9);
  });

  it("expands to the brute-force average's n sample maps, each once", () => {
    for (const n of [2, 4, 8, 32]) {
      const passes = passSchedule(pan, n)!;
      // Pass j maps the sample point q to q or passes[j] q; every choice of
      // the lg n passes is one term of the product: the composed maps.
      let terms: Affine2[] = [IDENTITY];
      for (const shift of passes) terms = terms.flatMap((t) => [t, compose(t, shift)]);
      const brute = bruteSamples(pan, n)!;
      expect(terms).toHaveLength(n);
      const unmatched = [...brute];
      for (const t of terms) {
        const k = unmatched.findIndex((b) => distance(b, t) < 1e-9);
        expect(k, `term ${JSON.stringify(t)} is one of U^i`).toBeGreaterThanOrEqual(0);
        unmatched.splice(k, 1);
      }
      expect(unmatched).toEqual([]);
      // And the samples span the whole frame: U^n is the motion itself.
      expect(distance(compose(brute[n - 1], brute[1]), pan)).toBeLessThan(1e-9);
    }
  });

  it("is undefined for a half turn (drawn unblurred) and rejects n that is not a power of two", () => {
    expect(passSchedule({ a: -1, b: 0, c: 0, d: -1, e: 0, f: 0 }, 8)).toBeUndefined();
    expect(() => passSchedule(pan, 6)).toThrow(/power of two, got 6/);
  });

  it("walks a translation in equal steps", () => {
    const samples = bruteSamples({ ...IDENTITY, e: 32 }, 8)!;
    expect(samples.map((s) => Number(s.e.toFixed(9)))).toEqual([0, 4, 8, 12, 16, 20, 24, 28]);
    expect(distance(power(samples[1], 8), { ...IDENTITY, e: 32 })).toBeLessThan(1e-12);
  });
});
