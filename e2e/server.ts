// Starts and stops a real `trompe serve` for the end-to-end tests (a worker
// fixture: one server per test worker) and runs `trompe render` for the
// reference images the frame tests compare against.
import { test as base } from "@playwright/test";
import { execFile, spawn, type ChildProcess } from "node:child_process";
import { createWriteStream, mkdirSync } from "node:fs";
import path from "node:path";
import { promisify } from "node:util";
import { REPO_ROOT, TROMPE_BIN, WEB_DIST } from "./paths";

/** How long the server may take to print its URL (it builds the scene first). */
const START_TIMEOUT_MS = 120_000;
const URL_PATTERN = /http:\/\/127\.0\.0\.1:(\d+)\/\?token=([^\s"'<>&]+)/;

export interface Server {
  /** The page URL the server printed, with its token. */
  url: string;
  port: number;
  token: string;
  wsUrl: string;
  /** The server's stdout and stderr go here. */
  logPath: string;
}

export async function startServer(logDir: string): Promise<{ server: Server; stop: () => Promise<void> }> {
  mkdirSync(logDir, { recursive: true });
  const logPath = path.join(logDir, `trompe-serve-${process.pid}.log`);
  const log = createWriteStream(logPath);
  const child: ChildProcess = spawn(TROMPE_BIN, ["serve", "--port", "0", "--web-dir", WEB_DIST], {
    cwd: REPO_ROOT,
    stdio: ["ignore", "pipe", "pipe"],
    env: { ...process.env, RUST_BACKTRACE: "1" },
  });
  child.stderr!.pipe(log, { end: false });
  const exited = new Promise<number | null>((resolve) => child.once("exit", (code) => resolve(code)));

  const server = await new Promise<Server>((resolve, reject) => {
    let buffered = "";
    const timer = setTimeout(() => {
      reject(new Error(`trompe serve printed no URL within ${START_TIMEOUT_MS} ms; see ${logPath}`));
    }, START_TIMEOUT_MS);
    child.stdout!.on("data", (chunk: Buffer) => {
      log.write(chunk);
      buffered += chunk.toString("utf8");
      const m = URL_PATTERN.exec(buffered);
      if (m) {
        clearTimeout(timer);
        const port = Number(m[1]);
        resolve({
          url: m[0],
          port,
          token: decodeURIComponent(m[2]),
          wsUrl: `ws://127.0.0.1:${port}/ws`,
          logPath,
        });
        buffered = "";
      }
    });
    child.once("error", (e) => {
      clearTimeout(timer);
      reject(e);
    });
    void exited.then((code) => {
      clearTimeout(timer);
      reject(new Error(`trompe serve exited with ${code} before printing its URL; see ${logPath}`));
    });
  });

  const stop = async () => {
    if (child.exitCode === null && child.signalCode === null) {
      child.kill("SIGTERM");
      const killer = setTimeout(() => child.kill("SIGKILL"), 5_000);
      await exited;
      clearTimeout(killer);
    }
    log.end();
  };
  return { server, stop };
}

/** Renders the reference image for a camera with `trompe render`. */
export async function renderReference(
  camera: string,
  out: string,
  opts: { width: number; height: number; fovDeg: number },
): Promise<void> {
  await promisify(execFile)(
    TROMPE_BIN,
    [
      "render",
      "--camera",
      camera,
      "--width",
      String(opts.width),
      "--height",
      String(opts.height),
      "--fov",
      String(opts.fovDeg),
      "--out",
      out,
    ],
    { cwd: REPO_ROOT, timeout: 300_000, maxBuffer: 16 << 20 },
  );
}

export const test = base.extend<object, { server: Server }>({
  server: [
    async ({}, use, workerInfo) => {
      const { server, stop } = await startServer(path.join(workerInfo.project.outputDir, "server-logs"));
      try {
        await use(server);
      } finally {
        await stop();
      }
    },
    { scope: "worker", timeout: START_TIMEOUT_MS + 30_000 },
  ],
});

export { expect } from "@playwright/test";
