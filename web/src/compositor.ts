// The compositor: draws a frame from the impostor cache with three.js: the sky
// (SceneInfo.sky_map per pixel, sampled exactly as the renderer samples it),
// then one premultiplied-alpha quad per impostor, back to front (order.ts),
// no depth test, no colour-space conversion; an object in a crossfade draws
// its outgoing image, then the new one, in its place. Near-field ground
// patches (nearfield.ts) are the one exception to no depth: they alone write
// and test depth, so a patch's own hills hide what lies behind them.
// Ground patches add the detail texture their alpha names (ground-detail.ts).
// Impostors that show window glass add the sky map's reflection per fragment
// (paper 6.2), with the view of the moment, as SceneInfo.glass_f0 defines and
// the reference renderer does (cluster/render/src/shade.rs, reflection).
// While the camera moves, the frame goes through the motion blur (blur.ts) on
// its way out.
import * as THREE from "three";
import { bruteSamples, DEFAULT_MAX_SAMPLES, MotionBlur, passSchedule, sampleCount } from "./blur";
import type { ImpostorEntry, LayerKind } from "./impostor-cache";
import { cameraAxes, interpolatePose, motionLength, screenMotion } from "./motion";
import { backToFront, type TileGridLike } from "./order";
import { normalize, posesEqual, type Pose } from "./pose";
import { GROUND_DETAIL_GLSL, WATER_ALPHA } from "./ground-detail";
import SKY_VERTEX from "./shaders/fullscreen.vert.glsl?raw";
import FOOTPRINT from "./shaders/footprint.glsl?raw";
import GROUND_BODY from "./shaders/ground.frag.glsl?raw";
import GROUND_VERTEX from "./shaders/ground.vert.glsl?raw";
import QUAD_FRAGMENT from "./shaders/quad.frag.glsl?raw";
import QUAD_VERTEX from "./shaders/quad.vert.glsl?raw";
import REFLECTING_BODY from "./shaders/reflecting.frag.glsl?raw";
import SKY_MAP from "./shaders/sky-map.glsl?raw";
import SKY_BODY from "./shaders/sky.frag.glsl?raw";

export interface SkyMapLike {
  width: number;
  height: number;
  /** SkyMapping: 1 is AZIMUTH_SQRT_ELEVATION, the only one there is. */
  mapping: number;
  rgb: Uint8Array;
  sunRadiusDeg: number;
  sunColor?: { r: number; g: number; b: number };
}

export interface Vec3Like {
  x: number;
  y: number;
  z: number;
}

/** SkyMapping.AZIMUTH_SQRT_ELEVATION in proto/trompe.proto. */
const AZIMUTH_SQRT_ELEVATION = 1;

export const NEAR = 0.05;
export const FAR = 100000;

// The sky map looked up as SKY_MAPPING_AZIMUTH_SQRT_ELEVATION defines
// (proto/trompe.proto) and as the renderer does (cluster/core/src/sky/map.rs):
// bilinear by hand between texelFetch'ed texels, so no texture filtering
// precision enters (shaders/sky-map.glsl, skyMap(), which the two programs
// that read the sky map begin with).
//
// The sky (shaders/sky.frag.glsl): pixel centre -> NDC -> view direction,
// exactly as the Viewpoint defines it; then the sun's disk, or the sky map.
const SKY_FRAGMENT = SKY_MAP + SKY_BODY;

// An impostor (shaders/quad.frag.glsl): the texel as is: it is already
// premultiplied and display-encoded. The crossfade opacity scales all four
// channels, which is what fading a premultiplied colour means (scaling only
// alpha would brighten it).
//
// A glass impostor (shaders/reflecting.frag.glsl): the same, plus the glass's
// reflection of the sky map along the mirror direction, by Schlick's Fresnel
// term (SceneInfo.glass_f0): uReflectance holds the glass fraction g and
// g (n * 0.5 + 0.5) for its normal n.
const REFLECTING_FRAGMENT = SKY_MAP + REFLECTING_BODY;
// A ground patch (shaders/ground.frag.glsl): the texel averaged over the
// pixel's footprint (shaders/footprint.glsl) times its detail texture, and
// on water the sky's reflection as on glass.
const GROUND_FRAGMENT = SKY_MAP + GROUND_DETAIL_GLSL + FOOTPRINT + `const float WATER_ALPHA = ${WATER_ALPHA}.0;\n` + GROUND_BODY;

