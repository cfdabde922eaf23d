// Tests for the impostor store (impostor-cache.ts): generation rules,
// retirement, texture layout, disposal of replaced GPU resources, and the
// crossfade from a replaced image to its replacement (weights and lifecycle).
import * as THREE from "three";
import { describe, expect, it, vi } from "vitest";
import { MAX_PIECE_M } from "./nearfield";
import {
  DEFAULT_FADE_MS,
  fadeWeights,
  ImpostorCache,
  makeQuadGeometry,
  type ImpostorUpdateLike,
} from "./impostor-cache";

const corners = [
  { x: 0, y: 0, z: 2 },
  { x: 1, y: 0, z: 2 },
  { x: 1, y: 0, z: 0 },
  { x: 0, y: 0, z: 0 },
];

function update(objectId: number, generation: bigint): ImpostorUpdateLike {
  return { objectId, generation, corners, width: 2, height: 1, order: { tile: 3, layer: 1 } };
}

const pixels = () => new Uint8Array(2 * 1 * 4).fill(7).buffer;

describe("ImpostorCache", () => {
  it("replaces with a higher generation and drops lower or equal ones", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 0 });
    expect(cache.put(update(1, 5n), pixels())).toBe("added");
    const first = cache.get(1)!;
    const disposed = vi.fn();
    first.texture.addEventListener("dispose", disposed);
    expect(cache.put(update(1, 4n), pixels())).toBe("dropped");
    expect(cache.put(update(1, 5n), pixels())).toBe("dropped");
    expect(cache.get(1)).toBe(first);
    expect(disposed).not.toHaveBeenCalled();
    expect(cache.put(update(1, 6n), pixels())).toBe("replaced");
    expect(cache.get(1)!.generation).toBe(6n);
    expect(disposed).toHaveBeenCalledTimes(1);
    expect(cache.size).toBe(1);
    // With fading off there is never an outgoing image.
    expect(cache.get(1)!.outgoing).toBeUndefined();
    expect(cache.fading).toBe(0);
  });

  it("retires and disposes", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));
    cache.put(update(1, 1n), pixels());
    cache.put(update(2, 1n), pixels());
    const tex = cache.get(2)!.texture;
    const geo = cache.get(2)!.quad.geometry;
    const texDisposed = vi.fn();
    const geoDisposed = vi.fn();
    tex.addEventListener("dispose", texDisposed);
    geo.addEventListener("dispose", geoDisposed);
    expect(cache.retire([2, 99])).toBe(1);
    expect(cache.get(2)).toBeUndefined();
    expect(cache.size).toBe(1);
    expect(texDisposed).toHaveBeenCalledTimes(1);
    expect(geoDisposed).toHaveBeenCalledTimes(1);
    // A retired object may come back with any generation.
    expect(cache.put(update(2, 1n), pixels())).toBe("added");
  });

  it("uploads texels as sent: no flip, no premultiply, mipmapped", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));
    cache.put(update(1, 1n), pixels());
    const t = cache.get(1)!.texture;
    expect(t.flipY).toBe(false);
    expect(t.premultiplyAlpha).toBe(false);
    expect(t.unpackAlignment).toBe(1);
    expect(t.generateMipmaps).toBe(true);
    expect(t.minFilter).toBe(THREE.LinearMipmapLinearFilter);
    expect(t.magFilter).toBe(THREE.LinearFilter);
    expect(t.colorSpace).toBe(THREE.NoColorSpace);
    expect(t.image.width).toBe(2);
    expect(t.image.height).toBe(1);
  });

  it("maps TL, TR, BR, BL to uv (0,0), (1,0), (1,1), (0,1)", () => {
    const g = makeQuadGeometry(corners);
    expect(Array.from(g.getAttribute("uv").array)).toEqual([0, 0, 1, 0, 1, 1, 0, 1]);
    expect(Array.from(g.getAttribute("position").array)).toEqual([0, 0, 2, 1, 0, 2, 1, 0, 0, 0, 0, 0]);
    expect(Array.from(g.getIndex()!.array)).toEqual([0, 1, 2, 0, 2, 3]);
    expect(() => makeQuadGeometry(corners.slice(0, 3))).toThrow(/4 corners/);
  });

  it("fades: the new image over the old at full, then the old out under the new at full", () => {
    expect(DEFAULT_FADE_MS).toBeGreaterThan(0);
    expect(fadeWeights(0)).toEqual({ outgoing: 1, incoming: 0 });
    expect(fadeWeights(0.25)).toEqual({ outgoing: 1, incoming: 0.5 });
    expect(fadeWeights(0.5)).toEqual({ outgoing: 1, incoming: 1 });
    expect(fadeWeights(0.75)).toEqual({ outgoing: 0.5, incoming: 1 });
    expect(fadeWeights(1)).toEqual({ outgoing: 0, incoming: 1 });
    expect(fadeWeights(-3)).toEqual({ outgoing: 1, incoming: 0 });
    expect(fadeWeights(7)).toEqual({ outgoing: 0, incoming: 1 });
    expect(fadeWeights(NaN)).toEqual({ outgoing: 0, incoming: 1 });
    for (let s = 0; s <= 1; s += 1 / 64) {
      const w = fadeWeights(s);
      // One of the two is always at full opacity: where both images are
      // opaque, no background shows through the stack at any moment.
      expect(Math.max(w.outgoing, w.incoming)).toBe(1);
      // Opaque over opaque: the displayed colour is exactly incoming * N +
      // (1 - incoming) * O in the first half, N in the second.
      const O = 0.2;
      const N = 0.9;
      const shown = w.incoming * N + (1 - w.incoming) * w.outgoing * O + (1 - w.incoming) * (1 - w.outgoing) * 0;
      const mix = s <= 0.5 ? w.incoming * N + (1 - w.incoming) * O : N;
      expect(shown).toBeCloseTo(mix, 12);
    }
  });

  it("keeps the replaced image until the fade ends, then disposes it", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 1000);
    expect(cache.fading).toBe(0);
    expect(cache.get(1)!.weight).toBe(1);
    const first = cache.get(1)!;
    const firstQuad = first.quad;
    const disposed = vi.fn();
    first.texture.addEventListener("dispose", disposed);

    expect(cache.put(update(1, 2n), pixels(), 2000)).toBe("replaced");
    const e = cache.get(1)!;
    expect(e.generation).toBe(2n);
    expect(e.outgoing?.layer.generation).toBe(1n);
    expect(e.outgoing?.layer.quad).toBe(firstQuad);
    expect(cache.fading).toBe(1);
    expect([e.outgoingWeight, e.weight]).toEqual([1, 0]);

    expect(cache.advance(2025)).toBe(1);
    expect([e.outgoingWeight, e.weight]).toEqual([1, 0.5]);
    expect(cache.advance(2075)).toBe(1);
    expect([e.outgoingWeight, e.weight]).toEqual([0.5, 1]);
    expect(disposed).not.toHaveBeenCalled();

    expect(cache.advance(2100)).toBe(0);
    expect(e.outgoing).toBeUndefined();
    expect([e.outgoingWeight, e.weight]).toEqual([0, 1]);
    expect(disposed).toHaveBeenCalledTimes(1);
    expect(cache.fading).toBe(0);
    // Nothing left to end: later frames change nothing.
    expect(cache.advance(5000)).toBe(0);
    expect(disposed).toHaveBeenCalledTimes(1);
  });

  it("a replacement mid-fade drops the oldest image and restarts from the one on top", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 0);
    const g1 = vi.fn();
    cache.get(1)!.texture.addEventListener("dispose", g1);
    cache.put(update(1, 2n), pixels(), 10);
    const g2 = vi.fn();
    cache.get(1)!.texture.addEventListener("dispose", g2);
    cache.advance(40);
    cache.put(update(1, 3n), pixels(), 50);
    expect(g1).toHaveBeenCalledTimes(1);
    expect(g2).not.toHaveBeenCalled();
    const e = cache.get(1)!;
    expect(e.outgoing?.layer.generation).toBe(2n);
    expect(e.outgoing?.startMs).toBe(50);
    expect(cache.advance(149)).toBe(1);
    expect(cache.advance(150)).toBe(0);
    expect(g2).toHaveBeenCalledTimes(1);
  });

  it("retire removes at once, the outgoing image too", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 0);
    const g1 = vi.fn();
    cache.get(1)!.texture.addEventListener("dispose", g1);
    cache.put(update(1, 2n), pixels(), 10);
    const g2 = vi.fn();
    cache.get(1)!.texture.addEventListener("dispose", g2);
    expect(cache.retire([1])).toBe(1);
    expect(g1).toHaveBeenCalledTimes(1);
    expect(g2).toHaveBeenCalledTimes(1);
    expect(cache.fading).toBe(0);
    expect(cache.advance(20)).toBe(0);

    cache.put(update(2, 1n), pixels(), 0);
    cache.put(update(2, 2n), pixels(), 0);
    expect(cache.fading).toBe(1);
    cache.clear();
    expect(cache.fading).toBe(0);
    expect(cache.size).toBe(0);
  });
});

