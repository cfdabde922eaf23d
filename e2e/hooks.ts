// The page's window.trompe test hooks as the end-to-end tests see them (the
// client's test-hooks.ts defines them): one declaration shared by every spec file,
// since a global can be declared only once; and the page helpers built on
// them (waiting for settled, capturing a frame).
import type { Page } from "@playwright/test";
import type { HeightGridLike } from "../web/src/ground";
import type { Rgba } from "./images";

export interface Hooks {
  settled: boolean;
  stats: {
    client: {
      impostorsReceived: number;
      impostorsReplaced: number;
      groundPatches: number;
      revealed: number;
      connection: string;
      fading: number;
      skipped: number;
      framesBlurred: number;
      framesDrawn: number;
      framesIdle: number;
      blurSamples: number;
      impostorsWithGlass: number;
      reflectanceBytes: number;
      impostorsWebp: number;
      decodeMsWebp: number;
      decodeMsOther: number;
      bytesReceived: number;
    };
    server: unknown;
  };
  /** SceneInfo as proto JSON: fields at their default value are left out. */
  scene: { ground?: Partial<HeightGridLike> } | null;
  blur: boolean;
  setCamera(c: string): void;
  capture(): Promise<{ width: number; height: number; data: string }>;
  captureMotion(
    from: string,
    method: "fast" | "image" | "poses",
    samples?: number,
  ): Promise<{ width: number; height: number; data: string; samples: number; ms: number }>;
  /** The camera and every impostor with its texels (web/src/test-hooks.ts ExportedFrame). */
  exportFrame(): unknown;
  /** The ground detail texture's GLSL run on the page's GPU at each sample (web/src/ground-detail-probe.ts). */
  groundDetail(samples: Array<{ kind: number; cell: [number, number]; local: [number, number]; footprint: number }>): number[];
}

declare global {
  interface Window {
    trompe: Hooks;
  }
}

/** How long a page may take to settle, generously: CI has two busy cores. */
export const SETTLE_TIMEOUT_MS = 120_000;

/** Waits until the page is settled and has received more than `minReceived` impostors. */
export async function waitSettled(page: Page, minReceived = 0): Promise<void> {
  try {
    await page.waitForFunction(
      (min) => window.trompe?.settled === true && window.trompe.stats.client.impostorsReceived > min,
      minReceived,
      { timeout: SETTLE_TIMEOUT_MS, polling: 250 },
    );
  } catch (e) {
    const stats = await page.evaluate(() => window.trompe?.stats).catch(() => undefined);
    throw new Error(`not settled within ${SETTLE_TIMEOUT_MS} ms; stats ${JSON.stringify(stats)}\n${e}`, { cause: e });
  }
}

/** The page's current frame, read back with gl.readPixels. */
export async function capture(page: Page): Promise<Rgba> {
  const c = await page.evaluate(() => window.trompe.capture());
  return { width: c.width, height: c.height, data: new Uint8Array(Buffer.from(c.data, "base64")) };
}
