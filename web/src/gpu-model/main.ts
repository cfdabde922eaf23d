// The GPU-model page (gpu-model.html): measures appendix A.2 through WebGL2
// on load and leaves the result on `window.trompeGpu`, where the Playwright
// run (e2e/gpu-model.spec.ts, `npm run bench:gpu-web`) picks it up and
// saves it for `trompe bench gpu --browser`. `?quick=1` runs the short plan.
import { Bench, plan, type Measurements } from "./measure";

export interface GpuModelPage {
  done: boolean;
  progress: string;
  result?: Measurements;
  error?: string;
}

declare global {
  interface Window {
    trompeGpu: GpuModelPage;
  }
}

const state: GpuModelPage = { done: false, progress: "starting" };
window.trompeGpu = state;
const shown = document.getElementById("progress")!;
const progress = (what: string) => {
  state.progress = what;
  shown.textContent = what;
};

const quick = new URLSearchParams(location.search).get("quick") === "1";
Promise.resolve()
  .then(() => new Bench(document.createElement("canvas")).measure(plan(quick), progress))
  .then((result) => {
    state.result = result;
    progress("done");
  })
  .catch((e: unknown) => {
    state.error = e instanceof Error ? e.message : String(e);
    progress(`failed: ${state.error}`);
  })
  .finally(() => {
    state.done = true;
  });
