// The ground's detail texture (grass blades, asphalt grain, paving grit) is
// added by the browser, per pixel, to the near-field ground patches the server
// sends without it (web/src/ground-detail.ts; the model is
// cluster/core/src/ground_detail.rs). Two checks: the GLSL itself, run on the
// page's GPU, gives the golden values the renderer's model wrote
// (proto/golden/ground-detail.json); and at the walker's feet the browser's
// frame matches the renderer's reference render of the same camera better
// than the same impostors drawn without the detail (`trompe bench composite`
// of the exported frame with every patch's detail kind cleared).
import { execFile } from "node:child_process";
import { mkdtempSync, readFileSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { promisify } from "node:util";
import { capture, waitSettled } from "./hooks";
import { readPng, writePng, type Rgba } from "./images";
import { REPO_ROOT, TROMPE_BIN } from "./paths";
import { expect, renderReference, test } from "./server";

interface Golden {
  samples: Array<{ kind: number; cell: [number, number]; local: [number, number]; footprint: number; detail: number }>;
}

/**
 * Largest difference allowed between the GLSL and the golden values: the
 * renderer's model works in double precision, the shader in single
 * precision (2e-3 is the bound the Rust and TypeScript ports are held to),
 * and the probe reads the value back to 2 / 65535.
 */
const MAX_GLSL_ERROR = 2.5e-3;

const WIDTH = 640;
const HEIGHT = 480;
const FOV_DEG = 60;
/** The walk's start, looking 30 degrees down: the bottom rows are ground 1.5 to 3 m away, with pixels of 4 to 8 mm. */
const CAMERA = "-60,-140,1.3169,60,-30";
/** The rows compared: the lower half of the frame, all near ground. */
const FIRST_ROW = HEIGHT / 2;

/**
 * RMS (RGB, 0..255) over the lower half of the frame against the reference
 * render (`trompe render`, 2x2 strata refined). Measured with Chromium on
 * SwiftShader: 0.684 with the detail; the same impostors drawn natively
 * without it, 7.755. The bound is about twice the first.
 */
const MAX_RMS_WITH_DETAIL = 1.5;
/** How much worse the frame without the detail must be (ratio of the RMS; 11.3 measured). */
const MIN_GAIN = 4;

function rmsRows(a: Rgba, b: Rgba, first: number): number {
  let sum = 0;
  let n = 0;
  for (let y = first; y < a.height; y++) {
    for (let x = 0; x < a.width; x++) {
      const i = 4 * (y * a.width + x);
      for (let c = 0; c < 3; c++) {
        sum += (a.data[i + c] - b.data[i + c]) ** 2;
        n++;
      }
    }
  }
  return Math.sqrt(sum / n);
}

interface ExportedQuad {
  rgba: string;
  drape?: unknown;
}

/** The exported frame with every ground patch's detail kind cleared (alpha 255: none). */
function withoutDetail(frame: { quads: ExportedQuad[] }): { quads: ExportedQuad[] } {
  return {
    ...frame,
    quads: frame.quads.map((q) => {
      if (!q.drape) return q;
      const px = Buffer.from(q.rgba, "base64");
      for (let i = 3; i < px.length; i += 4) px[i] = 255;
      return { ...q, rgba: px.toString("base64") };
    }),
  };
}

test("the browser's ground detail shader gives the renderer's golden values", async ({ page, server }) => {
  const golden: Golden = JSON.parse(readFileSync(path.join(REPO_ROOT, "proto", "golden", "ground-detail.json"), "utf8"));
  await page.goto(server.url);
  await page.waitForFunction(() => window.trompe !== undefined);
  const inputs = golden.samples.map(({ kind, cell, local, footprint }) => ({ kind, cell, local, footprint }));
  const got = await page.evaluate((s) => window.trompe.groundDetail(s), inputs);
  const errors = got.map((d, k) => Math.abs(d - golden.samples[k].detail));
  const worst = Math.max(...errors);
  console.log(`GLSL against golden: ${golden.samples.length} samples, worst ${worst.toExponential(2)} (bound ${MAX_GLSL_ERROR})`);
  expect(got.length).toBe(golden.samples.length);
  expect(worst).toBeLessThan(MAX_GLSL_ERROR);
});

test("the ground at the walker's feet shows the renderer's detail texture", async ({ browser, server }, testInfo) => {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  await page.goto(`${server.url}&camera=${CAMERA}&fov=${FOV_DEG}`);
  await waitSettled(page);
  const shot = await capture(page);
  const frame = (await page.evaluate(() => window.trompe.exportFrame())) as { quads: ExportedQuad[] };
  const dir = mkdtempSync(path.join(tmpdir(), "trompe-detail-"));
  const files = {
    browser: testInfo.outputPath("browser.png"),
    reference: path.join(dir, "reference.png"),
    frame: path.join(dir, "no-detail.json"),
    noDetail: testInfo.outputPath("native-no-detail.png"),
  };
  writePng(files.browser, shot);
  writeFileSync(files.frame, JSON.stringify(withoutDetail(frame)));
  await renderReference(CAMERA, files.reference, { width: WIDTH, height: HEIGHT, fovDeg: FOV_DEG });
  await promisify(execFile)(
    TROMPE_BIN,
    ["bench", "composite", "--frame", files.frame, "--out", files.noDetail, "--against", files.browser],
    {
      cwd: REPO_ROOT,
      timeout: 120_000,
      maxBuffer: 16 << 20,
    },
  );
  const reference = readPng(files.reference);
  await testInfo.attach("reference.png", { path: files.reference, contentType: "image/png" });
  const withDetail = rmsRows(shot, reference, FIRST_ROW);
  const without = rmsRows(readPng(files.noDetail), reference, FIRST_ROW);
  const patches = frame.quads.filter((q) => q.drape).length;
  console.log(
    `near ground against the reference: RMS ${withDetail.toFixed(3)} with the detail (bound ${MAX_RMS_WITH_DETAIL}), ${without.toFixed(3)} without; ${patches} ground patches`,
  );
  expect(patches).toBeGreaterThan(0);
  expect(withDetail).toBeLessThan(MAX_RMS_WITH_DETAIL);
  expect(without / withDetail).toBeGreaterThan(MIN_GAIN);
  await context.close();
});
