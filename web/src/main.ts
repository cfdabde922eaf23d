// Entry point: reads ?token, &camera, &fov, &fade, &blur and &reflect, then wires controls ->
// network worker (viewpoints), worker -> impostor cache, cache -> compositor,
// drawing every animation frame without waiting on the network; test hooks on window.trompe.
import { toJson } from "@bufbuild/protobuf";
import * as THREE from "three";
import { SceneInfoSchema, type SceneInfo, type Stats } from "./gen/trompe_pb";
import { DEFAULT_MAX_SAMPLES } from "./blur";
import { Compositor, type BlurMethod } from "./compositor";
import { isPowerOfTwo } from "./matrix-root";
import { Controls } from "./controls";
import { Hud, showNotice } from "./hud";
import { DEFAULT_FADE_MS, ImpostorCache } from "./impostor-cache";
import type { FromWorker, PoseMessage, ToWorker } from "./net-messages";
import { parseCameraString, poseFromYawPitch, v3, type Pose } from "./pose";

const DEFAULT_FOV_DEG = 60;
const HUD_INTERVAL_MS = 250;
const RATE_WINDOW = 4; // HUD intervals averaged for per-second rates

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
  readonly stats: ReturnType<typeof statsSnapshot>;
  readonly scene: unknown;
  /** Motion blur on or off (the HUD's toggle, B key, &blur=0). */
  blur: boolean;
  setCamera(camera: string): void;
  capture(): Promise<Capture>;
  /**
   * The current camera's frame, blurred as if the previous frame had been
   * at camera `from` (x,y,z,yaw,pitch), by `method`, with `samples` (a power
   * of two) or one sample per pixel of streak.
   */
  captureMotion(from: string, method: BlurMethod, samples?: number): Promise<MotionCapture>;
  /** The current camera and every impostor the cache holds (call when settled: no crossfade). */
  exportFrame(): ExportedFrame;
}

declare global {
  interface Window {
    trompe: TrompeHooks;
  }
}

interface ClientCounters {
  impostorsReceived: number;
  impostorsDropped: number;
  /** Updates that replaced an older generation (each starts a crossfade when fading is on). */
  impostorsReplaced: number;
  /** Impostors that came with a glass reflectance, and its bytes on the wire. */
  impostorsWithGlass: number;
  reflectanceBytes: number;
  retired: number;
  /** Held impostors shown by a swap (the arriving side of a split or merge). */
  revealed: number;
  /** Near-field ground patches received. */
  groundPatches: number;
  bytesReceived: number;
  framesDrawn: number;
  drawn: number;
  /** Quads outside the view, not drawn, in the last frame. */
  skipped: number;
  /** Crossfades running after the last frame. */
  fading: number;
  /** Frames drawn motion-blurred, and the samples of the last frame (0: unblurred). */
  framesBlurred: number;
  blurSamples: number;
  cached: number;
  viewpointsSent: number;
  lastSeqSent: number;
  decodeErrors: number;
  lastError: string;
  connection: string;
  closeCode: number | null;
  closeReason: string;
}

function statsSnapshot(stats: Stats | undefined, client: ClientCounters) {
  return {
    server: stats
      ? {
          viewpointSeq: Number(stats.viewpointSeq),
          jobsPending: stats.jobsPending,
          objectsVisible: stats.objectsVisible,
          impostorsValid: stats.impostorsValid,
          impostorsSent: Number(stats.impostorsSent),
          bytesSent: Number(stats.bytesSent),
          jobsSuperseded: Number(stats.jobsSuperseded),
          objectsCulled: Number(stats.objectsCulled),
          jobsCancelled: Number(stats.jobsCancelled),
          jobsRequested: Number(stats.jobsRequested),
          jobsPredicted: Number(stats.jobsPredicted),
          impostorsEmpty: Number(stats.impostorsEmpty),
          meanLifetimeS: stats.meanLifetimeS,
          meanExpectedLifetimeS: stats.meanExpectedLifetimeS,
        }
      : null,
    client: { ...client },
  };
}

function toBase64(bytes: Uint8Array): string {
  let s = "";
  const chunk = 0x8000;
  for (let i = 0; i < bytes.length; i += chunk) {
    s += String.fromCharCode(...bytes.subarray(i, i + chunk));
  }
  return btoa(s);
}

