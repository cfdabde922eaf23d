// A fixed delay for the network worker's injected latency (&latency=MS):
// every callback pushed runs `delayMs` after it was pushed, strictly in the
// order pushed, on one timer for the oldest still waiting.

export class DelayLine {
  private readonly queue: Array<{ due: number; run: () => void }> = [];
  private timer: ReturnType<typeof setTimeout> | undefined;
  private readonly delayMs: number;
  private readonly now: () => number;

  /** `now` is the clock (ms) the delay is measured on. */
  constructor(delayMs: number, now: () => number = () => performance.now()) {
    this.delayMs = delayMs;
    this.now = now;
  }

  /** Callbacks pushed and not yet run. */
  get size(): number {
    return this.queue.length;
  }

  /** Runs `run` delayMs from now, after everything pushed before it. */
  push(run: () => void): void {
    this.queue.push({ due: this.now() + this.delayMs, run });
    if (this.timer === undefined) this.arm();
  }

  private arm(): void {
    if (this.timer !== undefined) clearTimeout(this.timer);
    const head = this.queue[0];
    this.timer = setTimeout(this.drain, Math.max(0, head.due - this.now()));
  }

  private readonly drain = (): void => {
    this.timer = undefined;
    const now = this.now();
    try {
      // A timer may fire early by a fraction of a millisecond: what is not due yet waits for the next.
      while (this.queue.length > 0 && this.queue[0].due <= now) this.queue.shift()!.run();
    } finally {
      if (this.queue.length > 0) this.arm();
    }
  };
}
