// Camera poses in the scene frame (x east, y north, z up): the `x,y,z,yaw,pitch`
// camera string used by page URLs, tests and `trompe render --camera`, and the
// yaw/pitch <-> forward/up conversions that controls, the viewer and the test hooks share.

export interface V3 {
  x: number;
  y: number;
  z: number;
}

/** What the compositor draws from and what a Viewpoint carries. */
export interface Pose {
  position: V3;
  /** Unit view direction. */
  forward: V3;
  /** Unit up vector, orthogonal to forward. */
  up: V3;
  fovYDeg: number;
}

export interface YawPitchCamera {
  position: V3;
  yawDeg: number;
  pitchDeg: number;
}

const DEG = Math.PI / 180;

export function v3(x: number, y: number, z: number): V3 {
  return { x, y, z };
}

export function dot(a: V3, b: V3): number {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}

export function cross(a: V3, b: V3): V3 {
  return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}

export function normalize(a: V3): V3 {
  const n = Math.hypot(a.x, a.y, a.z);
  return n > 0 ? v3(a.x / n, a.y / n, a.z / n) : v3(0, 0, 0);
}

/**
 * forward = (cos p cos y, cos p sin y, sin p), right = normalize(forward x z),
 * up = right x forward. Looking straight up or down, right falls back to the
 * yaw's own right-hand direction.
 */
export function basisFromYawPitch(yawDeg: number, pitchDeg: number): { forward: V3; up: V3 } {
  const y = yawDeg * DEG;
  const p = pitchDeg * DEG;
  const forward = v3(Math.cos(p) * Math.cos(y), Math.cos(p) * Math.sin(y), Math.sin(p));
  let right = cross(forward, v3(0, 0, 1));
  if (Math.hypot(right.x, right.y, right.z) < 1e-12) right = v3(Math.sin(y), -Math.cos(y), 0);
  right = normalize(right);
  return { forward, up: cross(right, forward) };
}

/** The yaw and pitch (degrees) of a view direction. */
export function yawPitchFromForward(forward: V3): { yawDeg: number; pitchDeg: number } {
  const f = normalize(forward);
  return {
    yawDeg: Math.atan2(f.y, f.x) / DEG,
    pitchDeg: Math.asin(Math.max(-1, Math.min(1, f.z))) / DEG,
  };
}

/** Parses `x,y,z,yaw,pitch` (metres, degrees); throws on anything else. */
export function parseCameraString(s: string): YawPitchCamera {
  const parts = s.split(",").map((p) => p.trim());
  if (parts.length !== 5 || parts.some((p) => p === "")) {
    throw new Error(`camera must be x,y,z,yaw,pitch, got "${s}"`);
  }
  const n = parts.map(Number);
  if (n.some((v) => !Number.isFinite(v))) {
    throw new Error(`camera must be five finite numbers, got "${s}"`);
  }
  return { position: v3(n[0], n[1], n[2]), yawDeg: n[3], pitchDeg: n[4] };
}

export function poseFromYawPitch(c: YawPitchCamera, fovYDeg: number): Pose {
  const { forward, up } = basisFromYawPitch(c.yawDeg, c.pitchDeg);
  return { position: { ...c.position }, forward, up, fovYDeg };
}

export function posesEqual(a: Pose, b: Pose): boolean {
  const eq = (p: V3, q: V3) => p.x === q.x && p.y === q.y && p.z === q.z;
  return eq(a.position, b.position) && eq(a.forward, b.forward) && eq(a.up, b.up) && a.fovYDeg === b.fovYDeg;
}
