// The frame tests' cameras and bounds, and their comparison of a settled
// composite with `trompe render` of the same camera (RMS over RGB, 0..255):
// shared by frame.spec.ts (the embedded server) and cluster.spec.ts (the
// same start camera through Redis and worker processes).
import type { TestInfo } from "@playwright/test";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { diffImage, readPng, rmsRgb, writePng, type Rgba } from "./images";
import { expect, renderReference } from "./server";

export const WIDTH = 640;
export const HEIGHT = 480;
export const FOV_DEG = 60;

/**
 * Upper bounds on the RMS difference (RGB, 0..255) between a settled
 * composite and the reference render. Measured with Chromium 156 on
 * SwiftShader (bit-exact run to run) against `trompe serve` defaults
 * (seed 1, 2x2 strata refined where they disagree, threshold 1 px, codec
 * auto: each impostor's added RMS within 0.5) on the synthetic campus:
 * camera A 1.249 (1.109 with `--codec zlib`, 1.948 before the adaptive
 * sampling and the distant blocks) — every impostor fresh, texels on the
 * screen's pixel grid, so what remains is where antialiased edges of two
 * impostors meet (a building's foot on the ground, the horizon) and where
 * part-transparent tree canopies overlap: impostors composite per object,
 * the reference per sample; camera B 2.672 (2.644 with zlib, 4.704 before)
 * — after the move, impostors still under the 1 px threshold are reused,
 * so their texels are resampled and shifted by up to a pixel; on the fine
 * leaf texture of distant woods that costs the most. Both figures came out
 * the same in every run, idle or with one of the two cores kept busy, and
 * camera A's (with zlib) the same through the cluster (cluster.spec.ts). The bounds
 * are the zlib figures plus about 20%, as the walk's (the lossy codec takes
 * 0.14 and 0.03 of that margin): for a Chromium or SwiftShader build that
 * rasterizes antialiased edges a little differently, and for camera B
 * arrival timing on a slower machine changing what is reused.
 */
export const MAX_RMS_START = 1.35;
export const MAX_RMS_MOVED = 3.2;

/** South-west of the campus, 70 m up, looking north-east and a little down at the buildings. */
export const CAMERA_A = { x: -220, y: -300, z: 70, yaw: 55, pitch: -12 };

/** Camera A walked 40 m along its heading and turned 30 degrees to the left. */
export const CAMERA_B = (() => {
  const y = (CAMERA_A.yaw * Math.PI) / 180;
  return {
    x: CAMERA_A.x + 40 * Math.cos(y),
    y: CAMERA_A.y + 40 * Math.sin(y),
    z: CAMERA_A.z,
    yaw: CAMERA_A.yaw + 30,
    pitch: CAMERA_A.pitch,
  };
})();

export const cameraString = (c: typeof CAMERA_A) => [c.x, c.y, c.z, c.yaw, c.pitch].map((v) => Number(v.toFixed(4))).join(",");

/** Compares a capture with the reference for `camera`, saving actual, reference and diff PNGs. */
export async function compareWithReference(testInfo: TestInfo, actual: Rgba, camera: string, bound: number): Promise<void> {
  const files = {
    actual: testInfo.outputPath("actual.png"),
    reference: testInfo.outputPath("reference.png"),
    diff: testInfo.outputPath("diff.png"),
  };
  writePng(files.actual, actual);
  const refPath = path.join(mkdtempSync(path.join(tmpdir(), "trompe-ref-")), "ref.png");
  await renderReference(camera, refPath, { width: WIDTH, height: HEIGHT, fovDeg: FOV_DEG });
  const reference = readPng(refPath);
  writePng(files.reference, reference);
  const rms = rmsRgb(actual, reference);
  writePng(files.diff, diffImage(actual, reference, 4));
  for (const [name, p] of Object.entries(files)) await testInfo.attach(name, { path: p, contentType: "image/png" });
  console.log(`${testInfo.title}: camera ${camera}: RMS ${rms.toFixed(3)} (bound ${bound})`);
  testInfo.annotations.push({ type: "rms", description: rms.toFixed(3) });
  expect(rms, `RMS over RGB vs reference; images in ${path.dirname(files.actual)}`).toBeLessThan(bound);
}
