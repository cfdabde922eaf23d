// The camera's frame-to-frame motion on the screen, as the 2D affine map the
// motion blur (blur.ts) takes roots of: a least-squares fit of where points
// seen now were on the previous frame, in pixels (x right, y up, as GL's
// gl_FragCoord). Also the poses between two frames, for the brute-force
// blur that renders each of them.
import * as THREE from "three";
import { apply, invert, type Affine2 } from "./matrix-root";
import { cross, normalize, type Pose, type V3 } from "./pose";

/** Points per side of the grid the fit is made on. */
const GRID = 5;

interface View {
  position: V3;
  forward: V3;
  right: V3;
  up: V3;
  tanY: number;
  tanX: number;
}

/**
 * A pose's camera axes (right = forward x up; up made orthogonal to
 * forward) and its rotation as three.js cameras take it: x right, y up,
 * looking along -z.
 */
export function cameraAxes(pose: Pose): { forward: V3; right: V3; up: V3; rotation: THREE.Matrix4 } {
  const forward = normalize(pose.forward);
  const right = normalize(cross(forward, pose.up));
  const up = cross(right, forward);
  const rotation = new THREE.Matrix4().makeBasis(
    new THREE.Vector3(right.x, right.y, right.z),
    new THREE.Vector3(up.x, up.y, up.z),
    new THREE.Vector3(-forward.x, -forward.y, -forward.z),
  );
  return { forward, right, up, rotation };
}

function view(pose: Pose, aspect: number): View {
  const { forward, right, up } = cameraAxes(pose);
  const tanY = Math.tan((pose.fovYDeg * Math.PI) / 360);
  return { position: pose.position, forward, right, up, tanY, tanX: tanY * aspect };
}

/**
 * The affine map taking a pixel of the previous frame to where the same
 * point shows now, fitted over a grid of the current screen whose points lie
 * `depth` metres ahead (the rotation part does not depend on depth; the
 * translation part does, so the compositor passes the depth of what it
 * draws). Undefined when too few grid points are in front of both cameras.
 */
export function screenMotion(from: Pose, to: Pose, width: number, height: number, depth: number): Affine2 | undefined {
  const aspect = width / height;
  const a = view(from, aspect);
  const b = view(to, aspect);
  // Normal equations for x_prev = p . (x, y, 1) and y_prev = q . (x, y, 1).
  const ata = new Float64Array(9);
  const atx = new Float64Array(3);
  const aty = new Float64Array(3);
  let count = 0;
  for (let i = 0; i < GRID; i++) {
    for (let j = 0; j < GRID; j++) {
      const px = (width * (i + 0.5)) / GRID;
      const py = (height * (j + 0.5)) / GRID;
      const nx = (2 * px) / width - 1;
      const ny = (2 * py) / height - 1;
      const s = (k: keyof V3) => b.position[k] + depth * (b.forward[k] + nx * b.tanX * b.right[k] + ny * b.tanY * b.up[k]);
      const w = { x: s("x"), y: s("y"), z: s("z") };
      const v = { x: w.x - a.position.x, y: w.y - a.position.y, z: w.z - a.position.z };
      const z = v.x * a.forward.x + v.y * a.forward.y + v.z * a.forward.z;
      if (!(z > 1e-6)) continue;
      const qx = ((v.x * a.right.x + v.y * a.right.y + v.z * a.right.z) / (z * a.tanX) + 1) * 0.5 * width;
      const qy = ((v.x * a.up.x + v.y * a.up.y + v.z * a.up.z) / (z * a.tanY) + 1) * 0.5 * height;
      const row = [px, py, 1];
      for (let r = 0; r < 3; r++) {
        for (let c = 0; c < 3; c++) ata[3 * r + c] += row[r] * row[c];
        atx[r] += row[r] * qx;
        aty[r] += row[r] * qy;
      }
      count++;
    }
  }
  if (count < 3) return undefined;
  const p = solve3(ata, atx);
  const q = solve3(ata, aty);
  if (!p || !q) return undefined;
  // That fit takes a pixel now to where it was; the blur wants the other way.
  return invert({ a: p[0], b: p[1], e: p[2], c: q[0], d: q[1], f: q[2] });
}

/** Solves the 3x3 system m x = r by Cramer's rule; undefined if singular. */
function solve3(m: Float64Array, r: Float64Array): number[] | undefined {
  const det = (k: Float64Array) =>
    k[0] * (k[4] * k[8] - k[5] * k[7]) - k[1] * (k[3] * k[8] - k[5] * k[6]) + k[2] * (k[3] * k[7] - k[4] * k[6]);
  const d = det(m);
  if (!(Math.abs(d) > 1e-12)) return undefined;
  return [0, 1, 2].map((col) => {
    const k = Float64Array.from(m);
    for (let row = 0; row < 3; row++) k[3 * row + col] = r[row];
    return det(k) / d;
  });
}

/**
 * How far, in pixels, the motion moves the screen's corners and centre at
 * most: the length of the longest blur streak.
 */
export function motionLength(motion: Affine2, width: number, height: number): number {
  const back = invert(motion);
  if (!back) return Infinity;
  let len = 0;
  for (const [x, y] of [
    [0, 0],
    [width, 0],
    [0, height],
    [width, height],
    [width / 2, height / 2],
  ]) {
    const p = apply(back, x, y);
    len = Math.max(len, Math.hypot(p.x - x, p.y - y));
  }
  return len;
}

/**
 * The pose a fraction s of the way from `a` to `b`: position by straight
 * line, orientation by quaternion slerp, field of view linearly.
 */
export function interpolatePose(a: Pose, b: Pose, s: number): Pose {
  const quat = (p: Pose) => new THREE.Quaternion().setFromRotationMatrix(cameraAxes(p).rotation);
  const q = quat(a).slerp(quat(b), s);
  const f = new THREE.Vector3(0, 0, -1).applyQuaternion(q);
  const u = new THREE.Vector3(0, 1, 0).applyQuaternion(q);
  const lerp = (x: number, y: number) => x + (y - x) * s;
  return {
    position: { x: lerp(a.position.x, b.position.x), y: lerp(a.position.y, b.position.y), z: lerp(a.position.z, b.position.z) },
    forward: { x: f.x, y: f.y, z: f.z },
    up: { x: u.x, y: u.y, z: u.z },
    fovYDeg: lerp(a.fovYDeg, b.fovYDeg),
  };
}
