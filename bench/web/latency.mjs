// Latency and frame rate in the browser (issue 14, item 4): starts `trompe
// serve` on a free port and opens its URL in Debian's Chromium (SwiftShader
// WebGL), then
//   1. startup: ms to the first settled frame, the bytes and impostors it took;
//   2. viewpoint-to-screen over --moves camera changes (each 0.5 m along the
//      heading and 5 degrees of yaw from the last, from the start pose), each
//      the time from sending the first Viewpoint after the change to the first
//      frame drawn showing an impostor the server made for that viewpoint or a
//      later one (ImpostorUpdate.viewpoint_seq; web/src/timing.ts), waiting
//      for settled or 3 s between moves; the median over the moves answered,
//      and the medians of its parts: until the first such texture reached the
//      page, and that texture's render time on the server;
//   3. display fps over 5 s (--fps-s) of continuous motion from the settled
//      start pose (setCamera every animation frame, walking 1.5 m/s and
//      turning 15 degrees/s), with no injected latency and then, on a fresh
//      page load, with &latency=200 (--latency; web/src/delay.ts: 100 ms on
//      every message each way; the JSON keys keep the name 200ms). The display
//      must not wait on the network: fps_ratio_200ms_latency >= 0.95. A last
//      move on that page checks the latency is in effect (nothing answers a
//      viewpoint sooner).
// --params adds URL parameters to both pages (e.g. '&blur=0': motion blur
// off; on SwiftShader a camera change's blurred frame alone takes ~1 s).
// Human lines go to stderr; with --json, one JSON object to stdout. Exits
// non-zero if the server dies or a wait times out; the server and the
// browser are stopped either way. TROMPE_BIN picks the server binary
// (target/release/trompe).
//   node bench/web/latency.mjs [--size 1024x768] [--moves 12] [--latency 200] [--fps-s 5] [--params '&k=v'] [--json]
import { launchBrowser, startServer } from "./page.mjs";

const args = process.argv.slice(2);
const opt = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : fallback;
};
const [width, height] = opt("--size", "1024x768").split("x").map(Number);
const moves = Number(opt("--moves", "12"));
const latencyMs = Number(opt("--latency", "200"));
const FPS_MS = 1000 * Number(opt("--fps-s", "5"));
/** More URL parameters for both pages, e.g. "&blur=0". */
const extraParams = opt("--params", "");
const json = args.includes("--json");
if (!(width > 0 && height > 0 && Number.isInteger(moves) && moves > 0 && latencyMs >= 0 && FPS_MS > 0)) {
  console.error("usage: node bench/web/latency.mjs [--size WxH] [--moves N] [--latency MS] [--fps-s S] [--params '&k=v...'] [--json]");
  process.exit(2);
}

const STARTUP_TIMEOUT_MS = 150_000;
const MOVE_WAIT_MS = 3_000;
/** Back at the start pose before each fps run. */
const RESETTLE_TIMEOUT_MS = 30_000;
const STEP_M = 0.5;
const STEP_YAW_DEG = 5;
const WALK_M_PER_S = 1.5;
const TURN_DEG_PER_S = 15;

const log = (line) => console.error(line);
const median = (xs) => {
  if (xs.length === 0) return null;
  const s = [...xs].sort((a, b) => a - b);
  const m = s.length >> 1;
  return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
};
const round = (x, digits = 1) => (x === null ? null : Math.round(x * 10 ** digits) / 10 ** digits);

/** The camera `i` steps along the walk from `start` ([x, y, z, yaw, pitch]): STEP_M along the heading, STEP_YAW_DEG more yaw, each. */
function walk(start, i) {
  const [x0, y0, z, yaw0, pitch] = start;
  let x = x0;
  let y = y0;
  for (let k = 0; k < i; k++) {
    const yaw = ((yaw0 + k * STEP_YAW_DEG) * Math.PI) / 180;
    x += STEP_M * Math.cos(yaw);
    y += STEP_M * Math.sin(yaw);
  }
  return [x, y, z, yaw0 + i * STEP_YAW_DEG, pitch].map((v) => round(v, 4)).join(",");
}

const { server, url } = await startServer();
let died;
const serverDied = new Promise((_, reject) => {
  died = reject;
});
serverDied.catch(() => {});
class ServerDied extends Error {}
server.on("exit", (code, signal) => died(new ServerDied(`trompe serve exited (${signal ?? `code ${code}`}) during the benchmark`)));
/** `p`, unless the server dies first. */
const alive = (p) => Promise.race([p, serverDied]);

