// Time from page load to the first settled frame: starts `trompe serve` on a
// free port, opens the printed URL in Debian's Chromium (SwiftShader WebGL)
// and waits for window.trompe.settled; then again for each further visit
// (--visits), a new page on the same server: the first visitor pays for
// every render, a later one finds the ground patches made (the renderer
// keeps them) and the scene's lazily built structures warm.
// With --warm the server first renders what a window of the page's size is
// sent at the start view (`trompe serve --warm`), then listens.
//   node bench/web/first-settled.mjs [--camera x,y,z,yaw,pitch] [--size 1024x768] [--visits 1] [--warm]
import { launchBrowser, startServer } from "./page.mjs";

const args = process.argv.slice(2);
const opt = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : fallback;
};
const [width, height] = opt("--size", "1024x768").split("x").map(Number);
const camera = opt("--camera", "");

const visits = Number(opt("--visits", "1"));

const warm = args.includes("--warm");

const { server, url } = await startServer(undefined, warm ? ["--warm", `${width}x${height}`] : []);
const browser = await launchBrowser(server);
try {
  for (let visit = 1; visit <= visits; visit++) {
    const page = await browser.newPage({ viewport: { width, height } });
    const t0 = Date.now();
    await page.goto(camera ? `${url}&camera=${camera}` : url);
    await page.waitForFunction(() => window.trompe?.settled === true, null, { timeout: 600_000, polling: 100 });
    const ms = Date.now() - t0;
    const s = await page.evaluate(() => window.trompe.stats);
    const who = [visits > 1 ? `visit ${visit}` : "", warm ? "warmed server" : ""].filter(Boolean).join(", ");
    console.log(`first settled frame after ${ms} ms at ${width}x${height}${who ? ` (${who})` : ""}: ${s.server.impostorsSent} impostors, ${s.client.bytesReceived} bytes`);
    await page.close();
  }
} finally {
  await browser.close();
  server.kill();
}
