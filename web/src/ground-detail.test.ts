// The TypeScript model of the ground detail texture against the golden
// vectors the renderer's model writes (proto/golden/ground-detail.json): the
// same octave table, the same lattice values bit for bit, and the same detail
// at every sample, origins far from zero included.
import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";
import { DETAIL_OCTAVES, detailFromOrigin, kindOfAlpha, lattice, lowbias32, PERIOD_M, WATER_ALPHA } from "./ground-detail";

interface Golden {
  period: number;
  water_alpha: number;
  octaves: { wavelength: number; amplitude: number; seed: number }[][];
  lattice: [number, number, number, number][];
  samples: { kind: number; cell: [number, number]; local: [number, number]; footprint: number; detail: number }[];
}

const golden: Golden = JSON.parse(readFileSync(new URL("../../proto/golden/ground-detail.json", import.meta.url), "utf8"));

describe("ground detail", () => {
  it("has the renderer's octave table and period", () => {
    expect(PERIOD_M).toBe(golden.period);
    expect(DETAIL_OCTAVES.length).toBe(golden.octaves.length);
    golden.octaves.forEach((row, k) =>
      row.forEach((o, n) => {
        const mine = DETAIL_OCTAVES[k][n];
        expect(mine.wavelength).toBe(o.wavelength);
        expect(Math.fround(mine.amplitude)).toBe(o.amplitude);
        expect(mine.seed).toBe(o.seed);
      }),
    );
  });

  it("hashes the lattice bit for bit", () => {
    expect(lowbias32(0)).toBe(0);
    for (const [i, j, seed, value] of golden.lattice) expect(lattice(i, j, seed)).toBe(value);
  });

  it("gives the renderer's detail at every golden sample", () => {
    let worst = 0;
    for (const s of golden.samples) {
      worst = Math.max(worst, Math.abs(detailFromOrigin(s.kind, s.cell, s.local, s.footprint) - s.detail));
    }
    expect(golden.samples.length).toBeGreaterThan(100);
    expect(worst).toBeLessThan(2e-3);
    // The samples are not all 1: they test the noise, not only the fade.
    expect(golden.samples.filter((s) => Math.abs(s.detail - 1) > 0.05).length).toBeGreaterThan(golden.samples.length / 3);
  });

  it("reads the kind from a patch's alpha", () => {
    expect([255, 254, 253, 252, 251, 0].map(kindOfAlpha)).toEqual([0, 1, 2, 3, 0, 0]);
    expect(WATER_ALPHA).toBe(golden.water_alpha);
    expect(kindOfAlpha(WATER_ALPHA)).toBe(0);
  });
});
