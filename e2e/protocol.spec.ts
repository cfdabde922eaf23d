// Protocol tests with a raw WebSocket client against the gateway's /ws: every
// connection is opened with a Challenge; a Hello proving another token or
// none, or a Viewpoint before Hello, closes with 4001 and nothing else sent
// (no binary frame and no text frame); version 999 closes with 4002; a Hello
// answering the challenge gets SceneInfo next; a page of a foreign origin is
// refused with 403 before the upgrade. And the browser's own login: the
// token gone from the address bar and never on the wire (from a page that
// is not a secure context: insecure-origin.spec.ts).
import { create, fromBinary, toBinary, type MessageInitShape } from "@bufbuild/protobuf";
import { createHmac, hkdfSync } from "node:crypto";
import WebSocket from "ws";
import { ClientMessageSchema, CloseCode, Protocol, ServerMessageSchema } from "../web/src/gen/trompe_pb";
import { expect, test } from "./server";

const PROBE_TIMEOUT_MS = 15_000;

interface Outcome {
  code: number;
  reason: string;
  binary: Buffer[];
  text: string[];
}

function encode(init: MessageInitShape<typeof ClientMessageSchema>): Uint8Array {
  return toBinary(ClientMessageSchema, create(ClientMessageSchema, init));
}

/** The Hello's proof (proto/trompe.proto, Hello) with Node's crypto, apart from the client's @noble/hashes. */
function proof(token: string, nonce: Uint8Array, version: number, clientName: string): Uint8Array {
  const key = Buffer.from(hkdfSync("sha256", token, "trompe", "trompe hello key", 32));
  const versionBytes = Buffer.alloc(4);
  versionBytes.writeUInt32BE(version);
  return createHmac("sha256", key).update(nonce).update(versionBytes).update(clientName).digest();
}

/** A Hello answering `nonce` as a client holding `token`. */
function hello(token: string, nonce: Uint8Array, version: number = Protocol.VERSION): Uint8Array {
  return encode({
    body: { case: "hello", value: { protocolVersion: version, clientName: "e2e", proof: proof(token, nonce, version, "e2e") } },
  });
}

/** The nonce of a Challenge frame; fails on anything else. */
function nonceOf(frame: Buffer): Uint8Array {
  const msg = fromBinary(ServerMessageSchema, new Uint8Array(frame));
  if (msg.body.case !== "challenge") throw new Error(`expected the Challenge first, got ${msg.body.case}`);
  return msg.body.value.nonce;
}

/**
 * Connects, answers the server's Challenge with `first(nonce)`, and records
 * everything after the Challenge until the server closes.
 */
function probe(wsUrl: string, first: (nonce: Uint8Array) => Uint8Array): Promise<Outcome> {
  return new Promise((resolve, reject) => {
    const ws = new WebSocket(wsUrl);
    const out: Outcome = { code: 0, reason: "", binary: [], text: [] };
    let challenged = false;
    const timer = setTimeout(() => {
      ws.terminate();
      reject(
        new Error(
          `server did not close within ${PROBE_TIMEOUT_MS} ms; got ${out.binary.length} binary and ${out.text.length} text messages`,
        ),
      );
    }, PROBE_TIMEOUT_MS);
    ws.on("message", (data, isBinary) => {
      const buf = Array.isArray(data) ? Buffer.concat(data) : Buffer.from(data as ArrayBuffer);
      if (isBinary && !challenged) {
        challenged = true;
        ws.send(first(nonceOf(buf)));
      } else if (isBinary) out.binary.push(buf);
      else out.text.push(buf.toString("utf8"));
    });
    ws.on("close", (code, reason) => {
      clearTimeout(timer);
      out.code = code;
      out.reason = reason.toString("utf8");
      resolve(out);
    });
    ws.on("error", (e) => {
      clearTimeout(timer);
      reject(e);
    });
  });
}

/**
 * A refused connection got nothing but the Challenge before its close frame:
 * no binary frame (a ServerMessage) and no text frame (the protocol has none,
 * so any is a leak, such as an error page or a debug line written to the socket).
 */
function expectNothingSent(o: Outcome): void {
  expect(
    o.binary.map((b) => b.toString("hex")),
    "binary frames before the close",
  ).toEqual([]);
  expect(o.text, "text frames before the close").toEqual([]);
}

