// The page's test hooks on window.trompe, which the end-to-end tests
// (e2e/hooks.ts) and `trompe bench composite` read: whether the view has
// settled, the counters, the scene, the motion blur's toggle, the camera (to
// read or to fix), read-backs of the frame, and viewpoint-to-screen timing
// (timing.ts), which bench/web/latency.mjs reads.
import { toJson } from "@bufbuild/protobuf";
import { SceneInfoSchema } from "./gen/trompe_pb";
import type { BlurMethod } from "./compositor";
import { evalGroundDetailGlsl, type DetailSample } from "./ground-detail-probe";
import { newClientCounters, statsSnapshot, type StatsSnapshot } from "./counters";
import type { ImpostorEntry } from "./impostor-cache";
import { parseCameraString, poseFromYawPitch, yawPitchFromForward } from "./pose";
import type { ArrivedTexture, SentViewpoint, ShownFrame, ViewpointTimes } from "./timing";
import type { Viewer } from "./viewer";

export interface Capture {
  width: number;
  height: number;
  /** Base64 RGBA8, rows top to bottom. */
  data: string;
}

export interface MotionCapture extends Capture {
  /** Blur samples drawn (0: unblurred). */
  samples: number;
  /** Milliseconds from the start of the frame to its last pixel (a 1-pixel read-back). */
  ms: number;
}

/** One impostor as the compositor draws it: its quad (float32 corners, as drawn), order, texels and glass. */
export interface ExportedQuad {
  objectId: number;
  corners: number[][];
  width: number;
  height: number;
  order: { tile: number; layer: number; anchor?: number[]; tiles: number[] };
  weight: number;
  /** Base64 premultiplied RGBA8, rows top to bottom. */
  rgba: string;
  /** Base64 glass reflectance (ImpostorUpdate.reflectance's layout), where the impostor shows glass. */
  reflectance?: string;
  /** A ground patch's height grid (ImpostorUpdate.drape), where the image is draped over it; `corners` are then the texture's. */
  drape?: { minX: number; minY: number; spacing: number; nx: number; ny: number; heights: number[] };
}

/** What `trompe bench composite` needs to draw the page's frame natively. */
export interface ExportedFrame {
  width: number;
  height: number;
  pose: { position: number[]; forward: number[]; up: number[]; fovYDeg: number };
  quads: ExportedQuad[];
}

export interface TrompeHooks {
  readonly settled: boolean;
  readonly stats: StatsSnapshot;
  readonly scene: unknown;
  /** Motion blur on or off (the HUD's toggle, B key, &blur=0). */
  blur: boolean;
  /** The camera now, as x,y,z,yaw,pitch. */
  readonly camera: string;
  setCamera(camera: string): void;
  /**
   * Copies of the timing logs (timing.ts), times in performance.now() ms:
   * each Viewpoint sent (seq, when the worker sent it: to the WebSocket,
   * or with &latency to the delay ahead of it), and each frame drawn that showed impostor
   * textures for the first time (the highest ImpostorUpdate.viewpoint_seq
   * among them, when its render call returned, its framesDrawn), and each
   * texture that reached the page to be shown (its viewpoint_seq, when,
   * its render_ms; a held one when revealed). Frames drawn in all:
   * stats.client.framesDrawn.
   */
  readonly timing: { sent: SentViewpoint[]; shown: ShownFrame[]; arrived: ArrivedTexture[] };
  /**
   * viewpoint-to-screen(seq) in ms: from sending viewpoint `seq` to the first
   * frame drawn showing an impostor update the server produced for a
   * viewpoint >= seq (ImpostorUpdate.viewpoint_seq; a held update counts
   * from the swap that reveals it). Null until there is one, or when `seq`
   * is no longer in the log. Take seq as the first viewpoint sent after a
   * camera change: stats.client.lastSeqSent + 1 read before the change.
   */
  viewpointToScreen(seq: number): number | null;
  /** viewpointToScreen's breakdown: also when the first texture answering `seq` or later reached the page, and its render time; null when `seq` is not in the log. */
  viewpointTimes(seq: number): ViewpointTimes | null;
  capture(): Promise<Capture>;
  /**
   * The current camera's frame, blurred as if the previous frame had been
   * at camera `from` (x,y,z,yaw,pitch), by `method`, with `samples` (a power
   * of two) or one sample per pixel of streak.
   */
  captureMotion(from: string, method: BlurMethod, samples?: number): Promise<MotionCapture>;
  /** The current camera and every impostor the cache holds (call when settled: no crossfade). */
  exportFrame(): ExportedFrame;
  /** The ground detail texture's GLSL (ground-detail.ts) run on this GPU at each sample. */
  groundDetail(samples: DetailSample[]): number[];
}

declare global {
  interface Window {
    trompe: TrompeHooks;
  }
}

