// The running client: controls -> network worker (viewpoints, net-link.ts),
// worker -> impostor cache, cache -> compositor, drawing every animation
// frame that would differ from the one on screen, without waiting on the
// network; the HUD, and the motion blur's toggle (the HUD's checkbox, the B
// key).
import * as THREE from "three";
import type { SceneInfo } from "./gen/trompe_pb";
import { Compositor } from "./compositor";
import { Controls } from "./controls";
import { newClientCounters, RateMeter, type ClientCounters } from "./counters";
import { Hud } from "./hud";
import { ImpostorCache } from "./impostor-cache";
import { NetLink } from "./net-link";
import { DEFAULT_FOV_DEG, type ClientParams } from "./params";
import { posesEqual, poseFromYawPitch, v3, type Pose, type YawPitchCamera } from "./pose";

const HUD_INTERVAL_MS = 250;

/** What a frame is drawn from: an animation frame with the same as the last one drawn would draw the same pixels. */
interface FrameInputs {
  pose: Pose;
  width: number;
  height: number;
  cacheChanges: number;
  scenes: number;
  blur: boolean;
  /** Whether that frame was motion blurred (the next, from a still pose, is not). */
  blurred: boolean;
}

function sameFrame(a: FrameInputs, b: FrameInputs): boolean {
  return (
    posesEqual(a.pose, b.pose) &&
    a.width === b.width &&
    a.height === b.height &&
    a.cacheChanges === b.cacheChanges &&
    a.scenes === b.scenes &&
    a.blur === b.blur &&
    !a.blurred &&
    !b.blurred
  );
}

/** The pose to start from where the page gave no camera: the scene's initial viewpoint, or a default. */
function initialPose(scene: SceneInfo, params: ClientParams): Pose {
  const iv = scene.initialViewpoint;
  const fov = params.fovGiven ? params.fovDeg : iv && iv.fovYDeg > 0 ? iv.fovYDeg : DEFAULT_FOV_DEG;
  if (iv?.position && iv.forward && iv.up && Math.hypot(iv.up.x, iv.up.y, iv.up.z) > 0) {
    return { position: iv.position, forward: iv.forward, up: iv.up, fovYDeg: fov };
  }
  const p = iv?.position ?? v3(0, 0, 100);
  return poseFromYawPitch({ position: p, yawDeg: 90, pitchDeg: -20 }, fov);
}

export class Viewer {
  readonly compositor: Compositor;
  readonly cache: ImpostorCache;
  readonly controls: Controls;
  readonly counters: ClientCounters = newClientCounters();
  readonly net: NetLink;
  private readonly params: ClientParams;
  private readonly hud: Hud;
  private readonly blurToggle: HTMLInputElement;
  private readonly rates = new RateMeter();
  /** Whether the controls have a pose yet (&camera, setCamera or the scene's); no viewpoint goes out before. */
  private havePose = false;
  private lastHud = 0;
  private lastFrameAt = 0;
  /** Scene infos applied (each sets the sky and the tile grid). */
  private scenes = 0;
  /** What the frame on screen was drawn from. */
  private onScreen: FrameInputs | undefined;

  constructor(params: ClientParams) {
    this.params = params;
    THREE.ColorManagement.enabled = false;
    const compositor = new Compositor(document.body);
    this.compositor = compositor;
    compositor.blurEnabled = params.blur;
    compositor.maxBlurSamples = params.maxBlurSamples;
    compositor.reflectionsEnabled = params.reflections;
    compositor.setSize(window.innerWidth, window.innerHeight);
    this.cache = new ImpostorCache(compositor.makeImpostorMaterial, { fadeMs: params.fadeMs });
    this.hud = new Hud(document.body);
    this.controls = new Controls(compositor.canvas);
    this.blurToggle = this.hud.addToggle("motion blur (B)", params.blur, (on) => {
      compositor.blurEnabled = on;
    });
    window.addEventListener("keydown", (e) => {
      if (e.code === "KeyB" && !e.repeat) this.blur = !this.blur;
    });
    if (params.camera) {
      this.controls.setPose(poseFromYawPitch(params.camera, params.fovDeg));
      this.havePose = true;
    }
    this.net = new NetLink(this.cache, this.counters, (scene) => this.onScene(scene));
  }

  /** Connects, and draws from the next animation frame on. */
  start(token: string): void {
    this.net.connect(token, this.params.latencyMs);
    this.lastFrameAt = performance.now();
    requestAnimationFrame(this.frame);
  }

  /** Motion blur on or off (kept in step with the HUD's checkbox). */
  get blur(): boolean {
    return this.compositor.blurEnabled;
  }

