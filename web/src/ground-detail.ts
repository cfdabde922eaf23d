// The ground's detail texture (grass blades, asphalt grain, paving grit), added
// per pixel to draped ground patches: the server leaves it out of them, as it
// is finer than any texel it sends, and names each texel's kind in the
// patch's alpha (255 - kind; 255 none; WATER_ALPHA water). The model is
// cluster/core/src/ground_detail.rs; GROUND_DETAIL_GLSL is its
// detail_from_origin, and detailFromOrigin below the same in TypeScript, both
// pinned by proto/golden/ground-detail.json (ground-detail.test.ts, and the
// GLSL in the browser by e2e/frame.spec.ts).
//
// A point is taken relative to an origin on the PERIOD_M grid, on which every
// octave's lattice lines up: the origin's lattice cell is an integer (its
// cell times the octave's cells per period, wrapped to 32 bits), and the
// offset is small, so single precision is enough at any coordinate
// magnitude.

/** One octave: value noise of lattice spacing `wavelength` metres, scaled by `amplitude`, on lattice `seed`. */
export interface Octave {
  wavelength: number;
  amplitude: number;
  seed: number;
}

/** Two octaves per kind: kind k (1 grass, 2 asphalt, 3 paving) is row k - 1. */
export const DETAIL_OCTAVES: readonly (readonly Octave[])[] = [
  [
    { wavelength: 0.05, amplitude: 0.3, seed: 11 },
    { wavelength: 0.015, amplitude: 0.2, seed: 12 },
  ],
  [
    { wavelength: 0.012, amplitude: 0.25, seed: 13 },
    { wavelength: 0.04, amplitude: 0.12, seed: 14 },
  ],
  [
    { wavelength: 0.01, amplitude: 0.1, seed: 15 },
    { wavelength: 0.05, amplitude: 0.06, seed: 16 },
  ],
];

/** The period (metres) on which every octave's lattice lines up. */
export const PERIOD_M = 0.6;

/**
 * A ground patch's alpha byte on water (WATER_ALPHA in ground_detail.rs):
 * no detail kind, so no grain.
 */
export const WATER_ALPHA = 128;

/** The detail kind a ground patch's alpha byte names (0: none, as on water). */
export function kindOfAlpha(a: number): number {
  const k = 255 - a;
  return k >= 1 && k <= DETAIL_OCTAVES.length ? k : 0;
}

/** The origin cell (PERIOD_M units) at or below coordinate x. */
export function originCell(x: number): number {
  return Math.floor(x / PERIOD_M);
}

/**
 * A ground patch's detail origin cell: on the PERIOD_M grid at its top-left
 * corner (corners TL, TR, BR, BL), as the bench compositor takes it.
 */
export function detailOrigin(corners: readonly { x: number; y: number }[]): [number, number] {
  return [originCell(corners[0].x), originCell(corners[0].y)];
}

/** Lattice cells of an octave per PERIOD_M. */
export function cellsPerPeriod(o: Octave): number {
  return Math.round(PERIOD_M / o.wavelength);
}

/** Wellons' lowbias32: a bijective 32-bit integer mix. */
export function lowbias32(x: number): number {
  x = (x ^ (x >>> 16)) >>> 0;
  x = Math.imul(x, 0x7feb352d) >>> 0;
  x = (x ^ (x >>> 15)) >>> 0;
  x = Math.imul(x, 0x846ca68b) >>> 0;
  return (x ^ (x >>> 16)) >>> 0;
}

/** A lattice point's value in [-1, 1). */
export function lattice(i: number, j: number, seed: number): number {
  const h = lowbias32((i ^ lowbias32((j ^ lowbias32(seed)) >>> 0)) >>> 0);
  return (h >>> 8) / 8388608 - 1;
}

const f = Math.fround;
const quintic = (t: number) => f(f(f(t * t) * t) * f(f(t * f(f(t * 6) - 15)) + 10));

function fade(footprint: number, wavelength: number): number {
  const t = Math.min(1, Math.max(0, f(f(f(footprint / wavelength) - 0.125) / f(1 / 3 - 0.125))));
  return f(1 - f(f(t * t) * f(3 - 2 * t)));
}

/**
 * The detail factor (mean 1) of ground of `kind` at `local` metres from the
 * origin of cell `cell` (originCell of each coordinate), seen with a pixel
 * `footprint` metres wide: detail_from_origin in single precision.
 */
