import { describe, expect, it } from "vitest";
import { helloKey, helloProof } from "./auth";

const hex = (b: Uint8Array) => Array.from(b, (x) => x.toString(16).padStart(2, "0")).join("");

describe("the Hello's proof", () => {
  // The vector gateway/src/auth.rs checks the server's side against.
  it("is the server's HKDF and HMAC of the token, nonce, version and name", async () => {
    const key = await helloKey("9f2c41d07e3b4a5f8c6d1e2f3a4b5c6d");
    const proof = await helloProof(key, new Uint8Array(32).fill(7), 2, "trompe-web");
    expect(hex(proof)).toBe("0e2e72696dc012671af1e16f3e98009458ee46b55ec712d99cf5ce8df676a889");
  });

  it("depends on every input, and its key cannot be read back", async () => {
    const key = await helloKey("token-a-0123456789");
    const nonce = new Uint8Array(32).fill(1);
    const base = hex(await helloProof(key, nonce, 2, "web"));
    const other = await helloKey("token-b-0123456789");
    expect(hex(await helloProof(other, nonce, 2, "web"))).not.toBe(base);
    expect(hex(await helloProof(key, new Uint8Array(32).fill(2), 2, "web"))).not.toBe(base);
    expect(hex(await helloProof(key, nonce, 3, "web"))).not.toBe(base);
    expect(hex(await helloProof(key, nonce, 2, "web2"))).not.toBe(base);
    expect(key.extractable).toBe(false);
  });
});
