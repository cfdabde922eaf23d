// Build and dev-server settings for the web client. The gateway serves the
// built web/dist as static files and the WebSocket at /ws on the same port;
// in development Vite forwards /ws to a gateway given by TROMPE_GATEWAY.
// gpu-model.html, the WebGL2 side of `trompe bench gpu`, is a second page.
import { fileURLToPath } from "node:url";
import { defineConfig } from "vitest/config";

const page = (name: string) => fileURLToPath(new URL(name, import.meta.url));

export default defineConfig({
  base: "./",
  build: {
    outDir: "dist",
    emptyOutDir: true,
    target: "es2022",
    sourcemap: true,
    // three.js alone is about 600 kB minified.
    chunkSizeWarningLimit: 1000,
    rolldownOptions: {
      input: { main: page("index.html"), gpuModel: page("gpu-model.html") },
    },
  },
  worker: {
    format: "es",
  },
  server: {
    proxy: {
      "/ws": {
        target: process.env.TROMPE_GATEWAY ?? "ws://127.0.0.1:8080",
        ws: true,
      },
    },
  },
  test: {
    include: ["src/**/*.test.ts"],
    environment: "node",
    // A watchdog, not a performance bound: CI machines have two busy cores.
    testTimeout: 60_000,
  },
});
