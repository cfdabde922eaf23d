// Camera controls: drag to look, WASD/arrows to move, Q/E or Space/C up and
// down, Shift to run, Ctrl x10, F walk (eye 1.7 m above ground) or fly. viewer.ts
// reads a Pose and an estimated velocity from here every frame.
import { groundHeight, type HeightGridLike } from "./ground";
import { basisFromYawPitch, cross, normalize, v3, yawPitchFromForward, type Pose, type V3 } from "./pose";

export const EYE_HEIGHT_M = 1.7;
export const WALK_SPEED = 1.5;
export const RUN_SPEED = 10;
export const FAST_FACTOR = 10;
const LOOK_DEG_PER_PX = 0.2;
const MAX_PITCH_DEG = 89;
/** Velocity is the mean motion over this window. */
const VELOCITY_WINDOW_MS = 250;

export type MoveMode = "walk" | "fly";

const KEYS = {
  forward: ["KeyW", "ArrowUp"],
  back: ["KeyS", "ArrowDown"],
  left: ["KeyA", "ArrowLeft"],
  right: ["KeyD", "ArrowRight"],
  up: ["KeyQ", "Space"],
  down: ["KeyE", "KeyC"],
};
const HANDLED = new Set(Object.values(KEYS).flat());

export class Controls {
  /** When false, input is ignored and the pose stays where it was put. */
  enabled = true;
  mode: MoveMode = "fly";
  fovYDeg = 60;

  private position: V3 = v3(0, 0, 0);
  private yawDeg = 0;
  private pitchDeg = 0;
  /** An exact forward/up given by setPose, kept until the user turns. */
  private exact: { forward: V3; up: V3 } | undefined;
  private ground: HeightGridLike | undefined;
  private readonly down = new Set<string>();
  private shift = false;
  private ctrl = false;
  private dragging: { id: number; x: number; y: number } | undefined;
  private history: Array<{ t: number; p: V3 }> = [];
  private readonly removers: Array<() => void> = [];

  constructor(target: HTMLElement) {
    const on = <K extends keyof WindowEventMap>(where: Window | HTMLElement, type: K, fn: (e: WindowEventMap[K]) => void) => {
      where.addEventListener(type, fn as EventListener);
      this.removers.push(() => where.removeEventListener(type, fn as EventListener));
    };
    on(window, "keydown", (e) => this.onKey(e, true));
    on(window, "keyup", (e) => this.onKey(e, false));
    on(window, "blur", () => this.down.clear());
    on(target, "pointerdown", (e) => {
      this.dragging = { id: e.pointerId, x: e.clientX, y: e.clientY };
      target.setPointerCapture(e.pointerId);
    });
    on(target, "pointermove", (e) => {
      const d = this.dragging;
      if (!d || d.id !== e.pointerId) return;
      this.look(e.clientX - d.x, e.clientY - d.y);
      d.x = e.clientX;
      d.y = e.clientY;
    });
    const end = (e: PointerEvent) => {
      if (this.dragging?.id === e.pointerId) this.dragging = undefined;
    };
    on(target, "pointerup", end);
    on(target, "pointercancel", end);
  }

  dispose(): void {
    this.removers.forEach((r) => r());
  }

  setGround(ground: HeightGridLike | undefined): void {
    this.ground = ground;
  }

  /** Puts the camera exactly at a pose (a teleport: the velocity history restarts). */
  setPose(pose: Pose): void {
    this.position = { ...pose.position };
    const yp = yawPitchFromForward(pose.forward);
    this.yawDeg = yp.yawDeg;
    this.pitchDeg = yp.pitchDeg;
    this.exact = { forward: normalize(pose.forward), up: normalize(pose.up) };
    this.fovYDeg = pose.fovYDeg;
    this.history = [];
    const g = groundHeight(this.ground, pose.position.x, pose.position.y);
    this.mode = g !== undefined && Math.abs(pose.position.z - (g + EYE_HEIGHT_M)) < 0.5 ? "walk" : "fly";
  }

  pose(): Pose {
    const { forward, up } = this.exact ?? basisFromYawPitch(this.yawDeg, this.pitchDeg);
    return { position: { ...this.position }, forward, up, fovYDeg: this.fovYDeg };
  }

  /** Mean velocity (m/s) over the last VELOCITY_WINDOW_MS; zero when still. */
  velocity(): V3 {
    const h = this.history;
    if (h.length < 2) return v3(0, 0, 0);
    const a = h[0];
    const b = h[h.length - 1];
    const dt = (b.t - a.t) / 1000;
    if (dt <= 0) return v3(0, 0, 0);
    return v3((b.p.x - a.p.x) / dt, (b.p.y - a.p.y) / dt, (b.p.z - a.p.z) / dt);
  }

  /** Applies held keys for dt seconds and records the position at nowMs. */
  update(dt: number, nowMs: number): Pose {
    if (this.enabled && dt > 0) {
      const dir = (names: string[]) => (names.some((k) => this.down.has(k)) ? 1 : 0);
      const fwd = dir(KEYS.forward) - dir(KEYS.back);
      const side = dir(KEYS.right) - dir(KEYS.left);
      const lift = this.mode === "fly" ? dir(KEYS.up) - dir(KEYS.down) : 0;
      if (fwd || side || lift) {
        const speed = (this.shift ? RUN_SPEED : WALK_SPEED) * (this.ctrl ? FAST_FACTOR : 1);
        const { forward } = this.exact ?? basisFromYawPitch(this.yawDeg, this.pitchDeg);
        // Walking moves in the horizontal plane; flying along the view.
        const ahead = this.mode === "walk" ? normalize(v3(forward.x, forward.y, 0)) : forward;
        const right = normalize(cross(forward, v3(0, 0, 1)));
        const step = speed * dt;
        const p = this.position;
        p.x += (ahead.x * fwd + right.x * side) * step;
        p.y += (ahead.y * fwd + right.y * side) * step;
        p.z += ahead.z * fwd * step + lift * step;
        this.snapToGround();
      }
    }
    this.history.push({ t: nowMs, p: { ...this.position } });
    while (this.history.length > 2 && nowMs - this.history[1].t >= VELOCITY_WINDOW_MS) this.history.shift();
    return this.pose();
  }

  private snapToGround(): void {
    if (this.mode !== "walk") return;
    const g = groundHeight(this.ground, this.position.x, this.position.y);
    if (g !== undefined) this.position.z = g + EYE_HEIGHT_M;
  }

  private look(dx: number, dy: number): void {
    if (!this.enabled || (dx === 0 && dy === 0)) return;
    this.exact = undefined;
    this.yawDeg = ((((this.yawDeg - dx * LOOK_DEG_PER_PX) % 360) + 540) % 360) - 180;
    this.pitchDeg = Math.max(-MAX_PITCH_DEG, Math.min(MAX_PITCH_DEG, this.pitchDeg - dy * LOOK_DEG_PER_PX));
  }

  private onKey(e: KeyboardEvent, pressed: boolean): void {
    this.shift = e.shiftKey;
    this.ctrl = e.ctrlKey;
    if (e.target instanceof HTMLInputElement || e.target instanceof HTMLTextAreaElement) return;
    if (pressed && e.code === "KeyF" && !e.repeat) {
      this.mode = this.mode === "walk" ? "fly" : "walk";
      if (this.enabled) this.snapToGround();
      return;
    }
    if (!HANDLED.has(e.code)) return;
    e.preventDefault();
    if (pressed) this.down.add(e.code);
    else this.down.delete(e.code);
  }
}
