import { createHmac, hkdfSync, randomBytes } from "node:crypto";
import { describe, expect, it } from "vitest";
import { helloKey, helloProof } from "./auth";

const hex = (b: Uint8Array) => Array.from(b, (x) => x.toString(16).padStart(2, "0")).join("");

/** The proof with Node's own crypto (OpenSSL), apart from the client's implementation. */
function nodeProof(token: string, nonce: Uint8Array, version: number, clientName: string): string {
  const key = Buffer.from(hkdfSync("sha256", token, "trompe", "trompe hello key", 32));
  const versionBytes = Buffer.alloc(4);
  versionBytes.writeUInt32BE(version);
  return createHmac("sha256", key).update(nonce).update(versionBytes).update(clientName).digest("hex");
}

describe("the Hello's proof", () => {
  // The vector gateway/src/auth.rs checks the server's side against.
  it("is the server's HKDF and HMAC of the token, nonce, version and name", () => {
    const key = helloKey("9f2c41d07e3b4a5f8c6d1e2f3a4b5c6d");
    const proof = helloProof(key, new Uint8Array(32).fill(7), 2, "trompe-web");
    expect(hex(proof)).toBe("0e2e72696dc012671af1e16f3e98009458ee46b55ec712d99cf5ce8df676a889");
  });

  it("matches Node's crypto for other tokens, nonces, versions and names", () => {
    const cases: Array<[string, number, string]> = [
      ["token-a-0123456789", 2, "web"],
      ["ü-non-ascii-tökén-∑", 0xfffffffe, "trompe-web ✓"],
      ["x".repeat(200), 1, ""],
    ];
    for (const [token, version, name] of cases) {
      const nonce = new Uint8Array(randomBytes(32));
      expect(hex(helloProof(helloKey(token), nonce, version, name)), token).toBe(nodeProof(token, nonce, version, name));
    }
  });

  it("depends on every input, and its key shows nothing of itself", () => {
    const key = helloKey("token-a-0123456789");
    const nonce = new Uint8Array(32).fill(1);
    const base = hex(helloProof(key, nonce, 2, "web"));
    const other = helloKey("token-b-0123456789");
    expect(hex(helloProof(other, nonce, 2, "web"))).not.toBe(base);
    expect(hex(helloProof(key, new Uint8Array(32).fill(2), 2, "web"))).not.toBe(base);
    expect(hex(helloProof(key, nonce, 3, "web"))).not.toBe(base);
    expect(hex(helloProof(key, nonce, 2, "web2"))).not.toBe(base);
    // The same key answers again (nothing is used up).
    expect(hex(helloProof(key, nonce, 2, "web"))).toBe(base);
    expect(Object.keys(key)).toEqual([]);
    expect(JSON.stringify(key)).toBe("{}");
    expect(structuredClone(key)).toEqual({});
  });
});
