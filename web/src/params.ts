// The page's URL parameters: ?token (the session's, in the address that
// `trompe serve` prints), &camera=x,y,z,yaw,pitch, &fov=<degrees>,
// &fade=<ms>, &blur=<0 or samples>, &reflect=<0 or 1> and, for benchmarks,
// &latency=<ms> (injected into every round trip to the server). A bad value
// is ignored, its default stands, and the HUD says what was ignored.
import { DEFAULT_MAX_SAMPLES } from "./blur";
import { DEFAULT_FADE_MS } from "./impostor-cache";
import { isPowerOfTwo } from "./matrix-root";
import { parseCameraString, type YawPitchCamera } from "./pose";

export const DEFAULT_FOV_DEG = 60;

export interface ClientParams {
  /** Undefined when absent or empty: the client does not start. */
  token: string | undefined;
  /** The start camera; undefined when absent or bad (the scene's initial viewpoint is used). */
  camera: YawPitchCamera | undefined;
  /** Vertical field of view (degrees) for &camera and setCamera: &fov, or DEFAULT_FOV_DEG. */
  fovDeg: number;
  /** Whether &fov was given, even a bad one: then fovDeg, not the scene's, applies to its initial viewpoint. */
  fovGiven: boolean;
  /** Crossfade length (ms); fade=0 turns crossfading off. */
  fadeMs: number;
  /** Motion blur on (blur=0 turns it off), and its most samples (blur=<n>, a power of two from 2). */
  blur: boolean;
  maxBlurSamples: number;
  /** The sky's reflection in window glass (reflect=0 leaves it out). */
  reflections: boolean;
  /** Milliseconds added to the round trip, half to each message each way (latency=<ms>; 0: none). */
  latencyMs: number;
  /** The last bad parameter's message, for the HUD; "" when there is none. */
  error: string;
}

/** The query string `search` without its token: what the address bar keeps. */
export function withoutToken(search: string): string {
  const query = new URLSearchParams(search);
  query.delete("token");
  const rest = query.toString();
  return rest ? `?${rest}` : "";
}

/** fade=<ms>: a finite number, at least 0. */
export function parseFade(raw: string): number {
  const f = Number(raw);
  if (Number.isFinite(f) && f >= 0) return f;
  throw new Error(`ignored fade "${raw}"`);
}

/** blur=0 (off) or blur=<n>, a power of two from 2 (the most samples). */
export function parseBlur(raw: string): { on: boolean; maxSamples: number } {
  const b = Number(raw);
  if (b === 0) return { on: false, maxSamples: DEFAULT_MAX_SAMPLES };
  if (isPowerOfTwo(b) && b >= 2) return { on: true, maxSamples: b };
  throw new Error(`ignored blur "${raw}" (0, or a power of two from 2)`);
}

/** reflect=0 (off) or reflect=1 (on). */
export function parseReflect(raw: string): boolean {
  if (raw === "0") return false;
  if (raw === "1") return true;
  throw new Error(`ignored reflect "${raw}" (0 or 1)`);
}

/** latency=<ms>: a finite number, at least 0. */
export function parseLatency(raw: string): number {
  const ms = Number(raw);
  if (raw.trim() !== "" && Number.isFinite(ms) && ms >= 0) return ms;
  throw new Error(`ignored latency "${raw}" (milliseconds, at least 0)`);
}

/** fov=<degrees>: strictly between 0 and 180. */
export function parseFov(raw: string): number {
  const f = Number(raw);
  if (Number.isFinite(f) && f > 0 && f < 180) return f;
  throw new Error(`ignored fov "${raw}"`);
}

/** The parameters of a page address's query string (location.search). */
export function readParams(search: string): ClientParams {
  const query = new URLSearchParams(search);
  const p: ClientParams = {
    token: query.get("token") || undefined,
    camera: undefined,
    fovDeg: DEFAULT_FOV_DEG,
    fovGiven: query.get("fov") !== null,
    fadeMs: DEFAULT_FADE_MS,
    blur: true,
    maxBlurSamples: DEFAULT_MAX_SAMPLES,
    reflections: true,
    latencyMs: 0,
    error: "",
  };
  const read = (name: string, apply: (raw: string) => void): void => {
    const raw = query.get(name);
    if (raw === null) return;
    try {
      apply(raw);
    } catch (e) {
      p.error = e instanceof Error ? e.message : String(e);
    }
  };
  // In this order: where several are bad, the HUD shows the last.
  read("fade", (raw) => {
    p.fadeMs = parseFade(raw);
  });
  read("blur", (raw) => {
    const b = parseBlur(raw);
    p.blur = b.on;
    p.maxBlurSamples = b.maxSamples;
  });
  read("reflect", (raw) => {
    p.reflections = parseReflect(raw);
  });
  read("latency", (raw) => {
    p.latencyMs = parseLatency(raw);
  });
  read("fov", (raw) => {
    p.fovDeg = parseFov(raw);
  });
  read("camera", (raw) => {
    p.camera = parseCameraString(raw);
  });
  return p;
}