export interface FrameResult {
  /** Impostors drawn (inside the view frustum). */
  drawn: number;
  /** Quads (current or outgoing images) left undrawn because they lie outside the view. */
  skipped: number;
  /** Samples of the motion blur this frame (a power of two); 0 when drawn unblurred. */
  blurSamples: number;
}

/**
 * How a moving frame is blurred: "fast" is the fast exponentiation blur;
 * "image" and "poses" are the brute-force averages it is checked against (n
 * shifted copies of the frame, or n composites at the poses in between).
 */
export type BlurMethod = "fast" | "image" | "poses";

export interface MotionOptions {
  /** The pose of the previous frame; by default the last one rendered. */
  from?: Pose;
  method?: BlurMethod;
  /** Samples instead of one per pixel of streak (a power of two). */
  samples?: number;
}

/**
 * A streak longer than this fraction of the screen width is a jump of the
 * camera (a cut, setCamera), not motion within one frame: drawn unblurred.
 */
const CUT_FRACTION = 0.5;
/** Depth (metres) for the motion fit when nothing is drawn. */
const DEFAULT_DEPTH_M = 100;

function setOpacity(quad: THREE.Mesh, w: number): void {
  const m = quad.material as THREE.ShaderMaterial;
  if (m.uniforms?.uOpacity) m.uniforms.uOpacity.value = w;
}

export class Compositor {
  readonly canvas: HTMLCanvasElement;
  private readonly renderer: THREE.WebGLRenderer;
  private readonly camera = new THREE.PerspectiveCamera(60, 1, NEAR, FAR);
  private readonly scene = new THREE.Scene();
  private readonly impostors = new THREE.Group();
  private readonly sky: THREE.Mesh;
  private readonly skyMaterial: THREE.RawShaderMaterial;
  /** Uniforms every reflecting impostor shares with the sky: the map and f0 (0: no reflections). */
  private readonly shared = {
    uSkyMap: { value: null as THREE.Texture | null },
    uMapSize: { value: new THREE.Vector2(1, 1) },
    uGlassF0: { value: 0 },
  };
  /** Radians per pixel of the view (2 tan(fov_y / 2) / height), for ground patches' detail footprint. */
  private readonly pixelAngle = { value: 1 };
  private glassF0 = 0;
  /** Window reflections on or off (off draws the impostors' own colour only). */
  reflectionsEnabled = true;
  private skyTexture: THREE.DataTexture | undefined;
  private readonly frustum = new THREE.Frustum();
  private readonly viewProjection = new THREE.Matrix4();
  private grid: TileGridLike | undefined;
  private width = 1;
  private height = 1;
  private readonly blur: MotionBlur;
  /** Motion blur on or off, and its most samples per frame. */
  blurEnabled = true;
  maxBlurSamples = DEFAULT_MAX_SAMPLES;
  private previous: Pose | undefined;
  /** Median depth along the view of what the last prepared frame draws. */
  private depth = DEFAULT_DEPTH_M;

