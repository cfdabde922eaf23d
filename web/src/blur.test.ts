// Tests for the fast exponentiation blur's plan (blur.ts): one sample per
// pixel of streak in powers of two, and a pass schedule whose product
// prod_j (1 + T^(2^j)) expands to exactly the n shifts sum_i T^i that the
// brute-force average draws.
import * as THREE from "three";
import { describe, expect, it } from "vitest";
import { bruteSamples, MotionBlur, passSchedule, sampleCount } from "./blur";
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
    // The smallest limit the client takes (?blur=2) still blurs.
    expect(sampleCount(500, 2)).toBe(2);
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
    expect(() => passSchedule(pan, 6)).toThrow(/^blur: samples must be a power of two, got 6$/);
  });

  it("walks a translation in equal steps", () => {
    const samples = bruteSamples({ ...IDENTITY, e: 32 }, 8)!;
    expect(samples.map((s) => Number(s.e.toFixed(9)))).toEqual([0, 4, 8, 12, 16, 20, 24, 28]);
    expect(distance(power(samples[1], 8), { ...IDENTITY, e: 32 })).toBeLessThan(1e-12);
  });
});

/**
 * One copy of a drawn frame in an image: weight w times frame number `frame`
 * sampled at M p, for p the pixel (x right, y up, as gl_FragCoord).
 */
interface Term {
  w: number;
  m: Affine2;
  frame: number;
}

/** An image as a formula: a sum of terms, and whatever else shows in it (stale contents, a clear colour). */
interface Picture {
  terms: Term[];
  other: string[];
}

/**
 * A stand-in for THREE.WebGLRenderer that runs the blur's passes on pictures
 * instead of pixels. It takes the blur's fragment programs to do what the
 * paper's passes do: one that reads uWeight adds uWeight * src(uShift p) into
 * the target (with the additive blending it must be drawn with), the other
 * writes (src(p) + src(uShift p)) / 2. Textures are sampled the GL way, at
 * q / uViewport of the source's size; the canvas has a depth buffer holding
 * an older frame's depths; targets start with stale contents.
 */
class PictureGpu {
  readonly canvas = { width: 64, height: 48 };
  autoClear = true;
  readonly extensions: { has: (name: string) => boolean };
  readonly pictures = new Map<THREE.WebGLRenderTarget | null, Picture>();
  readonly targetTypes = new Set<THREE.TextureDataType>();
  private target: THREE.WebGLRenderTarget | null = null;
  private clearColor = new THREE.Color(0x336699);
  private clearAlpha = 1;

  constructor(extensions: string[]) {
    this.extensions = { has: (name) => extensions.includes(name) };
  }

  get clearState(): string {
    return `${this.clearColor.getHexString()}/${this.clearAlpha}`;
  }

  picture(target: THREE.WebGLRenderTarget | null): Picture {
    return this.pictures.get(target) ?? { terms: [], other: ["stale contents"] };
  }

  /** What the compositor's draw does: the frame, fitted to the target. */
  paint(target: THREE.WebGLRenderTarget | null, frame: number): void {
    const size = this.size(target);
    const fit: Affine2 = { ...IDENTITY, a: this.canvas.width / size.width, d: this.canvas.height / size.height };
    this.pictures.set(target, { terms: [{ w: 1, m: fit, frame }], other: [] });
  }

  setRenderTarget(target: THREE.WebGLRenderTarget | null): void {
    if (target) this.targetTypes.add(target.texture.type);
    this.target = target;
  }

  getClearColor(c: THREE.Color): THREE.Color {
    return c.copy(this.clearColor);
  }

  getClearAlpha(): number {
    return this.clearAlpha;
  }

  setClearColor(c: THREE.ColorRepresentation, alpha = 1): void {
    this.clearColor = new THREE.Color(c);
    this.clearAlpha = alpha;
  }

  clear(color = true): void {
    if (!color) return;
    const transparentBlack = this.clearColor.getHex() === 0 && this.clearAlpha === 0;
    this.pictures.set(this.target, { terms: [], other: transparentBlack ? [] : [`clear colour ${this.clearState}`] });
  }

  render(scene: THREE.Scene, _camera: THREE.Camera): void {
    if (this.autoClear) this.clear();
    const quad = scene.children[0] as THREE.Mesh;
    const material = quad.material as THREE.RawShaderMaterial;
    // What it takes on trust, it checks as far as it can: the vertex program
    // places the quad, the fragment program writes its colour from the inputs
    // the pass sets.
    if (!/gl_Position\s*=.*\bposition\b/.test(material.vertexShader)) throw new Error("the vertex program does not place the quad");
    for (const name of ["fragColor", "uSrc", "uShift", "uViewport"]) {
      if (!new RegExp(`\\b${name}\\b`).test(material.fragmentShader)) throw new Error(`the fragment program does not use ${name}`);
    }
    const u = material.uniforms;
    const src = [...this.pictures.keys()].find((t) => t?.texture === u.uSrc.value);
    if (src === undefined) throw new Error("the pass samples a texture that holds no picture");
    if (src === this.target) throw new Error("the pass reads the target it draws into");
    const el = (u.uShift.value as THREE.Matrix3).elements;
    // GLSL's mat3 is column-major: x' = el[0] x + el[3] y + el[6].
    const shift: Affine2 = { a: el[0], b: el[3], c: el[1], d: el[4], e: el[6], f: el[7] };
    const from = this.size(src);
    const viewport = u.uViewport.value as THREE.Vector2;
    const lookup: Affine2 = { ...IDENTITY, a: from.width / viewport.x, d: from.height / viewport.y };
    const at = (m: Affine2, w: number) => (t: Term) => ({ w: t.w * w, m: compose(t.m, m), frame: t.frame });
    const source = this.picture(src);
    const weighted = /\buWeight\b/.test(material.fragmentShader);
    const out: Picture = weighted
      ? { terms: source.terms.map(at(compose(lookup, shift), u.uWeight.value as number)), other: [...source.other] }
      : {
          terms: [...source.terms.map(at(lookup, 0.5)), ...source.terms.map(at(compose(lookup, shift), 0.5))],
          other: [...source.other],
        };
    if (this.target === null && material.depthTest) out.other.push("depth-tested against an older frame");
    const additive =
      material.blending === THREE.CustomBlending &&
      [material.blendEquation, material.blendEquationAlpha].every((q) => q === THREE.AddEquation) &&
      [material.blendSrc, material.blendDst, material.blendSrcAlpha, material.blendDstAlpha].every((f) => f === THREE.OneFactor);
    if (weighted !== additive || (!weighted && material.blending !== THREE.NoBlending)) {
      throw new Error(`a ${weighted ? "weighted" : "pair"} pass drawn with blending ${material.blending}`);
    }
    const before = this.picture(this.target);
    this.pictures.set(this.target, additive ? { terms: [...before.terms, ...out.terms], other: [...before.other, ...out.other] } : out);
  }

