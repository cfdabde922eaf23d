// Where the end-to-end tests find what they run: the repository root, the
// server binary (target/release/trompe, or TROMPE_BIN) and the built web
// client (web/dist). Shared by the global setup and the server fixture.
import { fileURLToPath } from "node:url";
import path from "node:path";

export const REPO_ROOT = fileURLToPath(new URL("..", import.meta.url));
export const TROMPE_BIN = process.env.TROMPE_BIN
  ? path.resolve(process.env.TROMPE_BIN)
  : path.join(REPO_ROOT, "target", "release", "trompe");
export const WEB_DIST = path.join(REPO_ROOT, "web", "dist");
