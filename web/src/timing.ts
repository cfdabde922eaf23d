// Viewpoint-to-screen timing, for the test hooks (window.trompe.timing,
// viewpointToScreen, viewpointTimes) and bench/web/latency.mjs: when each
// Viewpoint went out, when each impostor texture reached the page (with the
// viewpoint it answers and its render time), and when each frame that first
// showed new textures was drawn, with the newest viewpoint they answer.
//
// The wire links the two: ImpostorUpdate.viewpoint_seq is the Viewpoint the
// impostor was requested for. A held update (one side of a split or merge)
// counts when the ImpostorSwap that reveals it does, since only then is it
// drawn. Every time is the page's performance.now() (ms).
//
// viewpoint-to-screen(k) = the time of the first frame drawn that shows an
// impostor update the server produced in response to a viewpoint >= k
// (viewpoint_seq >= k), minus the time viewpoint k was sent. Viewpoint k is
// the first sent after a camera change; updates requested for an earlier
// viewpoint that arrive later do not count. "Sent" is when the network
// worker sent the Viewpoint: handed it to the WebSocket, or with &latency
// to the delay ahead of it (so the injected latency counts); "drawn" is when the compositor's render call for the frame
// returned, the browser putting it on screen at its next composite. A frame
// shows a texture when the cache held it for that frame (a quad outside the
// view is still counted, and a crossfade counts from its first frame). A
// texture "arrives" when the main thread takes it from the network worker
// (after decoding, and after any frame the main thread was drawing).

/** A Viewpoint sent: its seq and when. */
export interface SentViewpoint {
  seq: number;
  t: number;
}

/** A frame that showed textures for the first time: the highest viewpoint_seq among them, when, and the frame's number (framesDrawn). */
export interface ShownFrame {
  seq: number;
  t: number;
  frame: number;
}

/** A texture that reached the page to be shown (a held one: when revealed): the viewpoint it answers, when, its server render time. */
export interface ArrivedTexture {
  seq: number;
  t: number;
  renderMs: number;
}

/** What answered viewpoint k (ms after it was sent): the first texture for k or later to reach the page, and the first frame to show one. */
export interface ViewpointTimes {
  /** Null while none has arrived. */
  arrivedMs: number | null;
  /** That texture's ImpostorUpdate.render_ms. */
  renderMs: number | null;
  /** viewpoint-to-screen; null while none has been drawn. */
  drawnMs: number | null;
}

/** Entries kept of each log: the oldest go once there are twice as many. */
const KEEP = 4096;

function trim<T>(log: T[]): void {
  if (log.length > 2 * KEEP) log.splice(0, log.length - KEEP);
}

export class ViewpointTiming {
  /** Viewpoints sent, oldest first (the last KEEP to 2 KEEP). */
  readonly sent: SentViewpoint[] = [];
  /** Frames that first showed new textures, oldest first (the last KEEP to 2 KEEP). */
  readonly shown: ShownFrame[] = [];
  /** Textures that reached the page, oldest first (the last KEEP to 2 KEEP). */
  readonly arrived: ArrivedTexture[] = [];
  /** The highest viewpoint_seq among textures arrived and not yet drawn; -1 for none. */
  private pending = -1;
  /** viewpoint_seq and render time of each held update, by object, until a swap reveals it. */
  private readonly held = new Map<number, { seq: number; renderMs: number }>();

  viewpointSent(seq: number, t: number): void {
    this.sent.push({ seq, t });
    trim(this.sent);
  }

  /** At `t`, an update for `seq` came that will be in the next frame (it replaces any held one of the object's, as in the cache). */
  textureArrived(objectId: number, seq: number, t: number, renderMs: number): void {
    this.held.delete(objectId);
    this.pending = Math.max(this.pending, seq);
    this.arrived.push({ seq, t, renderMs });
    trim(this.arrived);
  }

  /** A held update for `seq`: it shows when revealed. */
  textureHeld(objectId: number, seq: number, renderMs: number): void {
    this.held.set(objectId, { seq, renderMs });
  }

  /** At `t`, a swap revealed these objects' held updates. */
  revealed(objectIds: Iterable<number>, t: number): void {
    for (const id of objectIds) {
      const h = this.held.get(id);
      if (h) this.textureArrived(id, h.seq, t, h.renderMs);
    }
  }

  /** These objects were retired: a held update of theirs will never show. */
  retired(objectIds: Iterable<number>): void {
    for (const id of objectIds) this.held.delete(id);
  }

  /** A new session: nothing is held any more. */
  clear(): void {
    this.held.clear();
  }

  /** Frame `frame` was drawn at `t`, with every texture arrived so far. */
  frameDrawn(t: number, frame: number): void {
    if (this.pending < 0) return;
    this.shown.push({ seq: this.pending, t, frame });
    this.pending = -1;
    trim(this.shown);
  }

  /** viewpoint-to-screen(k) in ms (see above); null while nothing answering viewpoint k or later has been drawn, or k is not in the log. */
  viewpointToScreen(k: number): number | null {
    return this.viewpointTimes(k)?.drawnMs ?? null;
  }

  /** What answered viewpoint k, and when; undefined when k is not in the log. */
  viewpointTimes(k: number): ViewpointTimes | undefined {
    const sent = this.sent.find((s) => s.seq === k);
    if (!sent) return undefined;
    const arrived = this.arrived.find((a) => a.seq >= k && a.t >= sent.t);
    const shown = this.shown.find((f) => f.seq >= k && f.t >= sent.t);
    return {
      arrivedMs: arrived ? arrived.t - sent.t : null,
      renderMs: arrived ? arrived.renderMs : null,
      drawnMs: shown ? shown.t - sent.t : null,
    };
  }
}