test.describe("handshake", () => {
  test("a Hello proving another token is refused with 4001 and nothing sent", async ({ server }) => {
    const o = await probe(server.wsUrl, (nonce) => hello(`${server.token}x`, nonce));
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNAUTHORIZED);
    expect(o.reason).toMatch(/token/i);
  });

  test("a Hello without a proof is refused with 4001 and nothing sent", async ({ server }) => {
    const o = await probe(server.wsUrl, () =>
      encode({ body: { case: "hello", value: { protocolVersion: Protocol.VERSION, clientName: "e2e" } } }),
    );
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNAUTHORIZED);
    expect(o.reason).toMatch(/token/i);
  });

  test("a Viewpoint before Hello is refused with 4001 and nothing sent", async ({ server }) => {
    const o = await probe(server.wsUrl, () =>
      encode({
        body: {
          case: "viewpoint",
          value: {
            seq: 1n,
            position: { x: 0, y: 0, z: 100 },
            forward: { x: 1, y: 0, z: 0 },
            up: { x: 0, y: 0, z: 1 },
            fovYDeg: 60,
            width: 640,
            height: 480,
          },
        },
      }),
    );
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNAUTHORIZED);
    expect(o.reason).toMatch(/token/i);
  });

  test("an unsupported protocol version is refused with 4002 naming both versions", async ({ server }) => {
    const o = await probe(server.wsUrl, (nonce) => hello(server.token, nonce, 999));
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNSUPPORTED_VERSION);
    expect(o.reason).toMatch(/\b999\b/);
    expect(o.reason).toMatch(new RegExp(`\\b${Protocol.VERSION}\\b`));
  });

  test("a Hello answering the challenge gets SceneInfo next", async ({ server }) => {
    const ws = new WebSocket(server.wsUrl);
    const first = await new Promise<Buffer>((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error("no message within 30 s")), 30_000);
      let challenged = false;
      ws.on("message", (data, isBinary) => {
        const buf = Array.isArray(data) ? Buffer.concat(data) : Buffer.from(data as ArrayBuffer);
        if (!isBinary) reject(new Error(`a text message: ${buf.toString()}`));
        if (!challenged) {
          challenged = true;
          ws.send(hello(server.token, nonceOf(buf)));
          return;
        }
        clearTimeout(timer);
        resolve(buf);
      });
      ws.on("close", (code, reason) => {
        clearTimeout(timer);
        reject(new Error(`closed ${code}: ${reason.toString()}`));
      });
      ws.on("error", reject);
    });
    ws.close();
    const msg = fromBinary(ServerMessageSchema, new Uint8Array(first));
    expect(msg.body.case).toBe("sceneInfo");
    if (msg.body.case === "sceneInfo") {
      const s = msg.body.value;
      expect(s.tiles?.nx).toBeGreaterThan(0);
      expect(s.skyMap).toBeDefined();
      expect(s.skyMap!.rgb.length).toBe(s.skyMap!.width * s.skyMap!.height * 3);
      expect(s.initialViewpoint?.position).toBeDefined();
    }
  });

  test("a page of another origin is refused with 403 before the upgrade", async ({ server }) => {
    const ws = new WebSocket(server.wsUrl, { origin: "http://evil.example" });
    const status = await new Promise<number>((resolve, reject) => {
      ws.on("unexpected-response", (_req, res) => resolve(res.statusCode ?? 0));
      ws.on("open", () => reject(new Error("upgraded")));
      ws.on("error", reject);
    });
    expect(status).toBe(403);
  });
});

test.describe("the browser's login", () => {
  test("proves the token; the token leaves the address bar and never goes on the wire", async ({ page, server }) => {
    const sockets: Buffer[][] = [];
    page.on("websocket", (ws) => {
      const frames: Buffer[] = [];
      sockets.push(frames);
      ws.on("framesent", (f) => frames.push(Buffer.from(f.payload)));
    });
    const loggedIn = () => page.evaluate(() => window.trompe?.scene !== null && window.trompe?.scene !== undefined);
    const firstSent = () => fromBinary(ClientMessageSchema, new Uint8Array(sockets.at(-1)![0]));
    await page.goto(`${server.url}&fov=50`);
    await expect.poll(loggedIn).toBe(true);
    expect(new URL(page.url()).searchParams.get("token")).toBeNull();
    expect(new URL(page.url()).searchParams.get("fov")).toBe("50");
    const hello = firstSent().body;
    expect(hello.case).toBe("hello");
    if (hello.case === "hello") expect(hello.value.proof.length).toBe(32);
    // A reload logs in again from the tab's own copy of the token.
    await page.reload();
    await expect.poll(loggedIn).toBe(true);
    expect(sockets.length).toBe(2);
    expect(firstSent().body.case).toBe("hello");
    for (const frame of sockets.flat()) expect(frame.includes(Buffer.from(server.token))).toBe(false);
  });
});
