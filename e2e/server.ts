// Starts and stops a real `trompe serve` for the end-to-end tests (a worker
// fixture: one server per test worker) and runs `trompe render` for the
// reference images the frame tests compare against. A file's or project's
// `clusterWorkers: N` option (default: the TROMPE_CLUSTER environment
// variable, else 0) starts the multi-process topology instead:
// redis-server, N `trompe worker` processes and `trompe serve --redis`, so
// the tests see impostors rendered by separate processes through Redis; the
// workers' own reports in Redis say what each of them rendered.
import { test as base } from "@playwright/test";
import { execFile, spawn, type ChildProcess } from "node:child_process";
import { createWriteStream, mkdirSync, type WriteStream } from "node:fs";
import { createServer } from "node:net";
import path from "node:path";
import { promisify } from "node:util";
import { REPO_ROOT, TROMPE_BIN, WEB_DIST } from "./paths";

/**
 * Upgrades (`trompe serve --upgrade-strata`, on by default) are off unless
 * a test asks for them: the frame tests compare what the renderer's own
 * samples composite to with `trompe render` at those samples, and a still
 * view would otherwise settle only once every impostor had been rendered
 * again at 4 times the samples. upgrade.spec.ts turns them on.
 */
const DEFAULT_SERVE_ARGS = ["--upgrade-strata", "0"];