/** Pose fields that make a new Viewpoint; velocity counts to the centimetre per second. */
function poseKey(p: PoseMessage): string {
  const v = (a: { x: number; y: number; z: number }) => `${a.x},${a.y},${a.z}`;
  const r = (x: number) => Math.round(x * 100) / 100;
  return [
    v(p.position),
    v(p.forward),
    v(p.up),
    p.fovYDeg,
    p.width,
    p.height,
    `${r(p.velocity.x)},${r(p.velocity.y)},${r(p.velocity.z)}`,
  ].join("|");
}

function start(): void {
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  const cameraParam = params.get("camera");
  const fovParam = params.get("fov");
  const fadeParam = params.get("fade");
  const blurParam = params.get("blur");
  const reflectParam = params.get("reflect");

  const client: ClientCounters = {
    impostorsReceived: 0,
    impostorsDropped: 0,
    impostorsReplaced: 0,
    impostorsWithGlass: 0,
    reflectanceBytes: 0,
    retired: 0,
    revealed: 0,
    groundPatches: 0,
    bytesReceived: 0,
    framesDrawn: 0,
    drawn: 0,
    skipped: 0,
    fading: 0,
    framesBlurred: 0,
    blurSamples: 0,
    cached: 0,
    viewpointsSent: 0,
    lastSeqSent: 0,
    decodeErrors: 0,
    lastError: "",
    connection: "not connected",
    closeCode: null,
    closeReason: "",
  };

  if (!token) {
    showNotice(
      document.body,
      "A token is needed",
      "Open the address that `trompe serve` prints when it starts: it looks like " +
        "http://127.0.0.1:<port>/?token=<token>. The token is in that line of the server's output.",
    );
    window.trompe = {
      settled: false,
      stats: statsSnapshot(undefined, client),
      scene: null,
      blur: false,
      setCamera() {},
      capture: () => Promise.reject(new Error("no token: the client is not running")),
      captureMotion: () => Promise.reject(new Error("no token: the client is not running")),
      exportFrame: () => {
        throw new Error("no token: the client is not running");
      },
    };
    return;
  }

  let errorText = "";
  // fade=<ms> sets the crossfade length, fade=0 turns it off.
  let fadeMs = DEFAULT_FADE_MS;
  if (fadeParam !== null) {
    const f = Number(fadeParam);
    if (Number.isFinite(f) && f >= 0) fadeMs = f;
    else errorText = `ignored fade "${fadeParam}"`;
  }

  // blur=0 turns the motion blur off, blur=<n> (a power of two) caps its samples.
  let maxBlurSamples = DEFAULT_MAX_SAMPLES;
  let blurOn = true;
  if (blurParam !== null) {
    const b = Number(blurParam);
    if (b === 0) blurOn = false;
    else if (isPowerOfTwo(b) && b >= 2) maxBlurSamples = b;
    else errorText = `ignored blur "${blurParam}" (0, or a power of two from 2)`;
  }

  THREE.ColorManagement.enabled = false;
  const compositor = new Compositor(document.body);
  compositor.blurEnabled = blurOn;
  compositor.maxBlurSamples = maxBlurSamples;
  // reflect=0 leaves the sky's reflection out of window glass.
  if (reflectParam === "0") compositor.reflectionsEnabled = false;
  else if (reflectParam !== null && reflectParam !== "1") errorText = `ignored reflect "${reflectParam}" (0 or 1)`;
  compositor.setSize(window.innerWidth, window.innerHeight);
  const cache = new ImpostorCache(compositor.makeImpostorMaterial, { fadeMs });
  const hud = new Hud(document.body);
  const controls = new Controls(compositor.canvas);
  const blurToggle = hud.addToggle("motion blur (B)", blurOn, (on) => {
    compositor.blurEnabled = on;
  });
  window.addEventListener("keydown", (e) => {
    if (e.code === "KeyB" && !e.repeat) blurToggle.checked = compositor.blurEnabled = !compositor.blurEnabled;
  });

  let fovDeg = DEFAULT_FOV_DEG;
  if (fovParam !== null) {
    const f = Number(fovParam);
    if (Number.isFinite(f) && f > 0 && f < 180) fovDeg = f;
    else errorText = `ignored fov "${fovParam}"`;
  }
  let havePose = false;
  if (cameraParam !== null) {
    try {
      controls.setPose(poseFromYawPitch(parseCameraString(cameraParam), fovDeg));
      havePose = true;
    } catch (e) {
      errorText = e instanceof Error ? e.message : String(e);
    }
  }

  let scene: SceneInfo | undefined;
  let lastStats: Stats | undefined;
  let lastSent: { seq: number; version: number } | undefined;
  let poseVersion = 0;
  let lastPoseKey = "";
  let workerBacklog = 0;
  /** framesDrawn when the last texture arrived; settled needs a frame after it. */
  let lastTextureFrame = 0;

  const worker = new Worker(new URL("./net.worker.ts", import.meta.url), { type: "module" });
  const toWorker = (m: ToWorker) => worker.postMessage(m);

  /** Posts the current pose to the worker when it differs from the last one posted. */
  const syncPose = (pose: Pose, now: number): void => {
    if (!havePose) return;
    const { width, height } = compositor.size;
    const msg: PoseMessage = {
      position: pose.position,
      forward: pose.forward,
      up: pose.up,
      fovYDeg: pose.fovYDeg,
      width,
      height,
      velocity: controls.velocity(),
      clientTimeMs: performance.timeOrigin + now,
    };
    const key = poseKey(msg);
    if (key === lastPoseKey) return;
    lastPoseKey = key;
    poseVersion++;
    toWorker({ type: "pose", version: poseVersion, pose: msg });
  };

  const onScene = (s: SceneInfo): void => {
    // A SceneInfo after the first comes from a new session (a reconnect):
    // it sends every impostor afresh, with generations of its own.
    if (scene) cache.clear();
    scene = s;
    compositor.setSky(s.skyMap, s.sunDirection, s.glassF0);
    compositor.setGrid(s.tiles);
    controls.setGround(s.ground);
    if (!havePose) {
      const iv = s.initialViewpoint;
      const fov = fovParam !== null ? fovDeg : iv && iv.fovYDeg > 0 ? iv.fovYDeg : DEFAULT_FOV_DEG;
      if (iv?.position && iv.forward && iv.up && Math.hypot(iv.up.x, iv.up.y, iv.up.z) > 0) {
        controls.setPose({ position: iv.position, forward: iv.forward, up: iv.up, fovYDeg: fov });
      } else {
        const p = iv?.position ?? v3(0, 0, 100);
        controls.setPose(poseFromYawPitch({ position: p, yawDeg: 90, pitchDeg: -20 }, fov));
      }
      havePose = true;
    }
  };

  worker.onmessage = (ev: MessageEvent<FromWorker>) => {
    const m = ev.data;
    if ("backlog" in m) workerBacklog = m.backlog;
    switch (m.type) {
      case "status":
        if (m.state === "closed") {
          client.closeCode = m.code ?? null;
          client.closeReason = m.reason ?? "";
          client.connection = `closed ${m.code}${m.reason ? `: ${m.reason}` : ""}`;
        } else if (m.state === "error") {
          if (client.closeCode === null) client.connection = "connection error";
        } else {
          client.connection = m.state;
        }
        break;
      case "frame":
        client.bytesReceived += m.bytes;
        break;
      case "scene":
        onScene(m.scene);
        break;
      case "impostor": {
        client.impostorsReceived++;
        if (m.reflectance) client.impostorsWithGlass++;
        client.reflectanceBytes += m.reflectanceBytes;
        const r = cache.put(m.update, m.pixels, performance.now(), m.reflectance);
        if (r === "dropped") client.impostorsDropped++;
        else lastTextureFrame = client.framesDrawn;
        if (r === "replaced") client.impostorsReplaced++;
        if (m.update.drape) client.groundPatches++;
        break;
      }
      case "swap": {
        const s = cache.swap(m.reveal, m.retire, performance.now());
        client.retired += s.retired;
        client.revealed += s.revealed;
        if (s.revealed > 0) lastTextureFrame = client.framesDrawn;
        break;
      }
      case "retire":
        client.retired += cache.retire(m.objectIds);
        break;
      case "stats":
        lastStats = m.stats;
        break;
      case "sent":
        lastSent = { seq: m.seq, version: m.version };
        client.viewpointsSent++;
        client.lastSeqSent = m.seq;
        break;
      case "error":
        client.decodeErrors++;
        client.lastError = m.message;
        break;
    }
  };

  const wsUrl = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`;
  toWorker({ type: "connect", url: wsUrl, token, clientName: "trompe-web" });

  const drawFrame = (): void => {
    const pose = controls.pose();
    client.fading = cache.advance(performance.now());
    const r = compositor.render(pose, cache.entries());
    client.framesDrawn++;
    client.drawn = r.drawn;
    client.skipped = r.skipped;
    client.blurSamples = r.blurSamples;
    if (r.blurSamples > 0) client.framesBlurred++;
    client.cached = cache.size;
  };

  const isSettled = (): boolean =>
    lastSent !== undefined &&
    lastStats !== undefined &&
    Number(lastStats.viewpointSeq) === lastSent.seq &&
    lastStats.jobsPending === 0 &&
    workerBacklog === 0 &&
    lastSent.version === poseVersion &&
    client.framesDrawn > lastTextureFrame &&
    // A frame mid-crossfade is not the steady image (advance() ran for the last frame drawn).
    cache.fading === 0 &&
    // Nor is one with the arriving side of a split or merge still held back.
    cache.held === 0;

  // HUD rates: counters sampled every HUD_INTERVAL_MS, averaged over RATE_WINDOW samples.
  const samples: Array<{ t: number; frames: number; received: number; bytes: number }> = [];
  let lastHud = 0;
  const updateHud = (now: number): void => {
    samples.push({ t: now, frames: client.framesDrawn, received: client.impostorsReceived, bytes: client.bytesReceived });
    while (samples.length > RATE_WINDOW + 1) samples.shift();
    const a = samples[0];
    const b = samples[samples.length - 1];
    const dt = (b.t - a.t) / 1000;
    const rate = (x: number) => (dt > 0 ? x / dt : 0);
    hud.update({
      fps: rate(b.frames - a.frames),
      drawn: client.drawn,
      skipped: client.skipped,
      fading: client.fading,
      fadeMs: cache.fadeMs,
      blur: compositor.blurEnabled ? client.blurSamples : undefined,
      cached: cache.size,
      receivedPerSec: rate(b.received - a.received),
      bytesPerSec: rate(b.bytes - a.bytes),
      groundPatches: client.groundPatches,
      jobsPending: lastStats?.jobsPending,
      server: lastStats,
      settled: isSettled(),
      connection: client.connection,
      mode: controls.enabled ? controls.mode : "fixed camera",
      error: errorText || client.lastError || undefined,
    });
  };

  let lastFrameAt = performance.now();
  const frame = (now: number): void => {
    requestAnimationFrame(frame);
    if (compositor.size.width !== window.innerWidth || compositor.size.height !== window.innerHeight) {
      compositor.setSize(window.innerWidth, window.innerHeight);
    }
    const dt = Math.min(0.25, Math.max(0, (now - lastFrameAt) / 1000));
    lastFrameAt = now;
    if (havePose) syncPose(controls.update(dt, now), now);
    drawFrame();
    if (now - lastHud >= HUD_INTERVAL_MS) {
      lastHud = now;
      updateHud(now);
    }
  };
  requestAnimationFrame(frame);

  window.trompe = {
    get settled() {
      return isSettled();
    },
    get stats() {
      return statsSnapshot(lastStats, client);
    },
    get scene() {
      return scene ? toJson(SceneInfoSchema, scene) : null;
    },
    get blur() {
      return compositor.blurEnabled;
    },
    set blur(on: boolean) {
      blurToggle.checked = compositor.blurEnabled = on;
    },
    setCamera(camera: string) {
      const c = parseCameraString(camera);
      controls.enabled = false;
      controls.setPose(poseFromYawPitch(c, fovDeg));
      havePose = true;
      syncPose(controls.pose(), performance.now());
    },
    async capture(): Promise<Capture> {
      drawFrame();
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
    exportFrame(): ExportedFrame {
      const pose = controls.pose();
      const v = (p: { x: number; y: number; z: number }) => [p.x, p.y, p.z];
      const quads: ExportedQuad[] = [];
      for (const e of cache.entries()) {
        const pos = e.quad.geometry.getAttribute("position");
        const img = e.texture.image as { data: Uint8Array; width: number; height: number };
        const glass = e.reflectance?.image as { data: Uint8Array } | undefined;
        const g = e.drape?.grid;
        quads.push({
          objectId: e.objectId,
          corners: e.drape ? e.drape.corners.map(v) : [0, 1, 2, 3].map((k) => [pos.getX(k), pos.getY(k), pos.getZ(k)]),
          width: img.width,
          height: img.height,
          order: { tile: e.order.tile, layer: e.order.layer, anchor: e.order.anchor ? v(e.order.anchor) : undefined, tiles: [...(e.order.tiles ?? [])] },
          weight: e.weight,
          rgba: toBase64(img.data),
          reflectance: glass ? toBase64(glass.data) : undefined,
          drape: g ? { minX: g.minX, minY: g.minY, spacing: g.spacing, nx: g.nx, ny: g.ny, heights: Array.from(g.heights) } : undefined,
        });
      }
      const { width, height } = compositor.size;
      return { width, height, pose: { position: v(pose.position), forward: v(pose.forward), up: v(pose.up), fovYDeg: pose.fovYDeg }, quads };
    },
  };
}

start();
