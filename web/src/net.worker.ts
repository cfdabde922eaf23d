// The network worker: owns the WebSocket to the gateway (/ws), answers the
// server's Challenge with a Hello that proves the token (auth.ts; the token
// is made into a key once and dropped), sends throttled Viewpoints, decodes
// ServerMessages and impostor payloads off the main thread, and posts them
// to net-link.ts in arrival order. A lost connection (a gateway restarting)
// is retried with backoff; the new session starts with the SceneInfo and the
// latest pose. With &latency=MS
// (benchmarks), every frame each way waits MS/2 ms in a DelayLine (delay.ts),
// in order: what goes out after the page sent it, what comes in (and the
// close) before it is decoded.
import { create, fromBinary, toBinary } from "@bufbuild/protobuf";
import { ClientMessageSchema, CloseCode, Protocol, ServerMessageSchema, type ClientMessage, type ServerMessage } from "./gen/trompe_pb";
import { helloKey, helloProof, type HelloKey } from "./auth";
import { decodePayload } from "./decode";
import { DelayLine } from "./delay";
import type { FromWorker, PoseMessage, ToWorker } from "./net-messages";

/** At most this many Viewpoints per second (~20/s). */
const MIN_SEND_INTERVAL_MS = 50;

const scope = self as unknown as DedicatedWorkerGlobalScope;

/** Reconnect delays: from 250 ms, doubling to 5 s. */
const RECONNECT_MIN_MS = 250;
const RECONNECT_MAX_MS = 5000;
/** Refusals: retrying would be refused again. */
const FINAL_CLOSE_CODES = new Set<number>([CloseCode.UNAUTHORIZED, CloseCode.UNSUPPORTED_VERSION, CloseCode.BAD_MESSAGE]);

let socket: WebSocket | undefined;
/** The key the Hellos' proofs are made with (from the token); undefined before the first connect. */
let key: HelloKey | undefined;
/** Whether this socket's Hello has gone out: viewpoints follow it. */
let helloSent = false;
let reconnectMs = RECONNECT_MIN_MS;
let latest: { version: number; pose: PoseMessage } | undefined;
let sentVersion = -1;
let lastSendAt = -Infinity;
let sendTimer: ReturnType<typeof setTimeout> | undefined;
let seq = 0n;
/** The injected latency's two halves; undefined without one (latency=0), and then nothing waits. */
let outgoing: DelayLine | undefined;
let incoming: DelayLine | undefined;

// Frames are decoded concurrently but delivered strictly in arrival order,
// so a Stats is never seen before the impostors the server sent ahead of it.
let backlog = 0;
let delivery: Promise<void> = Promise.resolve();

function post(msg: FromWorker, transfer: Transferable[] = []): void {
  scope.postMessage(msg, transfer);
}

function send(msg: ClientMessage): void {
  const ws = socket;
  if (!ws) return;
  const bytes = toBinary(ClientMessageSchema, msg);
  if (!outgoing) {
    ws.send(bytes);
    return;
  }
  // Meant for this connection: dropped if it has closed by the time it is due.
  outgoing.push(() => {
    if (ws.readyState === WebSocket.OPEN) ws.send(bytes);
  });
}

/** Runs `handle` now, or after the incoming half of the injected latency. */
function inbound(handle: () => void): void {
  if (incoming) incoming.push(handle);
  else handle();
}

function connect(url: string, clientName: string): void {
  post({ type: "status", state: "connecting" });
  const ws = new WebSocket(url);
  ws.binaryType = "arraybuffer";
  socket = ws;
  helloSent = false;
  ws.onopen = () => {
    reconnectMs = RECONNECT_MIN_MS;
    post({ type: "status", state: "open" });
  };
  ws.onmessage = (ev: MessageEvent) => {
    const data: unknown = ev.data;
    if (data instanceof ArrayBuffer) inbound(() => receive(data, ws, clientName));
  };
  ws.onerror = () => post({ type: "status", state: "error" });
  ws.onclose = (ev: CloseEvent) => inbound(() => closed(ev, url, clientName));
}

/** Answers `ws`'s challenge with the Hello, then sends the latest pose. */
function answer(ws: WebSocket, nonce: Uint8Array, clientName: string): void {
  if (socket !== ws) return;
  const proof = helloProof(key!, nonce, Protocol.VERSION, clientName);
  send(create(ClientMessageSchema, { body: { case: "hello", value: { protocolVersion: Protocol.VERSION, clientName, proof } } }));
  helloSent = true;
  maybeSendViewpoint();
}

