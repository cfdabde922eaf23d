// The messages between the main thread and the network worker
// (net.worker.ts): camera poses go in, decoded server messages, connection
// status and send receipts come out. Types only.
import type { ImpostorUpdate, SceneInfo, Stats } from "./gen/trompe_pb";
import type { V3 } from "./pose";

/** Everything a Viewpoint carries except its sequence number. */
export interface PoseMessage {
  position: V3;
  forward: V3;
  up: V3;
  fovYDeg: number;
  width: number;
  height: number;
  velocity: V3;
  clientTimeMs: number;
}

export type ToWorker =
  /** `latencyMs`: the injected round trip (&latency), half each way; 0 for none. */
  | { type: "connect"; url: string; token: string; clientName: string; latencyMs: number }
  /** `version` increases whenever the main thread's pose changes. */
  | { type: "pose"; version: number; pose: PoseMessage };

/** Decoded texels travel separately (transferred); the update's payload and reflectance are emptied. */
export interface ImpostorMessage {
  type: "impostor";
  update: ImpostorUpdate;
  pixels: ArrayBuffer;
  /** Glass fraction and normal per texel (ImpostorUpdate.reflectance), where the impostor shows glass. */
  reflectance?: ArrayBuffer;
  /** Compressed size of the reflectance on the wire (0 without glass). */
  reflectanceBytes: number;
  /** The worker's time decoding the payload and reflectance (ms). */
  decodeMs: number;
  backlog: number;
}

export type FromWorker =
  | { type: "status"; state: "connecting" | "open" | "closed" | "error"; code?: number; reason?: string }
  /** A frame arrived from the server; `backlog` frames are received but not yet delivered. */
  | { type: "frame"; bytes: number; backlog: number }
  | { type: "scene"; scene: SceneInfo; backlog: number }
  | ImpostorMessage
  | { type: "retire"; objectIds: number[]; backlog: number }
  | { type: "swap"; reveal: number[]; retire: number[]; backlog: number }
  | { type: "stats"; stats: Stats; backlog: number }
  /**
   * A Viewpoint with this seq went out for pose `version`, at `at` (ms since
   * the epoch: performance.timeOrigin + performance.now() in the worker),
   * before any injected latency.
   */
  | { type: "sent"; seq: number; version: number; at: number }
  | { type: "error"; message: string; backlog: number };
