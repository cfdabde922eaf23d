// Impostor payload decoding for the network worker: CODEC_ZLIB_RGBA through
// the platform's DecompressionStream("deflate") (zlib, RFC 1950),
// CODEC_WEBP_RGBA through the platform's image decoder (straight colour,
// premultiplied here as the gateway measured it), and CODEC_RAW_RGBA as is,
// each checked against width * height * 4 bytes.
import { Codec } from "./gen/trompe_pb";

export class PayloadError extends Error {}

/** Returns a fresh ArrayBuffer (safe to transfer) holding the premultiplied RGBA8 texels. */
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
    case Codec.WEBP_RGBA:
      bytes = premultiply(await decodeWebp(payload, width, height)).buffer as ArrayBuffer;
      break;
    default:
      throw new PayloadError(`unknown codec ${codec}`);
  }
  if (bytes.byteLength !== expected) {
    throw new PayloadError(`payload is ${bytes.byteLength} bytes, expected ${width}x${height}x4 = ${expected}`);
  }
  return bytes;
}

/**
 * Straight RGBA to premultiplied in place, `round(c * a / 255)` as the
 * gateway computes it (gateway/src/codec.rs `premultiply`).
 */
export function premultiply<T extends Uint8Array | Uint8ClampedArray>(rgba: T): T {
  for (let p = 0; p < rgba.length; p += 4) {
    const a = rgba[p + 3];
    for (let c = p; c < p + 3; c++) rgba[c] = Math.floor((rgba[c] * a + 127) / 255);
  }
  return rgba;
}

let scratch: OffscreenCanvasRenderingContext2D | undefined;

/**
 * The straight RGBA of a WebP image: decoded by the browser as libwebp
 * decodes it (left straight: the decoder's own premultiplication rounds
 * down), drawn into a 2D canvas (which premultiplies it, rounding to
 * nearest) and read back (which divides by alpha again, so premultiplying
 * gives the canvas's texels back: the gateway's round(c * a / 255)).
 */
async function decodeWebp(payload: Uint8Array, width: number, height: number): Promise<Uint8ClampedArray> {
  const blob = new Blob([payload as Uint8Array<ArrayBuffer>], { type: "image/webp" });
  let bitmap: ImageBitmap;
  try {
    bitmap = await createImageBitmap(blob, { premultiplyAlpha: "none", colorSpaceConversion: "none" });
  } catch (e) {
    throw new PayloadError(`payload is not a WebP image this browser decodes: ${String(e)}`);
  }
  try {
    if (bitmap.width !== width || bitmap.height !== height) {
      throw new PayloadError(`payload is a ${bitmap.width}x${bitmap.height} WebP image, expected ${width}x${height}`);
    }
    scratch ??= new OffscreenCanvas(width, height).getContext("2d", { willReadFrequently: true }) ?? undefined;
    if (!scratch) throw new PayloadError("no 2D canvas to decode WebP into");
    const canvas = scratch.canvas;
    if (canvas.width < width || canvas.height < height) {
      canvas.width = Math.max(canvas.width, width);
      canvas.height = Math.max(canvas.height, height);
    }
    scratch.globalCompositeOperation = "copy";
    scratch.drawImage(bitmap, 0, 0);
    return scratch.getImageData(0, 0, width, height).data;
  } finally {
    bitmap.close();
  }
}
