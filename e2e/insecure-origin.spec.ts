// The browser's login from a page that is not a secure context: the server
// listens on every address (`--host 0.0.0.0`, with a strong token, as
// `TROMPE_BIND=0.0.0.0 docker compose up` serves other machines) and the
// page is opened at this machine's own non-loopback IPv4 address over plain
// http, where browsers give no WebCrypto (crypto.subtle). The Hello's proof
// is made without it, so the session opens and the campus settles.
import { randomBytes } from "node:crypto";
import { networkInterfaces } from "node:os";
import { fromBinary } from "@bufbuild/protobuf";
import { ClientMessageSchema } from "../web/src/gen/trompe_pb";
import { waitSettled } from "./hooks";
import { expect, test } from "./server";

test.use({ serveArgs: ["--host", "0.0.0.0", "--token", randomBytes(16).toString("hex")] });

/** This machine's first non-loopback IPv4 address; undefined when it has none. */
function lanAddress(): string | undefined {
  for (const addrs of Object.values(networkInterfaces())) {
    for (const a of addrs ?? []) if (a.family === "IPv4" && !a.internal && !a.address.startsWith("127.")) return a.address;
  }
  return undefined;
}

test("a page at a non-loopback http:// address, not a secure context, logs in", async ({ page, server }) => {
  const address = lanAddress();
  test.skip(address === undefined, "this machine has no non-loopback IPv4 address to open the page at");
  const sent: Buffer[] = [];
  page.on("websocket", (ws) => ws.on("framesent", (f) => sent.push(Buffer.from(f.payload))));
  const origin = `http://${address}:${server.port}`;
  await page.goto(`${origin}/?token=${encodeURIComponent(server.token)}`);
  expect(new URL(page.url()).origin).toBe(origin);
  expect(await page.evaluate(() => window.isSecureContext)).toBe(false);
  expect(await page.evaluate(() => globalThis.crypto?.subtle === undefined)).toBe(true);
  // The session opens (the SceneInfo came after the Hello), else the poll shows why it closed.
  await expect
    .poll(() => page.evaluate(() => ({ scene: window.trompe?.scene != null, connection: window.trompe?.stats.client.connection })), {
      timeout: 60_000,
    })
    .toMatchObject({ scene: true });
  await waitSettled(page);
  expect(new URL(page.url()).searchParams.get("token")).toBeNull();
  const hello = fromBinary(ClientMessageSchema, new Uint8Array(sent[0])).body;
  expect(hello.case).toBe("hello");
  if (hello.case === "hello") expect(hello.value.proof.length).toBe(32);
  for (const frame of sent) expect(frame.includes(Buffer.from(server.token))).toBe(false);
});
