// Motion blur test: a settled view of the campus, panned 2 degrees to the
// left within one frame. The fast exponentiation blur (lg n passes) is
// compared with the brute-force averages of the paper's 6.3, drawn in the
// same page: n copies of the frame shifted by T^i (what the factorisation
// must reproduce exactly, but for rounding), and n composites rendered at
// the poses between the two frames (what motion blur means; the affine map
// approximates a pan's homography). A still camera is drawn unblurred, a
// real pan through setCamera blurs its frame, and the toggle turns it off.
import type { Page, TestInfo } from "@playwright/test";
import path from "node:path";
import { capture, waitSettled } from "./hooks";
import { diffImage, rmsRgb, writePng, type Rgba } from "./images";
import { expect, test } from "./server";

const WIDTH = 640;
const HEIGHT = 480;
const FOV_DEG = 60;
const SAMPLES = 16;

/** Camera A of the frame test, and the same camera turned 2 degrees to the left. */
const FROM = "-220,-300,70,55,-12";
const TO = "-220,-300,70,57,-12";

/**
 * Upper bounds on the RMS difference over RGB (0..255), measured with
 * Chromium on SwiftShader (bit-exact run to run) against `trompe serve`
 * defaults on the synthetic campus:
 * fast vs n shifted copies 0.524 — the same sum of n terms, but each pass
 * samples the last one's result between texels, so bilinear filtering
 * compounds over the lg n passes where the copies are filtered once, and
 * each pass rounds to half floats;
 * fast vs n composites at the poses between 3.997 over the whole frame,
 * 3.601 inside a margin of the streak's length — the affine fit of the
 * pan's homography puts streak ends a pixel or two off towards the sides
 * (the diff shows every edge outlined), each composite resamples the
 * impostors anew (the brick texture), and at the screen's edges the copies
 * clamp where the composites show what lies beyond.
 * The blur itself, fast vs the still frame: 14.670, far above both.
 */
const MAX_RMS_IMAGE = 0.8;
const MAX_RMS_POSES = 6.0;
const MAX_RMS_POSES_INNER = 5.5;
const MIN_RMS_STILL = 8.0;
/** Pixels left out at each side for the inner comparison: at least the streak length. */
const MARGIN = 32;

interface Shot extends Rgba {
  samples: number;
  ms: number;
}

async function captureMotion(page: Page, from: string, method: "fast" | "image" | "poses", samples?: number): Promise<Shot> {
  const c = await page.evaluate(([f, m, n]) => window.trompe.captureMotion(f as string, m as "fast", n as number | undefined), [
    from,
    method,
    samples,
  ] as const);
  return { ...c, data: new Uint8Array(Buffer.from(c.data, "base64")) };
}

function crop(img: Rgba, margin: number): Rgba {
  const w = img.width - 2 * margin;
  const h = img.height - 2 * margin;
  const data = new Uint8Array(w * h * 4);
  for (let y = 0; y < h; y++) {
    const start = ((y + margin) * img.width + margin) * 4;
    data.set(img.data.subarray(start, start + w * 4), y * w * 4);
  }
  return { width: w, height: h, data };
}

async function save(testInfo: TestInfo, images: Record<string, Rgba>): Promise<void> {
  for (const [name, img] of Object.entries(images)) {
    const file = testInfo.outputPath(`${name}.png`);
    writePng(file, img);
    await testInfo.attach(name, { path: file, contentType: "image/png" });
  }
}

test("a pan is blurred like the brute-force average of its n samples; a still camera is not", async ({ browser, server }, testInfo) => {
  const pageErrors: string[] = [];
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  page.on("pageerror", (e) => pageErrors.push(`pageerror: ${e.message}`));
  try {
    // Settle at the pan's start, then at its end, so the cache holds what both see.
    await page.goto(`${server.url}&camera=${FROM}&fov=${FOV_DEG}`);
    await waitSettled(page);
    const before = await page.evaluate(() => window.trompe.stats.client.impostorsReceived);
    await page.evaluate((c) => window.trompe.setCamera(c), TO);
    await waitSettled(page, before);

    const still = await capture(page);
    await page.screenshot({ path: testInfo.outputPath("page.png") });
    expect(await page.evaluate(() => window.trompe.stats.client.blurSamples), "a still camera is drawn unblurred").toBe(0);
    const unmoved = await captureMotion(page, TO, "fast");
    expect(unmoved.samples, "no motion, no blur").toBe(0);
    expect(rmsRgb(unmoved, still)).toBe(0);

    const auto = await captureMotion(page, FROM, "fast");
    const fast = await captureMotion(page, FROM, "fast", SAMPLES);
    const image = await captureMotion(page, FROM, "image", SAMPLES);
    const poses = await captureMotion(page, FROM, "poses", SAMPLES);
    expect([fast.samples, image.samples, poses.samples]).toEqual([SAMPLES, SAMPLES, SAMPLES]);
    // A 2 degree pan is about 15 to 20 pixels of streak: one sample per pixel.
    expect([16, 32]).toContain(auto.samples);

    await save(testInfo, {
      still,
      fast,
      "brute-image": image,
      "brute-poses": poses,
      "diff-fast-image": diffImage(fast, image, 16),
      "diff-fast-poses": diffImage(fast, poses, 4),
      "diff-fast-still": diffImage(fast, still, 1),
    });
    const rms = {
      image: rmsRgb(fast, image),
      poses: rmsRgb(fast, poses),
      posesInner: rmsRgb(crop(fast, MARGIN), crop(poses, MARGIN)),
      still: rmsRgb(fast, still),
    };
    const line =
      `n ${SAMPLES} (auto ${auto.samples}): RMS fast vs shifted copies ${rms.image.toFixed(3)}, vs composites at the poses between ` +
      `${rms.poses.toFixed(3)} (inner ${rms.posesInner.toFixed(3)}), vs still ${rms.still.toFixed(3)}; ` +
      `ms fast ${fast.ms.toFixed(1)}, copies ${image.ms.toFixed(1)}, composites ${poses.ms.toFixed(1)}`;
    console.log(line);
    testInfo.annotations.push({ type: "blur", description: line });
    expect(rms.image, `fast vs brute-force shifted copies; images in ${path.dirname(testInfo.outputPath("x"))}`).toBeLessThan(
      MAX_RMS_IMAGE,
    );
    expect(rms.poses, "fast vs brute-force composites at the poses between").toBeLessThan(MAX_RMS_POSES);
    expect(rms.posesInner, "the same inside the margin").toBeLessThan(MAX_RMS_POSES_INNER);
    expect(rms.still, "the blur shows").toBeGreaterThan(MIN_RMS_STILL);

    // A real pan: setCamera moves the camera between two animation frames; the
    // frame after it is blurred, the ones after that (still again) are not.
    const blurredBefore = await page.evaluate(() => window.trompe.stats.client.framesBlurred);
    await page.evaluate((c) => window.trompe.setCamera(c), FROM);
    await page.waitForFunction((n) => window.trompe.stats.client.framesBlurred > n, blurredBefore);
    await page.waitForFunction(() => window.trompe.stats.client.blurSamples === 0);
    // Off: the same pan back is drawn unblurred.
    const blurredOff = await page.evaluate(() => {
      window.trompe.blur = false;
      return window.trompe.stats.client.framesBlurred;
    });
    await page.evaluate((c) => window.trompe.setCamera(c), TO);
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    expect(await page.evaluate(() => window.trompe.stats.client.framesBlurred)).toBe(blurredOff);
    expect(pageErrors).toEqual([]);
  } finally {
    await context.close();
  }
});
