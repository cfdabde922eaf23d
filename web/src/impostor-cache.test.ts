// Tests for the impostor store (impostor-cache.ts): generation rules,
// retirement, texture layout, disposal of replaced GPU resources, and the
// crossfade from a replaced image to its replacement (weights and lifecycle).
import * as THREE from "three";
import fc from "fast-check";
import { describe, expect, it, vi } from "vitest";
import { MAX_PIECE_M } from "./nearfield";
import { DEFAULT_FADE_MS, fadeWeights, ImpostorCache, makeQuadGeometry, type ImpostorUpdateLike } from "./impostor-cache";
import { backToFront } from "./order";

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

  it("counts every change to what is drawn, and nothing else", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    const c0 = cache.changes;
    cache.put(update(1, 1n), pixels(), 0);
    const c1 = cache.changes;
    expect(c1).toBeGreaterThan(c0);
    // A stale generation changes nothing; a still cache stays the same.
    cache.put(update(1, 1n), pixels(), 0);
    cache.advance(10);
    expect(cache.changes).toBe(c1);
    // A replacement, and each frame of its crossfade, are changes.
    cache.put(update(1, 2n), pixels(), 20);
    const c2 = cache.changes;
    expect(c2).toBeGreaterThan(c1);
    cache.advance(50);
    expect(cache.changes).toBeGreaterThan(c2);
    cache.advance(500); // the fade ends here
    const c3 = cache.changes;
    cache.advance(510);
    expect(cache.changes).toBe(c3);
    cache.retire([1]);
    expect(cache.changes).toBeGreaterThan(c3);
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

describe("ImpostorCache entries", () => {
  const basic = () => new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));

  it("marks a new image's texels for upload", () => {
    const cache = basic();
    cache.put(update(1, 1n), pixels(), 0, pixels());
    // A texture whose version is 0 is never sent to the GPU: the quad would draw blank.
    expect(cache.get(1)!.texture.version).toBeGreaterThan(0);
    expect(cache.get(1)!.reflectance!.version).toBeGreaterThan(0);
  });

  it("keeps the draw order and viewpoint the image was sent with, and defaults them", () => {
    const cache = basic();
    const order = { tile: 7, layer: 2, anchor: { x: 1, y: -2, z: 3 }, tiles: [7, 8] };
    cache.put({ ...update(1, 1n), order, viewpointSeq: 42n }, pixels());
    expect(cache.get(1)!.order).toEqual(order);
    expect(cache.get(1)!.viewpointSeq).toBe(42n);
    cache.put({ ...update(2, 1n), order: undefined }, pixels());
    expect(cache.get(2)!.order).toEqual({ tile: 0, layer: 0, anchor: undefined, tiles: undefined });
    expect(cache.get(2)!.viewpointSeq).toBe(0n);
  });

  it("frees a retired image's material along with its texture and quad", () => {
    const cache = basic();
    cache.put(update(1, 1n), pixels());
    const material = cache.get(1)!.quad.material as THREE.Material;
    const disposed = vi.fn();
    material.addEventListener("dispose", disposed);
    cache.retire([1]);
    expect(disposed).toHaveBeenCalledTimes(1);
  });

  it("clear frees every image: shown, fading out, held and retired by a swap", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 0);
    cache.put(update(2, 1n), pixels(), 0);
    const replaced = cache.get(2)!.texture;
    cache.put(update(2, 2n), pixels(), 10);
    cache.put({ ...update(3, 1n), held: true }, pixels(), 10);
    cache.put(update(4, 1n), pixels(), 10);
    const departing = cache.get(4)!.texture;
    cache.swap([], [4], 10);
    const textures = [cache.get(1)!.texture, replaced, cache.get(2)!.texture, departing];
    const counts = textures.map((t) => {
      const f = vi.fn();
      t.addEventListener("dispose", f);
      return f;
    });
    expect(cache.held).toBe(1);
    cache.clear();
    expect(counts.map((f) => f.mock.calls.length)).toEqual([1, 1, 1, 1]);
    expect([cache.size, cache.held, cache.fading, [...cache.entries()].length]).toEqual([0, 0, 0, 0]);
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

  it("drops a held image no newer than the one shown or the one already held", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));
    cache.put(update(1, 5n), pixels());
    expect(cache.put(held(1, 5n), pixels())).toBe("dropped");
    expect(cache.put(held(1, 4n), pixels())).toBe("dropped");
    expect(cache.held).toBe(0);
    expect(cache.put(held(2, 3n), pixels())).toBe("held");
    expect(cache.put(held(2, 3n), pixels())).toBe("dropped");
    expect(cache.held).toBe(1);
    // The one held first is still the one a swap shows.
    expect(cache.swap([2], [])).toEqual({ revealed: 1, retired: 0 });
    expect(cache.get(2)!.generation).toBe(3n);
  });

  it("frees a held image that a newer held one replaces", () => {
    // Held entries are not reachable through get(): catch each texture as its material is made.
    const made: THREE.Texture[] = [];
    const cache = new ImpostorCache((map) => {
      made.push(map);
      return new THREE.MeshBasicMaterial({ map });
    });
    cache.put(held(3, 1n), pixels());
    const disposed = vi.fn();
    made[0].addEventListener("dispose", disposed);
    expect(cache.put(held(3, 2n), pixels())).toBe("held");
    expect(disposed).toHaveBeenCalledTimes(1);
    expect(cache.held).toBe(1);
  });

  it("revealing a held image of a shown object crossfades from the shown one, as a replacement does", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 0);
    cache.put(held(1, 2n), pixels(), 0);
    expect(cache.swap([1], [], 1000)).toEqual({ revealed: 1, retired: 0 });
    const e = cache.get(1)!;
    expect(e.generation).toBe(2n);
    expect(e.outgoing?.layer.generation).toBe(1n);
    // One crossfade, not a replacement and a fade-in on top of it.
    expect(cache.fading).toBe(1);
    expect([e.outgoingWeight, e.weight]).toEqual([1, 0]);
    cache.advance(1025);
    expect([e.outgoingWeight, e.weight]).toEqual([1, 0.5]);
    expect(cache.advance(1100)).toBe(0);
  });

  it("a replacement during a reveal's fade-in takes over with its own crossfade", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(held(1, 1n), pixels(), 0);
    cache.swap([1], [], 1000);
    cache.advance(1040);
    expect(cache.get(1)!.weight).toBe(fadeWeights(0.4).incoming);
    expect(cache.put(update(1, 2n), pixels(), 1040)).toBe("replaced");
    const e = cache.get(1)!;
    // 10 ms into the replacement's 100 ms crossfade, half way through the reveal's.
    cache.advance(1050);
    expect([e.outgoingWeight, e.weight]).toEqual([1, fadeWeights(0.1).incoming]);
    expect(cache.fading).toBe(1);
    cache.advance(1080);
    expect([e.outgoingWeight, e.weight]).toEqual([fadeWeights(0.4).outgoing, fadeWeights(0.4).incoming]);
  });

  it("a revealed image no frame drew during its fade-in shows at full opacity on the next", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(held(1, 1n), pixels(), 0);
    cache.swap([1], [], 1000);
    expect(cache.get(1)!.weight).toBe(0);
    // The tab was hidden: the first frame after the swap comes after the fade.
    expect(cache.advance(1500)).toBe(0);
    expect(cache.get(1)!.weight).toBe(1);
  });

  it("a swap that retires an object mid-crossfade frees the image it was fading from at once", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 0);
    const old = vi.fn();
    cache.get(1)!.texture.addEventListener("dispose", old);
    cache.put(update(1, 2n), pixels(), 10);
    const current = vi.fn();
    cache.get(1)!.texture.addEventListener("dispose", current);
    expect(cache.swap([], [1], 20)).toEqual({ revealed: 0, retired: 1 });
    expect(old).toHaveBeenCalledTimes(1);
    // The image on top fades out under what replaced it, then goes.
    expect([...cache.entries()].map((e) => [e.objectId, e.generation, e.outgoing])).toEqual([[1, 2n, undefined]]);
    expect(current).not.toHaveBeenCalled();
    expect(cache.advance(120)).toBe(0);
    expect(current).toHaveBeenCalledTimes(1);
    expect(old).toHaveBeenCalledTimes(1);
  });

  it("with fading turned off, the next frame ends every running fade", () => {
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 100 });
    cache.put(update(1, 1n), pixels(), 1000);
    cache.put(update(1, 2n), pixels(), 1000);
    cache.put(update(2, 1n), pixels(), 1000);
    cache.put(held(3, 1n), pixels(), 1000);
    cache.swap([3], [2], 1000);
    const retired = vi.fn();
    [...cache.entries()].find((e) => e.objectId === 2)!.texture.addEventListener("dispose", retired);
    expect(cache.fading).toBe(3);
    cache.fadeMs = 0;
    // In the same millisecond the fades began: none may be left half done.
    expect(cache.advance(1000)).toBe(0);
    expect([...cache.entries()].map((e) => [e.objectId, e.weight, e.outgoing])).toEqual([
      [1, 1, undefined],
      [3, 1, undefined],
    ]);
    expect(retired).toHaveBeenCalledTimes(1);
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
    // A finer patch over the same ground (a detail block) shares the first
    // patch's origin, so both give the same depth for the same point and
    // the depth test decides between them by order alone.
    const block = patchCorners.map((c) => ({ x: c.x / 2 + 2.5, y: c.y / 2 + 2.5, z: 0 }));
    cache.put({ objectId: 7, generation: 1n, corners: block, width: 2, height: 1, drape: grid }, pixels());
    expect(cache.get(7)!.quad.position.toArray()).toEqual(e.quad.position.toArray());
    expect(cache.get(6)!.quad.position.toArray()).toEqual([corners[0].x, corners[0].y, corners[0].z]);
  });
});

