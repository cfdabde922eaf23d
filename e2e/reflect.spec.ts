// Window reflection test: at eye height beside the quad, looking along a
// row of buildings, so that many windows are seen at grazing angles, where
// Fresnel reflection is strongest. The browser adds the sky's reflection
// per fragment from each impostor's glass reflectance; `trompe render` adds
// the same per sample. The settled composite must match the reference, and
// with the browser's reflections off (&reflect=0) it must match much worse
// on the window pixels: the reflection is in both, and they agree.
import type { Browser, TestInfo } from "@playwright/test";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { capture, waitSettled, type Hooks } from "./hooks";
import { diffImage, readPng, rmsRgb, writePng, type Rgba } from "./images";
import { expect, renderReference, test, type Server } from "./server";

const WIDTH = 640;
const HEIGHT = 480;
const FOV_DEG = 60;
/** West of the east side's first building, 6 m up, looking north-east along its west wall. */
const CAMERA = "145,-110,6,60,4";

/**
 * Bounds, measured with Chromium on SwiftShader (bit-exact run to run)
 * against `trompe serve` defaults on the synthetic campus: RMS over RGB
 * (0..255) against the reference 1.598 with reflections, 3.379 without
 * (1.622 and 3.381 before the adaptive sampling and the distant blocks);
 * over the 16242 window pixels alone (where the two captures differ by more
 * than GLASS_DIFF) 0.872 with reflections, 12.815 without. What remains on
 * the windows is resampling, and the reflection evaluated once per texel
 * (from the texel's mean glass fraction and normal) where the reference
 * evaluates it per sample. 14 of 89 impostors carried a reflectance.
 * MAX_RMS is the measured figure plus 25%.
 */
const MAX_RMS = 2.0;
const MAX_RMS_GLASS = 2.0;
const MIN_RMS_GLASS_OFF = 8.0;
const GLASS_DIFF = 6;

/** RMS over RGB of the pixels where `mask` holds. */
function rmsWhere(a: Rgba, b: Rgba, mask: boolean[]): number {
  let sum = 0;
  let n = 0;
  for (let p = 0; p < mask.length; p++) {
    if (!mask[p]) continue;
    for (let c = 0; c < 3; c++) sum += (a.data[4 * p + c] - b.data[4 * p + c]) ** 2;
    n += 3;
  }
  return Math.sqrt(sum / n);
}

async function settledFrame(browser: Browser, server: Server, flags: string) {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  const errors: string[] = [];
  page.on("pageerror", (e) => errors.push(e.message));
  try {
    await page.goto(`${server.url}&camera=${CAMERA}&fov=${FOV_DEG}${flags}`);
    await waitSettled(page);
    const shot = await capture(page);
    const stats = (await page.evaluate(() => window.trompe.stats)) as Hooks["stats"];
    expect(errors).toEqual([]);
    return { shot, client: stats.client };
  } finally {
    await context.close();
  }
}

async function save(testInfo: TestInfo, images: Record<string, Rgba>): Promise<void> {
  for (const [name, img] of Object.entries(images)) {
    const file = testInfo.outputPath(`${name}.png`);
    writePng(file, img);
    await testInfo.attach(name, { path: file, contentType: "image/png" });
  }
}

test("windows reflect the sky in the browser as in the reference render", async ({ browser, server }, testInfo) => {
  const on = await settledFrame(browser, server, "");
  const off = await settledFrame(browser, server, "&reflect=0");
  const refPath = path.join(mkdtempSync(path.join(tmpdir(), "trompe-ref-")), "ref.png");
  await renderReference(CAMERA, refPath, { width: WIDTH, height: HEIGHT, fovDeg: FOV_DEG });
  const reference = readPng(refPath);

  const glass = Array.from({ length: WIDTH * HEIGHT }, (_, p) =>
    [0, 1, 2].some((c) => Math.abs(on.shot.data[4 * p + c] - off.shot.data[4 * p + c]) > GLASS_DIFF),
  );
  const glassPixels = glass.filter(Boolean).length;
  await save(testInfo, {
    actual: on.shot,
    "actual-no-reflections": off.shot,
    reference,
    diff: diffImage(on.shot, reference, 4),
    "diff-no-reflections": diffImage(off.shot, reference, 4),
  });
  const rms = {
    on: rmsRgb(on.shot, reference),
    off: rmsRgb(off.shot, reference),
    glassOn: rmsWhere(on.shot, reference, glass),
    glassOff: rmsWhere(off.shot, reference, glass),
  };
  const c = on.client;
  const line =
    `RMS vs reference ${rms.on.toFixed(3)} (reflections off: ${rms.off.toFixed(3)}); on ${glassPixels} window pixels ` +
    `${rms.glassOn.toFixed(3)} (off: ${rms.glassOff.toFixed(3)}); ${c.impostorsWithGlass} of ${c.impostorsReceived} ` +
    `impostors with glass, reflectance ${c.reflectanceBytes} of ${c.bytesReceived} bytes`;
  console.log(line);
  testInfo.annotations.push({ type: "reflect", description: line });

  expect(glassPixels, "the view shows windows whose reflection the browser adds").toBeGreaterThan(2_000);
  expect(rms.on, "RMS over RGB vs reference, reflections on").toBeLessThan(MAX_RMS);
  expect(rms.glassOn, "RMS on the window pixels, reflections on").toBeLessThan(MAX_RMS_GLASS);
  expect(rms.glassOff, "RMS on the window pixels without the browser's reflections").toBeGreaterThan(MIN_RMS_GLASS_OFF);
  // Only impostors with glass carry the channel.
  expect(c.impostorsWithGlass).toBeGreaterThan(0);
  expect(c.impostorsWithGlass).toBeLessThan(c.impostorsReceived);
  expect(off.client.impostorsWithGlass, "the server sends the reflectance either way").toBe(c.impostorsWithGlass);
});
