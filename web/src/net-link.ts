// The main thread's side of the network worker (net.worker.ts; the messages
// are in net-messages.ts): starts the worker and has it connect, posts the
// camera pose whenever it changes, and applies what comes back in arrival
// order: impostors, swaps and retires to the impostor cache, the rest to the
// client's counters, the last SceneInfo and the server's last Stats; and
// logs when viewpoints went out and textures came in (timing.ts).
import { Codec, type SceneInfo, type Stats } from "./gen/trompe_pb";
import type { ClientCounters } from "./counters";
import type { ImpostorCache } from "./impostor-cache";
import type { FromWorker, ImpostorMessage, PoseMessage, ToWorker } from "./net-messages";
import { ViewpointTiming } from "./timing";

type StatusMessage = Extract<FromWorker, { type: "status" }>;

/** Pose fields that make a new Viewpoint; velocity counts to the centimetre per second. */
export function poseKey(p: PoseMessage): string {
  const v = (a: { x: number; y: number; z: number }) => `${a.x},${a.y},${a.z}`;
  const r = (x: number) => Math.round(x * 100) / 100;
  return [
    v(p.position),
    v(p.forward),
    v(p.up),
    p.fovYDeg,
    p.width,
    p.height,
    `${r(p.velocity.x)},${r(p.velocity.y)},${r(p.velocity.z)}`,
  ].join("|");
}

export class NetLink {
  /** The last SceneInfo; undefined before the first. */
  scene: SceneInfo | undefined;
  /** The server's last Stats; undefined before the first. */
  stats: Stats | undefined;
  /** framesDrawn when the last texture arrived; settled needs a frame after it. */
  lastTextureFrame = 0;
  /** When viewpoints went out and when what answers them was drawn (the viewer logs the frames). */
  readonly timing = new ViewpointTiming();
  private readonly worker: Worker;
  private readonly cache: ImpostorCache;
  private readonly client: ClientCounters;
  private readonly onScene: (scene: SceneInfo) => void;
  private lastSent: { seq: number; version: number } | undefined;
  private poseVersion = 0;
  private lastPoseKey = "";
  /** Frames the worker has received and not yet delivered. */
  private backlog = 0;

  /** `onScene` runs for every SceneInfo, after the cache is cleared for a new session's. */
  constructor(cache: ImpostorCache, client: ClientCounters, onScene: (scene: SceneInfo) => void) {
    this.cache = cache;
    this.client = client;
    this.onScene = onScene;
    this.worker = new Worker(new URL("./net.worker.ts", import.meta.url), { type: "module" });
    this.worker.onmessage = (ev: MessageEvent<FromWorker>) => this.receive(ev.data);
  }

  /** Connects to the gateway's WebSocket at /ws on the page's own host; `latencyMs` is injected into the round trip (&latency). */
  connect(token: string, latencyMs = 0): void {
    const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`;
    this.post({ type: "connect", url, token, clientName: "trompe-web", latencyMs });
  }

  /** Posts the pose to the worker when it differs from the last one posted. */
  sendPose(pose: PoseMessage): void {
    const key = poseKey(pose);
    if (key === this.lastPoseKey) return;
    this.lastPoseKey = key;
    this.poseVersion++;
    this.post({ type: "pose", version: this.poseVersion, pose });
  }

  /**
   * The last pose posted has gone out as a Viewpoint, the server's last Stats
   * answer it with no job pending, and the worker holds no frame undelivered.
   */
  get caughtUp(): boolean {
    const sent = this.lastSent;
    const stats = this.stats;
    return (
      sent !== undefined &&
      stats !== undefined &&
      Number(stats.viewpointSeq) === sent.seq &&
      stats.jobsPending === 0 &&
      this.backlog === 0 &&
      sent.version === this.poseVersion
    );
  }

  private post(m: ToWorker): void {
    this.worker.postMessage(m);
  }

  private receive(m: FromWorker): void {
    const client = this.client;
    if ("backlog" in m) this.backlog = m.backlog;
    switch (m.type) {
      case "status":
        this.onStatus(m);
        break;
      case "frame":
        client.bytesReceived += m.bytes;
        break;
      case "scene":
        // A SceneInfo after the first comes from a new session (a reconnect):
        // it sends every impostor afresh, with generations of its own.
        if (this.scene) {
          this.cache.clear();
          this.timing.clear();
        }
        this.scene = m.scene;
        this.onScene(m.scene);
        break;
      case "impostor":
        this.onImpostor(m);
        break;
      case "swap": {
        const now = performance.now();
        const s = this.cache.swap(m.reveal, m.retire, now);
        client.retired += s.retired;
        client.revealed += s.revealed;
        if (s.revealed > 0) this.lastTextureFrame = client.framesDrawn;
        // In the cache's order: a held update of a retired object is dropped before the reveal.
        this.timing.retired(m.retire);
        this.timing.revealed(m.reveal, now);
        break;
      }
      case "retire":
        client.retired += this.cache.retire(m.objectIds);
        this.timing.retired(m.objectIds);
        break;
      case "stats":
        this.stats = m.stats;
        break;
      case "sent":
        this.lastSent = { seq: m.seq, version: m.version };
        client.viewpointsSent++;
        client.lastSeqSent = m.seq;
        // The worker's clock starts at its own timeOrigin: to the page's.
        this.timing.viewpointSent(m.seq, m.at - performance.timeOrigin);
        break;
      case "error":
        client.decodeErrors++;
        client.lastError = m.message;
        break;
    }
  }

  private onStatus(m: StatusMessage): void {
    const client = this.client;
    if (m.state === "closed") {
      client.closeCode = m.code ?? null;
      client.closeReason = m.reason ?? "";
      client.connection = `closed ${m.code}${m.reason ? `: ${m.reason}` : ""}`;
    } else if (m.state === "error") {
      if (client.closeCode === null) client.connection = "connection error";
    } else {
      client.connection = m.state;
    }
  }

  private onImpostor(m: ImpostorMessage): void {
    const client = this.client;
    client.impostorsReceived++;
    if (m.reflectance) client.impostorsWithGlass++;
    client.reflectanceBytes += m.reflectanceBytes;
    if (m.update.codec === Codec.WEBP_RGBA) {
      client.impostorsWebp++;
      client.decodeMsWebp += m.decodeMs;
    } else {
      client.decodeMsOther += m.decodeMs;
    }
    const now = performance.now();
    let r;
    try {
      r = this.cache.put(m.update, m.pixels, now, m.reflectance);
    } catch (e) {
      // One malformed update is lost; everything already drawn stays.
      client.decodeErrors++;
      client.lastError = e instanceof Error ? e.message : String(e);
      return;
    }
    if (r === "dropped") client.impostorsDropped++;
    else this.lastTextureFrame = client.framesDrawn;
    const seq = Number(m.update.viewpointSeq);
    if (r === "held") this.timing.textureHeld(m.update.objectId, seq, m.update.renderMs);
    else if (r !== "dropped") this.timing.textureArrived(m.update.objectId, seq, now, m.update.renderMs);
    if (r === "replaced") client.impostorsReplaced++;
    if (m.update.drape) client.groundPatches++;
  }
}