const browser = await launchBrowser(server);
let failed = false;
const stop = async () => {
  await browser.close().catch(() => {});
  server.kill();
};
process.on("SIGINT", () => {
  server.kill();
  process.exit(130);
});

/** Waits for settled within `timeout` ms; false on timeout when `soft`, else throws. */
async function waitSettled(page, timeout, soft = false) {
  try {
    await alive(page.waitForFunction(() => window.trompe?.settled === true, null, { timeout, polling: 50 }));
    return true;
  } catch (e) {
    if (e instanceof ServerDied) throw e;
    if (soft && e.name === "TimeoutError") return false;
    const stats = await page.evaluate(() => window.trompe?.stats).catch(() => undefined);
    throw new Error(`not settled within ${timeout} ms (${e.message.split("\n")[0]}); stats ${JSON.stringify(stats)}`, { cause: e });
  }
}

/** Opens a page at the start pose and waits for it to settle: ms, bytes and impostors it took. */
async function openSettled(query) {
  const page = await browser.newPage({ viewport: { width, height } });
  page.on("pageerror", (e) => log(`page error: ${e.message}`));
  const t0 = Date.now();
  await alive(page.goto(`${url}${query}`));
  await waitSettled(page, STARTUP_TIMEOUT_MS);
  const ms = Date.now() - t0;
  const s = await page.evaluate(() => window.trompe.stats);
  const error = await page.evaluate(() => document.body.innerText.match(/ignored [^\n]*/)?.[0] ?? "");
  if (error) throw new Error(`the page ignored a parameter: ${error}`);
  return { page, ms, bytes: s.client.bytesReceived, impostors: s.client.impostorsReceived };
}

/**
 * Moves the camera to `camera`, waits for settled or MOVE_WAIT_MS; returns the
 * first viewpoint sent after the change and what answered it (viewpointTimes:
 * drawnMs is viewpoint-to-screen, null when nothing for it showed in time).
 */
async function move(page, camera) {
  const before = await page.evaluate((c) => {
    const b = { t: performance.now(), seq: window.trompe.stats.client.lastSeqSent };
    window.trompe.setCamera(c);
    return b;
  }, camera);
  // The worker sends at most one Viewpoint per 50 ms.
  await alive(
    page.waitForFunction((seq) => window.trompe.stats.client.lastSeqSent > seq, before.seq, { timeout: MOVE_WAIT_MS, polling: 10 }),
  );
  const k = await page.evaluate((t) => window.trompe.timing.sent.find((s) => s.t >= t).seq, before.t);
  const settled = await waitSettled(page, MOVE_WAIT_MS, true);
  const times = await page.evaluate((seq) => window.trompe.viewpointTimes(seq), k);
  return { seq: k, settled, ...times };
}

/**
 * Display fps over FPS_MS of motion from `start`, setCamera every animation
 * frame: frames drawn between the first and the last animation frame of the
 * run over the time between them (rAF timestamps), and the longest frame.
 */
async function fps(page, start) {
  return alive(
    page.evaluate(
      ({ start, ms, speed, turn }) =>
        new Promise((resolve) => {
          const [x0, y0, z, yaw0, pitch] = start;
          let t0;
          let frames0;
          let last;
          let longest = 0;
          const step = (now) => {
            const frames = window.trompe.stats.client.framesDrawn;
            if (t0 === undefined) {
              t0 = now;
              frames0 = frames;
            } else {
              longest = Math.max(longest, now - last);
            }
            last = now;
            const s = (now - t0) / 1000;
            const yaw = yaw0 + turn * s;
            // The heading turns as it walks: the arc from the start pose.
            const w = (turn * Math.PI) / 180;
            const y0r = (yaw0 * Math.PI) / 180;
            const x = w ? x0 + (speed / w) * (Math.sin(y0r + w * s) - Math.sin(y0r)) : x0 + speed * s * Math.cos(y0r);
            const y = w ? y0 - (speed / w) * (Math.cos(y0r + w * s) - Math.cos(y0r)) : y0 + speed * s * Math.sin(y0r);
            window.trompe.setCamera([x, y, z, yaw, pitch].join(","));
            if (now - t0 < ms) requestAnimationFrame(step);
            else resolve({ fps: (1000 * (frames - frames0)) / (now - t0), frames: frames - frames0, longestMs: longest });
          };
          requestAnimationFrame(step);
        }),
      { start, ms: FPS_MS, speed: WALK_M_PER_S, turn: TURN_DEG_PER_S },
    ),
  );
}

