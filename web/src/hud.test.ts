// Tests for the HUD's text (hud.ts hudLines): the reuse, lifetime, skipped
// work, prediction and occlusion lines from the server's Stats, and the client's counts.
import { describe, expect, it } from "vitest";
import { formatSeconds, hudLines, type HudState } from "./hud";

const base: HudState = {
  fps: 59.6,
  drawn: 120,
  skipped: 37,
  cached: 160,
  fading: 2,
  fadeMs: 150,
  receivedPerSec: 12,
  bytesPerSec: 34_500,
  groundPatches: 2,
  jobsPending: 3,
  settled: false,
  connection: "open",
  mode: "fly",
  blur: 0,
};

describe("hudLines", () => {
  it("shows the client's counts and no server lines before any Stats", () => {
    expect(hudLines(base)).toEqual([
      "60 fps  fly  blur still",
      "impostors 120 shown / 160 held, 37 off view  fading 2",
      "received 12/s  34.5 kB/s  ground patches 2",
      "jobs pending 3  settled no",
      "open",
    ]);
    expect(hudLines({ ...base, fadeMs: 0 })[1]).toMatch(/fade off$/);
  });

  it("shows the motion blur's samples while moving, and when it is off", () => {
    expect(hudLines({ ...base, blur: 16 })[0]).toBe("60 fps  fly  blur 16");
    expect(hudLines({ ...base, blur: undefined })[0]).toBe("60 fps  fly  blur off");
  });

  it("shows reuse, lifetimes against eq. 4, skipped work, predicted renders and occluded objects", () => {
    const lines = hudLines({
      ...base,
      server: {
        jobsPending: 3,
        objectsVisible: 150,
        impostorsValid: 141,
        jobsSuperseded: 5n,
        objectsCulled: 812n,
        jobsCancelled: 9n,
        jobsRequested: 640n,
        meanLifetimeS: 4.237,
        meanExpectedLifetimeS: 12.5,
        jobsPredicted: 44n,
        impostorsEmpty: 17n,
        objectsOccluded: 96n,
        updatesUndelivered: 2n,
      },
      error: "ignored fov",
    });
    expect(lines.slice(4)).toEqual([
      "reuse 141/150 valid  life 4.24 s (eq.4 12.5 s)",
      "skipped 812 culled  9 cancelled  5 superseded  17 empty",
      "renders 640 asked  44 predicted  2 undelivered",
      "occluded 96 in view behind terrain or buildings",
      "open",
      "ignored fov",
    ]);
  });

  it("writes a dash for lifetimes not yet measured", () => {
    expect(formatSeconds(0)).toBe("-");
    expect(formatSeconds(Infinity)).toBe("-");
    expect(formatSeconds(NaN)).toBe("-");
    expect(formatSeconds(250.4)).toBe("250 s");
  });
});
