// Fast exponentiation motion blur (paper 6.3) for the whole screen: the
// composite is drawn once into a texture, then lg n render-to-texture passes
// each add the image shifted by twice the last shift into itself,
// B = prod_{j < lg n} (1 + T^(2^j)) G / n with T = M^(1/n) (matrix-root.ts)
// for the frame-to-frame motion M (motion.ts). The brute-force averages the
// paper compares against (n shifted images, or n composites rendered at the
// poses between the two frames) are here too, for tests and the bench.
import * as THREE from "three";
import { compose, IDENTITY, isPowerOfTwo, power, rootAffine, type Affine2 } from "./matrix-root";
import PAIR_FRAGMENT from "./shaders/blur-pair.frag.glsl?raw";
import TERM_FRAGMENT from "./shaders/blur-term.frag.glsl?raw";
import PASS_VERTEX from "./shaders/fullscreen.vert.glsl?raw";

/** Blur streaks shorter than this (pixels) are not drawn: the camera is still. */
export const STILL_PX = 0.5;
/** Samples at most, by default: 64 one-pixel steps, 6 passes. */
export const DEFAULT_MAX_SAMPLES = 64;

/**
 * Samples for a streak of `length` pixels: one per pixel, rounded up to a
 * power of two, at least 2, at most `max`; 0 (no blur) for a still camera.
 */
export function sampleCount(length: number, max: number): number {
  if (!(length >= STILL_PX) || max < 2) return 0;
  let n = 2;
  while (n < length && n < max) n *= 2;
  return n;
}

/**
 * The second sample of each pass: for output pixel q, pass j averages the
 * image at q with the image at U^(2^j) q, where U = motion^(1/n) and motion
 * takes a pixel of the previous frame to the current one (the streak at q
 * gathers what passed over q between the two frames). Undefined where the
 * motion has no real root (a reflection or a half turn: see hasNoRealRoot),
 * which the compositor draws unblurred.
 */
export function passSchedule(motion: Affine2, samples: number): Affine2[] | undefined {
  if (!isPowerOfTwo(samples)) throw new Error(`blur: samples must be a power of two, got ${samples}`);
  const u = rootAffine(motion, samples);
  if (!u) return undefined;
  const passes: Affine2[] = [];
  let shift = u;
  for (let k = 1; k < samples; k *= 2) {
    passes.push(shift);
    shift = compose(shift, shift);
  }
  return passes;
}

/** U^i for i < n: the sample maps of the brute-force average (the product of passSchedule, expanded). */
export function bruteSamples(motion: Affine2, samples: number): Affine2[] | undefined {
  const u = rootAffine(motion, samples);
  return u ? Array.from({ length: samples }, (_, i) => (i === 0 ? IDENTITY : power(u, i))) : undefined;
}

function mat3(m: Affine2): THREE.Matrix3 {
  return new THREE.Matrix3().set(m.a, m.b, m.e, m.c, m.d, m.f, 0, 0, 1);
}

/** Draws a frame into the given target (null: the canvas). */
export type DrawInto = (target: THREE.WebGLRenderTarget | null) => void;