  constructor(container: HTMLElement) {
    this.renderer = new THREE.WebGLRenderer({
      antialias: false,
      alpha: false,
      premultipliedAlpha: true,
      preserveDrawingBuffer: false,
      powerPreference: "high-performance",
    });
    this.renderer.setPixelRatio(1);
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.renderer.toneMapping = THREE.NoToneMapping;
    this.renderer.setClearColor(0x000000, 1);
    this.renderer.sortObjects = true;
    this.canvas = this.renderer.domElement;
    this.canvas.style.display = "block";
    container.appendChild(this.canvas);

    this.camera.up.set(0, 0, 1);
    this.camera.matrixAutoUpdate = false;

    this.skyMaterial = new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3,
      vertexShader: SKY_VERTEX,
      fragmentShader: SKY_FRAGMENT,
      uniforms: {
        uViewport: { value: new THREE.Vector2(1, 1) },
        uForward: { value: new THREE.Vector3(1, 0, 0) },
        uRight: { value: new THREE.Vector3(0, -1, 0) },
        uUp: { value: new THREE.Vector3(0, 0, 1) },
        uTanHalfY: { value: Math.tan((30 * Math.PI) / 180) },
        uAspect: { value: 1 },
        uSkyMap: this.shared.uSkyMap,
        uMapSize: this.shared.uMapSize,
        uSunDirection: { value: new THREE.Vector3(0, 0, 1) },
        uSunCos: { value: 1 },
        uSunDisk: { value: 0 },
        uSunColor: { value: new THREE.Vector3(1, 1, 1) },
      },
      depthTest: false,
      depthWrite: false,
      blending: THREE.NoBlending,
    });
    this.sky = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), this.skyMaterial);
    this.sky.frustumCulled = false;
    this.sky.renderOrder = -1;
    this.sky.visible = false;
    this.sky.name = "sky";
    this.scene.add(this.sky);
    this.scene.add(this.impostors);
    this.blur = new MotionBlur(this.renderer);
  }

  /**
   * A material for one impostor quad or ground patch: premultiplied alpha,
   * (ONE, ONE_MINUS_SRC_ALPHA) on colour and alpha; depth only for patches;
   * reflecting the sky where a reflectance texture says it shows glass.
   */
  makeImpostorMaterial = (
    texture: THREE.Texture,
    kind: LayerKind = "quad",
    reflectance?: THREE.Texture,
    detailCell: readonly [number, number] = [0, 0],
  ): THREE.Material =>
    new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3,
      vertexShader: kind === "ground" ? GROUND_VERTEX : QUAD_VERTEX,
      fragmentShader: kind === "ground" ? GROUND_FRAGMENT : reflectance ? REFLECTING_FRAGMENT : QUAD_FRAGMENT,
      uniforms:
        kind === "ground"
          ? {
              map: { value: texture },
              uOpacity: { value: 1 },
              // Cells wrap to 32 bits, as the shader's arithmetic does.
              uDetailCell: { value: Int32Array.of(detailCell[0], detailCell[1]) },
              uPixelAngle: this.pixelAngle,
              // Water mirrors the sky as glass does.
              ...this.shared,
            }
          : reflectance
            ? { map: { value: texture }, uOpacity: { value: 1 }, uReflectance: { value: reflectance }, ...this.shared }
            : { map: { value: texture }, uOpacity: { value: 1 } },
      transparent: true,
      depthTest: kind === "ground",
      depthWrite: kind === "ground",
      // A detail block is drawn after its tile's patch, on the same surface.
      depthFunc: THREE.LessEqualDepth,
      side: THREE.DoubleSide,
      premultipliedAlpha: false,
      blending: THREE.CustomBlending,
      blendEquation: THREE.AddEquation,
      blendSrc: THREE.OneFactor,
      blendDst: THREE.OneMinusSrcAlphaFactor,
      blendEquationAlpha: THREE.AddEquation,
      blendSrcAlpha: THREE.OneFactor,
      blendDstAlpha: THREE.OneMinusSrcAlphaFactor,
    });

  /**
   * Shows `map` behind the impostors, with the sun's disk towards `sun`, and
   * reflected in window glass of Fresnel reflectance `glassF0` at normal
   * incidence; nothing (black) without a map.
   */
  setSky(map: SkyMapLike | undefined, sun: Vec3Like | undefined, glassF0 = 0): void {
    this.glassF0 = glassF0;
    const u = this.skyMaterial.uniforms;
    this.skyTexture?.dispose();
    this.skyTexture = undefined;
    this.shared.uSkyMap.value = null;
    const n = map ? map.width * map.height : 0;
    if (!map || n === 0 || map.mapping !== AZIMUTH_SQRT_ELEVATION || map.rgb.length !== 3 * n) {
      this.sky.visible = false;
      return;
    }
    const rgba = new Uint8Array(4 * n);
    for (let k = 0; k < n; k++) {
      rgba[4 * k] = map.rgb[3 * k];
      rgba[4 * k + 1] = map.rgb[3 * k + 1];
      rgba[4 * k + 2] = map.rgb[3 * k + 2];
      rgba[4 * k + 3] = 255;
    }
    // Row 0 (the horizon) is texel row 0: texelFetch reads the rows as given.
    const tex = new THREE.DataTexture(rgba, map.width, map.height, THREE.RGBAFormat, THREE.UnsignedByteType);
    tex.minFilter = THREE.NearestFilter;
    tex.magFilter = THREE.NearestFilter;
    tex.generateMipmaps = false;
    tex.flipY = false;
    tex.colorSpace = THREE.NoColorSpace;
    tex.needsUpdate = true;
    this.skyTexture = tex;
    this.shared.uSkyMap.value = tex;
    this.shared.uMapSize.value.set(map.width, map.height);
    const len = sun ? Math.hypot(sun.x, sun.y, sun.z) : 0;
    const disk = len > 0 && map.sunRadiusDeg > 0;
    if (disk && sun) (u.uSunDirection.value as THREE.Vector3).set(sun.x / len, sun.y / len, sun.z / len);
    u.uSunCos.value = Math.cos((map.sunRadiusDeg * Math.PI) / 180);
    u.uSunDisk.value = disk ? 1 : 0;
    const c = map.sunColor ?? { r: 1, g: 1, b: 1 };
    (u.uSunColor.value as THREE.Vector3).set(c.r, c.g, c.b);
    this.sky.visible = true;
  }

  setGrid(grid: TileGridLike | undefined): void {
    this.grid = grid;
  }

  setSize(width: number, height: number): void {
    this.width = Math.max(1, Math.floor(width));
    this.height = Math.max(1, Math.floor(height));
    this.renderer.setSize(this.width, this.height, true);
    this.blur.setSize(this.width, this.height);
  }

  get size(): { width: number; height: number } {
    return { width: this.width, height: this.height };
  }

  /** Places the camera exactly at the pose: looks along forward, with the given up. */
  private placeCamera(pose: Pose): void {
    const c = this.camera;
    c.fov = pose.fovYDeg;
    c.aspect = this.width / this.height;
    c.near = NEAR;
    c.far = FAR;
    c.updateProjectionMatrix();
    const { forward: f, right, up, rotation } = cameraAxes(pose);
    c.matrix.copy(rotation).setPosition(pose.position.x, pose.position.y, pose.position.z);
    c.matrixWorld.copy(c.matrix);
    c.matrixWorldInverse.copy(c.matrixWorld).invert();
    c.matrix.decompose(c.position, c.quaternion, c.scale);

    const u = this.skyMaterial.uniforms;
    (u.uViewport.value as THREE.Vector2).set(this.width, this.height);
    (u.uForward.value as THREE.Vector3).set(f.x, f.y, f.z);
    (u.uRight.value as THREE.Vector3).set(right.x, right.y, right.z);
    (u.uUp.value as THREE.Vector3).set(up.x, up.y, up.z);
    u.uTanHalfY.value = Math.tan((pose.fovYDeg * Math.PI) / 360);
    this.pixelAngle.value = (2 * u.uTanHalfY.value) / this.height;
    u.uAspect.value = this.width / this.height;
    this.shared.uGlassF0.value = this.reflectionsEnabled && this.sky.visible ? this.glassF0 : 0;
  }

  /** Places the camera and every impostor in the frustum, back to front. */
  private prepare(pose: Pose, entries: Iterable<ImpostorEntry>): { drawn: number; skipped: number } {
    this.placeCamera(pose);
    this.viewProjection.multiplyMatrices(this.camera.projectionMatrix, this.camera.matrixWorldInverse);
    this.frustum.setFromProjectionMatrix(this.viewProjection);
    const inView: ImpostorEntry[] = [];
    let skipped = 0;
    const place = (quad: THREE.Mesh, bounds: THREE.Box3, weight: number): boolean => {
      if (quad.parent !== this.impostors) this.impostors.add(quad);
      const visible = weight > 0 && this.frustum.intersectsBox(bounds);
      quad.visible = visible;
      if (visible) setOpacity(quad, weight);
      else if (weight > 0) skipped++;
      return visible;
    };
    for (const e of entries) {
      const out = e.outgoing ? place(e.outgoing.layer.quad, e.outgoing.layer.bounds, e.outgoingWeight) : false;
      const cur = place(e.quad, e.bounds, e.weight);
      if (out || cur) inView.push(e);
    }
    const sorted = backToFront(
      inView,
      (e) => e.order,
      (e) => e.objectId,
      pose.position,
      pose.forward,
      this.grid,
    );
    // Two slots per object: the outgoing image first, the new one over it.
    sorted.forEach((e, i) => {
      if (e.outgoing) e.outgoing.layer.quad.renderOrder = 2 * i;
      e.quad.renderOrder = 2 * i + 1;
    });
    this.depth = this.medianDepth(pose, sorted);
    return { drawn: sorted.length, skipped };
  }

  private medianDepth(pose: Pose, entries: ImpostorEntry[]): number {
    const f = normalize(pose.forward);
    const c = new THREE.Vector3();
    const depths = entries
      .map((e) => {
        e.bounds.getCenter(c);
        return (c.x - pose.position.x) * f.x + (c.y - pose.position.y) * f.y + (c.z - pose.position.z) * f.z;
      })
      .filter((d) => d > NEAR)
      .sort((a, b) => a - b);
    return depths.length ? depths[depths.length >> 1] : DEFAULT_DEPTH_M;
  }

  private draw = (target: THREE.WebGLRenderTarget | null): void => {
    this.renderer.setRenderTarget(target);
    this.renderer.render(this.scene, this.camera);
  };

  /**
   * Draws one frame: sky, then every impostor in the frustum, back to front;
   * blurred by the motion from the previous frame's pose when the camera
   * moved (not when still, nor across a cut, nor where the motion has no
   * real root, nor with the blur off).
   */
  render(pose: Pose, entries: Iterable<ImpostorEntry>, motion: MotionOptions = {}): FrameResult {
    const from = motion.from ?? this.previous;
    this.previous = pose;
    const list = [...entries];
    const result = this.prepare(pose, list);
    const blurSamples = from && this.blurEnabled && !posesEqual(from, pose) ? this.drawBlurred(from, pose, list, motion) : 0;
    if (blurSamples === 0) this.draw(null);
    return { ...result, blurSamples };
  }

  /** Draws the prepared frame blurred by the motion from `from`; the samples, or 0 (and nothing drawn) where it stays sharp. */
  private drawBlurred(from: Pose, pose: Pose, list: ImpostorEntry[], motion: MotionOptions): number {
    const m = screenMotion(from, pose, this.width, this.height, this.depth);
    if (!m) return 0;
    const length = motionLength(m, this.width, this.height);
    const n = motion.samples ?? (length > CUT_FRACTION * this.width ? 0 : sampleCount(length, this.maxBlurSamples));
    if (n < 2) return 0;
    switch (motion.method ?? "fast") {
      case "fast": {
        const passes = passSchedule(m, n);
        if (passes) this.blur.fast(this.draw, passes);
        return passes ? n : 0;
      }
      case "image": {
        const samples = bruteSamples(m, n);
        if (samples) this.blur.bruteImage(this.draw, samples);
        return samples ? n : 0;
      }
      case "poses":
        this.blur.brutePoses((i, target) => {
          this.prepare(interpolatePose(pose, from, i / n), list);
          this.draw(target);
        }, n);
        this.prepare(pose, list);
        return n;
    }
  }

  /** Waits for the GPU to finish the frame: a 1-pixel read-back, the reliable sync point. */
  finish(): void {
    const gl = this.renderer.getContext();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  }

  /** The drawing buffer as RGBA8, rows top to bottom; call right after render, in the same task. */
  readPixels(): { width: number; height: number; data: Uint8Array } {
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth;
    const h = gl.drawingBufferHeight;
    const raw = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const out = new Uint8Array(raw.length);
    const row = w * 4;
    for (let y = 0; y < h; y++) out.set(raw.subarray((h - 1 - y) * row, (h - y) * row), y * row);
    return { width: w, height: h, data: out };
  }
}
