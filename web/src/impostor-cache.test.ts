// Tests for the impostor store (impostor-cache.ts): generation rules,
// retirement, texture layout and disposal of replaced GPU resources.
import * as THREE from "three";
import { describe, expect, it, vi } from "vitest";
import { ImpostorCache, makeQuadGeometry, type ImpostorUpdateLike } from "./impostor-cache";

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
    const cache = new ImpostorCache((map) => new THREE.MeshBasicMaterial({ map }));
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
});
