// Golden wire vectors (proto/golden/vectors.json): each decodes, re-encodes
// to the same bytes, matches its stored canonical JSON, and the JSON parses
// back to the same bytes. The Rust bindings check the same file.
import { readFileSync } from "node:fs";
import { fromBinary, fromJson, toBinary, toJson, type DescMessage, type JsonValue } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import { ClientMessageSchema, ServerMessageSchema } from "./gen/trompe_pb";

interface Vector {
  name: string;
  type: string;
  hex: string;
  json: JsonValue;
}

const vectors: Vector[] = JSON.parse(readFileSync(new URL("../../proto/golden/vectors.json", import.meta.url), "utf8"));

const schemas: Record<string, DescMessage> = {
  [ClientMessageSchema.typeName]: ClientMessageSchema,
  [ServerMessageSchema.typeName]: ServerMessageSchema,
};

const fromHex = (h: string) => new Uint8Array(Buffer.from(h, "hex"));
const toHex = (b: Uint8Array) => Buffer.from(b).toString("hex");

describe("golden vectors", () => {
  it("covers both directions and every message kind", () => {
    const kinds = new Set(vectors.map((v) => Object.keys(v.json as object)[0]));
    expect([...kinds].sort()).toEqual(["challenge", "hello", "impostor", "retire", "sceneInfo", "stats", "swap", "viewpoint"]);
  });

  for (const v of vectors) {
    it(`${v.name}: binary and JSON round trips`, () => {
      const schema = schemas[v.type];
      expect(schema, `unknown type ${v.type}`).toBeDefined();
      const msg = fromBinary(schema, fromHex(v.hex));
      expect(toHex(toBinary(schema, msg))).toBe(v.hex);
      expect(toJson(schema, msg)).toEqual(v.json);
      expect(toHex(toBinary(schema, fromJson(schema, v.json)))).toBe(v.hex);
    });
  }
});