/** How long the server may take to print its URL (it builds the scene first). */
const START_TIMEOUT_MS = 120_000;
/** The printed URL: `http://<listening address>:<port>/?token=<token>`. */
const URL_PATTERN = /http:\/\/(\[[0-9a-f:.]+\]|[^\s/:]+):(\d+)\/\?token=([^\s"'<>&]+)/i;

export interface Server {
  /** The page URL the server printed, with its token (at 127.0.0.1 when it listens on every address). */
  url: string;
  port: number;
  token: string;
  wsUrl: string;
  /** The server's stdout and stderr go here. */
  logPath: string;
  /** What the server said it serves, and how ("... with 2 render workers.", "... through Redis at ..."). */
  banner: string;
  /** The cluster topology's Redis and the scene's key prefix there; absent for the embedded server. */
  cluster?: { redisUrl: string; sceneKey: string; workers: number };
}

/** What a `trompe worker` reports in Redis with each heartbeat (cluster/queue/src/redis_queue WorkerReport). */
export interface WorkerReport {
  threads: number;
  /** Renders delivered so far. */
  jobs: number;
  render_ms: number;
}

/** Worker processes of the cluster topology by default; 0: the embedded server. */
const CLUSTER_WORKERS = Number(process.env.TROMPE_CLUSTER ?? 0);
const BANNER_PATTERN = /^Trompe is serving .*$/m;
const SCENE_KEY_PATTERN = /\(scene key ([0-9a-f]+)\)/;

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

/** redis-server and `workers` worker processes of the cluster topology: its URL and how to stop them. */
async function startCluster(log: WriteStream, workers: number): Promise<{ url: string; stop: () => Promise<void> }> {
  const port = await freePort();
  const stops = [startChild("redis-server", ["--port", String(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no"], log)];
  const url = `redis://127.0.0.1:${port}`;
  for (let i = 0; i < workers; i++) {
    stops.push(startChild(TROMPE_BIN, ["worker", "--redis", url, "--threads", "1"], log));
  }
  return { url, stop: async () => void (await Promise.all(stops.map((s) => s()))) };
}

/** The reports of the cluster's workers, by worker (Redis hash `trompe:<scene key>:workers`). */
export async function workerReports(server: Server): Promise<Map<string, WorkerReport>> {
  if (!server.cluster) throw new Error("the embedded server has no worker processes");
  const { stdout } = await promisify(execFile)(
    "redis-cli",
    ["-u", server.cluster.redisUrl, "--raw", "HGETALL", `trompe:${server.cluster.sceneKey}:workers`],
    { timeout: 10_000 },
  );
  const lines = stdout.split("\n").filter((l) => l.length > 0);
  const reports = new Map<string, WorkerReport>();
  for (let i = 0; i + 1 < lines.length; i += 2) reports.set(lines[i], JSON.parse(lines[i + 1]) as WorkerReport);
  return reports;
}

export async function startServer(
  logDir: string,
  extraArgs: string[] = [],
  clusterWorkers = CLUSTER_WORKERS,
): Promise<{ server: Server; stop: () => Promise<void> }> {
  mkdirSync(logDir, { recursive: true });
  const logPath = path.join(logDir, `trompe-serve-${process.pid}${clusterWorkers > 0 ? `-cluster${clusterWorkers}` : ""}.log`);
  const log = createWriteStream(logPath);
  const cluster = clusterWorkers > 0 ? await startCluster(log, clusterWorkers) : undefined;
  const defaults = extraArgs.includes(DEFAULT_SERVE_ARGS[0]) ? [] : DEFAULT_SERVE_ARGS;
  const args = ["serve", "--port", "0", "--web-dir", WEB_DIST, ...(cluster ? ["--redis", cluster.url] : []), ...defaults, ...extraArgs];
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
        // `--host 0.0.0.0` prints the unspecified address, which is no page to open.
        const host = m[1] === "0.0.0.0" ? "127.0.0.1" : m[1] === "[::]" ? "[::1]" : m[1];
        const port = Number(m[2]);
        const banner = BANNER_PATTERN.exec(buffered)?.[0] ?? "";
        const sceneKey = SCENE_KEY_PATTERN.exec(banner)?.[1];
        if (cluster && !sceneKey) {
          reject(new Error(`trompe serve --redis named no scene key: ${JSON.stringify(banner)}`));
          return;
        }
        resolve({
          url: `http://${host}:${port}/?token=${m[3]}`,
          port,
          token: decodeURIComponent(m[3]),
          wsUrl: `ws://${host}:${port}/ws`,
          logPath,
          banner,
          cluster: cluster && sceneKey ? { redisUrl: cluster.url, sceneKey, workers: clusterWorkers } : undefined,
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
    await cluster?.stop();
    log.end();
  };
  const server = await started
    .then(async (s) => {
      // Every worker has loaded the scene and reported in before a test
      // starts, so all of them take jobs from the first viewpoint on.
      if (s.cluster) await waitForWorkers(s, s.cluster.workers);
      return s;
    })
    .catch(async (e: unknown) => {
      await stop();
      throw e;
    });
  return { server, stop };
}

/** Waits until `n` workers have reported in Redis. */
async function waitForWorkers(server: Server, n: number): Promise<void> {
  const deadline = Date.now() + START_TIMEOUT_MS;
  for (;;) {
    const reports = await workerReports(server);
    if (reports.size >= n) return;
    if (Date.now() > deadline) {
      throw new Error(`${reports.size} of ${n} trompe workers reported in Redis within ${START_TIMEOUT_MS} ms; see ${server.logPath}`);
    }
    await new Promise((r) => setTimeout(r, 250));
  }
}

/** Renders the reference image for a camera with `trompe render` (at `opts.strata` per pixel side: the server's own by default). */
export async function renderReference(
  camera: string,
  out: string,
  opts: { width: number; height: number; fovDeg: number; strata?: number },
): Promise<void> {
  await promisify(execFile)(
    TROMPE_BIN,
    [
      "render",
      ...(opts.strata ? ["--strata", String(opts.strata)] : []),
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

export const test = base.extend<object, { server: Server; serveArgs: string[]; clusterWorkers: number }>({
  /** More `trompe serve` arguments for a file's server (`test.use({ serveArgs })`). */
  serveArgs: [[], { scope: "worker", option: true }],
  /** Worker processes behind Redis for a file's or project's server; 0: the embedded server. */
  clusterWorkers: [CLUSTER_WORKERS, { scope: "worker", option: true }],
  server: [
    async ({ serveArgs, clusterWorkers }, use, workerInfo) => {
      const { server, stop } = await startServer(path.join(workerInfo.project.outputDir, "server-logs"), serveArgs, clusterWorkers);
      try {
        await use(server);
      } finally {
        await stop();
      }
    },
    { scope: "worker", timeout: 2 * START_TIMEOUT_MS + 30_000 },
  ],
});

export { expect } from "@playwright/test";