function toBase64(bytes: Uint8Array): string {
  let s = "";
  const chunk = 0x8000;
  for (let i = 0; i < bytes.length; i += chunk) {
    s += String.fromCharCode(...bytes.subarray(i, i + chunk));
  }
  return btoa(s);
}

const xyz = (p: { x: number; y: number; z: number }) => [p.x, p.y, p.z];

function exportQuad(e: ImpostorEntry): ExportedQuad {
  const pos = e.quad.geometry.getAttribute("position");
  const at = e.quad.position;
  const img = e.texture.image as { data: Uint8Array; width: number; height: number };
  const glass = e.reflectance?.image as { data: Uint8Array } | undefined;
  const g = e.drape?.grid;
  return {
    objectId: e.objectId,
    corners: e.drape ? e.drape.corners.map(xyz) : [0, 1, 2, 3].map((k) => [pos.getX(k) + at.x, pos.getY(k) + at.y, pos.getZ(k) + at.z]),
    width: img.width,
    height: img.height,
    order: {
      tile: e.order.tile,
      layer: e.order.layer,
      anchor: e.order.anchor ? xyz(e.order.anchor) : undefined,
      tiles: [...(e.order.tiles ?? [])],
    },
    weight: e.weight,
    rgba: toBase64(img.data),
    reflectance: glass ? toBase64(glass.data) : undefined,
    drape: g ? { minX: g.minX, minY: g.minY, spacing: g.spacing, nx: g.nx, ny: g.ny, heights: Array.from(g.heights) } : undefined,
  };
}

function exportFrame(viewer: Viewer): ExportedFrame {
  const pose = viewer.controls.pose();
  const quads = [...viewer.cache.entries()].map(exportQuad);
  const { width, height } = viewer.compositor.size;
  return {
    width,
    height,
    pose: { position: xyz(pose.position), forward: xyz(pose.forward), up: xyz(pose.up), fovYDeg: pose.fovYDeg },
    quads,
  };
}

/** The hooks of a running client. */
export function installHooks(viewer: Viewer): void {
  const { compositor, controls, cache } = viewer;
  window.trompe = {
    get settled() {
      return viewer.isSettled();
    },
    get stats() {
      return statsSnapshot(viewer.net.stats, viewer.counters);
    },
    get scene() {
      const scene = viewer.net.scene;
      return scene ? toJson(SceneInfoSchema, scene) : null;
    },
    get blur() {
      return viewer.blur;
    },
    set blur(on: boolean) {
      viewer.blur = on;
    },
    get camera() {
      const { position: p, forward } = controls.pose();
      const { yawDeg, pitchDeg } = yawPitchFromForward(forward);
      return [p.x, p.y, p.z, yawDeg, pitchDeg].join(",");
    },
    setCamera(camera: string) {
      viewer.setCamera(parseCameraString(camera));
    },
    get timing() {
      const t = viewer.net.timing;
      return { sent: t.sent.map((s) => ({ ...s })), shown: t.shown.map((f) => ({ ...f })), arrived: t.arrived.map((a) => ({ ...a })) };
    },
    viewpointToScreen: (seq: number) => viewer.net.timing.viewpointToScreen(seq),
    viewpointTimes: (seq: number) => viewer.net.timing.viewpointTimes(seq) ?? null,
    async capture(): Promise<Capture> {
      viewer.drawFrame();
      const px = compositor.readPixels();
      return { width: px.width, height: px.height, data: toBase64(px.data) };
    },
    async captureMotion(from: string, method: BlurMethod, samples?: number): Promise<MotionCapture> {
      const previous = poseFromYawPitch(parseCameraString(from), controls.pose().fovYDeg);
      const t0 = performance.now();
      const r = compositor.render(controls.pose(), cache.entries(), { from: previous, method, samples });
      compositor.finish();
      const ms = performance.now() - t0;
      const px = compositor.readPixels();
      return { width: px.width, height: px.height, data: toBase64(px.data), samples: r.blurSamples, ms };
    },
    exportFrame: () => exportFrame(viewer),
    groundDetail: (samples: DetailSample[]) => evalGroundDetailGlsl(samples),
  };
}

/** The hooks of a page that did not start (no token): never settled, and every read-back fails. */
export function installIdleHooks(): void {
  const notRunning = () => new Error("no token: the client is not running");
  window.trompe = {
    settled: false,
    stats: statsSnapshot(undefined, newClientCounters()),
    scene: null,
    blur: false,
    camera: "",
    setCamera() {},
    timing: { sent: [], shown: [], arrived: [] },
    viewpointToScreen: () => null,
    viewpointTimes: () => null,
    capture: () => Promise.reject(notRunning()),
    captureMotion: () => Promise.reject(notRunning()),
    exportFrame: () => {
      throw notRunning();
    },
    groundDetail: (samples: DetailSample[]) => evalGroundDetailGlsl(samples),
  };
}
