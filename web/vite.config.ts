// Build and dev-server settings for the web client. The gateway serves the
// built web/dist as static files and the WebSocket at /ws on the same port;
// in development Vite forwards /ws to a gateway given by TROMPE_GATEWAY.
import { defineConfig } from "vitest/config";

export default defineConfig({
  base: "./",
  build: {
    outDir: "dist",
    emptyOutDir: true,
    target: "es2022",
    sourcemap: true,
    // three.js alone is about 600 kB minified.
    chunkSizeWarningLimit: 1000,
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
