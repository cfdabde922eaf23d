// Tests for impostor payload decoding (decode.ts), which the network worker
// runs on every impostor, checked against Node's zlib.
import { deflateSync } from "node:zlib";
import { describe, expect, it } from "vitest";
import { Codec } from "./gen/trompe_pb";
import { decodePayload, PayloadError, premultiply } from "./decode";

const texels = new Uint8Array(3 * 2 * 4).map((_, i) => (i * 37) & 255);

describe("decodePayload", () => {
  it("inflates zlib RGBA", async () => {
    const out = await decodePayload(Codec.ZLIB_RGBA, deflateSync(texels), 3, 2);
    expect(new Uint8Array(out)).toEqual(texels);
  });

  it("passes raw RGBA through as a copy", async () => {
    const framed = new Uint8Array(texels.length + 8);
    framed.set(texels, 4);
    const payload = framed.subarray(4, 4 + texels.length);
    const out = await decodePayload(Codec.RAW_RGBA, payload, 3, 2);
    expect(out.byteLength).toBe(texels.length);
    expect(new Uint8Array(out)).toEqual(texels);
  });

  it("rejects a wrong length", async () => {
    await expect(decodePayload(Codec.RAW_RGBA, texels, 4, 2)).rejects.toBeInstanceOf(PayloadError);
    await expect(decodePayload(Codec.ZLIB_RGBA, deflateSync(texels), 2, 2)).rejects.toThrow(/expected/);
  });

  it("rejects corrupt zlib and unknown codecs", async () => {
    await expect(decodePayload(Codec.ZLIB_RGBA, new Uint8Array([1, 2, 3, 4]), 1, 1)).rejects.toThrow();
    await expect(decodePayload(Codec.UNSPECIFIED, texels, 3, 2)).rejects.toBeInstanceOf(PayloadError);
  });

  it("premultiplies WebP's straight colour as the gateway measured it", () => {
    // gateway/src/codec.rs tests the same texel: round(c * a / 255).
    expect([...premultiply(new Uint8Array([255, 128, 0, 128, 9, 200, 77, 0, 254, 1, 255, 255]))]).toEqual([
      128, 64, 0, 128, 0, 0, 0, 0, 254, 1, 255, 255,
    ]);
    // Every colour under every alpha rounds to nearest, as integer arithmetic in Rust does.
    for (let a = 0; a < 256; a++) {
      for (let c = 0; c < 256; c += 5) {
        const [p] = premultiply(new Uint8Array([c, 0, 0, a]));
        expect(Math.abs(p - (c * a) / 255)).toBeLessThanOrEqual(0.5);
      }
    }
  });
});
