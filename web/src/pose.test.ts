// Tests for camera strings and yaw/pitch bases (pose.ts) and the ground
// height lookup (ground.ts) that walk mode uses.
import fc from "fast-check";
import { describe, expect, it } from "vitest";
import { groundHeight } from "./ground";
import { basisFromYawPitch, cross, dot, parseCameraString, yawPitchFromForward } from "./pose";

describe("camera strings", () => {
  it("parses x,y,z,yaw,pitch", () => {
    expect(parseCameraString("-12.5, 40,1.7,90,-10")).toEqual({
      position: { x: -12.5, y: 40, z: 1.7 },
      yawDeg: 90,
      pitchDeg: -10,
    });
  });

  it("rejects malformed strings", () => {
    for (const s of ["", "1,2,3,4", "1,2,3,4,5,6", "1,2,x,4,5", "1,,3,4,5", "1,2,3,4,Infinity"]) {
      expect(() => parseCameraString(s)).toThrow();
    }
  });
});

describe("basisFromYawPitch", () => {
  it("follows forward = (cos p cos y, cos p sin y, sin p), up = right x forward", () => {
    const { forward, up } = basisFromYawPitch(30, -20);
    const c = Math.PI / 180;
    expect(forward.x).toBeCloseTo(Math.cos(-20 * c) * Math.cos(30 * c), 15);
    expect(forward.y).toBeCloseTo(Math.cos(-20 * c) * Math.sin(30 * c), 15);
    expect(forward.z).toBeCloseTo(Math.sin(-20 * c), 15);
    expect(dot(forward, up)).toBeCloseTo(0, 15);
    expect(dot(up, up)).toBeCloseTo(1, 15);
    expect(up.z).toBeGreaterThan(0);
    // right = forward x up points to the right of the view: yaw - 90 degrees.
    const right = cross(forward, up);
    expect(right.x).toBeCloseTo(Math.cos(-60 * c), 12);
    expect(right.y).toBeCloseTo(Math.sin(-60 * c), 12);
  });

  it("stays well defined looking straight down", () => {
    const { forward, up } = basisFromYawPitch(90, -90);
    expect(forward.z).toBeCloseTo(-1, 15);
    expect(dot(forward, up)).toBeCloseTo(0, 12);
    expect(Math.hypot(up.x, up.y, up.z)).toBeCloseTo(1, 12);
    expect(up.y).toBeCloseTo(1, 12);
  });

  it("inverts with yawPitchFromForward", () => {
    const { forward } = basisFromYawPitch(-135, 12.5);
    const yp = yawPitchFromForward(forward);
    expect(yp.yawDeg).toBeCloseTo(-135, 12);
    expect(yp.pitchDeg).toBeCloseTo(12.5, 12);
  });
});

describe("groundHeight", () => {
  const g = { minX: -10, minY: 0, spacing: 10, nx: 3, ny: 2, heights: [0, 10, 20, 5, 15, 25] };

  it("is exact at grid points and bilinear between", () => {
    expect(groundHeight(g, -10, 0)).toBe(0);
    expect(groundHeight(g, 10, 10)).toBe(25);
    expect(groundHeight(g, -5, 0)).toBeCloseTo(5);
    expect(groundHeight(g, 5, 5)).toBeCloseTo(17.5, 12);
  });

  it("clamps outside the grid and refuses malformed grids", () => {
    expect(groundHeight(g, -100, -100)).toBe(0);
    expect(groundHeight(g, 100, 100)).toBe(25);
    expect(groundHeight(undefined, 0, 0)).toBeUndefined();
    expect(groundHeight({ ...g, heights: [1, 2] }, 0, 0)).toBeUndefined();
  });
});

describe("yaw/pitch bases over every pose (fast-check)", () => {
  it("are orthonormal and right-handed, straight down and up included", () => {
    const pitch = fc.oneof(fc.double({ min: -90, max: 90, noNaN: true }), fc.constantFrom(-90, 90, 90 - 1e-12, -90 + 1e-12));
    fc.assert(
      fc.property(fc.double({ min: -720, max: 720, noNaN: true }), pitch, (yaw, p) => {
        const { forward, up } = basisFromYawPitch(yaw, p);
        expect(Math.abs(dot(forward, forward) - 1)).toBeLessThan(1e-12);
        expect(Math.abs(dot(up, up) - 1)).toBeLessThan(1e-12);
        expect(Math.abs(dot(forward, up))).toBeLessThan(1e-12);
        // Right = forward x up lies level: the picture never rolls.
        expect(Math.abs(cross(forward, up).z)).toBeLessThan(1e-9);
      }),
      { numRuns: 500, seed: 18 },
    );
  });
});
