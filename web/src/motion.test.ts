// Tests for the camera's screen motion (motion.ts): a pan is a shift by the
// focal length times the tangent of the turn, a still camera is the
// identity, and the poses between two frames run from one to the other.
import { describe, expect, it } from "vitest";
import { apply, distance, IDENTITY } from "./matrix-root";
import { interpolatePose, motionLength, screenMotion } from "./motion";
import { poseFromYawPitch, v3 } from "./pose";

const W = 640;
const H = 480;
const pose = (yaw: number, pitch = 0, x = 0) => poseFromYawPitch({ position: v3(x, 0, 10), yawDeg: yaw, pitchDeg: pitch }, 60);

describe("screenMotion", () => {
  it("is the identity for a still camera", () => {
    expect(distance(screenMotion(pose(30), pose(30), W, H, 50)!, IDENTITY)).toBeLessThan(1e-9);
    expect(motionLength(screenMotion(pose(30), pose(30), W, H, 50)!, W, H)).toBeLessThan(1e-9);
  });

  it("shifts the screen by f tan(turn) to f tan(turn) (1 + (W/2f)^2) for a pan to the left", () => {
    const f = H / 2 / Math.tan(Math.PI / 6);
    const m = screenMotion(pose(30), pose(32), W, H, 50)!;
    // Turning left (yaw grows) moves what was in the centre to the right; a
    // pan is a homography, whose shift grows towards the sides, and the
    // affine fit spreads that over the screen.
    const c = apply(m, W / 2, H / 2);
    const centre = f * Math.tan((2 * Math.PI) / 180);
    expect(c.x - W / 2).toBeGreaterThan(centre);
    expect(c.x - W / 2).toBeLessThan(centre * (1 + (W / 2 / f) ** 2));
    expect(Math.abs(c.y - H / 2)).toBeLessThan(0.5);
    // A small pan is nearly a pure shift.
    expect(Math.abs(m.b) + Math.abs(m.c)).toBeLessThan(0.01);
  });

  it("depends on depth for a sideways step, not for a turn", () => {
    const near = screenMotion(pose(90, 0, 0), pose(90, 0, 1), W, H, 10)!;
    const far = screenMotion(pose(90, 0, 0), pose(90, 0, 1), W, H, 100)!;
    // A step to the right moves the view to the left, ten times as far at a tenth of the depth.
    const shift = (m: typeof near) => apply(m, W / 2, H / 2).x - W / 2;
    expect(shift(far)).toBeLessThan(-1);
    expect(shift(near)).toBeCloseTo(10 * shift(far), 6);
    const turnNear = screenMotion(pose(30), pose(31), W, H, 10)!;
    const turnFar = screenMotion(pose(30), pose(31), W, H, 1000)!;
    expect(distance(turnNear, turnFar)).toBeLessThan(1e-6);
  });
});

describe("interpolatePose", () => {
  it("runs from the first pose to the second, the turn shared evenly", () => {
    const a = pose(10, -5, 0);
    const b = pose(30, 5, 8);
    const mid = interpolatePose(a, b, 0.5);
    expect(mid.position.x).toBeCloseTo(4, 12);
    const ends = [interpolatePose(a, b, 0), interpolatePose(a, b, 1)];
    for (const [p, q] of [
      [ends[0], a],
      [ends[1], b],
    ]) {
      expect(p.forward.x).toBeCloseTo(q.forward.x, 9);
      expect(p.forward.y).toBeCloseTo(q.forward.y, 9);
      expect(p.forward.z).toBeCloseTo(q.forward.z, 9);
      expect(p.up.z).toBeCloseTo(q.up.z, 9);
    }
    const angle = (p: typeof a, q: typeof a) =>
      Math.acos(Math.min(1, p.forward.x * q.forward.x + p.forward.y * q.forward.y + p.forward.z * q.forward.z));
    expect(angle(a, mid)).toBeCloseTo(angle(mid, b), 9);
  });
});