  private size(target: THREE.WebGLRenderTarget | null): { width: number; height: number } {
    return target ?? this.canvas;
  }
}

/** The picture is exactly the mean of the frames at the given maps (each used once, weight 1 / n), and nothing else. */
function expectMean(picture: Picture, expected: Array<{ m: Affine2; frame: number }>): void {
  expect(picture.other).toEqual([]);
  // Like terms add up: (x + x) / 2 is x.
  const terms: Term[] = [];
  for (const t of picture.terms) {
    const like = terms.find((u) => u.frame === t.frame && distance(u.m, t.m) < 1e-12);
    if (like) like.w += t.w;
    else terms.push({ ...t });
  }
  expect(terms).toHaveLength(expected.length);
  const unmatched = [...expected];
  for (const t of terms) {
    expect(t.w).toBeCloseTo(1 / expected.length, 12);
    const k = unmatched.findIndex((e) => e.frame === t.frame && distance(e.m, t.m) < 1e-9);
    expect(k, `term ${JSON.stringify(t)} is one of the expected samples`).toBeGreaterThanOrEqual(0);
    unmatched.splice(k, 1);
  }
}

describe("MotionBlur", () => {
  const setup = (extensions = ["EXT_color_buffer_float"]) => {
    const gpu = new PictureGpu(extensions);
    const blur = new MotionBlur(gpu as unknown as THREE.WebGLRenderer);
    blur.setSize(gpu.canvas.width, gpu.canvas.height);
    const draw = (target: THREE.WebGLRenderTarget | null) => {
      // The frame goes into a target the passes then read, never straight onto the canvas.
      expect(target).toBeInstanceOf(THREE.WebGLRenderTarget);
      gpu.paint(target, 0);
    };
    return { gpu, blur, draw };
  };

  it("fast: lg n passes leave on the canvas the mean of the frame at U^i, i < n", () => {
    for (const n of [2, 4, 16]) {
      const { gpu, blur, draw } = setup();
      const before = gpu.clearState;
      blur.fast(draw, passSchedule(pan, n)!);
      expectMean(
        gpu.picture(null),
        bruteSamples(pan, n)!.map((m) => ({ m, frame: 0 })),
      );
      expect(gpu.autoClear).toBe(true);
      expect(gpu.clearState).toBe(before);
    }
  });

  it("bruteImage: the n shifted copies of the frame, averaged", () => {
    const { gpu, blur, draw } = setup();
    const before = gpu.clearState;
    const samples = bruteSamples(pan, 8)!;
    blur.bruteImage(draw, samples);
    expectMean(
      gpu.picture(null),
      samples.map((m) => ({ m, frame: 0 })),
    );
    // Again: the sum starts from nothing each time, not from the last one.
    blur.bruteImage(draw, samples);
    expectMean(
      gpu.picture(null),
      samples.map((m) => ({ m, frame: 0 })),
    );
    expect(gpu.autoClear).toBe(true);
    expect(gpu.clearState).toBe(before);
  });

  it("brutePoses: the n frames drawn at the poses between, averaged", () => {
    const { gpu, blur } = setup();
    const drawn: number[] = [];
    const drawAt = (i: number, target: THREE.WebGLRenderTarget) => {
      expect(target).toBeInstanceOf(THREE.WebGLRenderTarget);
      drawn.push(i);
      gpu.paint(target, i);
    };
    blur.brutePoses(drawAt, 4);
    expect(drawn).toEqual([0, 1, 2, 3]);
    expectMean(
      gpu.picture(null),
      [0, 1, 2, 3].map((frame) => ({ m: IDENTITY, frame })),
    );
  });

  it("follows the canvas size", () => {
    const { gpu, blur, draw } = setup();
    Object.assign(gpu.canvas, { width: 300, height: 200 });
    blur.setSize(300, 200);
    blur.fast(draw, passSchedule(pan, 4)!);
    expectMean(
      gpu.picture(null),
      bruteSamples(pan, 4)!.map((m) => ({ m, frame: 0 })),
    );
  });

  it("sums in half floats where the context can render to them, in 8 bits where not", () => {
    for (const [extensions, type] of [
      [["EXT_color_buffer_float"], THREE.HalfFloatType],
      [["EXT_color_buffer_half_float"], THREE.HalfFloatType],
      [[], THREE.UnsignedByteType],
    ] as const) {
      const { gpu, blur, draw } = setup([...extensions]);
      blur.fast(draw, passSchedule(pan, 4)!);
      expect([...gpu.targetTypes], extensions.join()).toEqual([type]);
    }
  });
});
