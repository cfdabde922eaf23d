// The client's counters (what arrived, what was drawn, the connection), the
// stats snapshot the test hooks return with the server's last Stats, and the
// per-second rates the HUD shows.
import type { Stats } from "./gen/trompe_pb";

/** HUD intervals averaged for per-second rates. */
const RATE_WINDOW = 4;

export interface ClientCounters {
  impostorsReceived: number;
  impostorsDropped: number;
  /** Updates that replaced an older generation (each starts a crossfade when fading is on). */
  impostorsReplaced: number;
  /** Impostors that came with a glass reflectance, and its bytes on the wire. */
  impostorsWithGlass: number;
  reflectanceBytes: number;
  /** Impostors that came as WebP (CODEC_WEBP_RGBA), and the network worker's decode time of those and of the others (ms, summed). */
  impostorsWebp: number;
  decodeMsWebp: number;
  decodeMsOther: number;
  retired: number;
  /** Held impostors shown by a swap (the arriving side of a split or merge). */
  revealed: number;
  /** Near-field ground patches received. */
  groundPatches: number;
  bytesReceived: number;
  framesDrawn: number;
  /** Animation frames left undrawn: the frame on screen was already the one they would draw. */
  framesIdle: number;
  drawn: number;
  /** Quads outside the view, not drawn, in the last frame. */
  skipped: number;
  /** Crossfades running after the last frame. */
  fading: number;
  /** Frames drawn motion-blurred, and the samples of the last frame (0: unblurred). */
  framesBlurred: number;
  blurSamples: number;
  cached: number;
  viewpointsSent: number;
  lastSeqSent: number;
  decodeErrors: number;
  lastError: string;
  connection: string;
  closeCode: number | null;
  closeReason: string;
}

export function newClientCounters(): ClientCounters {
  return {
    impostorsReceived: 0,
    impostorsDropped: 0,
    impostorsReplaced: 0,
    impostorsWithGlass: 0,
    reflectanceBytes: 0,
    impostorsWebp: 0,
    decodeMsWebp: 0,
    decodeMsOther: 0,
    retired: 0,
    revealed: 0,
    groundPatches: 0,
    bytesReceived: 0,
    framesDrawn: 0,
    framesIdle: 0,
    drawn: 0,
    skipped: 0,
    fading: 0,
    framesBlurred: 0,
    blurSamples: 0,
    cached: 0,
    viewpointsSent: 0,
    lastSeqSent: 0,
    decodeErrors: 0,
    lastError: "",
    connection: "not connected",
    closeCode: null,
    closeReason: "",
  };
}

export interface ServerStatsSnapshot {
  viewpointSeq: number;
  jobsPending: number;
  objectsVisible: number;
  impostorsValid: number;
  impostorsSent: number;
  bytesSent: number;
  jobsSuperseded: number;
  objectsCulled: number;
  jobsCancelled: number;
  jobsRequested: number;
  jobsPredicted: number;
  impostorsEmpty: number;
  /** Updates dropped for a client that read too slowly, and asked for again. */
  updatesUndelivered: number;
  meanLifetimeS: number;
  meanExpectedLifetimeS: number;
}

export interface StatsSnapshot {
  /** The server's last Stats, its 64-bit counts as numbers; null before the first. */
  server: ServerStatsSnapshot | null;
  /** A copy of the client's counters. */
  client: ClientCounters;
}

export function statsSnapshot(stats: Stats | undefined, client: ClientCounters): StatsSnapshot {
  return {
    server: stats
      ? {
          viewpointSeq: Number(stats.viewpointSeq),
          jobsPending: stats.jobsPending,
          objectsVisible: stats.objectsVisible,
          impostorsValid: stats.impostorsValid,
          impostorsSent: Number(stats.impostorsSent),
          bytesSent: Number(stats.bytesSent),
          jobsSuperseded: Number(stats.jobsSuperseded),
          objectsCulled: Number(stats.objectsCulled),
          jobsCancelled: Number(stats.jobsCancelled),
          jobsRequested: Number(stats.jobsRequested),
          jobsPredicted: Number(stats.jobsPredicted),
          impostorsEmpty: Number(stats.impostorsEmpty),
          updatesUndelivered: Number(stats.updatesUndelivered),
          meanLifetimeS: stats.meanLifetimeS,
          meanExpectedLifetimeS: stats.meanExpectedLifetimeS,
        }
      : null,
    client: { ...client },
  };
}

export interface Rates {
  fps: number;
  receivedPerSec: number;
  bytesPerSec: number;
}

/** Frames, impostors and bytes per second, from the counters sampled at each HUD update, over the last RATE_WINDOW updates. */
export class RateMeter {
  private readonly samples: Array<{ t: number; frames: number; received: number; bytes: number }> = [];

  sample(now: number, client: ClientCounters): Rates {
    const samples = this.samples;
    // Display frames: drawn, or shown again unchanged.
    samples.push({
      t: now,
      frames: client.framesDrawn + client.framesIdle,
      received: client.impostorsReceived,
      bytes: client.bytesReceived,
    });
    while (samples.length > RATE_WINDOW + 1) samples.shift();
    const a = samples[0];
    const b = samples[samples.length - 1];
    const dt = (b.t - a.t) / 1000;
    const rate = (x: number) => (dt > 0 ? x / dt : 0);
    return { fps: rate(b.frames - a.frames), receivedPerSec: rate(b.received - a.received), bytesPerSec: rate(b.bytes - a.bytes) };
  }
}
