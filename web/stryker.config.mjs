// Mutation testing (StrykerJS) of the web client's draw order, motion blur,
// matrix root and impostor cache: how many deliberate bugs in them the vitest
// suite catches. Run from the repository root by `scripts/mutants.sh web`;
// too slow for CI. The tests read proto/golden and bench/golden, so the
// sandbox copies web/ and those two folders from the root (node_modules is
// linked, not copied).
/** @type {import("@stryker-mutator/api/core").PartialStrykerOptions} */
export default {
  mutate: ["web/src/order.ts", "web/src/blur.ts", "web/src/matrix-root.ts", "web/src/impostor-cache.ts"],
  ignorePatterns: [
    "/*",
    "!/package.json",
    "!/web",
    "/web/dist",
    "!/proto",
    "/proto/*",
    "!/proto/golden",
    "!/bench",
    "/bench/*",
    "!/bench/golden",
  ],
  testRunner: "vitest",
  // The config `npm run test -w web` uses; its test globs are relative to web/.
  vitest: { configFile: "web/vite.config.ts", dir: "web" },
  // CI-sized machines have two cores, shared with other work.
  concurrency: 2,
  tempDirName: ".stryker-tmp",
  reporters: ["clear-text", "progress", "html", "json"],
  htmlReporter: { fileName: "reports/mutation/web.html" },
  jsonReporter: { fileName: "reports/mutation/web.json" },
  clearTextReporter: { allowColor: false, logTests: false, reportMutants: false },
  thresholds: { high: 90, low: 75, break: null },
};
