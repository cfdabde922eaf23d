// Time from page load to the first settled frame: starts `trompe serve` on a
// free port, opens the printed URL in Debian's Chromium (SwiftShader WebGL)
// and waits for window.trompe.settled.
//   node bench/web/first-settled.mjs [--camera x,y,z,yaw,pitch] [--size 1024x768]
import { spawn } from "node:child_process";
import { chromium } from "@playwright/test";

const args = process.argv.slice(2);
const opt = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : fallback;
};
const [width, height] = opt("--size", "1024x768").split("x").map(Number);
const camera = opt("--camera", "");
const bin = process.env.TROMPE_BIN ?? "target/release/trompe";

const server = spawn(bin, ["serve", "--port", "0", "--web-dir", "web/dist"], { stdio: ["ignore", "pipe", "inherit"] });
const url = await new Promise((resolve, reject) => {
  let out = "";
  server.stdout.on("data", (d) => {
    out += d;
    const m = out.match(/http:\/\/127\.0\.0\.1:\d+\/\?token=\w+/);
    if (m) resolve(m[0]);
  });
  server.on("exit", (code) => reject(new Error(`trompe serve exited with ${code}`)));
});
const browser = await chromium.launch({
  executablePath: "/usr/bin/chromium",
  args: ["--headless", "--no-sandbox", "--no-first-run", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--disable-quic", "--hide-scrollbars", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
}).catch((e) => {
  server.kill();
  throw e;
});
try {
  const page = await browser.newPage({ viewport: { width, height } });
  const t0 = Date.now();
  await page.goto(camera ? `${url}&camera=${camera}` : url);
  await page.waitForFunction(() => window.trompe?.settled === true, null, { timeout: 600_000, polling: 100 });
  const ms = Date.now() - t0;
  const s = await page.evaluate(() => window.trompe.stats);
  console.log(`first settled frame after ${ms} ms at ${width}x${height}: ${s.server.impostorsSent} impostors, ${s.client.bytesReceived} bytes`);
} finally {
  await browser.close();
  server.kill();
}