export class MotionBlur {
  private readonly renderer: THREE.WebGLRenderer;
  private readonly targets: THREE.WebGLRenderTarget[];
  private readonly scene = new THREE.Scene();
  private readonly camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1);
  private readonly quad: THREE.Mesh;
  private readonly pair: THREE.RawShaderMaterial;
  private readonly term: THREE.RawShaderMaterial;

  constructor(renderer: THREE.WebGLRenderer) {
    this.renderer = renderer;
    // Half floats keep lg n halvings (and n brute-force terms) from rounding
    // to 8 bits at every step; 8-bit targets where the context cannot render to them.
    const ext = renderer.extensions;
    const type = ext.has("EXT_color_buffer_float") || ext.has("EXT_color_buffer_half_float") ? THREE.HalfFloatType : THREE.UnsignedByteType;
    this.targets = [0, 1].map(
      () =>
        new THREE.WebGLRenderTarget(1, 1, {
          type,
          format: THREE.RGBAFormat,
          minFilter: THREE.LinearFilter,
          magFilter: THREE.LinearFilter,
          wrapS: THREE.ClampToEdgeWrapping,
          wrapT: THREE.ClampToEdgeWrapping,
          depthBuffer: false,
          generateMipmaps: false,
          colorSpace: THREE.NoColorSpace,
        }),
    );
    const uniforms = () => ({
      uSrc: { value: null },
      uViewport: { value: new THREE.Vector2(1, 1) },
      uShift: { value: new THREE.Matrix3() },
      uWeight: { value: 1 },
    });
    const material = (fragmentShader: string, blending: THREE.Blending) =>
      new THREE.RawShaderMaterial({
        glslVersion: THREE.GLSL3,
        vertexShader: PASS_VERTEX,
        fragmentShader,
        uniforms: uniforms(),
        depthTest: false,
        depthWrite: false,
        blending,
      });
    // One fast-exponentiation pass (shaders/blur-pair.frag.glsl): the mean
    // of the image here and at uShift. One term of a brute-force average
    // (shaders/blur-term.frag.glsl), added into the target.
    this.pair = material(PAIR_FRAGMENT, THREE.NoBlending);
    this.term = material(TERM_FRAGMENT, THREE.CustomBlending);
    Object.assign(this.term, {
      blendEquation: THREE.AddEquation,
      blendSrc: THREE.OneFactor,
      blendDst: THREE.OneFactor,
      blendEquationAlpha: THREE.AddEquation,
      blendSrcAlpha: THREE.OneFactor,
      blendDstAlpha: THREE.OneFactor,
    });
    this.quad = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), this.pair);
    this.quad.frustumCulled = false;
    this.scene.add(this.quad);
  }

  setSize(width: number, height: number): void {
    for (const t of this.targets) t.setSize(width, height);
    for (const m of [this.pair, this.term]) (m.uniforms.uViewport.value as THREE.Vector2).set(width, height);
  }

  private pass(material: THREE.RawShaderMaterial, src: THREE.WebGLRenderTarget, shift: Affine2, dst: THREE.WebGLRenderTarget | null): void {
    this.quad.material = material;
    material.uniforms.uSrc.value = src.texture;
    material.uniforms.uShift.value = mat3(shift);
    // The quad covers the target; a clear would wipe the sum the terms add into.
    const autoClear = this.renderer.autoClear;
    this.renderer.autoClear = false;
    this.renderer.setRenderTarget(dst);
    this.renderer.render(this.scene, this.camera);
    this.renderer.autoClear = autoClear;
  }

  /** The fast blur: the frame once, then one pass per shift of passSchedule, the last into the canvas. */
  fast(draw: DrawInto, passes: Affine2[]): void {
    let [src, dst] = this.targets;
    draw(src);
    passes.forEach((shift, j) => {
      this.pass(this.pair, src, shift, j === passes.length - 1 ? null : dst);
      [src, dst] = [dst, src];
    });
  }

  /** The brute-force average of the frame at each of the sample maps (bruteSamples). */
  bruteImage(draw: DrawInto, samples: Affine2[]): void {
    const [frame, sum] = this.targets;
    draw(frame);
    this.clear(sum);
    this.term.uniforms.uWeight.value = 1 / samples.length;
    for (const shift of samples) this.pass(this.term, frame, shift, sum);
    this.pass(this.pair, sum, IDENTITY, null);
  }

  /** The brute-force average of n frames, each drawn by drawAt(i) (the poses between two frames). */
  brutePoses(drawAt: (i: number, target: THREE.WebGLRenderTarget) => void, samples: number): void {
    const [frame, sum] = this.targets;
    this.clear(sum);
    this.term.uniforms.uWeight.value = 1 / samples;
    for (let i = 0; i < samples; i++) {
      drawAt(i, frame);
      this.pass(this.term, frame, IDENTITY, sum);
    }
    // The pair pass at the identity shift is a plain copy: (x + x) / 2.
    this.pass(this.pair, sum, IDENTITY, null);
  }

  private clear(target: THREE.WebGLRenderTarget): void {
    const old = new THREE.Color();
    this.renderer.getClearColor(old);
    const alpha = this.renderer.getClearAlpha();
    this.renderer.setRenderTarget(target);
    this.renderer.setClearColor(0x000000, 0);
    this.renderer.clear(true, false, false);
    this.renderer.setClearColor(old, alpha);
  }
}
