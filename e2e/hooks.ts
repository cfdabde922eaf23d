// The page's window.trompe test hooks as the end-to-end tests see them (the
// client's main.ts defines them): one declaration shared by every spec file,
// since a global can be declared only once.
import type { HeightGridLike } from "../web/src/ground";

export interface Hooks {
  settled: boolean;
  stats: {
    client: {
      impostorsReceived: number;
      impostorsReplaced: number;
      connection: string;
      fading: number;
      skipped: number;
    };
    server: unknown;
  };
  /** SceneInfo as proto JSON: fields at their default value are left out. */
  scene: { ground?: Partial<HeightGridLike> } | null;
  setCamera(c: string): void;
  capture(): Promise<{ width: number; height: number; data: string }>;
}

declare global {
  interface Window {
    trompe: Hooks;
  }
}