export function detailFromOrigin(
  kind: number,
  cell: readonly [number, number],
  local: readonly [number, number],
  footprint: number,
): number {
  const row = DETAIL_OCTAVES[kind - 1];
  if (!row) return 1;
  let d = 1;
  for (const o of row) {
    const wl = f(o.wavelength);
    const w = fade(f(footprint), wl);
    if (w === 0) continue;
    const qx = f(f(local[0]) / wl);
    const qy = f(f(local[1]) / wl);
    const cx = Math.floor(qx);
    const cy = Math.floor(qy);
    const m = cellsPerPeriod(o);
    const i = (Math.imul(cell[0] >>> 0, m) + cx) >>> 0;
    const j = (Math.imul(cell[1] >>> 0, m) + cy) >>> 0;
    const u = quintic(f(qx - cx));
    const v = quintic(f(qy - cy));
    const h = (di: number, dj: number) => lattice((i + di) >>> 0, (j + dj) >>> 0, o.seed);
    const lo = f(h(0, 0) + f(u * f(h(1, 0) - h(0, 0))));
    const hi = f(h(0, 1) + f(u * f(h(1, 1) - h(0, 1))));
    d = f(d + f(f(f(o.amplitude) * w) * f(lo + f(v * f(hi - lo)))));
  }
  return d;
}

const glslFloat = (x: number) => (Number.isInteger(x) ? x.toFixed(1) : String(x));

/**
 * GLSL ES 3.00 of `float groundDetail(uint kind, uvec2 cell, vec2 local, float
 * footprint)`, with the octave table as constants, and sRGB decode/encode.
 */
export const GROUND_DETAIL_GLSL = `
const vec4 DETAIL_OCTAVES[${DETAIL_OCTAVES.length * 2}] = vec4[](
  ${DETAIL_OCTAVES.flat()
    .map((o) => `vec4(${glslFloat(o.wavelength)}, ${glslFloat(o.amplitude)}, ${glslFloat(o.seed)}, ${glslFloat(cellsPerPeriod(o))})`)
    .join(",\n  ")});

uint lowbias32(uint x) {
  x ^= x >> 16u;
  x *= 0x7feb352du;
  x ^= x >> 15u;
  x *= 0x846ca68bu;
  return x ^ (x >> 16u);
}

float detailLattice(uint i, uint j, uint seed) {
  uint h = lowbias32(i ^ lowbias32(j ^ lowbias32(seed)));
  return float(h >> 8u) / 8388608.0 - 1.0;
}

float detailQuintic(float t) {
  return t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
}

float detailFade(float footprint, float wavelength) {
  float t = clamp((footprint / wavelength - 0.125) / (1.0 / 3.0 - 0.125), 0.0, 1.0);
  return 1.0 - t * t * (3.0 - 2.0 * t);
}

float groundDetail(uint kind, uvec2 cell, vec2 local, float footprint) {
  float d = 1.0;
  if (kind < 1u || kind > ${DETAIL_OCTAVES.length}u) return d;
  for (uint k = 0u; k < 2u; k++) {
    vec4 o = DETAIL_OCTAVES[(kind - 1u) * 2u + k];
    float w = detailFade(footprint, o.x);
    if (w == 0.0) continue;
    vec2 q = local / o.x;
    vec2 c = floor(q);
    uint m = uint(o.w);
    uint seed = uint(o.z);
    uint i = cell.x * m + uint(int(c.x));
    uint j = cell.y * m + uint(int(c.y));
    float u = detailQuintic(q.x - c.x);
    float v = detailQuintic(q.y - c.y);
    float h00 = detailLattice(i, j, seed);
    float h10 = detailLattice(i + 1u, j, seed);
    float h01 = detailLattice(i, j + 1u, seed);
    float h11 = detailLattice(i + 1u, j + 1u, seed);
    float lo = h00 + u * (h10 - h00);
    float hi = h01 + u * (h11 - h01);
    d += o.y * w * (lo + v * (hi - lo));
  }
  return d;
}

vec3 srgbDecode(vec3 c) {
  return mix(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, vec3(lessThanEqual(c, vec3(0.04045))));
}

vec3 srgbEncode(vec3 l) {
  l = clamp(l, 0.0, 1.0);
  return mix(1.055 * pow(l, vec3(1.0 / 2.4)) - 0.055, 12.92 * l, vec3(lessThanEqual(l, vec3(0.0031308))));
}
`;
