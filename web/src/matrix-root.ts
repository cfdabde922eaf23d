// 2D affine maps of the screen and their principal n-th roots, for the fast
// exponentiation blur (paper 6.3): T = M^(1/n) must satisfy T^i T^j = T^(i+j),
// so the blur can add the image shifted by T^(2^j) into itself lg n times.
// The root is taken by repeated principal square roots (n a power of two),
// each by the determinant-scaled Denman-Beavers iteration, which is stable
// where a root exists (Higham, "Functions of Matrices", 6.3).

/** x' = a x + b y + e, y' = c x + d y + f. */
export interface Affine2 {
  a: number;
  b: number;
  c: number;
  d: number;
  e: number;
  f: number;
}

export const IDENTITY: Affine2 = { a: 1, b: 0, c: 0, d: 1, e: 0, f: 0 };

/** p q: first q, then p. */
export function compose(p: Affine2, q: Affine2): Affine2 {
  return {
    a: p.a * q.a + p.b * q.c,
    b: p.a * q.b + p.b * q.d,
    c: p.c * q.a + p.d * q.c,
    d: p.c * q.b + p.d * q.d,
    e: p.a * q.e + p.b * q.f + p.e,
    f: p.c * q.e + p.d * q.f + p.f,
  };
}

export function apply(m: Affine2, x: number, y: number): { x: number; y: number } {
  return { x: m.a * x + m.b * y + m.e, y: m.c * x + m.d * y + m.f };
}

/** The inverse, or undefined for a singular map. */
export function invert(m: Affine2): Affine2 | undefined {
  const det = m.a * m.d - m.b * m.c;
  if (!(Math.abs(det) > 0) || !Number.isFinite(det)) return undefined;
  const a = m.d / det;
  const b = -m.b / det;
  const c = -m.c / det;
  const d = m.a / det;
  return { a, b, c, d, e: -(a * m.e + b * m.f), f: -(c * m.e + d * m.f) };
}

/** m^k for a whole k >= 0, by repeated squaring. */
export function power(m: Affine2, k: number): Affine2 {
  let result = IDENTITY;
  let base = m;
  for (let e = k; e > 0; e = Math.floor(e / 2)) {
    if (e % 2 === 1) result = compose(result, base);
    base = compose(base, base);
  }
  return result;
}

/** Largest absolute difference of the six coefficients. */
export function distance(p: Affine2, q: Affine2): number {
  return Math.max(
    Math.abs(p.a - q.a),
    Math.abs(p.b - q.b),
    Math.abs(p.c - q.c),
    Math.abs(p.d - q.d),
    Math.abs(p.e - q.e),
    Math.abs(p.f - q.f),
  );
}

/**
 * Whether the linear part has an eigenvalue on the closed negative real axis
 * (a reflection, det <= 0; a 180 degree rotation; any flip through a negative
 * scale). Such a map has no real principal root: its root would be complex
 * (scipy's fractional_matrix_power returns one), and the real part of a
 * complex root is no longer a root, nor a motion between the two frames.
 */
export function hasNoRealRoot(m: Affine2): boolean {
  const det = m.a * m.d - m.b * m.c;
  if (!(det > 0)) return true;
  const half = (m.a + m.d) / 2;
  const disc = half * half - det;
  // Complex eigenvalues are fine; real ones must both be positive (their
  // product det is, so the smaller one decides).
  return disc >= 0 && half - Math.sqrt(disc) <= 0;
}

type M3 = Float64Array;

function m3(m: Affine2): M3 {
  return Float64Array.of(m.a, m.b, m.e, m.c, m.d, m.f, 0, 0, 1);
}

function det3(m: M3): number {
  return m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6]);
}

function inv3(m: M3): M3 {
  const det = det3(m);
  const r = Float64Array.of(
    m[4] * m[8] - m[5] * m[7],
    m[2] * m[7] - m[1] * m[8],
    m[1] * m[5] - m[2] * m[4],
    m[5] * m[6] - m[3] * m[8],
    m[0] * m[8] - m[2] * m[6],
    m[2] * m[3] - m[0] * m[5],
    m[3] * m[7] - m[4] * m[6],
    m[1] * m[6] - m[0] * m[7],
    m[0] * m[4] - m[1] * m[3],
  );
  for (let k = 0; k < 9; k++) r[k] /= det;
  return r;
}

const MAX_ITERATIONS = 60;

function fromM3(y: M3): Affine2 {
  return { a: y[0], b: y[1], c: y[3], d: y[4], e: y[2], f: y[5] };
}

/**
 * The principal square root by the scaled Denman-Beavers iteration on the
 * 3x3 homogeneous matrix: Y0 = M, Z0 = I, Y <- (mu Y + Z^-1 / mu) / 2,
 * Z <- (mu Z + Y^-1 / mu) / 2, with mu = |det Y det Z|^(-1/6); Y tends to
 * M^(1/2), Z to M^(-1/2). The root of an affine map is affine, so the bottom
 * row comes out as (0, 0, 1) and is dropped. Undefined where hasNoRealRoot.
 */
export function sqrtAffine(m: Affine2): Affine2 | undefined {
  if (hasNoRealRoot(m)) return undefined;
  let y = m3(m);
  let z = m3(IDENTITY);
  let scaling = true;
  let last = Infinity;
  for (let k = 0; k < MAX_ITERATIONS; k++) {
    const mu = scaling ? Math.pow(Math.abs(det3(y) * det3(z)), -1 / 6) : 1;
    const yi = inv3(y);
    const zi = inv3(z);
    const ny = new Float64Array(9);
    const nz = new Float64Array(9);
    let change = 0;
    let size = 0;
    for (let i = 0; i < 9; i++) {
      ny[i] = (mu * y[i] + zi[i] / mu) / 2;
      nz[i] = (mu * z[i] + yi[i] / mu) / 2;
      change = Math.max(change, Math.abs(ny[i] - y[i]));
      size = Math.max(size, Math.abs(ny[i]));
    }
    if (!Number.isFinite(size)) return undefined;
    y = ny;
    z = nz;
    if (scaling) {
      // Scaling speeds the early steps; near convergence it only adds rounding.
      scaling = change > 1e-2 * size;
    } else if (change <= 1e-14 * size || change >= last) {
      // Quadratic convergence ends at rounding level, where the steps stop shrinking.
      return fromM3(y);
    }
    last = scaling ? Infinity : change;
  }
  return undefined;
}

/** Whether n is a power of two, 1 included. */
export function isPowerOfTwo(n: number): boolean {
  return Number.isInteger(n) && n >= 1 && (n & (n - 1)) === 0;
}

/**
 * M^(1/n), the principal root, for n a power of two: lg n principal square
 * roots (the principal root of a principal root is the principal root).
 * Undefined where M has no real principal root (see hasNoRealRoot).
 */
export function rootAffine(m: Affine2, n: number): Affine2 | undefined {
  if (!isPowerOfTwo(n)) throw new Error(`matrix root: n must be a power of two, got ${n}`);
  let r: Affine2 | undefined = m;
  for (let k = n; k > 1 && r; k /= 2) r = sqrtAffine(r);
  return r;
}
