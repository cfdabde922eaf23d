// The client's impostor store, object_id -> {generation, texture, quad, order}:
// net-link.ts puts decoded updates, retires and swaps in, the compositor draws its
// entries. Higher generations replace (crossfading from the old image, paper
// 3.3), lower ones drop; replaced resources are disposed once their fade ends.
// Held updates (one side of a split or merge) wait undrawn until a swap shows
// them and retires the other side in the same frame, the one fading in over
// the other as a replaced image does.
import * as THREE from "three";
import type { HeightGridLike } from "./ground";
import { detailOrigin } from "./ground-detail";
import { makeDrapeGeometry } from "./nearfield";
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
  /** A near-field ground patch: the texture is draped over this grid, not put on a quad. */
  drape?: HeightGridLike;
  /** Kept undrawn until a swap reveals it. */
  held?: boolean;
}

/** What a material is for: an impostor quad, or a draped ground patch. */
export type LayerKind = "quad" | "ground";

/** One drawable image of an object: its texture on its quad. */
export interface ImpostorLayer {
  readonly generation: bigint;
  readonly texture: THREE.DataTexture;
  /** Glass fraction and normal per texel, where the image shows window glass. */
  readonly reflectance?: THREE.DataTexture;
  /** The textured quad: its mesh placed at an origin near it, its vertices relative to that (makeEntry). */
  readonly quad: THREE.Mesh;
  readonly bounds: THREE.Box3;
  /** A ground patch's height grid and the corners its texture spans, where the image is draped. */
  readonly drape?: { readonly grid: HeightGridLike; readonly corners: readonly V3[] };
}

/** A replaced image still on screen while the new one fades in over it. */
export interface FadingLayer {
  readonly layer: ImpostorLayer;
  /** performance.now() time the replacement arrived. */
  readonly startMs: number;
}

export interface ImpostorEntry extends ImpostorLayer {
  readonly objectId: number;
  readonly order: DrawOrderLike;
  readonly viewpointSeq: bigint;
  /** The image this one replaced, drawn just before it until the fade ends. */
  outgoing?: FadingLayer;
  /** Opacity of this entry's own image (1 when no fade is running), set by advance(). */
  weight: number;
  /** Opacity of the outgoing image, set by advance(). */
  outgoingWeight: number;
}

/** How long a replaced impostor takes to give way to its replacement (paper 3.3). */
export const DEFAULT_FADE_MS = 150;

/**
 * Opacities of the outgoing and incoming images at fade progress s in [0, 1]:
 * the new image ramps up over the old one at full opacity during the first
 * half, then the old one ramps down under the new one at full opacity.
 *
 * Why this and not old (1 - s) under new s: with premultiplied OVER, two
 * part-transparent layers let the background through where both are opaque
 * (at s = 1/2 a quarter of the background shows in the middle of a solid
 * wall, a visible flicker across the whole object). Here one of the two is
 * always at full opacity, so wherever either image is opaque the stack stays
 * opaque, and where both are opaque the result is exactly the premultiplied
 * mix w N + (1 - w) O of the two. The old image at full opacity throughout
 * would pop where only it has coverage (the parallax sliver at the edges)
 * when it is removed; the second half fades that sliver out instead.
 * Weights scale all four premultiplied channels.
 */
export function fadeWeights(s: number): { outgoing: number; incoming: number } {
  const t = Number.isFinite(s) ? Math.min(1, Math.max(0, s)) : 1;
  return { outgoing: Math.min(1, 2 * (1 - t)), incoming: Math.min(1, 2 * t) };
}

export type PutResult = "added" | "replaced" | "dropped" | "held";

/**
 * RGBA8 texels as sent: premultiplied, rows top to bottom, no colour-space
 * conversion (the reflectance texels too: premultiplied by the glass fraction).
 */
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

const ORIGIN: V3 = { x: 0, y: 0, z: 0 };

/**
 * Two triangles over TL, TR, BR, BL with uv (0,0), (1,0), (1,1), (0,1): t = 0 is the top row.
 * Positions are relative to `origin`, taken off in double before they become float32.
 */
export function makeQuadGeometry(corners: V3[], origin: V3 = ORIGIN): THREE.BufferGeometry {
  if (corners.length !== 4) throw new Error(`an impostor quad needs 4 corners, got ${corners.length}`);
  const g = new THREE.BufferGeometry();
  g.setAttribute(
    "position",
    new THREE.Float32BufferAttribute(
      corners.flatMap((c) => [c.x - origin.x, c.y - origin.y, c.z - origin.z]),
      3,
    ),
  );
  g.setAttribute("uv", new THREE.Float32BufferAttribute([0, 0, 1, 0, 1, 1, 0, 1], 2));
  g.setIndex([0, 1, 2, 0, 2, 3]);
  g.computeBoundingBox();
  g.computeBoundingSphere();
  return g;
}

