// The cluster topology end to end: frame.spec.ts's start camera served by
// `trompe serve --redis` with CLUSTER_WORKERS `trompe worker` processes
// behind one redis-server (this file's own server fixture), so a browser
// test goes through Redis and worker processes on every run. The settled
// composite must match the reference as the embedded server's does, and the
// workers' own reports in Redis must account for every impostor the page
// received: the gateway has no renderer in this topology, but a fixture that
// quietly started the embedded server would pass a frame check alone.
import { CAMERA_A, cameraString, compareWithReference, FOV_DEG, HEIGHT, MAX_RMS_START, WIDTH } from "./frame-reference";
import { capture, waitSettled } from "./hooks";
import { expect, test, workerReports } from "./server";

/** Two, so that the test also sees the queue share jobs between processes. */
const CLUSTER_WORKERS = 2;
/** Worker reports reach Redis with each heartbeat (every 200 ms): how long to wait for the last. */
const REPORT_TIMEOUT_MS = 30_000;

test.use({ clusterWorkers: CLUSTER_WORKERS });

test("through Redis and two worker processes, the start camera's settled composite matches the reference", async ({
  browser,
  server,
}, testInfo) => {
  expect(server.banner, "the gateway serves through Redis, with no render threads of its own").toMatch(/ through Redis at /);
  const pageErrors: string[] = [];
  const context = await browser.newContext({ viewport: { width: WIDTH, height: HEIGHT }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  page.on("pageerror", (e) => pageErrors.push(`pageerror: ${e.message}`));
  try {
    await page.goto(`${server.url}&camera=${cameraString(CAMERA_A)}&fov=${FOV_DEG}`);
    await waitSettled(page);
    const shot = await capture(page);
    expect([shot.width, shot.height]).toEqual([WIDTH, HEIGHT]);
    const { received, sent } = await page.evaluate(() => ({
      received: window.trompe.stats.client.impostorsReceived,
      sent: Number((window.trompe.stats.server as { impostorsSent?: bigint } | undefined)?.impostorsSent ?? 0),
    }));

    // Every impostor the page received was rendered by a worker and
    // delivered through Redis: the workers' delivered jobs (renders that
    // showed nothing, and superseded ones, included) cover them all, and
    // each worker took its share of the queue.
    let reports = await workerReports(server);
    const deadline = Date.now() + REPORT_TIMEOUT_MS;
    const total = () => [...reports.values()].reduce((n, r) => n + r.jobs, 0);
    while (total() < received && Date.now() < deadline) {
      await new Promise((r) => setTimeout(r, 200));
      reports = await workerReports(server);
    }
    const jobs = [...reports].map(([w, r]) => `${w}: ${r.jobs} jobs, ${(r.render_ms / 1e3).toFixed(1)} s`);
    console.log(`impostors received ${received}, sent ${sent}; worker reports: ${jobs.join("; ")}`);
    expect(reports.size, `workers reporting in Redis (${jobs.join("; ")})`).toBe(CLUSTER_WORKERS);
    expect(received, "impostors received").toBeGreaterThan(0);
    expect(sent, "the gateway's count of impostors sent").toBe(received);
    expect(total(), "renders the workers delivered, against impostors received").toBeGreaterThanOrEqual(received);
    for (const [w, r] of reports) expect(r.jobs, `renders delivered by worker ${w}`).toBeGreaterThan(0);

    await compareWithReference(testInfo, shot, cameraString(CAMERA_A), MAX_RMS_START);
    expect(pageErrors).toEqual([]);
  } finally {
    await context.close();
  }
});