/** One frame from the server: counted at once, decoded concurrently, delivered in arrival order. */
function receive(data: ArrayBuffer, ws: WebSocket, clientName: string): void {
  backlog++;
  post({ type: "frame", bytes: data.byteLength, backlog });
  const handled = handleFrame(new Uint8Array(data), ws, clientName);
  delivery = delivery.then(async () => {
    let out: { msg: FromWorker; transfer: Transferable[] } | undefined;
    try {
      out = await handled;
    } catch (e) {
      backlog--;
      post({ type: "error", message: e instanceof Error ? e.message : String(e), backlog });
      return;
    }
    backlog--;
    if (out) {
      (out.msg as { backlog: number }).backlog = backlog;
      post(out.msg, out.transfer);
    } else {
      post({ type: "frame", bytes: 0, backlog });
    }
  });
}

/** The connection closed: retried with backoff unless the server refused it for good. */
function closed(ev: CloseEvent, url: string, clientName: string): void {
  socket = undefined;
  helloSent = false;
  if (sendTimer !== undefined) clearTimeout(sendTimer);
  post({ type: "status", state: "closed", code: ev.code, reason: ev.reason });
  if (FINAL_CLOSE_CODES.has(ev.code)) return;
  // The new session knows nothing yet: send the latest pose again once open.
  sentVersion = -1;
  setTimeout(() => {
    if (!socket) connect(url, clientName);
  }, reconnectMs);
  reconnectMs = Math.min(2 * reconnectMs, RECONNECT_MAX_MS);
}

/**
 * Decodes one frame from `ws` into the message for the main thread
 * (undefined: nothing to post); a challenge is answered here.
 */
async function handleFrame(
  frame: Uint8Array,
  ws: WebSocket,
  clientName: string,
): Promise<{ msg: FromWorker; transfer: Transferable[] } | undefined> {
  const msg: ServerMessage = fromBinary(ServerMessageSchema, frame);
  const body = msg.body;
  switch (body.case) {
    case "challenge":
      answer(ws, body.value.nonce, clientName);
      return undefined;
    case "sceneInfo":
      return { msg: { type: "scene", scene: body.value, backlog: 0 }, transfer: [] };
    case "impostor": {
      const u = body.value;
      const started = performance.now();
      const pixels = await decodePayload(u.codec, u.payload, u.width, u.height);
      const reflectance = u.reflectance.length ? await decodePayload(u.reflectanceCodec, u.reflectance, u.width, u.height) : undefined;
      const decodeMs = performance.now() - started;
      const reflectanceBytes = u.reflectance.length;
      u.payload = new Uint8Array(0);
      u.reflectance = new Uint8Array(0);
      const transfer = reflectance ? [pixels, reflectance] : [pixels];
      return { msg: { type: "impostor", update: u, pixels, reflectance, reflectanceBytes, decodeMs, backlog: 0 }, transfer };
    }
    case "retire":
      return { msg: { type: "retire", objectIds: [...body.value.objectIds], backlog: 0 }, transfer: [] };
    case "swap":
      return {
        msg: { type: "swap", reveal: [...body.value.reveal], retire: [...body.value.retire], backlog: 0 },
        transfer: [],
      };
    case "stats":
      return { msg: { type: "stats", stats: body.value, backlog: 0 }, transfer: [] };
    default:
      return undefined;
  }
}

/** Sends the latest pose if it changed, no sooner than MIN_SEND_INTERVAL_MS after the last. */
function maybeSendViewpoint(): void {
  if (!latest || latest.version === sentVersion || !socket || !helloSent || socket.readyState !== WebSocket.OPEN) return;
  const wait = lastSendAt + MIN_SEND_INTERVAL_MS - performance.now();
  if (wait > 0) {
    if (sendTimer === undefined) {
      sendTimer = setTimeout(() => {
        sendTimer = undefined;
        maybeSendViewpoint();
      }, wait);
    }
    return;
  }
  const { version, pose } = latest;
  seq += 1n;
  send(
    create(ClientMessageSchema, {
      body: {
        case: "viewpoint",
        value: {
          seq,
          position: pose.position,
          forward: pose.forward,
          up: pose.up,
          fovYDeg: pose.fovYDeg,
          width: pose.width,
          height: pose.height,
          clientTimeMs: pose.clientTimeMs,
          velocity: pose.velocity,
        },
      },
    }),
  );
  sentVersion = version;
  lastSendAt = performance.now();
  post({ type: "sent", seq: Number(seq), version, at: performance.timeOrigin + lastSendAt });
}

scope.onmessage = (ev: MessageEvent<ToWorker>) => {
  const m = ev.data;
  switch (m.type) {
    case "connect":
      if (m.latencyMs > 0 && !outgoing) {
        outgoing = new DelayLine(m.latencyMs / 2);
        incoming = new DelayLine(m.latencyMs / 2);
      }
      // The token becomes the derived key once; the string is not kept.
      key ??= helloKey(m.token);
      if (!socket) connect(m.url, m.clientName);
      break;
    case "pose":
      latest = { version: m.version, pose: m.pose };
      maybeSendViewpoint();
      break;
  }
};
