// Image helpers for the frame tests: PNG read and write (pngjs), RMS
// difference over RGB on the 0..255 scale, and an amplified difference image
// for looking at where a composite departs from its reference.
import { readFileSync, writeFileSync } from "node:fs";
import { PNG } from "pngjs";

export interface Rgba {
  width: number;
  height: number;
  /** RGBA8, rows top to bottom. */
  data: Uint8Array;
}

export function readPng(file: string): Rgba {
  const png = PNG.sync.read(readFileSync(file));
  return { width: png.width, height: png.height, data: new Uint8Array(png.data) };
}

export function writePng(file: string, img: Rgba): void {
  const png = new PNG({ width: img.width, height: img.height });
  png.data = Buffer.from(img.data.buffer, img.data.byteOffset, img.data.byteLength);
  writeFileSync(file, PNG.sync.write(png));
}

/** Root mean square difference over the R, G and B channels of every pixel (0..255). */
export function rmsRgb(a: Rgba, b: Rgba): number {
  if (a.width !== b.width || a.height !== b.height) {
    throw new Error(`image sizes differ: ${a.width}x${a.height} vs ${b.width}x${b.height}`);
  }
  let sum = 0;
  for (let i = 0; i < a.data.length; i += 4) {
    for (let c = 0; c < 3; c++) {
      const d = a.data[i + c] - b.data[i + c];
      sum += d * d;
    }
  }
  return Math.sqrt(sum / (a.width * a.height * 3));
}

/** |a - b| per channel, times `gain`, opaque. */
export function diffImage(a: Rgba, b: Rgba, gain = 4): Rgba {
  const out = new Uint8Array(a.data.length);
  for (let i = 0; i < a.data.length; i += 4) {
    for (let c = 0; c < 3; c++) out[i + c] = Math.min(255, Math.abs(a.data[i + c] - b.data[i + c]) * gain);
    out[i + 3] = 255;
  }
  return { width: a.width, height: a.height, data: out };
}
