// The WebGL2 side of the GPU model (eq. 1, appendix A): opens
// gpu-model.html from the real server in Chromium, checks that the page
// measured finite positive triangle, fill and upload rates, saves the
// measurements and fits them with the same Rust fitter as the native bench
// (`trompe bench gpu --browser ... --skip-native`).
//
// The short plan by default; `npm run bench:gpu-web` sets TROMPE_GPU_WEB=full
// for the full one and TROMPE_GPU_WEB_OUT for where the JSON goes.
import { execFile } from "node:child_process";
import { mkdirSync, readFileSync, writeFileSync } from "node:fs";
import path from "node:path";
import { promisify } from "node:util";
import type { GpuModelPage } from "../web/src/gpu-model/main";
import { REPO_ROOT, TROMPE_BIN } from "./paths";
import { expect, test } from "./server";

const full = process.env.TROMPE_GPU_WEB === "full";
const MEASURE_TIMEOUT_MS = full ? 1_200_000 : 120_000;

const median = (xs: number[]) => [...xs].sort((a, b) => a - b)[Math.floor(xs.length / 2)];

test("the GPU-model page measures WebGL2 rates that the model fitter reads", async ({ page, server }, testInfo) => {
  test.setTimeout(MEASURE_TIMEOUT_MS + 60_000);
  const response = await page.goto(`${new URL(server.url).origin}/gpu-model.html${full ? "" : "?quick=1"}`);
  expect(response?.ok(), "web/dist/gpu-model.html is served (build it with `npm run build:web`)").toBe(true);
  await page.waitForFunction(() => window.trompeGpu?.done, undefined, { timeout: MEASURE_TIMEOUT_MS, polling: 500 });
  const state: GpuModelPage = await page.evaluate(() => window.trompeGpu);
  expect(state.error).toBeUndefined();
  const m = state.result!;

  // Finite positive rates: triangles and pixels per second of every draw, bytes per second of every upload.
  const rate = (count: number, seconds: number[]) => count / median(seconds);
  for (const d of [...m.triangles, ...m.pixels]) {
    const triPerS = rate(d.triangles, d.seconds);
    const pixPerS = (triPerS * (d.side_px * d.side_px)) / 2;
    expect(Number.isFinite(triPerS) && triPerS > 0, `${d.side_px} px: ${triPerS} triangles/s`).toBe(true);
    expect(Number.isFinite(pixPerS) && pixPerS > 0).toBe(true);
  }
  expect(m.triangles.length).toBeGreaterThanOrEqual(9);
  expect(m.pixels.map((p) => p.mode).sort()).toEqual(["blended", "plain", "textured", "textured_blended"]);
  // An upload is the difference of two runs (the same bytes at every size, drawn as
  // fewer quads the larger the textures) and may drown in their noise on a busy
  // machine; at the largest size it outweighs the draws that follow it most.
  for (const u of m.uploads) {
    const bytesPerS = rate(u.textures * 4 * u.size_px * u.size_px, u.seconds);
    expect(Number.isFinite(bytesPerS), `${u.size_px} px uploads: ${bytesPerS} B/s`).toBe(true);
  }
  const largest = Math.max(...m.uploads.map((u) => u.size_px));
  for (const u of m.uploads.filter((u) => u.size_px === largest)) {
    expect(rate(u.textures * 4 * u.size_px * u.size_px, u.seconds), `${u.size_px} px uploads`).toBeGreaterThan(0);
  }

  const out = process.env.TROMPE_GPU_WEB_OUT
    ? path.resolve(REPO_ROOT, process.env.TROMPE_GPU_WEB_OUT)
    : testInfo.outputPath("gpu_webgl2.json");
  mkdirSync(path.dirname(out), { recursive: true });
  writeFileSync(out, JSON.stringify(m, null, 1));

  const fitted = testInfo.outputPath("fit");
  await promisify(execFile)(TROMPE_BIN, ["bench", "gpu", "--skip-native", "--browser", out, "--out", fitted], { cwd: REPO_ROOT });
  const report = JSON.parse(readFileSync(path.join(fitted, "gpu_model.json"), "utf8"));
  expect(report.devices.map((d: { device: string }) => d.device)).toEqual(["webgl2 (browser)"]);
  for (const model of [report.devices[0].max_model, report.devices[0].additive_model]) {
    expect(model.alpha_s).toBeGreaterThan(0);
    expect(model.beta_s).toBeGreaterThan(0);
  }
  expect(readFileSync(path.join(fitted, "gpu_model.md"), "utf8")).toContain("## webgl2 (browser)");
  console.log(`GPU model measurements: ${out}\n${readFileSync(path.join(fitted, "gpu_model.md"), "utf8")}`);
});