/** Coordinates past this (metres from the scene's origin) are no scene's: the server refuses grids wider than 1,000 km. */
const MAX_COORDINATE_M = 1e7;

/**
 * Throws, naming the object and the field, where an update cannot be drawn
 * as it says: corners that are not four finite points, a size its texels
 * do not fill, a draw order that is not numbers. Checked before anything
 * changes, so a bad update leaves the cache as it was.
 */
export function checkUpdate(u: ImpostorUpdateLike, pixels: ArrayBuffer, reflectance?: ArrayBuffer): void {
  const fail = (what: string) => {
    throw new Error(`impostor ${u.objectId} (generation ${u.generation}): ${what}`);
  };
  const finite = (p: V3 | undefined) =>
    !!p && [p.x, p.y, p.z].every((c) => typeof c === "number" && Number.isFinite(c) && Math.abs(c) <= MAX_COORDINATE_M);
  if (u.corners.length !== 4) fail(`an impostor quad needs 4 corners, got ${u.corners.length}`);
  if (!u.corners.every(finite)) fail(`a corner is not a point within ${MAX_COORDINATE_M} m of the origin`);
  if (!(Number.isInteger(u.width) && Number.isInteger(u.height) && u.width > 0 && u.height > 0)) {
    fail(`its size ${u.width}x${u.height} is not two positive whole numbers`);
  }
  const bytes = u.width * u.height * 4;
  if (pixels.byteLength !== bytes) fail(`${pixels.byteLength} bytes of texels for ${u.width}x${u.height} (${bytes})`);
  if (reflectance && reflectance.byteLength !== bytes) fail(`${reflectance.byteLength} bytes of reflectance for ${u.width}x${u.height}`);
  const o = u.order;
  if (o) {
    if (![o.tile, o.layer, ...(o.tiles ?? [])].every(Number.isFinite)) fail("its draw order's tile or layer is not a number");
    if (o.anchor && !finite(o.anchor)) fail(`its draw order's anchor is not a point within ${MAX_COORDINATE_M} m of the origin`);
  }
}

export interface CacheOptions {
  /** Crossfade length for a replaced impostor; 0 replaces at once. */
  fadeMs?: number;
}

export class ImpostorCache {
  private readonly byId = new Map<number, ImpostorEntry>();
  /** Entries with an outgoing layer, so advance() does not walk the whole cache. */
  private readonly fadingIds = new Set<number>();
  /** Held entries, not drawn until revealed. */
  private readonly heldById = new Map<number, ImpostorEntry>();
  /** Revealed entries fading in, with the time they were revealed. */
  private readonly fadingIn = new Map<number, number>();
  /** Entries a swap retired, drawn fading out under what replaced them. */
  private departing: Array<{ entry: ImpostorEntry; startMs: number }> = [];
  private changeCount = 0;
  /** Where every ground patch's vertices are measured from (see makeEntry). */
  private groundOrigin?: V3;
  fadeMs: number;

  constructor(
    private readonly makeMaterial: (
      texture: THREE.Texture,
      kind: LayerKind,
      reflectance?: THREE.Texture,
      detailCell?: readonly [number, number],
    ) => THREE.Material,
    options: CacheOptions = {},
  ) {
    this.fadeMs = Math.max(0, options.fadeMs ?? DEFAULT_FADE_MS);
  }

  get size(): number {
    return this.byId.size;
  }

  /** Counts every change to what entries() gives or how it is weighted: equal counts draw the same frame from the same pose. */
  get changes(): number {
    return this.changeCount;
  }

  /** Crossfades still running: replacements, and both sides of swaps. */
  get fading(): number {
    return this.fadingIds.size + this.fadingIn.size + this.departing.length;
  }

  get(objectId: number): ImpostorEntry | undefined {
    return this.byId.get(objectId);
  }

  /** Entries received held and not yet revealed. */
  get held(): number {
    return this.heldById.size;
  }

  /** What to draw: every shown entry, and those a swap retired while they fade out. */
  *entries(): IterableIterator<ImpostorEntry> {
    yield* this.byId.values();
    for (const d of this.departing) yield d.entry;
  }

