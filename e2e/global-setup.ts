// Global setup for the end-to-end tests: builds nothing, only checks that the
// release server binary and the built web client are there, and says how to
// make them when they are not.
import { accessSync, constants, existsSync } from "node:fs";
import path from "node:path";
import { TROMPE_BIN, WEB_DIST } from "./paths";

export default function globalSetup(): void {
  const missing: string[] = [];
  try {
    accessSync(TROMPE_BIN, constants.X_OK);
  } catch {
    missing.push(`server binary ${TROMPE_BIN} (build it with \`cargo build --release -p trompe-gateway\`, or set TROMPE_BIN)`);
  }
  if (!existsSync(path.join(WEB_DIST, "index.html"))) {
    missing.push(`web client ${WEB_DIST}/index.html (build it with \`npm run build:web\`)`);
  }
  if (missing.length) throw new Error(`end-to-end tests need:\n  ${missing.join("\n  ")}`);
}
