// Walking test: a short stored path at eye height north across the campus
// quad, one pose every WALK_STEP_MS through setCamera; at three sampled poses
// the settled composite is compared with `trompe render` of that pose (RMS
// over RGB) and checked for holes, and new impostors must arrive as it walks.
// Then one more step, watched frame by frame while it settles, checks for
// pops: no tile of the display may change between consecutive frames by
// nearly as much as the step itself changes its most-changed tile between
// the two poses' reference renders.
import type { TestInfo } from "@playwright/test";
import { mkdirSync, mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { groundHeight, type HeightGridLike } from "../web/src/ground";
import { blobs, diffImage, type Blob, farMask, largestTile, readPng, rmsRgb, tileRms, writePng, type Rgba } from "./images";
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
 * Pixels at the clear colour where the reference has something: 0, 0, 0.
 */
const MAX_RMS = 5.6;

/**
 * Holes: pixels off by more than HOLE_DIFF in some channel, in 8-connected
 * blobs. Measured in five runs: 57, 117, 269 (once 276) such pixels at
 * poses 0, 4, 7, all of them leaf texels scattered over canopies or short
 * runs one pixel high along the skyline, where a reused impostor's edge
 * sits a pixel off; the largest blob 12, 7 and 25 pixels (that run: 25 x 1
 * px on the horizon at pose 7). A missing object or a late impostor leaves
 * one solid blob: up to 400 pixels for an object 20 px across, tens of
 * thousands for a terrain tile. MAX_HOLE_BLOB is twice the longest run,
 * since a run's length follows how much of one skyline a reused impostor
 * shifts, which arrival timing changes; it is still an eighth of a 20 x 20
 * px hole. MAX_HOLE_PIXELS is the largest total plus 50%, the same reuse
 * scattering more texels.
 */
const HOLE_DIFF = 60;
const MAX_HOLE_BLOB = 50;
const MAX_HOLE_PIXELS = 420;

/** Most frames captured, back to back, while the watched step settles. */
const POP_FRAMES = 40;
/**
 * A pop is a change of the display that the camera did not make, and it is
 * local: an impostor appearing at once, a hole opening, a grove and its
 * trees shown together or neither. A whole-frame RMS dilutes it: a 60 x 60
 * px block of sky pasted into pose 7's reference is a whole-frame change of
 * 6.97, under half the step's own 14.35. So the check is per tile of
 * POP_TILE px: after the step's own frame, the largest tile change between
 * consecutive captures must stay under POP_FRACTION of the largest tile
 * change between the two poses' reference renders, the most any part of the
 * view has to change for the step. 16 px: a tile lies wholly inside any
 * block of 2 * 16 - 1 = 31 px or more, so a 32 x 32 px pop fills at least
 * one tile wherever it falls (with 32 px tiles it may cover only a quarter
 * of each of four); smaller tiles would score single leaf texels. Measured
 * in five runs (16 px tiles): the step's largest tile change 83.08 (the near
 * trees on the left, shifting against the sky); displayed largest tile
 * changes 69.26 to 76.01 for the step's own frame (old impostors seen from
 * the new pose), then, as its impostors arrived and crossfaded in, 18.55 to
 * 35.32, ratios 0.223 to 0.425, all on those trees. 0.425 came when every
 * new impostor arrived between two captures: it is the whole change of that
 * tile from the step's own frame to the settled one, the most arrival timing
 * can put into one capture while each impostor is replaced once.
 * POP_FRACTION is that plus 30%; a 60 or a 32 px block of sky pasted
 * anywhere on the lawn scores at least 0.70.
 */
const POP_TILE = 16;
const POP_FRACTION = 0.55;

/**
 * Pixels that show a hole: the clear colour (opaque black, which neither the
 * sky nor any lit surface of the campus is) where the reference is not black,
 * or a difference over `threshold` in any channel (a missing impostor shows
 * sky where the reference has terrain, far more than resampling moves a
 * pixel); and the largest 8-connected blob of the latter, which tells one
 * hole from the same number of texels scattered by resampling.
 */
function holePixels(actual: Rgba, reference: Rgba, threshold: number): { clear: number; far: number; blob: Blob } {
  let clear = 0;
  const a = actual.data;
  const r = reference.data;
  for (let i = 0; i < a.length; i += 4) {
    const isClear = a[i] === 0 && a[i + 1] === 0 && a[i + 2] === 0;
    const refBlack = r[i] === 0 && r[i + 1] === 0 && r[i + 2] === 0;
    if (isClear && !refBlack) clear++;
  }
  const mask = farMask(actual, reference, threshold);
  const far = mask.reduce((n, m) => n + m, 0);
  const blob = blobs(mask, actual.width)[0] ?? { pixels: 0, x0: 0, y0: 0, x1: -1, y1: -1 };
  return { clear, far, blob };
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
  const b = holes.blob;
  const blob = `${b.pixels} px in ${b.x0}..${b.x1} x ${b.y0}..${b.y1}`;
  console.log(
    `${name}: camera ${camera}: RMS ${rms.toFixed(3)}, clear ${holes.clear}, off by >${HOLE_DIFF}: ${holes.far}, largest blob ${blob}`,
  );
  testInfo.annotations.push({
    type: name,
    description: `RMS ${rms.toFixed(3)} clear ${holes.clear} far ${holes.far} largest blob ${blob}`,
  });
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
    const results: Array<{ pose: number; rms: number; clear: number; far: number; blob: Blob }> = [];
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
        results.push({ pose: i, rms: r.rms, ...r.holes });
        last = shot;
      } else {
        await page.waitForTimeout(WALK_STEP_MS);
      }
      received.push(await page.evaluate(() => window.trompe.stats.client.impostorsReceived));
    }
    // The watched step: frames captured as the new pose's impostors arrive.
    const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
    await page.evaluate((c) => window.trompe.setCamera(c), path_[POP_POSE]);
    const changes: Array<{ value: number; x: number; y: number }> = [];
    let prev = last!;
    for (let k = 0; k < POP_FRAMES; k++) {
      const frame = await capture(page);
      changes.push(largestTile(tileRms(frame, prev, POP_TILE)));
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
    const step = largestTile(tileRms(refs[0], refs[1], POP_TILE));
    const later = changes.slice(1);
    const at = (c: { value: number; x: number; y: number }) => `${c.value.toFixed(2)} at (${c.x}, ${c.y})`;
    console.log(
      `pop check, ${POP_TILE} px tiles: the step's largest tile change ${at(step)}; displayed largest tile changes ${changes.map(at).join(", ")}; ratios ${later.map((c) => (c.value / step.value).toFixed(3)).join(" ")}`,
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
      const b = r.blob;
      expect(
        b.pixels,
        `pose ${r.pose}: largest 8-connected blob of pixels off by more than ${HOLE_DIFF} (a hole), in ${b.x0}..${b.x1} x ${b.y0}..${b.y1}`,
      ).toBeLessThanOrEqual(MAX_HOLE_BLOB);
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
      expect(
        c.value / step.value,
        `frame ${k + 2} after the step: largest ${POP_TILE} px tile change against the frame before, at (${c.x}, ${c.y}), over the step's largest (a pop)`,
      ).toBeLessThan(POP_FRACTION);
    }
    expect(pageErrors).toEqual([]);
  } finally {
    await context.close();
  }
});