  /**
   * Adds or replaces an impostor. A replacement at time `nowMs` starts a
   * crossfade from the image on screen; if that image was itself still fading
   * in, the older one it was covering is dropped at once (a third image in
   * flight is rare and would only stack more layers).
   */
  put(update: ImpostorUpdateLike, pixels: ArrayBuffer, nowMs = 0, reflectancePixels?: ArrayBuffer): PutResult {
    checkUpdate(update, pixels, reflectancePixels);
    const shown = this.byId.get(update.objectId);
    const waiting = this.heldById.get(update.objectId);
    if ((shown && shown.generation >= update.generation) || (waiting && waiting.generation >= update.generation)) return "dropped";
    this.changeCount++;
    if (update.held) {
      if (waiting) ImpostorCache.dispose(waiting);
      this.heldById.set(update.objectId, this.makeEntry(update, pixels, reflectancePixels));
      return "held";
    }
    if (waiting) {
      this.heldById.delete(update.objectId);
      ImpostorCache.dispose(waiting);
    }
    return this.show(this.makeEntry(update, pixels, reflectancePixels), nowMs);
  }

  /**
   * One atomic change: the held entries named in `reveal` are shown and the
   * objects in `retire` removed, both from the next frame drawn on. With
   * fading on, the two sides crossfade as a replacement does (fadeWeights):
   * the revealed ones ramp up over the retired ones, which then ramp down.
   * Returns how many of each there were.
   */
  swap(reveal: Iterable<number>, retire: Iterable<number>, nowMs = 0): { revealed: number; retired: number } {
    this.changeCount++;
    let retired = 0;
    if (this.fadeMs > 0) {
      for (const id of retire) {
        this.dropHeld(id);
        const e = this.byId.get(id);
        if (!e) continue;
        this.forget(id);
        if (e.outgoing) ImpostorCache.dispose(e.outgoing.layer);
        e.outgoing = undefined;
        e.weight = 1;
        this.departing.push({ entry: e, startMs: nowMs });
        retired++;
      }
    } else {
      retired = this.retire(retire);
    }
    let revealed = 0;
    for (const id of reveal) {
      const e = this.heldById.get(id);
      if (!e) continue;
      this.heldById.delete(id);
      const r = this.show(e, nowMs);
      if (r === "dropped") continue;
      revealed++;
      if (r === "added" && this.fadeMs > 0) {
        e.weight = fadeWeights(0).incoming;
        this.fadingIn.set(id, nowMs);
      }
    }
    return { revealed, retired };
  }

  private dropHeld(id: number): void {
    const waiting = this.heldById.get(id);
    if (!waiting) return;
    this.heldById.delete(id);
    ImpostorCache.dispose(waiting);
  }

  /** Takes `id` out of the shown entries and their fades (disposing nothing). */
  private forget(id: number): void {
    this.byId.delete(id);
    this.fadingIds.delete(id);
    this.fadingIn.delete(id);
  }

  private makeEntry(update: ImpostorUpdateLike, pixels: ArrayBuffer, reflectancePixels?: ArrayBuffer): ImpostorEntry {
    const texture = makeImpostorTexture(pixels, update.width, update.height);
    const reflectance = reflectancePixels ? makeImpostorTexture(reflectancePixels, update.width, update.height) : undefined;
    // Vertices are kept relative to an origin near them and the mesh placed
    // there: three.js forms the model-view matrix in double, so a quad
    // 50 km from the scene's origin is as steady at arm's length as one at
    // the origin (float32 scene coordinates there are 4 mm apart). A quad's
    // is its first corner. Ground patches share one, the first patch's:
    // a tile's patch and the detail blocks over it are the same surface,
    // drawn with a depth test that lets the later one win only where both
    // give the very same depth, which takes the same transform.
    const first = update.corners[0] ?? ORIGIN;
    const origin = update.drape ? (this.groundOrigin ??= { x: first.x, y: first.y, z: 0 }) : first;
    const geometry = update.drape ? makeDrapeGeometry(update.drape, update.corners, origin) : makeQuadGeometry(update.corners, origin);
    const material = update.drape
      ? this.makeMaterial(texture, "ground", reflectance, detailOrigin(update.corners))
      : this.makeMaterial(texture, "quad", reflectance);
    const quad = new THREE.Mesh(geometry, material);
    quad.frustumCulled = false;
    quad.position.set(origin.x, origin.y, origin.z);
    quad.updateMatrix();
    quad.matrixAutoUpdate = false;
    quad.name = `${update.drape ? "ground patch" : "impostor"} ${update.objectId}`;
    const o = update.order;
    return {
      objectId: update.objectId,
      generation: update.generation,
      texture,
      reflectance,
      quad,
      bounds: geometry.boundingBox!.clone().translate(quad.position),
      drape: update.drape ? { grid: update.drape, corners: update.corners } : undefined,
      order: {
        tile: o?.tile ?? 0,
        layer: o?.layer ?? 0,
        anchor: o?.anchor ? { x: o.anchor.x, y: o.anchor.y, z: o.anchor.z } : undefined,
        tiles: o?.tiles ? Array.from(o.tiles) : undefined,
      },
      viewpointSeq: update.viewpointSeq ?? 0n,
      weight: 1,
      outgoingWeight: 0,
    };
  }

