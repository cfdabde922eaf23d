// Lossy impostors in the browser: one server sends every impostor lossless
// (`--codec zlib`), another per impostor the smallest of zlib and WebP
// (lossless, near-lossless or lossy) within an error budget
// (`--codec auto --max-rms`).
// The same page settles at the same camera against each; the network
// worker decodes the WebP payloads (createImageBitmap, premultiplied as the
// gateway measured them) into the same textures zlib fills. Each impostor's
// texels as the compositor holds them (window.trompe.exportFrame) are
// compared between the two, and so are the composited frames.
import type { Browser, TestInfo } from "@playwright/test";
import { CAMERA_A, cameraString, FOV_DEG, HEIGHT, WIDTH } from "./frame-reference";
import { capture, waitSettled } from "./hooks";
import { diffImage, rmsRgb, writePng, type Rgba } from "./images";
import { expect, startServer, test, type Server } from "./server";

/**
 * The lossy server's budget: added RMS (0..255, premultiplied RGBA) per
 * impostor. Twice the default, so that VP8 (lossy) payloads are common:
 * at the default 0.5 most impostors come as lossless WebP, which must
 * decode exact.
 */
const MAX_RMS = 1.0;
/**
 * The browser's decode of a lossy impostor against the zlib path's exact
 * texels, per impostor, may exceed the budget the gateway measured with
 * libwebp by no more than this: both run libwebp's bit-exact decoders and
 * premultiply with round(c * a / 255) (the browser in its canvas), but a
 * browser's canvas may round a texel one level apart. Measured: the worst
 * 0.999 at a budget of 1, none above it.
 */
const BROWSER_MARGIN = 0.1;
/**
 * RMS over RGB (0..255) between the two composited frames. Each impostor
 * adds at most MAX_RMS over its four channels; the frame's error is mostly
 * that of the nearest, largest impostors (magnified texels), and the sky
 * where no impostor covers a pixel adds none. Measured 0.857 with Chromium
 * 156 on SwiftShader (bit-exact run to run); the bound is that plus about
 * 20%, as the frame tests': for another build's texture filtering.
 */
const MAX_FRAME_RMS = 1.05;
/**
 * At least this many of the settled frame's impostors came with texels
 * changed by a lossy WebP (measured 46 of 171 at this budget, see the log
 * line; 8 at the default budget).
 */
const MIN_LOSSY = 20;

interface Quad {
  objectId: number;
  width: number;
  height: number;
  corners: number[][];
  rgba: string;
}

interface Settled {
  frame: Rgba;
  quads: Map<number, Quad>;
  client: { impostorsReceived: number; impostorsWebp: number; decodeMsWebp: number; decodeMsOther: number; bytesReceived: number };
  errors: string[];
}

async function settleAt(browser: Browser, server: Server): Promise<Settled> {
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const errors: string[] = [];
  try {
    const page = await context.newPage();
    page.on("pageerror", (e) => errors.push(`pageerror: ${e.message}`));
    page.on("console", (m) => {
      if (m.type() === "error") errors.push(`console error: ${m.text()}`);
    });
    await page.goto(`${server.url}&camera=${cameraString(CAMERA_A)}&fov=${FOV_DEG}`);
    await waitSettled(page);
    const frame = await capture(page);
    const exported = (await page.evaluate(() => window.trompe.exportFrame())) as { quads: Quad[] };
    const client = await page.evaluate(() => window.trompe.stats.client);
    return { frame, quads: new Map(exported.quads.map((q) => [q.objectId, q])), client, errors };
  } finally {
    await context.close();
  }
}

const texels = (q: Quad) => new Uint8Array(Buffer.from(q.rgba, "base64"));

/** RMS over every byte (0..255), whether every texel's colour is at most its alpha (premultiplied), and whether alpha is exact. */
function compareTexels(lossy: Uint8Array, exact: Uint8Array): { rms: number; premultiplied: boolean; alphaExact: boolean } {
  let sum = 0;
  let premultiplied = true;
  let alphaExact = true;
  for (let p = 0; p < lossy.length; p += 4) {
    for (let c = 0; c < 4; c++) sum += (lossy[p + c] - exact[p + c]) ** 2;
    if (lossy[p] > lossy[p + 3] || lossy[p + 1] > lossy[p + 3] || lossy[p + 2] > lossy[p + 3]) premultiplied = false;
    if (lossy[p + 3] !== exact[p + 3]) alphaExact = false;
  }
  return { rms: Math.sqrt(sum / Math.max(1, lossy.length)), premultiplied, alphaExact };
}

