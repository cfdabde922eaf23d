// Frame tests: the browser's composite of impostors, once settled, against
// `trompe render` of the same camera (RMS over RGB, 0..255), first from a
// fixed starting camera, then after a real move with setCamera; cameras and
// bounds in frame-reference.ts.
import type { Browser, Page } from "@playwright/test";
import {
  CAMERA_A,
  CAMERA_B,
  cameraString,
  compareWithReference,
  FOV_DEG,
  HEIGHT,
  MAX_RMS_MOVED,
  MAX_RMS_START,
  WIDTH,
} from "./frame-reference";
import { capture, waitSettled } from "./hooks";
import { expect, test, type Server } from "./server";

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

// eslint-disable-next-line no-empty-pattern -- Playwright reads a hook's fixtures from its first parameter, which must be a destructuring pattern, even an empty one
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

test("a settled still view is not drawn again until something changes", async ({ server }) => {
  void server;
  await waitSettled(page);
  const counts = () =>
    page.evaluate(() => {
      const c = window.trompe.stats.client;
      return { drawn: c.framesDrawn, idle: c.framesIdle, received: c.impostorsReceived };
    });
  const animationFrames = (n: number) =>
    page.evaluate(
      (n) =>
        new Promise<void>((resolve) => {
          let left = n;
          const next = () => (--left <= 0 ? resolve() : requestAnimationFrame(next));
          requestAnimationFrame(next);
        }),
      n,
    );
  const before = await counts();
  await animationFrames(12);
  const still = await counts();
  expect(still.idle - before.idle).toBeGreaterThanOrEqual(10);
  // Only an arrival (and its crossfade) may draw a still view again.
  if (still.received === before.received) expect(still.drawn).toBe(before.drawn);
  // A move is drawn at once.
  const [x, y, z, yaw, pitch] = cameraString(CAMERA_A).split(",").map(Number);
  await page.evaluate((c) => window.trompe.setCamera(c), [x, y, z, yaw + 1, pitch].join(","));
  await animationFrames(2);
  expect((await counts()).drawn).toBeGreaterThan(still.drawn);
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