describe("a long session's clock (fast-check)", () => {
  // No clock reaches a shader: the crossfade's weights are worked out here,
  // in double, from performance.now(). After hours, days or a year of
  // session they are what they are in its first second.
  it("crossfades the same at any time of the session", () => {
    const weightsAt = (t0: number, x: number) => {
      const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: DEFAULT_FADE_MS });
      cache.put(update(1, 1n), pixels(), t0);
      cache.advance(t0 + 1000);
      cache.put(update(1, 2n), pixels(), t0 + 1000);
      cache.advance(t0 + 1000 + x);
      const e = cache.get(1)!;
      return [e.weight, e.outgoingWeight];
    };
    // Mid-fade both images show.
    expect(weightsAt(0, 0.5 * DEFAULT_FADE_MS)[1]).toBeGreaterThan(0);
    fc.assert(
      fc.property(fc.constantFrom(3.6e7, 2.6e9, 3.2e10), fc.double({ min: 0, max: 2 * DEFAULT_FADE_MS, noNaN: true }), (t0, x) => {
        const [w, o] = weightsAt(t0, x);
        const [w0, o0] = weightsAt(0, x);
        expect(Math.abs(w - w0)).toBeLessThan(1e-6);
        expect(Math.abs(o - o0)).toBeLessThan(1e-6);
      }),
      { numRuns: 200, seed: 18 },
    );
  });
});