  /** Draws `entry` from now on, crossfading from the image it replaces. */
  private show(entry: ImpostorEntry, nowMs: number): PutResult {
    const old = this.byId.get(entry.objectId);
    if (old && old.generation >= entry.generation) {
      ImpostorCache.dispose(entry);
      return "dropped";
    }
    let outgoing: FadingLayer | undefined;
    if (old) {
      if (old.outgoing) ImpostorCache.dispose(old.outgoing.layer);
      if (this.fadeMs > 0) {
        outgoing = {
          layer: {
            generation: old.generation,
            texture: old.texture,
            reflectance: old.reflectance,
            quad: old.quad,
            bounds: old.bounds,
            drape: old.drape,
          },
          startMs: nowMs,
        };
      } else {
        ImpostorCache.dispose(old);
      }
    }
    const w = outgoing ? fadeWeights(0) : { outgoing: 0, incoming: 1 };
    entry.outgoing = outgoing;
    entry.weight = w.incoming;
    entry.outgoingWeight = w.outgoing;
    this.byId.set(entry.objectId, entry);
    if (outgoing) this.fadingIds.add(entry.objectId);
    else this.fadingIds.delete(entry.objectId);
    return old ? "replaced" : "added";
  }

  /**
   * Sets every running fade's weights for time `nowMs` and ends (disposing the
   * outgoing image of) those that are done. Call once per frame before drawing.
   * Returns how many fades are still running.
   */
  advance(nowMs: number): number {
    if (this.fading > 0) this.changeCount++;
    for (const id of this.fadingIds) {
      const e = this.byId.get(id);
      if (!e?.outgoing) {
        this.fadingIds.delete(id);
        continue;
      }
      const s = this.fadeMs > 0 ? (nowMs - e.outgoing.startMs) / this.fadeMs : 1;
      if (s >= 1) {
        ImpostorCache.dispose(e.outgoing.layer);
        e.outgoing = undefined;
        e.weight = 1;
        e.outgoingWeight = 0;
        this.fadingIds.delete(id);
      } else {
        const w = fadeWeights(s);
        e.weight = w.incoming;
        e.outgoingWeight = w.outgoing;
      }
    }
    const progress = (startMs: number) => (this.fadeMs > 0 ? (nowMs - startMs) / this.fadeMs : 1);
    for (const [id, startMs] of this.fadingIn) {
      const e = this.byId.get(id);
      const s = progress(startMs);
      // A replacement since has its own crossfade.
      if (!e || e.outgoing || s >= 1) {
        if (e && !e.outgoing) e.weight = 1;
        this.fadingIn.delete(id);
      } else {
        e.weight = fadeWeights(s).incoming;
      }
    }
    this.departing = this.departing.filter((d) => {
      const s = progress(d.startMs);
      if (s >= 1) {
        ImpostorCache.dispose(d.entry);
        return false;
      }
      d.entry.weight = fadeWeights(s).outgoing;
      return true;
    });
    return this.fading;
  }

  /** Removes the named objects, shown or held; returns how many were shown. */
  retire(objectIds: Iterable<number>): number {
    this.changeCount++;
    let n = 0;
    for (const id of objectIds) {
      this.dropHeld(id);
      const e = this.byId.get(id);
      if (!e) continue;
      this.forget(id);
      if (e.outgoing) ImpostorCache.dispose(e.outgoing.layer);
      ImpostorCache.dispose(e);
      n++;
    }
    return n;
  }

  clear(): void {
    this.changeCount++;
    for (const e of this.heldById.values()) ImpostorCache.dispose(e);
    this.heldById.clear();
    for (const e of this.byId.values()) {
      if (e.outgoing) ImpostorCache.dispose(e.outgoing.layer);
      ImpostorCache.dispose(e);
    }
    for (const d of this.departing) ImpostorCache.dispose(d.entry);
    this.departing = [];
    this.byId.clear();
    this.fadingIds.clear();
    this.fadingIn.clear();
  }

  private static dispose(e: ImpostorLayer): void {
    e.quad.removeFromParent();
    e.texture.dispose();
    e.reflectance?.dispose();
    e.quad.geometry.dispose();
    const m = e.quad.material;
    (Array.isArray(m) ? m : [m]).forEach((x) => x.dispose());
  }
}
