// Tests for viewpoint-to-screen timing (timing.ts): which frame answers which
// viewpoint, held updates counting from their reveal, and what never shows.
import { describe, expect, it } from "vitest";
import { ViewpointTiming } from "./timing";

describe("ViewpointTiming", () => {
  it("times a viewpoint to the first frame showing an update for it or a later one", () => {
    const t = new ViewpointTiming();
    t.viewpointSent(1, 0);
    t.frameDrawn(16, 1);
    t.viewpointSent(2, 20);
    // Requested for viewpoint 1: does not answer viewpoint 2.
    t.textureArrived(5, 1, 25, 7);
    t.frameDrawn(33, 2);
    expect(t.viewpointToScreen(1)).toBe(33);
    expect(t.viewpointToScreen(2)).toBeNull();
    t.viewpointSent(3, 40);
    t.textureArrived(6, 3, 45, 2);
    t.frameDrawn(50, 3);
    t.frameDrawn(66, 4);
    // Viewpoint 3's answer is also an answer to viewpoint 2.
    expect(t.viewpointToScreen(2)).toBe(30);
    expect(t.viewpointToScreen(3)).toBe(10);
    expect(t.shown).toEqual([
      { seq: 1, t: 33, frame: 2 },
      { seq: 3, t: 50, frame: 3 },
    ]);
    expect(t.viewpointToScreen(4)).toBeNull();
    expect(t.viewpointTimes(2)).toEqual({ arrivedMs: 25, renderMs: 2, drawnMs: 30 });
    expect(t.viewpointTimes(1)).toEqual({ arrivedMs: 25, renderMs: 7, drawnMs: 33 });
    expect(t.viewpointTimes(4)).toBeUndefined();
  });

  it("takes the highest viewpoint among the textures a frame shows first", () => {
    const t = new ViewpointTiming();
    t.viewpointSent(1, 0);
    t.viewpointSent(2, 10);
    t.textureArrived(1, 2, 12, 0);
    t.textureArrived(2, 1, 14, 0);
    t.frameDrawn(20, 1);
    expect(t.shown).toEqual([{ seq: 2, t: 20, frame: 1 }]);
    expect(t.viewpointToScreen(1)).toBe(20);
    expect(t.viewpointToScreen(2)).toBe(10);
  });

  it("counts a held update from the swap that reveals it", () => {
    const t = new ViewpointTiming();
    t.viewpointSent(4, 100);
    t.textureHeld(7, 4, 3);
    t.textureHeld(8, 4, 3);
    t.frameDrawn(110, 1);
    expect(t.viewpointToScreen(4)).toBeNull();
    // A retired object's held update never shows; nor one replaced by a shown one.
    t.retired([7]);
    t.revealed([7], 112);
    t.textureArrived(8, 3, 114, 1);
    t.revealed([8], 116);
    t.frameDrawn(120, 2);
    expect(t.viewpointTimes(4)).toEqual({ arrivedMs: null, renderMs: null, drawnMs: null });
    t.textureHeld(9, 4, 9);
    t.frameDrawn(125, 3);
    t.revealed([9], 127);
    t.frameDrawn(130, 4);
    expect(t.viewpointTimes(4)).toEqual({ arrivedMs: 27, renderMs: 9, drawnMs: 30 });
  });

  it("forgets held updates with a new session, and keeps a bounded log", () => {
    const t = new ViewpointTiming();
    t.textureHeld(1, 1, 0);
    t.clear();
    t.revealed([1], 4);
    t.frameDrawn(5, 1);
    expect(t.shown).toEqual([]);
    for (let i = 1; i <= 10_000; i++) t.viewpointSent(i, i);
    expect(t.sent.length).toBeLessThanOrEqual(8192);
    expect(t.sent[t.sent.length - 1]).toEqual({ seq: 10_000, t: 10_000 });
    expect(t.viewpointToScreen(1)).toBeNull();
  });
});
