// The bench's native compositor against the browser's: at three poses of the
// stored walk path the page settles, its frame is captured (gl.readPixels)
// and its impostors exported with their texels (window.trompe.exportFrame),
// and `trompe bench composite` draws exactly that set natively (wgpu); the
// two images must agree within MAX_RMS, so the bench's error figures speak
// for what the browser shows.
import { execFile } from "node:child_process";
import { readFileSync, writeFileSync } from "node:fs";
import path from "node:path";
import { promisify } from "node:util";
import { capture, waitSettled } from "./hooks";
import { writePng } from "./images";
import { REPO_ROOT, TROMPE_BIN } from "./paths";
import { expect, test } from "./server";

const WIDTH = 640;
const HEIGHT = 480;

/**
 * RMS over RGB (0..255) between the browser's frame and the native
 * composite of the same impostors. Both draw the same sky lookup and the
 * same quads in the same order with the same blending; what differs is the
 * two rasterizers' texture filtering and mip chains (SwiftShader against
 * lavapipe). Measured with Chromium on SwiftShader and lavapipe (LLVM 15):
 * 0.028 at the start of the walk, 0.140 halfway, 0.081 at its end.
 */
const MAX_RMS = 0.5;

interface StoredPath {
  fov_y_deg: number;
  keys: Array<[number, [number, number, number, number, number]]>;
}

const walk: StoredPath = JSON.parse(readFileSync(path.join(REPO_ROOT, "bench", "paths", "walk.path.json"), "utf8"));
/** Start, middle and end of the walk. */
const SAMPLED = [0, Math.floor(walk.keys.length / 2), walk.keys.length - 1].map((k) => walk.keys[k]);

test.describe.configure({ mode: "serial" });

test("the native compositor draws the browser's frame from the same impostors", async ({ browser, server }, testInfo) => {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  const pose = (p: number[]) => p.map((v) => Number(v.toFixed(4))).join(",");
  await page.goto(`${server.url}&camera=${pose(SAMPLED[0][1])}&fov=${walk.fov_y_deg}`);
  const results: string[] = [];
  for (const [t, p] of SAMPLED) {
    const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
    await page.evaluate((c) => window.trompe.setCamera(c), pose(p));
    await waitSettled(page, t === SAMPLED[0][0] ? 0 : before);
    const shot = await capture(page);
    const frame = await page.evaluate(() => window.trompe.exportFrame());
    const files = { frame: testInfo.outputPath(`walk-${t}s.json`), browser: testInfo.outputPath(`walk-${t}s-browser.png`), native: testInfo.outputPath(`walk-${t}s-native.png`) };
    writeFileSync(files.frame, JSON.stringify(frame));
    writePng(files.browser, shot);
    const { stdout } = await promisify(execFile)(
      TROMPE_BIN,
      ["bench", "composite", "--frame", files.frame, "--out", files.native, "--against", files.browser],
      { cwd: REPO_ROOT, timeout: 120_000, maxBuffer: 16 << 20 },
    );
    const r = JSON.parse(stdout.trim().split("\n").pop() ?? "{}") as { rms: number; quads: number; adapter: string };
    for (const f of [files.browser, files.native]) await testInfo.attach(path.basename(f), { path: f, contentType: "image/png" });
    results.push(`t = ${t} s: ${r.quads} quads, RMS ${r.rms.toFixed(3)} (${r.adapter})`);
    console.log(`walk at ${t} s: ${r.quads} quads, browser against native RMS ${r.rms.toFixed(3)} (bound ${MAX_RMS})`);
    expect(r.quads).toBeGreaterThan(10);
    expect(r.rms, `browser against native composite at t = ${t} s`).toBeLessThan(MAX_RMS);
  }
  testInfo.annotations.push({ type: "rms", description: results.join("; ") });
  await context.close();
});