  set blur(on: boolean) {
    this.blurToggle.checked = this.compositor.blurEnabled = on;
  }

  /** Fixes the camera at `camera` (the controls stop moving it) and sends it. */
  setCamera(camera: YawPitchCamera): void {
    this.controls.enabled = false;
    this.controls.setPose(poseFromYawPitch(camera, this.params.fovDeg));
    this.havePose = true;
    this.syncPose(this.controls.pose(), performance.now());
  }

  /** Draws the cache's entries from the controls' pose and counts what was drawn. */
  drawFrame(): void {
    const client = this.counters;
    const pose = this.controls.pose();
    client.fading = this.cache.advance(performance.now());
    const r = this.compositor.render(pose, this.cache.entries());
    this.onScreen = { ...this.frameInputs(pose), blurred: r.blurSamples > 0 };
    client.framesDrawn++;
    this.net.timing.frameDrawn(performance.now(), client.framesDrawn);
    client.drawn = r.drawn;
    client.skipped = r.skipped;
    client.blurSamples = r.blurSamples;
    if (r.blurSamples > 0) client.framesBlurred++;
    client.cached = this.cache.size;
  }

  /** The frame on screen is the steady image of the last pose sent: all its impostors are in and drawn. */
  isSettled(): boolean {
    return (
      this.net.caughtUp &&
      this.counters.framesDrawn > this.net.lastTextureFrame &&
      // A frame mid-crossfade is not the steady image (advance() ran for the last frame drawn).
      this.cache.fading === 0 &&
      // Nor is one with the arriving side of a split or merge still held back.
      this.cache.held === 0
    );
  }

  private readonly frame = (now: number): void => {
    requestAnimationFrame(this.frame);
    const compositor = this.compositor;
    if (compositor.size.width !== window.innerWidth || compositor.size.height !== window.innerHeight) {
      compositor.setSize(window.innerWidth, window.innerHeight);
    }
    const dt = Math.min(0.25, Math.max(0, (now - this.lastFrameAt) / 1000));
    this.lastFrameAt = now;
    if (this.havePose) this.syncPose(this.controls.update(dt, now), now);
    // Nothing that would change the picture: the frame on screen stays
    // (no GPU work for a still view whose impostors have all arrived).
    // A running crossfade moves on with every frame drawn.
    const still = this.cache.fading === 0 && this.onScreen && sameFrame(this.onScreen, this.frameInputs(this.controls.pose()));
    if (still) this.counters.framesIdle++;
    else this.drawFrame();
    if (now - this.lastHud >= HUD_INTERVAL_MS) {
      this.lastHud = now;
      this.updateHud(now);
    }
  };

  private frameInputs(pose: Pose): FrameInputs {
    const { width, height } = this.compositor.size;
    return {
      pose,
      width,
      height,
      cacheChanges: this.cache.changes,
      scenes: this.scenes,
      blur: this.compositor.blurEnabled,
      blurred: false,
    };
  }

  /** Sends the pose (with the view's size and the controls' velocity) once there is one. */
  private syncPose(pose: Pose, now: number): void {
    if (!this.havePose) return;
    const { width, height } = this.compositor.size;
    this.net.sendPose({
      position: pose.position,
      forward: pose.forward,
      up: pose.up,
      fovYDeg: pose.fovYDeg,
      width,
      height,
      velocity: this.controls.velocity(),
      clientTimeMs: performance.timeOrigin + now,
    });
  }

  private onScene(s: SceneInfo): void {
    this.scenes++;
    this.compositor.setSky(s.skyMap, s.sunDirection, s.glassF0);
    this.compositor.setGrid(s.tiles);
    this.controls.setGround(s.ground);
    if (!this.havePose) {
      this.controls.setPose(initialPose(s, this.params));
      this.havePose = true;
    }
  }

  private updateHud(now: number): void {
    const client = this.counters;
    const stats = this.net.stats;
    const rates = this.rates.sample(now, client);
    this.hud.update({
      fps: rates.fps,
      drawn: client.drawn,
      skipped: client.skipped,
      fading: client.fading,
      fadeMs: this.cache.fadeMs,
      blur: this.compositor.blurEnabled ? client.blurSamples : undefined,
      cached: this.cache.size,
      receivedPerSec: rates.receivedPerSec,
      bytesPerSec: rates.bytesPerSec,
      groundPatches: client.groundPatches,
      jobsPending: stats?.jobsPending,
      server: stats,
      settled: this.isSettled(),
      connection: client.connection,
      mode: this.controls.enabled ? this.controls.mode : "fixed camera",
      error: this.params.error || client.lastError || undefined,
    });
  }
}
