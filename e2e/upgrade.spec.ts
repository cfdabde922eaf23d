// Reuse spent on quality in the browser: with upgrades on (`trompe serve
// --upgrade-strata 4`, the default), a still view settles only once every
// impostor has been rendered again at 4x4 strata (16 samples per texel, 80
// where they disagree), and the browser crossfades to them. Both that
// composite and one from a server without upgrades are compared with a
// converged render of the same camera (`trompe render --strata 8`: 64
// samples per pixel, 320 where they disagree): the upgraded one must be
// measurably nearer, and must have come as more impostors than the plain.
import type { Browser } from "@playwright/test";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { CAMERA_A, cameraString, FOV_DEG, HEIGHT, WIDTH } from "./frame-reference";
import { capture, waitSettled } from "./hooks";
import { diffImage, readPng, rmsRgb, writePng, type Rgba } from "./images";
import { expect, renderReference, startServer, test, type Server } from "./server";

/** The converged reference's strata per pixel side. */
const REFERENCE_STRATA = 8;
/**
 * The upgraded composite's RMS against the converged reference must be at
 * most this fraction of the plain one's. Measured with Chromium 156 on
 * SwiftShader at camera A: upgraded 1.423 (330 impostors received: 171 and
 * their upgrades, less the ground and what eq. 4 does not let last),
 * plain 2.536, a fraction of 0.56. Upgrades halve each impostor's sampling
 * noise; what impostors add (edges where two meet, overlapping canopies)
 * stays. The bound leaves room for another build's filtering.
 */
const MAX_RMS_FRACTION = 0.7;

test.use({ serveArgs: ["--upgrade-strata", "4"] });

async function settleAt(browser: Browser, server: Server): Promise<{ frame: Rgba; received: number }> {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  try {
    const page = await context.newPage();
    await page.goto(`${server.url}&camera=${cameraString(CAMERA_A)}&fov=${FOV_DEG}`);
    await waitSettled(page);
    const frame = await capture(page);
    const received = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
    return { frame, received };
  } finally {
    await context.close();
  }
}

test("upgraded impostors composite nearer a converged render than the renderer's own samples do", async ({ browser, server }, testInfo) => {
  const upgraded = await settleAt(browser, server);
  const plainServer = await startServer(testInfo.outputPath("plain-server"), ["--upgrade-strata", "0"]);
  let plain: { frame: Rgba; received: number };
  try {
    plain = await settleAt(browser, plainServer.server);
  } finally {
    await plainServer.stop();
  }
  const refPath = path.join(mkdtempSync(path.join(tmpdir(), "trompe-ref-")), "ref.png");
  await renderReference(cameraString(CAMERA_A), refPath, { width: WIDTH, height: HEIGHT, fovDeg: FOV_DEG, strata: REFERENCE_STRATA });
  const reference = readPng(refPath);
  const [rmsUpgraded, rmsPlain] = [rmsRgb(upgraded.frame, reference), rmsRgb(plain.frame, reference)];
  writePng(testInfo.outputPath("upgraded.png"), upgraded.frame);
  writePng(testInfo.outputPath("plain.png"), plain.frame);
  writePng(testInfo.outputPath("reference.png"), reference);
  writePng(testInfo.outputPath("diff-upgraded.png"), diffImage(upgraded.frame, reference, 4));
  writePng(testInfo.outputPath("diff-plain.png"), diffImage(plain.frame, reference, 4));
  console.log(
    `camera A against ${REFERENCE_STRATA ** 2} samples per pixel: upgraded RMS ${rmsUpgraded.toFixed(3)} ` +
      `(${upgraded.received} impostors received), plain ${rmsPlain.toFixed(3)} (${plain.received})`,
  );
  testInfo.annotations.push({ type: "rms", description: `upgraded ${rmsUpgraded.toFixed(3)}, plain ${rmsPlain.toFixed(3)}` });
  expect(upgraded.received).toBeGreaterThan(plain.received);
  expect(rmsUpgraded).toBeLessThan(MAX_RMS_FRACTION * rmsPlain);
});
