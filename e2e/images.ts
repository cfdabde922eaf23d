// Image helpers for the frame tests: PNG read and write (pngjs), RMS
// difference over RGB on the 0..255 scale, for the whole frame and per tile
// (a local change the whole-frame figure dilutes), 8-connected blobs of
// far-off pixels (holes), and an amplified difference image for looking at
// where a composite departs from its reference.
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

/** One figure per square tile of `tile` px, row by row from the top left. */
export interface TileGrid {
  tile: number;
  cols: number;
  rows: number;
  values: Float64Array;
}

/**
 * RMS difference over RGB (0..255) of `a` and `b` in each tile of `tile` px;
 * the last column and row of tiles are cut short where the image size is not
 * a multiple of `tile`.
 */
export function tileRms(a: Rgba, b: Rgba, tile: number): TileGrid {
  if (a.width !== b.width || a.height !== b.height) {
    throw new Error(`image sizes differ: ${a.width}x${a.height} vs ${b.width}x${b.height}`);
  }
  const cols = Math.ceil(a.width / tile);
  const rows = Math.ceil(a.height / tile);
  const sums = new Float64Array(cols * rows);
  const counts = new Float64Array(cols * rows);
  for (let y = 0; y < a.height; y++) {
    const rowBase = Math.floor(y / tile) * cols;
    for (let x = 0; x < a.width; x++) {
      const i = (y * a.width + x) * 4;
      let s = 0;
      for (let c = 0; c < 3; c++) {
        const d = a.data[i + c] - b.data[i + c];
        s += d * d;
      }
      const t = rowBase + Math.floor(x / tile);
      sums[t] += s;
      counts[t] += 3;
    }
  }
  const values = new Float64Array(cols * rows);
  for (let t = 0; t < values.length; t++) values[t] = Math.sqrt(sums[t] / counts[t]);
  return { tile, cols, rows, values };
}

/** The tile of `grid` with the largest value, and where it is (its top-left pixel). */
export function largestTile(grid: TileGrid): { value: number; x: number; y: number } {
  let best = 0;
  for (let t = 1; t < grid.values.length; t++) if (grid.values[t] > grid.values[best]) best = t;
  return { value: grid.values[best], x: (best % grid.cols) * grid.tile, y: Math.floor(best / grid.cols) * grid.tile };
}

/** 1 where some RGB channel of `a` and `b` differs by more than `threshold`, else 0; one byte a pixel. */
export function farMask(a: Rgba, b: Rgba, threshold: number): Uint8Array {
  const mask = new Uint8Array(a.width * a.height);
  for (let p = 0, i = 0; p < mask.length; p++, i += 4) {
    const d = Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]), Math.abs(a.data[i + 2] - b.data[i + 2]));
    if (d > threshold) mask[p] = 1;
  }
  return mask;
}

/** An 8-connected blob of set pixels: its size in pixels and its bounding box. */
export interface Blob {
  pixels: number;
  x0: number;
  y0: number;
  x1: number;
  y1: number;
}

/** The 8-connected blobs of the set pixels of `mask` (`width` pixels a row), largest first. */
export function blobs(mask: Uint8Array, width: number): Blob[] {
  const height = mask.length / width;
  const seen = new Uint8Array(mask.length);
  const stack: number[] = [];
  const out: Blob[] = [];
  for (let start = 0; start < mask.length; start++) {
    if (!mask[start] || seen[start]) continue;
    const b: Blob = { pixels: 0, x0: width, y0: height, x1: -1, y1: -1 };
    seen[start] = 1;
    stack.push(start);
    while (stack.length) {
      const p = stack.pop()!;
      const x = p % width;
      const y = (p - x) / width;
      b.pixels++;
      b.x0 = Math.min(b.x0, x);
      b.x1 = Math.max(b.x1, x);
      b.y0 = Math.min(b.y0, y);
      b.y1 = Math.max(b.y1, y);
      for (let dy = -1; dy <= 1; dy++) {
        const ny = y + dy;
        if (ny < 0 || ny >= height) continue;
        for (let dx = -1; dx <= 1; dx++) {
          const nx = x + dx;
          if (nx < 0 || nx >= width) continue;
          const q = ny * width + nx;
          if (mask[q] && !seen[q]) {
            seen[q] = 1;
            stack.push(q);
          }
        }
      }
    }
    out.push(b);
  }
  return out.sort((p, q) => q.pixels - p.pixels);
}
