// The client's impostor store, object_id -> {generation, texture, quad, order}:
// main.ts puts decoded updates and retires in, the compositor draws its entries.
// Higher generations replace, lower ones drop; replaced resources are disposed.
import * as THREE from "three";
import type { DrawOrderLike } from "./order";
import type { V3 } from "./pose";

export interface ImpostorUpdateLike {
  objectId: number;
  generation: bigint;
  /** TL, TR, BR, BL. */
  corners: V3[];
  width: number;
  height: number;
  order?: DrawOrderLike;
  viewpointSeq?: bigint;
}

export interface ImpostorEntry {
  readonly objectId: number;
  readonly generation: bigint;
  readonly texture: THREE.DataTexture;
  /** The textured quad, in scene coordinates. */
  readonly quad: THREE.Mesh;
  readonly bounds: THREE.Box3;
  readonly order: DrawOrderLike;
  readonly viewpointSeq: bigint;
}

export type PutResult = "added" | "replaced" | "dropped";

/** RGBA8 texels as sent: premultiplied, rows top to bottom, no colour-space conversion. */
export function makeImpostorTexture(pixels: ArrayBuffer, width: number, height: number): THREE.DataTexture {
  const tex = new THREE.DataTexture(new Uint8Array(pixels), width, height, THREE.RGBAFormat, THREE.UnsignedByteType);
  tex.colorSpace = THREE.NoColorSpace;
  tex.flipY = false;
  tex.premultiplyAlpha = false;
  tex.unpackAlignment = 1;
  tex.generateMipmaps = true;
  tex.minFilter = THREE.LinearMipmapLinearFilter;
  tex.magFilter = THREE.LinearFilter;
  tex.wrapS = THREE.ClampToEdgeWrapping;
  tex.wrapT = THREE.ClampToEdgeWrapping;
  tex.needsUpdate = true;
  return tex;
}

/** Two triangles over TL, TR, BR, BL with uv (0,0), (1,0), (1,1), (0,1): t = 0 is the top row. */
export function makeQuadGeometry(corners: V3[]): THREE.BufferGeometry {
  if (corners.length !== 4) throw new Error(`an impostor quad needs 4 corners, got ${corners.length}`);
  const g = new THREE.BufferGeometry();
  g.setAttribute(
    "position",
    new THREE.Float32BufferAttribute(corners.flatMap((c) => [c.x, c.y, c.z]), 3),
  );
  g.setAttribute("uv", new THREE.Float32BufferAttribute([0, 0, 1, 0, 1, 1, 0, 1], 2));
  g.setIndex([0, 1, 2, 0, 2, 3]);
  g.computeBoundingBox();
  g.computeBoundingSphere();
  return g;
}

export class ImpostorCache {
  private readonly byId = new Map<number, ImpostorEntry>();

  constructor(private readonly makeMaterial: (texture: THREE.Texture) => THREE.Material) {}

  get size(): number {
    return this.byId.size;
  }

  get(objectId: number): ImpostorEntry | undefined {
    return this.byId.get(objectId);
  }

  entries(): IterableIterator<ImpostorEntry> {
    return this.byId.values();
  }

  put(update: ImpostorUpdateLike, pixels: ArrayBuffer): PutResult {
    const old = this.byId.get(update.objectId);
    if (old && old.generation >= update.generation) return "dropped";
    const texture = makeImpostorTexture(pixels, update.width, update.height);
    const geometry = makeQuadGeometry(update.corners);
    const quad = new THREE.Mesh(geometry, this.makeMaterial(texture));
    quad.frustumCulled = false;
    quad.matrixAutoUpdate = false;
    quad.name = `impostor ${update.objectId}`;
    const o = update.order;
    this.byId.set(update.objectId, {
      objectId: update.objectId,
      generation: update.generation,
      texture,
      quad,
      bounds: geometry.boundingBox!.clone(),
      order: {
        tile: o?.tile ?? 0,
        layer: o?.layer ?? 0,
        anchor: o?.anchor ? { x: o.anchor.x, y: o.anchor.y, z: o.anchor.z } : undefined,
        tiles: o?.tiles ? Array.from(o.tiles) : undefined,
      },
      viewpointSeq: update.viewpointSeq ?? 0n,
    });
    if (old) ImpostorCache.dispose(old);
    return old ? "replaced" : "added";
  }

  /** Removes the named objects; returns how many were present. */
  retire(objectIds: Iterable<number>): number {
    let n = 0;
    for (const id of objectIds) {
      const e = this.byId.get(id);
      if (!e) continue;
      this.byId.delete(id);
      ImpostorCache.dispose(e);
      n++;
    }
    return n;
  }

  clear(): void {
    for (const e of this.byId.values()) ImpostorCache.dispose(e);
    this.byId.clear();
  }

  private static dispose(e: ImpostorEntry): void {
    e.quad.removeFromParent();
    e.texture.dispose();
    e.quad.geometry.dispose();
    const m = e.quad.material;
    (Array.isArray(m) ? m : [m]).forEach((x) => x.dispose());
  }
}
