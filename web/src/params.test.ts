// Tests for the page's URL parameters (params.ts): defaults, good values, and
// what a bad one leaves in place and reports.
import { describe, expect, it } from "vitest";
import { DEFAULT_MAX_SAMPLES } from "./blur";
import { DEFAULT_FADE_MS } from "./impostor-cache";
import { DEFAULT_FOV_DEG, readParams, withoutToken } from "./params";

describe("URL parameters", () => {
  it("defaults without any", () => {
    expect(readParams("")).toEqual({
      token: undefined,
      camera: undefined,
      fovDeg: DEFAULT_FOV_DEG,
      fovGiven: false,
      fadeMs: DEFAULT_FADE_MS,
      blur: true,
      maxBlurSamples: DEFAULT_MAX_SAMPLES,
      reflections: true,
      latencyMs: 0,
      error: "",
    });
  });

  it("takes good values", () => {
    const p = readParams("?token=abc&camera=1,2,3,90,-10&fov=45&fade=0&blur=16&reflect=0&latency=200");
    expect(p).toEqual({
      token: "abc",
      camera: { position: { x: 1, y: 2, z: 3 }, yawDeg: 90, pitchDeg: -10 },
      fovDeg: 45,
      fovGiven: true,
      fadeMs: 0,
      blur: true,
      maxBlurSamples: 16,
      reflections: false,
      latencyMs: 200,
      error: "",
    });
    expect(readParams("?blur=0")).toMatchObject({ blur: false, maxBlurSamples: DEFAULT_MAX_SAMPLES });
    expect(readParams("?reflect=1").reflections).toBe(true);
    expect(readParams("?latency=0").latencyMs).toBe(0);
    expect(readParams("?latency=12.5").latencyMs).toBe(12.5);
  });

  it("treats an empty token as none", () => {
    expect(readParams("?token=").token).toBeUndefined();
  });

  it("ignores a bad value, keeps its default and names it", () => {
    expect(readParams("?fade=-1")).toMatchObject({ fadeMs: DEFAULT_FADE_MS, error: 'ignored fade "-1"' });
    expect(readParams("?blur=3")).toMatchObject({
      blur: true,
      maxBlurSamples: DEFAULT_MAX_SAMPLES,
      error: 'ignored blur "3" (0, or a power of two from 2)',
    });
    expect(readParams("?blur=1").error).toBe('ignored blur "1" (0, or a power of two from 2)');
    expect(readParams("?reflect=yes")).toMatchObject({ reflections: true, error: 'ignored reflect "yes" (0 or 1)' });
    for (const bad of ["-1", "abc", "", "Infinity"]) {
      expect(readParams(`?latency=${bad}`)).toMatchObject({ latencyMs: 0, error: `ignored latency "${bad}" (milliseconds, at least 0)` });
    }
    expect(readParams("?fov=180")).toMatchObject({ fovDeg: DEFAULT_FOV_DEG, fovGiven: true, error: 'ignored fov "180"' });
    expect(readParams("?camera=1,2,3")).toMatchObject({ camera: undefined, error: 'camera must be x,y,z,yaw,pitch, got "1,2,3"' });
  });

  it("reports the last bad one in fade, blur, reflect, latency, fov, camera order", () => {
    expect(readParams("?camera=x&fade=-1").error).toMatch(/^camera must be/);
    expect(readParams("?fov=0&blur=5&fade=x").error).toBe('ignored fov "0"');
    expect(readParams("?reflect=2&fade=x").error).toBe('ignored reflect "2" (0 or 1)');
    expect(readParams("?fov=0&latency=-5&reflect=2").error).toBe('ignored fov "0"');
    expect(readParams("?latency=-5&reflect=2").error).toBe('ignored latency "-5" (milliseconds, at least 0)');
  });

  it("leaves the address bar everything but the token", () => {
    expect(withoutToken("?token=abc&camera=1,2,3,4,5&fov=50")).toBe("?camera=1%2C2%2C3%2C4%2C5&fov=50");
    expect(withoutToken("?token=abc")).toBe("");
    expect(withoutToken("?fade=0")).toBe("?fade=0");
    expect(withoutToken("")).toBe("");
  });
});