describe("quads far from the scene's origin", () => {
  /**
   * The worst pixel error of `mesh`'s corners as WebGL draws them from
   * `camera`: three.js forms the model-view matrix in double and uploads it
   * as float32; the shader multiplies float32 positions by it in float32.
   */
  function worstCornerPx(mesh: THREE.Mesh, camera: THREE.PerspectiveCamera, exact: THREE.Vector3[]): number {
    mesh.updateMatrixWorld();
    const mv = new THREE.Matrix4().multiplyMatrices(camera.matrixWorldInverse, mesh.matrixWorld);
    const m = Float32Array.from(mv.elements);
    const f = Math.fround;
    const pos = mesh.geometry.getAttribute("position");
    const focal = 384 / Math.tan((camera.fov * Math.PI) / 360);
    let worst = 0;
    for (let k = 0; k < 4; k++) {
      const p = [pos.getX(k), pos.getY(k), pos.getZ(k)];
      const q = [0, 1, 2].map((r) => f(f(f(f(m[r] * p[0]) + f(m[4 + r] * p[1])) + f(m[8 + r] * p[2])) + m[12 + r]));
      const e = exact[k].clone().applyMatrix4(camera.matrixWorldInverse);
      const dx = focal * (q[0] / -q[2] - e.x / -e.z);
      const dy = focal * (q[1] / -q[2] - e.y / -e.z);
      worst = Math.max(worst, Math.hypot(dx, dy));
    }
    return worst;
  }

  it("stay within a hundredth of a pixel at arm's length 50 km out, where scene coordinates in float32 would not", () => {
    const eye = new THREE.Vector3(35355.33906, 35355.33906, 101.7);
    const camera = new THREE.PerspectiveCamera(60, 1024 / 768, 0.05, 1e5);
    camera.position.copy(eye);
    camera.lookAt(eye.x + 1, eye.y + 0.3, eye.z - 0.2);
    camera.updateMatrixWorld();
    const near = [
      { x: eye.x + 2.0, y: eye.y - 0.40037, z: eye.z + 0.5 },
      { x: eye.x + 2.0, y: eye.y + 0.60011, z: eye.z + 0.5 },
      { x: eye.x + 2.0, y: eye.y + 0.60011, z: eye.z - 0.5 },
      { x: eye.x + 2.0, y: eye.y - 0.40037, z: eye.z - 0.5 },
    ];
    const exact = near.map((c) => new THREE.Vector3(c.x, c.y, c.z));
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }), { fadeMs: 0 });
    cache.put({ ...update(1, 1n), corners: near }, pixels());
    const entry = cache.get(1)!;
    expect(worstCornerPx(entry.quad, camera, exact)).toBeLessThan(0.01);
    // Its bounds are in scene coordinates, for culling and draw order.
    expect(entry.bounds.min.x).toBeCloseTo(eye.x + 2.0, 6);
    expect(entry.bounds.max.y).toBeCloseTo(eye.y + 0.60011, 6);
    // The same quad in scene coordinates is off by about a pixel.
    const absolute = new THREE.Mesh(makeQuadGeometry(near), new THREE.MeshBasicMaterial());
    expect(worstCornerPx(absolute, camera, exact)).toBeGreaterThan(0.3);
  });
});

