// Protocol tests with a raw WebSocket client against the gateway's /ws: a bad
// or missing token, or a Viewpoint before Hello, closes with 4001 and nothing
// sent (no binary frame and no text frame); version 999 closes with 4002 and
// nothing sent; a good Hello gets SceneInfo first.
import { create, fromBinary, toBinary, type MessageInitShape } from "@bufbuild/protobuf";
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

/** Connects, sends `first` on open, and records everything until the server closes. */
function probe(wsUrl: string, first: Uint8Array): Promise<Outcome> {
  return new Promise((resolve, reject) => {
    const ws = new WebSocket(wsUrl);
    const out: Outcome = { code: 0, reason: "", binary: [], text: [] };
    const timer = setTimeout(() => {
      ws.terminate();
      reject(
        new Error(
          `server did not close within ${PROBE_TIMEOUT_MS} ms; got ${out.binary.length} binary and ${out.text.length} text messages`,
        ),
      );
    }, PROBE_TIMEOUT_MS);
    ws.on("open", () => ws.send(first));
    ws.on("message", (data, isBinary) => {
      const buf = Array.isArray(data) ? Buffer.concat(data) : Buffer.from(data as ArrayBuffer);
      if (isBinary) out.binary.push(buf);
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
 * A refused connection got nothing before its close frame: no binary frame
 * (a ServerMessage) and no text frame (the protocol has none, so any is a
 * leak, such as an error page or a debug line written to the socket).
 */
function expectNothingSent(o: Outcome): void {
  expect(
    o.binary.map((b) => b.toString("hex")),
    "binary frames before the close",
  ).toEqual([]);
  expect(o.text, "text frames before the close").toEqual([]);
}

test.describe("handshake", () => {
  test("a wrong token is refused with 4001 and nothing sent", async ({ server }) => {
    const bad = server.token.length > 1 ? server.token.slice(0, -1) + (server.token.endsWith("x") ? "y" : "x") : "wrong";
    const o = await probe(
      server.wsUrl,
      encode({ body: { case: "hello", value: { protocolVersion: Protocol.VERSION, token: bad, clientName: "e2e" } } }),
    );
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNAUTHORIZED);
    expect(o.reason).toMatch(/token/i);
  });

  test("a Hello without a token is refused with 4001 and nothing sent", async ({ server }) => {
    const o = await probe(
      server.wsUrl,
      encode({ body: { case: "hello", value: { protocolVersion: Protocol.VERSION, clientName: "e2e" } } }),
    );
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNAUTHORIZED);
    expect(o.reason).toMatch(/token/i);
  });

  test("a Viewpoint before Hello is refused with 4001 and nothing sent", async ({ server }) => {
    const o = await probe(
      server.wsUrl,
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
    const o = await probe(
      server.wsUrl,
      encode({ body: { case: "hello", value: { protocolVersion: 999, token: server.token, clientName: "e2e" } } }),
    );
    expectNothingSent(o);
    expect(o.code).toBe(CloseCode.UNSUPPORTED_VERSION);
    expect(o.reason).toMatch(/\b999\b/);
    expect(o.reason).toMatch(new RegExp(`\\b${Protocol.VERSION}\\b`));
  });

  test("the right token gets SceneInfo first", async ({ server }) => {
    const ws = new WebSocket(server.wsUrl);
    const first = await new Promise<Buffer>((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error("no message within 30 s")), 30_000);
      ws.on("open", () =>
        ws.send(
          encode({
            body: { case: "hello", value: { protocolVersion: Protocol.VERSION, token: server.token, clientName: "e2e" } },
          }),
        ),
      );
      ws.on("message", (data, isBinary) => {
        clearTimeout(timer);
        if (!isBinary) reject(new Error(`first message is text: ${data.toString()}`));
        resolve(Array.isArray(data) ? Buffer.concat(data) : Buffer.from(data as ArrayBuffer));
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
});
