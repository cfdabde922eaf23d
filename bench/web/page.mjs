// What the browser benchmarks share: `trompe serve` on a free port (its
// printed URL, with the token) and Debian's Chromium with SwiftShader WebGL.
import { spawn } from "node:child_process";
import { chromium } from "@playwright/test";

/** Starts `trompe serve --port 0` (and `extra` arguments); resolves to the server process and the URL it printed. */
// Upgrades (`trompe serve --upgrade-strata`) are off unless `extra` names
// them, or TROMPE_UPGRADE_STRATA does: "settled" waits for every job, and a
// first settled frame is the one with every impostor at the renderer's own
// samples; the upgrades that follow refine what is already there.
export async function startServer(bin = process.env.TROMPE_BIN ?? "target/release/trompe", extra = []) {
  const upgrades = extra.includes("--upgrade-strata") ? [] : ["--upgrade-strata", process.env.TROMPE_UPGRADE_STRATA ?? "0"];
  const server = spawn(bin, ["serve", "--port", "0", "--web-dir", "web/dist", ...upgrades, ...extra], { stdio: ["ignore", "pipe", "inherit"] });
  const url = await new Promise((resolve, reject) => {
    let out = "";
    server.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/http:\/\/127\.0\.0\.1:\d+\/\?token=\w+/);
      if (m) resolve(m[0]);
    });
    server.on("exit", (code) => reject(new Error(`trompe serve exited with ${code}`)));
  });
  return { server, url };
}

/** Launches headless Chromium; stops `server` if that fails. */
export function launchBrowser(server) {
  return chromium
    .launch({
      executablePath: "/usr/bin/chromium",
      args: ["--headless", "--no-sandbox", "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--disable-quic", "--hide-scrollbars", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
    })
    .catch((e) => {
      server.kill();
      throw e;
    });
}
