// Frame tests: the browser's composite of impostors, once settled, against
// `trompe render` of the same camera (RMS over RGB, 0..255), first from a
// fixed starting camera, then after a real move with setCamera.
import type { Browser, Page, TestInfo } from "@playwright/test";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { diffImage, readPng, rmsRgb, writePng, type Rgba } from "./images";
import { capture, waitSettled } from "./hooks";
import { expect, renderReference, test, type Server } from "./server";

const WIDTH = 640;
const HEIGHT = 480;
const FOV_DEG = 60;

/**
 * Upper bounds on the RMS difference (RGB, 0..255) between a settled
 * composite and the reference render. Measured with Chromium 156 on
 * SwiftShader (bit-exact run to run) against `trompe serve` defaults
 * (seed 1, 2x2 strata refined where they disagree, zlib, threshold 1 px) on
 * the synthetic campus: camera A 1.109 (1.948 before the adaptive sampling
 * and the distant blocks) — every impostor fresh, texels on the screen's
 * pixel grid, so what remains is where antialiased edges of two impostors
 * meet (a building's foot on the ground, the horizon) and where
 * part-transparent tree canopies overlap: impostors composite per object,
 * the reference per sample; camera B 2.644 (4.704 before) — after the move,
 * impostors still under the 1 px threshold are reused, so their texels are
 * resampled and shifted by up to a pixel; on the fine leaf texture of
 * distant woods that costs the most. The bounds are the figures plus about
 * 80% and 50%, the second for arrival timing changing what is reused.
 */
const MAX_RMS_START = 2.0;
const MAX_RMS_MOVED = 4.0;

/** South-west of the campus, 70 m up, looking north-east and a little down at the buildings. */
const CAMERA_A = { x: -220, y: -300, z: 70, yaw: 55, pitch: -12 };

/** Camera A walked 40 m along its heading and turned 30 degrees to the left. */
const CAMERA_B = (() => {
  const y = (CAMERA_A.yaw * Math.PI) / 180;
  return {
    x: CAMERA_A.x + 40 * Math.cos(y),
    y: CAMERA_A.y + 40 * Math.sin(y),
    z: CAMERA_A.z,
    yaw: CAMERA_A.yaw + 30,
    pitch: CAMERA_A.pitch,
  };
})();

const cameraString = (c: typeof CAMERA_A) =>
  [c.x, c.y, c.z, c.yaw, c.pitch].map((v) => Number(v.toFixed(4))).join(",");

/** Compares a capture with the reference for `camera`, saving actual, reference and diff PNGs. */
async function compareWithReference(testInfo: TestInfo, actual: Rgba, camera: string, bound: number): Promise<void> {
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

test.describe.configure({ mode: "serial" });

let page: Page;
const pageErrors: string[] = [];

async function openPage(browser: Browser, server: Server): Promise<void> {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  page = await context.newPage();
  page.on("pageerror", (e) => pageErrors.push(`pageerror: ${e.message}`));
  page.on("console", (m) => {
    if (m.type() === "error" || m.type() === "warning") pageErrors.push(`console ${m.type()}: ${m.text()}`);
  });
  await page.goto(`${server.url}&camera=${cameraString(CAMERA_A)}&fov=${FOV_DEG}`);
}

test.afterAll(async () => {
  await page?.context().close();
});

test.afterEach(async ({}, testInfo) => {
  if (pageErrors.length) await testInfo.attach("page-errors", { body: pageErrors.join("\n") });
});

test("a settled composite from the starting camera matches the reference", async ({ browser, server }, testInfo) => {
  await openPage(browser, server);
  await waitSettled(page);
  const shot = await capture(page);
  expect([shot.width, shot.height]).toEqual([WIDTH, HEIGHT]);
  await page.screenshot({ path: testInfo.outputPath("page.png") });
  await compareWithReference(testInfo, shot, cameraString(CAMERA_A), MAX_RMS_START);
});

test("after a move, the new composite matches that camera's reference", async ({ server }, testInfo) => {
  void server;
  const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
  await page.evaluate((c) => window.trompe.setCamera(c), cameraString(CAMERA_B));
  await waitSettled(page, before);
  const shot = await capture(page);
  await page.screenshot({ path: testInfo.outputPath("page.png") });
  await compareWithReference(testInfo, shot, cameraString(CAMERA_B), MAX_RMS_MOVED);
});