describe("malformed updates from the server (fast-check)", () => {
  type Op = { update: ImpostorUpdateLike; bytes: number; good: boolean };
  const coordinate = fc.double({ min: -1000, max: 1000, noNaN: true });
  const point = fc.record({ x: coordinate, y: coordinate, z: coordinate });
  const good: fc.Arbitrary<Op> = fc
    .record({
      objectId: fc.integer({ min: 1, max: 12 }),
      generation: fc.bigInt({ min: 1n, max: 40n }),
      at: point,
      width: fc.integer({ min: 1, max: 3 }),
      height: fc.integer({ min: 1, max: 3 }),
      tile: fc.integer({ min: 0, max: 8 }),
      layer: fc.integer({ min: 0, max: 2 }),
      anchor: point,
    })
    .map(({ objectId, generation, at, width, height, tile, layer, anchor }) => ({
      update: {
        objectId,
        generation,
        corners: [at, { ...at, x: at.x + 1 }, { ...at, x: at.x + 1, z: at.z - 1 }, { ...at, z: at.z - 1 }],
        width,
        height,
        order: { tile, layer, anchor },
      },
      bytes: width * height * 4,
      good: true,
    }));
  const bad = fc.double();
  // A good update spoilt in one field, as a corrupt or hostile server might.
  const spoilt: fc.Arbitrary<Op> = fc
    .tuple(good, fc.integer({ min: 0, max: 7 }), fc.oneof(fc.constantFrom(NaN, Infinity, -Infinity, 1e300, -1e300), bad))
    .map(([op, how, v]) => {
      const u = structuredClone(op.update);
      let bytes = op.bytes;
      // Not a number, infinite, or past any scene.
      const wild = Number.isFinite(v) && Math.abs(v) <= 1e7 ? NaN : v;
      switch (how) {
        case 0:
          u.corners = u.corners.slice(0, 3);
          break;
        case 1:
          u.corners[2] = { ...u.corners[2], y: wild };
          break;
        case 2:
          u.width = 0;
          break;
        case 3:
          u.height = 1.5;
          break;
        case 4:
          bytes += 4;
          break;
        case 5:
          u.order = { ...u.order!, anchor: { ...u.order!.anchor!, x: wild } };
          break;
        case 6:
          u.order = { ...u.order!, layer: NaN };
          break;
        default:
          u.corners.push(u.corners[0]);
      }
      return { update: u, bytes, good: false };
    });

  it("are refused by name and leave what was good as it was, drawn in the same order", () => {
    fc.assert(
      fc.property(fc.array(fc.oneof(good, spoilt), { maxLength: 40 }), point, (ops, eye) => {
        const material = (map: THREE.Texture) => new THREE.MeshBasicMaterial({ map });
        const withBad = new ImpostorCache(material, { fadeMs: 0 });
        const goodOnly = new ImpostorCache(material, { fadeMs: 0 });
        for (const op of ops) {
          const pixels = new ArrayBuffer(op.bytes);
          if (op.good) {
            withBad.put(op.update, pixels);
            goodOnly.put(op.update, pixels);
          } else {
            expect(() => withBad.put(op.update, pixels)).toThrow(new RegExp(`^impostor ${op.update.objectId} \\(generation`));
          }
        }
        const drawn = (c: ImpostorCache) =>
          backToFront(
            [...c.entries()],
            (e) => e.order,
            (e) => e.objectId,
            eye,
            { x: 0.6, y: 0.8, z: 0 },
            undefined,
          ).map((e) => `${e.objectId}:${e.generation}`);
        expect(drawn(withBad)).toEqual(drawn(goodOnly));
      }),
      { numRuns: 300 },
    );
  });
});
