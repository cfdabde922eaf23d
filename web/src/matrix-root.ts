// 2D affine maps of the screen and their principal n-th roots, for the fast
// exponentiation blur (paper 6.3): T = M^(1/n) must satisfy T^i T^j = T^(i+j),
// so the blur can add the image shifted by T^(2^j) into itself lg n times.
// The root is taken by repeated principal square roots (n a power of two),
// each in closed form: the 2x2 linear part's (Higham, "Functions of
// Matrices", 6.2), then the translation from a well-conditioned 2x2 solve.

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

/**
 * The principal square root of an affine map x -> A x + t. Its linear part
 * is the principal root of the 2x2 A in closed form, R = (A + s I) / r with
 * s = sqrt(det A) and r = sqrt(tr A + 2 s) (Cayley-Hamilton: R^2 = A); its
 * translation u solves R u + u = t, and R + I is well conditioned (the
 * principal root's eigenvalues have positive real parts). Iterating on the
 * 3x3 homogeneous matrix instead (Denman-Beavers) loses the translation of
 * a nearly singular map: its condition grows as |t| / det A. Undefined
 * where hasNoRealRoot.
 */
export function sqrtAffine(m: Affine2): Affine2 | undefined {
  if (hasNoRealRoot(m)) return undefined;
  const s = Math.sqrt(m.a * m.d - m.b * m.c);
  const r = Math.sqrt(m.a + m.d + 2 * s);
  if (!(r > 0) || !Number.isFinite(r)) return undefined;
  const a = (m.a + s) / r;
  const b = m.b / r;
  const c = m.c / r;
  const d = (m.d + s) / r;
  const det = (a + 1) * (d + 1) - b * c;
  const e = ((d + 1) * m.e - b * m.f) / det;
  const f = ((a + 1) * m.f - c * m.e) / det;
  return { a, b, c, d, e, f };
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
