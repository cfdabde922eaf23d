// The bench's native compositor against the browser's: at three poses of the
// stored walk path, and at eye height along a wall of windows (the view of
// reflect.spec.ts), the page settles, its frame is captured (gl.readPixels)
// and its impostors exported with their texels and glass reflectance
// (window.trompe.exportFrame), and `trompe bench composite` draws exactly
// that set natively (wgpu), quads and draped near-field ground patches alike;
// the two images must agree within MAX_RMS, so the bench's error figures
// speak for what the browser shows. The same frame
// drawn natively without the reflectance must not: along the windows it
// differs by more than MIN_RMS_NO_GLASS, so the bound checks the reflection.
import { execFile } from "node:child_process";
import { readFileSync, writeFileSync } from "node:fs";
import path from "node:path";
import { promisify } from "node:util";
import type { Page, TestInfo } from "@playwright/test";
import { capture, waitSettled } from "./hooks";
import { writePng } from "./images";
import { REPO_ROOT, TROMPE_BIN } from "./paths";
import { expect, test } from "./server";

const WIDTH = 640;
const HEIGHT = 480;

/**
 * RMS over RGB (0..255) between the browser's frame and the native
 * composite of the same impostors. Both draw the same sky lookup, the same
 * quads and draped ground patches in the same order with the same blending
 * and the same window reflection; what differs is the two rasterizers'
 * texture filtering and mip chains (SwiftShader against lavapipe), most of
 * it on the ground patch under the walker, magnified some 20 times.
 * Measured with Chromium on SwiftShader and lavapipe (LLVM 15): 0.382 at the
 * start of the walk, 0.494 halfway, 0.496 at its end (each with one or two
 * ground patches), 0.280 along the windows; the bound is twice the largest.
 * (Without patches, every tile an impostor, the walk's frames agreed to
 * 0.03 to 0.14.)
 */
const MAX_RMS = 1.0;
/**
 * The same frames drawn natively without the reflectance, measured alike:
 * 0.617, 0.714 and 0.675 on the walk, 3.075 along the windows (13 of 118
 * impostors with glass); the bound is half the last.
 */
const MIN_RMS_NO_GLASS = 1.5;

interface StoredPath {
  fov_y_deg: number;
  keys: Array<[number, [number, number, number, number, number]]>;
}

/** The part of an exported frame (web/src/test-hooks.ts ExportedFrame) this test reads. */
interface Exported {
  quads: Array<{ reflectance?: string; drape?: unknown }>;
}

interface Compared {
  quads: number;
  glassQuads: number;
  /** Of the quads, ground patches draped over their tile. */
  patches: number;
  rms: number;
  /** RMS of the native frame drawn without the impostors' reflectance. */
  rmsNoGlass: number;
  adapter: string;
}

const walk: StoredPath = JSON.parse(readFileSync(path.join(REPO_ROOT, "bench", "paths", "walk.path.json"), "utf8"));
/** Start, middle and end of the walk. */
const SAMPLED = [0, Math.floor(walk.keys.length / 2), walk.keys.length - 1].map((k) => walk.keys[k]);
/** reflect.spec.ts's view: 6 m up beside a building, looking north-east along its wall of windows. */
const WINDOWS = { camera: "145,-110,6,60,4", fovDeg: 60 };

const run = promisify(execFile);

async function native(frame: string, out: string, against: string): Promise<{ rms: number; quads: number; adapter: string }> {
  const { stdout } = await run(TROMPE_BIN, ["bench", "composite", "--frame", frame, "--out", out, "--against", against], {
    cwd: REPO_ROOT,
    timeout: 120_000,
    maxBuffer: 16 << 20,
  });
  return JSON.parse(stdout.trim().split("\n").pop() ?? "{}");
}

/** Captures the settled page, exports its frame and draws it natively, with and without the reflectance. */
async function compare(page: Page, testInfo: TestInfo, name: string): Promise<Compared> {
  const shot = await capture(page);
  const frame = (await page.evaluate(() => window.trompe.exportFrame())) as Exported;
  const files = {
    frame: testInfo.outputPath(`${name}.json`),
    noGlass: testInfo.outputPath(`${name}-no-glass.json`),
    browser: testInfo.outputPath(`${name}-browser.png`),
    native: testInfo.outputPath(`${name}-native.png`),
    nativeNoGlass: testInfo.outputPath(`${name}-native-no-glass.png`),
  };
  writeFileSync(files.frame, JSON.stringify(frame));
  writeFileSync(files.noGlass, JSON.stringify({ ...frame, quads: frame.quads.map((q) => ({ ...q, reflectance: undefined })) }));
  writePng(files.browser, shot);
  const r = await native(files.frame, files.native, files.browser);
  const off = await native(files.noGlass, files.nativeNoGlass, files.browser);
  for (const f of [files.browser, files.native, files.nativeNoGlass])
    await testInfo.attach(path.basename(f), { path: f, contentType: "image/png" });
  const c = {
    quads: r.quads,
    glassQuads: frame.quads.filter((q) => q.reflectance).length,
    patches: frame.quads.filter((q) => q.drape).length,
    rms: r.rms,
    rmsNoGlass: off.rms,
    adapter: r.adapter,
  };
  const line = `${name}: ${c.quads} quads (${c.glassQuads} with glass, ${c.patches} ground patches), browser against native RMS ${c.rms.toFixed(3)} (bound ${MAX_RMS}), without the native reflection ${c.rmsNoGlass.toFixed(3)} (${c.adapter})`;
  console.log(line);
  testInfo.annotations.push({ type: "rms", description: line });
  expect(c.quads).toBeGreaterThan(10);
  expect(c.rms, `browser against native composite, ${name}`).toBeLessThan(MAX_RMS);
  return c;
}

const pose = (p: number[]) => p.map((v) => Number(v.toFixed(4))).join(",");

test.describe.configure({ mode: "serial" });

test("the native compositor draws the browser's frame from the same impostors", async ({ browser, server }, testInfo) => {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  await page.goto(`${server.url}&camera=${pose(SAMPLED[0][1])}&fov=${walk.fov_y_deg}`);
  let patches = 0;
  for (const [t, p] of SAMPLED) {
    const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
    await page.evaluate((c) => window.trompe.setCamera(c), pose(p));
    await waitSettled(page, t === SAMPLED[0][0] ? 0 : before);
    patches += (await compare(page, testInfo, `walk-${t}s`)).patches;
  }
  expect(patches, "the ground under the walker is drawn from its near-field patches").toBeGreaterThan(0);
  await context.close();
});

test("the native compositor reflects the sky in window glass as the browser does", async ({ browser, server }, testInfo) => {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  await page.goto(`${server.url}&camera=${WINDOWS.camera}&fov=${WINDOWS.fovDeg}`);
  await waitSettled(page);
  const c = await compare(page, testInfo, "windows");
  expect(c.glassQuads, "impostors in view show window glass").toBeGreaterThan(0);
  expect(c.rmsNoGlass, "the native frame without its reflection, against the browser's").toBeGreaterThan(MIN_RMS_NO_GLASS);
  await context.close();
});