function attachFrames(testInfo: TestInfo, lossy: Rgba, exact: Rgba): void {
  writePng(testInfo.outputPath("lossy.png"), lossy);
  writePng(testInfo.outputPath("zlib.png"), exact);
  writePng(testInfo.outputPath("diff.png"), diffImage(lossy, exact, 16));
}

test.use({ serveArgs: ["--codec", "auto", "--max-rms", String(MAX_RMS)] });

test("lossy WebP impostors decode in the worker within their budget and composite like zlib's", async ({ browser, server }, testInfo) => {
  const lossy = await settleAt(browser, server);
  const zlibServer = await startServer(testInfo.outputPath("zlib-server"), ["--codec", "zlib"]);
  let exact: Settled;
  try {
    exact = await settleAt(browser, zlibServer.server);
  } finally {
    await zlibServer.stop();
  }
  expect(lossy.errors.concat(exact.errors)).toEqual([]);
  expect(exact.client.impostorsWebp).toBe(0);
  expect(lossy.client.impostorsWebp).toBeGreaterThan(0);

  // The same camera from the start asks for the same planes; compare those that match.
  let compared = 0;
  let lossyQuads = 0;
  let worst = 0;
  const over: string[] = [];
  for (const [id, q] of lossy.quads) {
    const e = exact.quads.get(id);
    if (!e || e.width !== q.width || e.height !== q.height || JSON.stringify(e.corners) !== JSON.stringify(q.corners)) continue;
    compared++;
    const r = compareTexels(texels(q), texels(e));
    if (r.rms === 0) continue;
    lossyQuads++;
    worst = Math.max(worst, r.rms);
    if (r.rms > MAX_RMS + BROWSER_MARGIN || !r.premultiplied || !r.alphaExact) {
      over.push(
        `object ${id} ${q.width}x${q.height}: rms ${r.rms.toFixed(3)}, premultiplied ${r.premultiplied}, alpha exact ${r.alphaExact}`,
      );
    }
  }
  const frameRms = rmsRgb(lossy.frame, exact.frame);
  attachFrames(testInfo, lossy.frame, exact.frame);
  const ms = (total: number, n: number) => (n ? (total / n).toFixed(2) : "-");
  const others = lossy.client.impostorsReceived - lossy.client.impostorsWebp;
  console.log(
    `codec: ${lossy.quads.size} impostors shown, ${lossy.client.impostorsWebp} of ${lossy.client.impostorsReceived} received as WebP, ` +
      `${compared} matched the zlib run's planes, ${lossyQuads} of them changed by lossy coding ` +
      `(worst texel RMS ${worst.toFixed(3)}, budget ${MAX_RMS}); frame RMS ${frameRms.toFixed(3)} (bound ${MAX_FRAME_RMS}); ` +
      `bytes ${lossy.client.bytesReceived} against zlib's ${exact.client.bytesReceived}; worker decode ms per impostor: ` +
      `WebP ${ms(lossy.client.decodeMsWebp, lossy.client.impostorsWebp)}, zlib ${ms(exact.client.decodeMsOther, exact.client.impostorsReceived)} ` +
      `(and ${ms(lossy.client.decodeMsOther, others)} for the lossy run's zlib ones; each includes waiting behind the other arrivals)`,
  );
  expect(compared).toBeGreaterThanOrEqual(0.8 * lossy.quads.size);
  expect(lossyQuads).toBeGreaterThanOrEqual(MIN_LOSSY);
  expect(lossyQuads).toBeLessThanOrEqual(lossy.client.impostorsWebp);
  // Every other impostor, zlib or lossless WebP, came exact.
  expect(over, "lossy impostors over budget, or not premultiplied, or with altered coverage").toEqual([]);
  expect(worst).toBeGreaterThan(0.5 * MAX_RMS);
  expect(frameRms).toBeLessThan(MAX_FRAME_RMS);
  expect(lossy.client.bytesReceived).toBeLessThan(exact.client.bytesReceived);
});