/** Back to the start pose, settled (or RESETTLE_TIMEOUT_MS), then fps of the motion. */
async function fpsFromStart(page, start, label) {
  await page.evaluate((c) => window.trompe.setCamera(c), start.join(","));
  if (!(await waitSettled(page, RESETTLE_TIMEOUT_MS, true)))
    log(`${label}: not settled at the start pose within ${RESETTLE_TIMEOUT_MS} ms`);
  const f = await fps(page, start);
  log(`${label}: ${f.fps.toFixed(2)} fps over ${FPS_MS / 1000} s of motion (${f.frames} frames, the longest ${f.longestMs.toFixed(0)} ms)`);
  return f.fps;
}

let result;
try {
  log(`latency benchmark at ${width}x${height}: ${moves} moves, then fps with 0 and ${latencyMs} ms injected latency`);
  const first = await openSettled(extraParams);
  log(`startup: settled after ${first.ms} ms, ${first.bytes} bytes, ${first.impostors} impostors`);
  const startCamera = await first.page.evaluate(() => window.trompe.camera);
  const start = startCamera.split(",").map(Number);
  log(`start pose ${start.map((v) => round(v, 2)).join(",")}`);

  const times = [];
  const arrivals = [];
  const renders = [];
  let unanswered = 0;
  for (let i = 1; i <= moves; i++) {
    const camera = walk(start, i);
    const m = await move(first.page, camera);
    if (m.drawnMs === null) unanswered++;
    else times.push(round(m.drawnMs));
    if (m.arrivedMs !== null) {
      arrivals.push(m.arrivedMs);
      renders.push(m.renderMs);
    }
    const what =
      m.drawnMs === null
        ? `no update for it drawn within ${MOVE_WAIT_MS} ms`
        : `${m.drawnMs.toFixed(1)} ms (arrived after ${m.arrivedMs?.toFixed(1)} ms, rendered in ${m.renderMs?.toFixed(1)} ms)`;
    log(`move ${i} to ${camera}: viewpoint ${m.seq}, viewpoint-to-screen ${what}${m.settled ? "" : `, not settled in ${MOVE_WAIT_MS} ms`}`);
  }
  // Of the figures as written, to the 0.1 ms.
  const med = median(times);
  if (med === null) throw new Error(`no move was answered by an impostor update drawn within ${MOVE_WAIT_MS} ms`);
  log(
    `viewpoint-to-screen median ${med.toFixed(1)} ms over ${times.length} of ${moves} moves; ` +
      `to the page ${round(median(arrivals))} ms, of which rendering ${round(median(renders))} ms (medians)`,
  );

  const fps0 = await fpsFromStart(first.page, start, "latency 0 ms");
  await first.page.close();

  const second = await openSettled(`${extraParams}&latency=${latencyMs}`);
  log(`with latency ${latencyMs} ms: settled after ${second.ms} ms`);
  const fpsL = await fpsFromStart(second.page, start, `latency ${latencyMs} ms`);
  const check = await move(second.page, walk(start, 1));
  if (check.arrivedMs === null) log(`latency ${latencyMs} ms: nothing answered a move within ${MOVE_WAIT_MS} ms to check the latency`);
  else if (check.arrivedMs < latencyMs) throw new Error(`with latency ${latencyMs} ms, a move was answered after ${check.arrivedMs} ms`);
  else
    log(`latency ${latencyMs} ms: a move was answered after ${check.arrivedMs.toFixed(1)} ms, drawn after ${check.drawnMs?.toFixed(1)} ms`);
  await second.page.close();
  // The ratio of the figures as written (bench/check-summary.py checks it is exactly theirs).
  const fps0r = round(fps0, 3);
  const fpsLr = round(fpsL, 3);
  if (!(fps0r > 0)) throw new Error("no frame was drawn during the motion without latency");
  const ratio = fpsLr / fps0r;
  log(`fps ratio ${ratio.toFixed(3)} (${ratio >= 0.95 ? "meets" : "misses"} the 0.95 bound)`);

  result = {
    width,
    height,
    startup_s: round(first.ms / 1000, 2),
    startup_bytes: first.bytes,
    startup_impostors: first.impostors,
    viewpoint_to_screen_ms: times,
    viewpoint_to_screen_ms_median: round(med),
    moves_without_update: unanswered,
    viewpoint_to_arrival_ms_median: round(median(arrivals)),
    render_ms_median: round(median(renders)),
    fps_0ms: fps0r,
    fps_200ms: fpsLr,
    fps_ratio_200ms_latency: ratio,
    latency_injected_ms: latencyMs,
  };
} catch (e) {
  failed = true;
  console.error(`latency benchmark failed: ${e.message}`);
} finally {
  server.removeAllListeners("exit");
  await stop();
}
if (failed) process.exit(1);
if (json) console.log(JSON.stringify(result));
