// Motion blur cost against n: the fast exponentiation blur (lg n passes)
// side by side with the brute-force averages (n shifted copies of the frame;
// n composites at the poses between two frames), for a 2 degree pan over the
// campus in Debian's Chromium (SwiftShader WebGL). Starts `trompe serve` on a
// free port, settles the view, then times each method for each n: the
// fastest of --reps frames (the least disturbed by whatever else the machine
// runs), each from the first draw to a 1-pixel read-back.
//   node bench/web/blur.mjs [--size 640x480] [--max 128] [--reps 5]
import { launchBrowser, startServer } from "./page.mjs";

const args = process.argv.slice(2);
const opt = (name, fallback) => {
  const i = args.indexOf(name);
  return i >= 0 ? args[i + 1] : fallback;
};
const [width, height] = opt("--size", "640x480").split("x").map(Number);
const maxN = Number(opt("--max", "128"));
const reps = Number(opt("--reps", "5"));
const from = "-220,-300,70,55,-12";
const to = "-220,-300,70,57,-12";

const { server, url } = await startServer();
const browser = await launchBrowser(server);
try {
  const page = await browser.newPage({ viewport: { width, height } });
  await page.goto(`${url}&camera=${to}&fov=60`);
  await page.waitForFunction(() => window.trompe?.settled === true, null, { timeout: 600_000, polling: 100 });
  // The animation loop would draw between the timed frames; these frames are drawn by the hook alone.
  const time = (method, n) =>
    page.evaluate(
      async ([f, m, k, r]) => {
        const ms = [];
        await window.trompe.captureMotion(f, m, k);
        for (let i = 0; i < r; i++) ms.push((await window.trompe.captureMotion(f, m, k)).ms);
        return Math.min(...ms);
      },
      [method === "still" ? to : from, method === "still" ? "fast" : method, n, reps],
    );
  const still = await time("still", undefined);
  console.log(`${width}x${height}, 2 degree pan, fastest of ${reps}; unblurred frame ${still.toFixed(1)} ms`);
  console.log("n\tlg n\tfast ms\tcopies ms\tcomposites ms\tcopies/fast\tcomposites/fast\t(fast - unblurred)/lg n");
  for (let n = 2; n <= maxN; n *= 2) {
    const fast = await time("fast", n);
    const image = await time("image", n);
    const poses = await time("poses", n);
    const lg = Math.log2(n);
    console.log(
      [n, lg, fast.toFixed(1), image.toFixed(1), poses.toFixed(1), (image / fast).toFixed(2), (poses / fast).toFixed(2),
        ((fast - still) / lg).toFixed(1)].join("\t"),
    );
  }
} finally {
  await browser.close();
  server.kill();
}
