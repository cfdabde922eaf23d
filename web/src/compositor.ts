// The compositor: draws a frame from the impostor cache with three.js: the sky
// (SceneInfo.sky_map per pixel, sampled exactly as the renderer samples it),
// then one premultiplied-alpha quad per impostor, back to front (order.ts),
// no depth test, no colour-space conversion; an object in a crossfade draws
// its outgoing image, then the new one, in its place. Near-field ground
// patches (nearfield.ts) are the one exception to no depth: they alone write
// and test depth, so a patch's own hills hide what lies behind them.
import * as THREE from "three";
import type { ImpostorEntry, LayerKind } from "./impostor-cache";
import { backToFront, type TileGridLike } from "./order";
import { cross, normalize, type Pose } from "./pose";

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

const SKY_VERTEX = /* glsl */ `
in vec3 position;
void main() {
  gl_Position = vec4(position.xy, 0.0, 1.0);
}`;

// Pixel centre -> NDC -> view direction, exactly as the Viewpoint defines it;
// then the sun's disk, or the sky map looked up as SKY_MAPPING_AZIMUTH_SQRT_ELEVATION
// defines (proto/trompe.proto) and as the renderer does (cluster/src/sky/map.rs):
// bilinear by hand between texelFetch'ed texels, so no texture filtering
// precision enters.
const SKY_FRAGMENT = /* glsl */ `
precision highp float;
precision highp int;
precision highp sampler2D;
uniform vec2 uViewport;
uniform vec3 uForward;
uniform vec3 uRight;
uniform vec3 uUp;
uniform float uTanHalfY;
uniform float uAspect;
uniform sampler2D uSkyMap;
uniform vec2 uMapSize;
uniform vec3 uSunDirection;
uniform float uSunCos;
uniform float uSunDisk;
uniform vec3 uSunColor;
out vec4 fragColor;
const float PI = 3.141592653589793;
vec3 texel(int i, int j) {
  return texelFetch(uSkyMap, ivec2(i, j), 0).rgb;
}
vec3 skyMap(vec3 d) {
  float w = uMapSize.x;
  float h = uMapSize.y;
  float u = atan(d.y, d.x) / (2.0 * PI);
  u -= floor(u);
  float s = u * w - 0.5;
  float t = clamp(sqrt(asin(clamp(d.z, 0.0, 1.0)) / (0.5 * PI)) * h - 0.5, 0.0, h - 1.0);
  float fs = floor(s);
  float ft = floor(t);
  float fx = s - fs;
  float fy = t - ft;
  int iw = int(w);
  int ih = int(h);
  int i0 = int(mod(fs, w));
  int i1 = (i0 + 1) % iw;
  int j0 = min(int(ft), ih - 1);
  int j1 = min(j0 + 1, ih - 1);
  return mix(mix(texel(i0, j0), texel(i1, j0), fx), mix(texel(i0, j1), texel(i1, j1), fx), fy);
}
void main() {
  vec2 ndc = gl_FragCoord.xy / uViewport * 2.0 - 1.0;
  vec3 d = normalize(uForward + (ndc.x * uTanHalfY * uAspect) * uRight + (ndc.y * uTanHalfY) * uUp);
  vec3 c = (uSunDisk > 0.5 && dot(d, uSunDirection) >= uSunCos) ? uSunColor : skyMap(d);
  fragColor = vec4(c, 1.0);
}`;

const QUAD_VERTEX = /* glsl */ `
in vec3 position;
in vec2 uv;
uniform mat4 modelViewMatrix;
uniform mat4 projectionMatrix;
out vec2 vUv;
void main() {
  vUv = uv;
  gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0);
}`;

// The texel as is: it is already premultiplied and display-encoded. The
// crossfade opacity scales all four channels, which is what fading a
// premultiplied colour means (scaling only alpha would brighten it).
const QUAD_FRAGMENT = /* glsl */ `
precision highp float;
uniform sampler2D map;
uniform float uOpacity;
in vec2 vUv;
out vec4 fragColor;
void main() {
  fragColor = texture(map, vUv) * uOpacity;
}`;

export interface FrameResult {
  /** Impostors drawn (inside the view frustum). */
  drawn: number;
  /** Quads (current or outgoing images) left undrawn because they lie outside the view. */
  skipped: number;
}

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
  private skyTexture: THREE.DataTexture | undefined;
  private readonly frustum = new THREE.Frustum();
  private readonly viewProjection = new THREE.Matrix4();
  private grid: TileGridLike | undefined;
  private width = 1;
  private height = 1;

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
        uSkyMap: { value: null },
        uMapSize: { value: new THREE.Vector2(1, 1) },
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
  }

  /**
   * A material for one impostor quad or ground patch: premultiplied alpha,
   * (ONE, ONE_MINUS_SRC_ALPHA) on colour and alpha; depth only for patches.
   */
  makeImpostorMaterial = (texture: THREE.Texture, kind: LayerKind = "quad"): THREE.Material =>
    new THREE.RawShaderMaterial({
      glslVersion: THREE.GLSL3,
      vertexShader: QUAD_VERTEX,
      fragmentShader: QUAD_FRAGMENT,
      uniforms: { map: { value: texture }, uOpacity: { value: 1 } },
      transparent: true,
      depthTest: kind === "ground",
      depthWrite: kind === "ground",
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

  /** Shows `map` behind the impostors, with the sun's disk towards `sun`; nothing (black) without a map. */
  setSky(map: SkyMapLike | undefined, sun: Vec3Like | undefined): void {
    const u = this.skyMaterial.uniforms;
    this.skyTexture?.dispose();
    this.skyTexture = undefined;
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
    u.uSkyMap.value = tex;
    (u.uMapSize.value as THREE.Vector2).set(map.width, map.height);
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
    const f = normalize(pose.forward);
    const right = normalize(cross(f, pose.up));
    const up = cross(right, f);
    const basis = new THREE.Matrix4().makeBasis(
      new THREE.Vector3(right.x, right.y, right.z),
      new THREE.Vector3(up.x, up.y, up.z),
      new THREE.Vector3(-f.x, -f.y, -f.z),
    );
    c.matrix.copy(basis).setPosition(pose.position.x, pose.position.y, pose.position.z);
    c.matrixWorld.copy(c.matrix);
    c.matrixWorldInverse.copy(c.matrixWorld).invert();
    c.matrix.decompose(c.position, c.quaternion, c.scale);

    const u = this.skyMaterial.uniforms;
    (u.uViewport.value as THREE.Vector2).set(this.width, this.height);
    (u.uForward.value as THREE.Vector3).set(f.x, f.y, f.z);
    (u.uRight.value as THREE.Vector3).set(right.x, right.y, right.z);
    (u.uUp.value as THREE.Vector3).set(up.x, up.y, up.z);
    u.uTanHalfY.value = Math.tan((pose.fovYDeg * Math.PI) / 360);
    u.uAspect.value = this.width / this.height;
  }

  /** Draws one frame: sky, then every impostor in the frustum, back to front. */
  render(pose: Pose, entries: Iterable<ImpostorEntry>): FrameResult {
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
    const sorted = backToFront(inView, (e) => e.order, (e) => e.objectId, pose.position, pose.forward, this.grid);
    // Two slots per object: the outgoing image first, the new one over it.
    sorted.forEach((e, i) => {
      if (e.outgoing) e.outgoing.layer.quad.renderOrder = 2 * i;
      e.quad.renderOrder = 2 * i + 1;
    });
    this.renderer.render(this.scene, this.camera);
    return { drawn: sorted.length, skipped };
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