describe("ImpostorCache held updates and swaps", () => {
  const held = (objectId: number, generation: bigint): ImpostorUpdateLike => ({ ...update(objectId, generation), held: true });

  it("keeps a held update undrawn until a swap reveals it and retires the other side in the same call", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));
    // A grove (10) shows; its trees (11, 12) arrive held.
    cache.put(update(10, 1n), pixels());
    expect(cache.put(held(11, 2n), pixels())).toBe("held");
    expect(cache.put(held(12, 3n), pixels())).toBe("held");
    const drawn = () => [...cache.entries()].map((e) => e.objectId).sort((a, b) => a - b);
    expect(drawn()).toEqual([10]);
    expect(cache.held).toBe(2);
    // An older held image is dropped, a newer one replaces the held one.
    expect(cache.put(held(11, 1n), pixels())).toBe("dropped");
    expect(cache.put(held(11, 4n), pixels())).toBe("held");
    expect(cache.held).toBe(2);
    const grove = cache.get(10)!;
    expect(cache.swap([11, 12, 99], [10], 1000)).toEqual({ revealed: 2, retired: 1 });
    expect(cache.get(10)).toBeUndefined();
    expect(cache.get(11)!.generation).toBe(4n);
    expect(cache.held).toBe(0);
    // The two sides crossfade: the trees ramp up over the grove at full
    // opacity, then the grove ramps down under them, and goes.
    const weights = () => [...cache.entries()].map((e) => [e.objectId, e.weight]);
    expect(drawn()).toEqual([10, 11, 12]);
    cache.advance(1000 + DEFAULT_FADE_MS / 4);
    expect(weights()).toEqual([
      [11, 0.5],
      [12, 0.5],
      [10, 1],
    ]);
    cache.advance(1000 + (3 * DEFAULT_FADE_MS) / 4);
    expect(weights()).toEqual([
      [11, 1],
      [12, 1],
      [10, 0.5],
    ]);
    const disposed = vi.fn();
    grove.texture.addEventListener("dispose", disposed);
    expect(cache.fading).toBe(3);
    expect(cache.advance(1000 + DEFAULT_FADE_MS)).toBe(0);
    expect(drawn()).toEqual([11, 12]);
    expect(disposed).toHaveBeenCalledTimes(1);
  });

  it("swaps at once with fading off", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 0 });
    cache.put(update(10, 1n), pixels());
    cache.put(held(11, 2n), pixels());
    expect(cache.swap([11], [10])).toEqual({ revealed: 1, retired: 1 });
    expect([...cache.entries()].map((e) => [e.objectId, e.weight])).toEqual([[11, 1]]);
    expect(cache.fading).toBe(0);
  });

  it("an unheld update of a held object shows at once; retiring a held object disposes it", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));
    cache.put(held(1, 1n), pixels());
    expect(cache.put(update(1, 2n), pixels())).toBe("added");
    expect(cache.held).toBe(0);
    cache.put(held(2, 1n), pixels());
    // Retired while held: it was never drawn, so it counts as no retirement of a shown one.
    expect(cache.swap([2], [2])).toEqual({ revealed: 0, retired: 0 });
    expect(cache.held).toBe(0);
    expect(cache.get(2)).toBeUndefined();
  });

  it("builds a ground patch as a draped heightfield with a ground material", () => {
    const kinds: string[] = [];
    const cache = new ImpostorCache((map, kind) => {
      kinds.push(kind);
      return new THREE.MeshBasicMaterial({ map });
    });
    const grid = { minX: 0, minY: 0, spacing: 5, nx: 3, ny: 3, heights: [0, 0, 0, 0, 4, 0, 0, 0, 0] };
    const patchCorners = [
      { x: 0, y: 10, z: 0 },
      { x: 10, y: 10, z: 0 },
      { x: 10, y: 0, z: 0 },
      { x: 0, y: 0, z: 0 },
    ];
    cache.put({ objectId: 5, generation: 1n, corners: patchCorners, width: 2, height: 1, drape: grid }, pixels());
    const e = cache.get(5)!;
    expect(kinds).toEqual(["ground"]);
    // 4 cells of 2 triangles, each cut into pieces of at most MAX_PIECE_M.
    const n = Math.ceil(5 / MAX_PIECE_M);
    expect(e.quad.geometry.getAttribute("position").count).toBe(4 * 2 * n * n * 3);
    expect(e.drape?.grid).toBe(grid);
    expect(e.bounds.max.z).toBe(4);
    cache.put(update(6, 1n), pixels());
    expect(kinds).toEqual(["ground", "quad"]);
  });
});
