// Impostor payload decoding for the network worker: CODEC_ZLIB_RGBA through
// the platform's DecompressionStream("deflate") (zlib, RFC 1950), and
// CODEC_RAW_RGBA as is, both checked against width * height * 4 bytes.
import { Codec } from "./gen/trompe_pb";

export class PayloadError extends Error {}

/** Returns a fresh ArrayBuffer (safe to transfer) holding the RGBA8 texels. */
export async function decodePayload(codec: Codec, payload: Uint8Array, width: number, height: number): Promise<ArrayBuffer> {
  const expected = width * height * 4;
  let bytes: ArrayBuffer;
  switch (codec) {
    case Codec.RAW_RGBA:
      bytes = payload.slice().buffer as ArrayBuffer;
      break;
    case Codec.ZLIB_RGBA: {
      const stream = new Blob([payload as Uint8Array<ArrayBuffer>]).stream().pipeThrough(new DecompressionStream("deflate"));
      bytes = await new Response(stream).arrayBuffer();
      break;
    }
    default:
      throw new PayloadError(`unknown codec ${codec}`);
  }
  if (bytes.byteLength !== expected) {
    throw new PayloadError(`payload is ${bytes.byteLength} bytes, expected ${width}x${height}x4 = ${expected}`);
  }
  return bytes;
}
