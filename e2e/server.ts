// Starts and stops a real `trompe serve` for the end-to-end tests (a worker
// fixture: one server per test worker) and runs `trompe render` for the
// reference images the frame tests compare against. TROMPE_CLUSTER=N starts
// the multi-process topology instead: redis-server, N `trompe worker`
// processes and `trompe serve --redis`, so the same tests see impostors
// rendered by separate processes through Redis.
import { test as base } from "@playwright/test";
import { execFile, spawn, type ChildProcess } from "node:child_process";
import { createWriteStream, mkdirSync, type WriteStream } from "node:fs";
import { createServer } from "node:net";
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

/** Worker processes of the cluster topology; 0: the embedded default. */
const CLUSTER_WORKERS = Number(process.env.TROMPE_CLUSTER ?? 0);

function freePort(): Promise<number> {
  return new Promise((resolve, reject) => {
    const s = createServer();
    s.once("error", reject);
    s.listen(0, "127.0.0.1", () => {
      const port = (s.address() as { port: number }).port;
      s.close(() => resolve(port));
    });
  });
}

/** A child whose output goes to `log`, killed by the returned function. */
function startChild(bin: string, args: string[], log: WriteStream): () => Promise<void> {
  const child = spawn(bin, args, { cwd: REPO_ROOT, stdio: ["ignore", "pipe", "pipe"] });
  child.stdout!.pipe(log, { end: false });
  child.stderr!.pipe(log, { end: false });
  const exited = new Promise<void>((resolve) => child.once("exit", () => resolve()));
  return async () => {
    if (child.exitCode === null && child.signalCode === null) {
      child.kill("SIGKILL");
      await exited;
    }
  };
}

/** redis-server and the worker processes of the cluster topology: its URL and how to stop them. */
async function startCluster(log: WriteStream): Promise<{ url: string; stop: () => Promise<void> }> {
  const port = await freePort();
  const stops = [startChild("redis-server", ["--port", String(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"], log)];
  const url = `redis://127.0.0.1:${port}`;
  for (let i = 0; i < CLUSTER_WORKERS; i++) {
    stops.push(startChild(TROMPE_BIN, ["worker", "--redis", url, "--threads", "1"], log));
  }
  return { url, stop: async () => void (await Promise.all(stops.map((s) => s()))) };
}

export async function startServer(logDir: string, extraArgs: string[] = []): Promise<{ server: Server; stop: () => Promise<void> }> {
  mkdirSync(logDir, { recursive: true });
  const logPath = path.join(logDir, `trompe-serve-${process.pid}.log`);
  const log = createWriteStream(logPath);
  const cluster = CLUSTER_WORKERS > 0 ? await startCluster(log) : undefined;
  const args = ["serve", "--port", "0", "--web-dir", WEB_DIST, ...(cluster ? ["--redis", cluster.url] : []), ...extraArgs];
  const child: ChildProcess = spawn(TROMPE_BIN, args, {
    cwd: REPO_ROOT,
    stdio: ["ignore", "pipe", "pipe"],
    env: { ...process.env, RUST_BACKTRACE: "1" },
  });
  child.stderr!.pipe(log, { end: false });
  const exited = new Promise<number | null>((resolve) => child.once("exit", (code) => resolve(code)));

  const started = new Promise<Server>((resolve, reject) => {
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

  const server = await started.catch(async (e: unknown) => {
    await cluster?.stop();
    throw e;
  });

  const stop = async () => {
    if (child.exitCode === null && child.signalCode === null) {
      child.kill("SIGTERM");
      const killer = setTimeout(() => child.kill("SIGKILL"), 5_000);
      await exited;
      clearTimeout(killer);
    }
    await cluster?.stop();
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

export const test = base.extend<object, { server: Server; serveArgs: string[] }>({
  /** More `trompe serve` arguments for a file's server (`test.use({ serveArgs })`). */
  serveArgs: [[], { scope: "worker", option: true }],
  server: [
    async ({ serveArgs }, use, workerInfo) => {
      const { server, stop } = await startServer(path.join(workerInfo.project.outputDir, "server-logs"), serveArgs);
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
