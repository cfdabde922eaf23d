// Walking test: a short stored path at eye height north across the campus
// quad, one pose every WALK_STEP_MS through setCamera; at three sampled poses
// the settled composite is compared with `trompe render` of that pose (RMS
// over RGB) and checked for holes, and new impostors must arrive as it walks.
// Then one more step, watched frame by frame while it settles, checks for
// pops: no change between displayed frames may approach the change the step
// itself makes between the two poses' reference renders.
import type { TestInfo } from "@playwright/test";
import { mkdirSync, mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { groundHeight, type HeightGridLike } from "../web/src/ground";
import { diffImage, readPng, rmsRgb, writePng, type Rgba } from "./images";
import { capture, SETTLE_TIMEOUT_MS, waitSettled } from "./hooks";
import { expect, renderReference, test } from "./server";

const WIDTH = 640;
const HEIGHT = 480;
const FOV_DEG = 60;
const EYE_HEIGHT_M = 1.7;

/** The stored path: from the scene's start on the quad, 1.5 m steps due north (yaw 90). */
const START = { x: 0, y: -140 };
const STEP_M = 1.5;
const POSES = 8;
/** The step watched for pops: from the last pose of the walk to one more. */
const POP_POSE = POSES;
const YAW_DEG = 90;
const PITCH_DEG = 0;
/** A pose every half second: a brisk walk at 3 m/s, the pace the server sees between viewpoints. */
const WALK_STEP_MS = 500;
/** Poses at which the walk stops until settled and compares with the reference. */
const SAMPLED = [0, 4, 7];

/**
 * Upper bounds, measured with Chromium on SwiftShader (bit-exact run to run)
 * against `trompe serve` defaults (seed 1, 2x2 strata refined to 4x4 more
 * where they disagree, zlib, threshold 1 px, crossfade on, near field on,
 * distant blocks merged) on the synthetic campus, at eye height: RMS over
 * RGB (0..255): pose 0 2.874, pose 4 3.647, pose 7 4.643 (3.695, 4.513,
 * 5.814 before the adaptive sampling, the distant blocks and the cut of the
 * ground patch into small triangles, without which SwiftShader drew the
 * ground at the walker's feet in one flat colour). The ground under the
 * walker is its draped ground patch, exact in parallax and only softened at
 * the feet (a patch texel is 12.5 cm, the ground's albedo varies over 10
 * cm); what grows along the walk is reuse under the 1 px threshold of the
 * other impostors, resampled and shifted by up to a pixel, nearly all of it
 * on the fine leaf texture of the canopies along the horizon (the diff
 * images show it). The bound is the largest measured figure plus 20%, for
 * arrival timing on a slower machine changing what is reused.
 * Pixels off by more than HOLE_DIFF in some channel: 57, 117, 269, all of
 * them single leaf texels scattered over canopies; a missing terrain tile or
 * a late impostor in this view leaves a solid patch of tens of thousands.
 * Pixels at the clear colour where the reference has something: 0, 0, 0.
 */
const MAX_RMS = 5.6;
const HOLE_DIFF = 60;
const MAX_HOLE_PIXELS = 900;

/** Most frames captured, back to back, while the watched step settles. */
const POP_FRAMES = 40;
/**
 * A pop is a frame-to-frame change of the display that the camera did not
 * make: after the step's own frame, every change between consecutive
 * captures must stay under POP_FRACTION of the RMS between the two poses'
 * reference renders (an impostor appearing at once, a hole opening, a grove
 * and its trees shown together or neither, all change far more than a
 * crossfade's slice does between two captures). Measured: the step's
 * reference change 13.469; displayed changes 11.222 (the step's own frame,
 * old impostors seen from the new pose), then 3.239 and 2.988 as its
 * impostors arrived, crossfaded in.
 */
const POP_FRACTION = 0.5;

/**
 * Pixels that show a hole: the clear colour (opaque black, which neither the
 * sky nor any lit surface of the campus is) where the reference is not black,
 * or a difference over `threshold` in any channel (a missing impostor shows
 * sky where the reference has terrain, far more than resampling moves a pixel).
 */
function holePixels(actual: Rgba, reference: Rgba, threshold: number): { clear: number; far: number } {
  let clear = 0;
  let far = 0;
  const a = actual.data;
  const r = reference.data;
  for (let i = 0; i < a.length; i += 4) {
    const isClear = a[i] === 0 && a[i + 1] === 0 && a[i + 2] === 0;
    const refBlack = r[i] === 0 && r[i + 1] === 0 && r[i + 2] === 0;
    if (isClear && !refBlack) clear++;
    const d = Math.max(Math.abs(a[i] - r[i]), Math.abs(a[i + 1] - r[i + 1]), Math.abs(a[i + 2] - r[i + 2]));
    if (d > threshold) far++;
  }
  return { clear, far };
}

async function compare(testInfo: TestInfo, name: string, actual: Rgba, camera: string) {
  const dir = testInfo.outputPath(name);
  const files = {
    actual: path.join(dir, "actual.png"),
    reference: path.join(dir, "reference.png"),
    diff: path.join(dir, "diff.png"),
  };
  const refPath = path.join(mkdtempSync(path.join(tmpdir(), "trompe-ref-")), "ref.png");
  await renderReference(camera, refPath, { width: WIDTH, height: HEIGHT, fovDeg: FOV_DEG });
  const reference = readPng(refPath);
  mkdirSync(dir, { recursive: true });
  writePng(files.actual, actual);
  writePng(files.reference, reference);
  writePng(files.diff, diffImage(actual, reference, 4));
  for (const [k, p] of Object.entries(files)) await testInfo.attach(`${name} ${k}`, { path: p, contentType: "image/png" });
  const rms = rmsRgb(actual, reference);
  const holes = holePixels(actual, reference, HOLE_DIFF);
  console.log(`${name}: camera ${camera}: RMS ${rms.toFixed(3)}, clear ${holes.clear}, off by >${HOLE_DIFF}: ${holes.far}`);
  testInfo.annotations.push({ type: name, description: `RMS ${rms.toFixed(3)} clear ${holes.clear} far ${holes.far}` });
  return { rms, holes, dir };
}

test("walking north across the quad: sampled poses match the reference, no holes, impostors keep arriving", async ({
  browser,
  server,
}, testInfo) => {
  const pageErrors: string[] = [];
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  page.on("pageerror", (e) => pageErrors.push(`pageerror: ${e.message}`));
  try {
    const first = `${START.x},${START.y},${EYE_HEIGHT_M + 10},${YAW_DEG},${PITCH_DEG}`;
    await page.goto(`${server.url}&camera=${first}&fov=${FOV_DEG}`);
    await page.waitForFunction(() => window.trompe?.scene != null, undefined, { timeout: SETTLE_TIMEOUT_MS });
    const ground = (await page.evaluate(() => window.trompe.scene?.ground)) ?? {};
    const grid: HeightGridLike = {
      minX: ground.minX ?? 0,
      minY: ground.minY ?? 0,
      spacing: ground.spacing ?? 0,
      nx: ground.nx ?? 0,
      ny: ground.ny ?? 0,
      heights: ground.heights ?? [],
    };
    const path_ = Array.from({ length: POP_POSE + 1 }, (_, i) => {
      const x = START.x;
      const y = START.y + Math.min(i, POP_POSE) * STEP_M;
      const g = groundHeight(grid, x, y);
      expect(g, "SceneInfo.ground gives a height on the path").toBeDefined();
      return [x, y, g! + EYE_HEIGHT_M, YAW_DEG, PITCH_DEG].map((v) => Number(v.toFixed(4))).join(",");
    });

    const received: number[] = [];
    let last: Rgba | undefined;
    const results: Array<{ pose: number; rms: number; clear: number; far: number }> = [];
    for (let i = 0; i < POSES; i++) {
      const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
      await page.evaluate((c) => window.trompe.setCamera(c), path_[i]);
      if (SAMPLED.includes(i)) {
        await waitSettled(page, i === 0 ? 0 : before);
        const shot = await capture(page);
        expect([shot.width, shot.height]).toEqual([WIDTH, HEIGHT]);
        const fading = await page.evaluate(() => window.trompe.stats.client.fading);
        expect(fading, "settled means no crossfade is running").toBe(0);
        const r = await compare(testInfo, `pose-${i}`, shot, path_[i]);
        await page.screenshot({ path: path.join(r.dir, "page.png") });
        results.push({ pose: i, rms: r.rms, clear: r.holes.clear, far: r.holes.far });
        last = shot;
      } else {
        await page.waitForTimeout(WALK_STEP_MS);
      }
      received.push(await page.evaluate(() => window.trompe.stats.client.impostorsReceived));
    }
    // The watched step: frames captured as the new pose's impostors arrive.
    const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
    await page.evaluate((c) => window.trompe.setCamera(c), path_[POP_POSE]);
    const changes: number[] = [];
    let prev = last!;
    for (let k = 0; k < POP_FRAMES; k++) {
      const frame = await capture(page);
      changes.push(rmsRgb(frame, prev));
      prev = frame;
      const done = await page.evaluate((min) => window.trompe.settled && window.trompe.stats.client.impostorsReceived > min, before);
      if (done) break;
    }
    const refs = await Promise.all(
      [POSES - 1, POP_POSE].map(async (i) => {
        const file = path.join(mkdtempSync(path.join(tmpdir(), "trompe-ref-")), "ref.png");
        await renderReference(path_[i], file, { width: WIDTH, height: HEIGHT, fovDeg: FOV_DEG });
        return readPng(file);
      }),
    );
    const stepChange = rmsRgb(refs[0], refs[1]);
    const later = changes.slice(1);
    console.log(
      `pop check: reference change for the step ${stepChange.toFixed(3)}; displayed changes ${changes.map((c) => c.toFixed(3)).join(" ")}`,
    );
    const { groundPatches: patches, revealed } = await page.evaluate(() => window.trompe.stats.client);
    console.log(`impostors received after each pose: ${received.join(" ")}`);
    console.log(`ground patches received: ${patches}; held impostors revealed by swaps: ${revealed}`);
    const replaced = await page.evaluate(() => window.trompe.stats.client.impostorsReplaced);
    console.log(`impostors replaced (crossfades started) along the walk: ${replaced}`);
    console.log(JSON.stringify(results));

    for (const r of results) {
      expect(r.rms, `pose ${r.pose}: RMS over RGB vs reference`).toBeLessThan(MAX_RMS);
      expect(r.clear, `pose ${r.pose}: pixels left at the clear colour`).toBe(0);
      expect(r.far, `pose ${r.pose}: pixels off by more than ${HOLE_DIFF}`).toBeLessThan(MAX_HOLE_PIXELS);
    }
    // Each stretch between sampled poses brought new impostors: the walk is
    // served as it goes, not only from what the first view received.
    for (let k = 1; k < SAMPLED.length; k++) {
      expect(received[SAMPLED[k]], `impostors arrived between poses ${SAMPLED[k - 1]} and ${SAMPLED[k]}`).toBeGreaterThan(
        received[SAMPLED[k - 1]],
      );
    }
    // Walking replaces impostors already on screen (the near terrain): those
    // are the crossfades, all finished by the time each pose settled.
    expect(replaced, "impostors replaced by newer generations").toBeGreaterThan(0);
    // The ground under the walker is a draped ground patch (the near field).
    expect(patches, "ground patches for the near field").toBeGreaterThan(0);
    expect(later.length, "frames captured while the step settled").toBeGreaterThan(0);
    for (const [k, c] of later.entries()) {
      expect(c, `frame ${k + 2} after the step: change against the one before (a pop)`).toBeLessThan(POP_FRACTION * stepChange);
    }
    expect(pageErrors).toEqual([]);
  } finally {
    await context.close();
  }
});
