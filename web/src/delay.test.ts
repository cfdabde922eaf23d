// Tests for the injected latency's delay line (delay.ts): every callback runs
// its delay after it was pushed, never before, and in the order pushed, on
// fake timers.
import { afterEach, beforeEach, describe, expect, it, vi } from "vitest";
import { DelayLine } from "./delay";

describe("DelayLine", () => {
  beforeEach(() => {
    vi.useFakeTimers();
  });
  afterEach(() => {
    vi.useRealTimers();
  });

  it("runs each callback its delay after it was pushed, in order", () => {
    const line = new DelayLine(100, () => Date.now());
    const t0 = Date.now();
    const ran: Array<[string, number]> = [];
    const push = (name: string) => line.push(() => ran.push([name, Date.now() - t0]));
    push("a");
    vi.advanceTimersByTime(30);
    push("b");
    push("c");
    vi.advanceTimersByTime(69);
    expect(ran).toEqual([]);
    expect(line.size).toBe(3);
    vi.advanceTimersByTime(1);
    expect(ran).toEqual([["a", 100]]);
    vi.advanceTimersByTime(29);
    expect(ran).toEqual([["a", 100]]);
    vi.advanceTimersByTime(1);
    expect(ran).toEqual([
      ["a", 100],
      ["b", 130],
      ["c", 130],
    ]);
    expect(line.size).toBe(0);
  });

  it("keeps the order of a long burst, and of callbacks pushed while it drains", () => {
    const line = new DelayLine(50, () => Date.now());
    const ran: number[] = [];
    for (let i = 0; i < 200; i++) {
      line.push(() => {
        ran.push(i);
        // Pushed from inside the line: waits its own full delay, after the rest.
        if (i === 0) line.push(() => ran.push(1000));
      });
      if (i % 7 === 0) vi.advanceTimersByTime(1);
    }
    vi.advanceTimersByTime(49);
    expect(ran.length).toBeGreaterThan(0);
    expect(ran.length).toBeLessThan(200);
    vi.advanceTimersByTime(100);
    expect(ran).toEqual([...Array.from({ length: 200 }, (_, i) => i), 1000]);
  });

  it("runs what is due before a callback that throws, and the rest later", () => {
    const line = new DelayLine(10, () => Date.now());
    const ran: string[] = [];
    line.push(() => ran.push("a"));
    line.push(() => {
      throw new Error("boom");
    });
    vi.advanceTimersByTime(5);
    line.push(() => ran.push("c"));
    expect(() => vi.advanceTimersByTime(5)).toThrow("boom");
    expect(ran).toEqual(["a"]);
    vi.advanceTimersByTime(5);
    expect(ran).toEqual(["a", "c"]);
  });
});
