// Writes proto/golden/vectors.json (`npm run golden`): fixed ClientMessage and
// ServerMessage values as hex and canonical JSON, which the TypeScript and Rust
// bindings both decode and re-encode in their tests. Commit the output.
import { writeFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import { deflateSync } from "node:zlib";
import { create, fromBinary, toBinary, toJson, type MessageInitShape } from "@bufbuild/protobuf";
import {
  ClientMessageSchema,
  Codec,
  Protocol,
  ServerMessageSchema,
  SkyMapping,
} from "../../web/src/gen/trompe_pb";

type ClientInit = MessageInitShape<typeof ClientMessageSchema>;
type ServerInit = MessageInitShape<typeof ServerMessageSchema>;

const U64_MAX = 18446744073709551615n;
const ABOVE_2_53 = 9007199254740993n; // 2^53 + 1: not representable as a double

// A 2x2 premultiplied RGBA impostor: opaque red, half-covered green, clear, white.
const texels = new Uint8Array([255, 0, 0, 255, 0, 128, 0, 128, 0, 0, 0, 0, 255, 255, 255, 255]);
// The same texels as lossy WebP, written by the gateway's codec (gateway/src/codec.rs
// `webp_encode`, lossy at quality 100; libwebp 1.x): its colour is the straight
// colour of `texels`, and its alpha plane is exact.
const texelsWebp = Buffer.from(
  "524946467c00000057454250565038580a00000010000000010000010000414c50480500000000ff8000ff00565038205000" +
    "00007002009d012a0200020000000025a00274ba01f801fa000332ac466000feffff497bffacffff6c3ffff3c101ff1e3fff" +
    "4e4909fd7c9b21c4006a427ffbe3fbf41b4cffbe40fffb7c1fcc19bfff6ec800",
  "hex",
);

const client: Array<[string, ClientInit]> = [
  [
    "hello",
    {
      body: {
        case: "hello",
        value: {
          protocolVersion: Protocol.VERSION,
          clientName: "trompe-web · Trompe-l'œil 眼 🎨",
          proof: Uint8Array.from({ length: 32 }, (_, i) => (i * 37 + 11) & 0xff),
        },
      },
    },
  ],
  ["hello_empty", { body: { case: "hello", value: {} } }],
  [
    "hello_unsupported_version",
    { body: { case: "hello", value: { protocolVersion: 999, clientName: "probe", proof: new Uint8Array([1]) } } },
  ],
  [
    "viewpoint",
    {
      body: {
        case: "viewpoint",
        value: {
          seq: ABOVE_2_53,
          position: { x: -312.625, y: 87.03125, z: 41.7 },
          forward: { x: 0.6123724356957945, y: -0.6123724356957946, z: -0.5 },
          up: { x: 0.35355339059327373, y: -0.3535533905932738, z: 0.8660254037844386 },
          fovYDeg: 60,
          width: 640,
          height: 480,
          clientTimeMs: 1734189123456.789,
          velocity: { x: -1.5, y: 0.25, z: 0 },
        },
      },
    },
  ],
  [
    "viewpoint_still",
    {
      body: {
        case: "viewpoint",
        value: {
          seq: U64_MAX,
          position: { x: 0, y: -1280, z: 1e-7 },
          forward: { x: 1, y: 0, z: 0 },
          up: { x: 0, y: 0, z: 1 },
          fovYDeg: 45.5,
          width: 1,
          height: 4096,
          clientTimeMs: 0.001,
          velocity: {},
        },
      },
    },
  ],
];

const server: Array<[string, ServerInit]> = [
  ["challenge", { body: { case: "challenge", value: { nonce: Uint8Array.from({ length: 32 }, (_, i) => 255 - i) } } }],
  [
    "scene_info",
    {
      body: {
        case: "sceneInfo",
        value: {
          sceneId: "campus-seed-1",
          name: "Synthetic campus — Zürich-Nord ⛰",
          origin: { x: 500000.25, y: 4649776.75, z: -12.5 },
          boundsMin: { x: -1280, y: -1280, z: -61.25 },
          boundsMax: { x: 1280, y: 1280, z: 88.5 },
          tiles: { minX: -1280, minY: -1280, tileSize: 160, nx: 16, ny: 16 },
          sunDirection: { x: -0.3, y: 0.4, z: 0.8660254037844386 },
          ground: {
            minX: -1280,
            minY: -1280,
            spacing: 1280,
            nx: 3,
            ny: 2,
            heights: [-12.5, 0, 3.25, 60.125, -0.1, 1.1],
          },
          initialViewpoint: {
            seq: 0n,
            position: { x: 0, y: -600, z: 120 },
            forward: { x: 0, y: 0.9396926207859084, z: -0.3420201433256687 },
            up: { x: 0, y: 0.3420201433256687, z: 0.9396926207859084 },
            fovYDeg: 60,
            width: 1024,
            height: 768,
          },
          objectCount: 1234,
          errorThresholdPx: 0.75,
          skyMap: {
            width: 4,
            height: 2,
            mapping: SkyMapping.AZIMUTH_SQRT_ELEVATION,
            // Row 0 (horizon) pale, row 1 (towards the zenith) deep blue.
            rgb: new Uint8Array([
              200, 210, 230, 190, 205, 228, 180, 200, 226, 170, 195, 224,
              60, 100, 200, 55, 95, 198, 50, 90, 196, 45, 85, 194,
            ]),
            sunRadiusDeg: 0.2665,
            sunColor: { r: 1, g: 0.95, b: 0.875 },
          },
        },
      },
    },
  ],
  [
    "impostor_zlib",
    {
      body: {
        case: "impostor",
        value: {
          objectId: 4242,
          generation: ABOVE_2_53,
          corners: [
            { x: -10.5, y: 20, z: 15.75 },
            { x: 10.5, y: 20, z: 15.75 },
            { x: 10.5, y: 20, z: -0.25 },
            { x: -10.5, y: 20, z: -0.25 },
          ],
          width: 2,
          height: 2,
          codec: Codec.ZLIB_RGBA,
          payload: deflateSync(texels, { level: 9 }),
          order: { tile: 137, layer: 1, anchor: { x: 0, y: 20, z: -0.25 } },
          viewpointSeq: 17n,
          renderMs: 3.125,
        },
      },
    },
  ],
  [
    "impostor_raw",
    {
      body: {
        case: "impostor",
        value: {
          objectId: 0,
          generation: 1n,
          corners: [
            { x: -1280, y: -1120, z: 0 },
            { x: -1120, y: -1120, z: 0 },
            { x: -1120, y: -1280, z: 0 },
            { x: -1280, y: -1280, z: 0 },
          ],
          width: 1,
          height: 1,
          codec: Codec.RAW_RGBA,
          payload: new Uint8Array([12, 34, 56, 255]),
          order: { tile: 0, layer: 0, anchor: { x: -1200, y: -1200, z: -3.5 } },
          viewpointSeq: U64_MAX,
          renderMs: 0.0625,
        },
      },
    },
  ],
  [
    "impostor_ground_patch",
    {
      body: {
        case: "impostor",
        value: {
          objectId: 119,
          generation: 9n,
          corners: [
            { x: -160, y: 0, z: 1.25 },
            { x: 0, y: 0, z: 0.5 },
            { x: 0, y: -160, z: -0.75 },
            { x: -160, y: -160, z: 0 },
          ],
          width: 1,
          height: 1,
          codec: Codec.RAW_RGBA,
          payload: new Uint8Array([40, 60, 20, 255]),
          order: { tile: 119, layer: 0, anchor: { x: -80, y: -80, z: 0.25 } },
          viewpointSeq: 3n,
          renderMs: 812.5,
          drape: { minX: -160, minY: -160, spacing: 160, nx: 2, ny: 2, heights: [0, -0.75, 1.25, 0.5] },
        },
      },
    },
  ],
  [
    "impostor_webp",
    {
      body: {
        case: "impostor",
        value: {
          objectId: 4243,
          generation: 3n,
          corners: [
            { x: -10.5, y: 20, z: 15.75 },
            { x: 10.5, y: 20, z: 15.75 },
            { x: 10.5, y: 20, z: -0.25 },
            { x: -10.5, y: 20, z: -0.25 },
          ],
          width: 2,
          height: 2,
          codec: Codec.WEBP_RGBA,
          payload: new Uint8Array(texelsWebp),
          order: { tile: 137, layer: 1, anchor: { x: 0, y: 20, z: -0.25 } },
          viewpointSeq: 18n,
          renderMs: 2.5,
          reflectance: deflateSync(texels, { level: 9 }),
          reflectanceCodec: Codec.ZLIB_RGBA,
        },
      },
    },
  ],
  ["impostor_held", { body: { case: "impostor", value: { objectId: 5001, generation: 2n, width: 1, height: 1, codec: Codec.RAW_RGBA, payload: new Uint8Array([0, 0, 0, 0]), held: true } } }],
  ["retire", { body: { case: "retire", value: { objectIds: [7, 0, 4294967295, 12] } } }],
  ["swap", { body: { case: "swap", value: { reveal: [5001, 5002, 4294967295], retire: [5000] } } }],
  [
    "stats",
    {
      body: {
        case: "stats",
        value: {
          viewpointSeq: ABOVE_2_53,
          jobsPending: 3,
          objectsVisible: 211,
          impostorsValid: 198,
          impostorsSent: 123456789012n,
          bytesSent: U64_MAX,
          jobsSuperseded: 42n,
          objectsCulled: 1n,
          objectsOccluded: 2n ** 40n + 3n,
        },
      },
    },
  ],
  ["stats_empty", { body: { case: "stats", value: {} } }],
];

const hex = (b: Uint8Array) => Buffer.from(b).toString("hex");

const vectors = [
  ...client.map(([name, init]) => {
    const bytes = toBinary(ClientMessageSchema, create(ClientMessageSchema, init));
    // JSON of the decoded message, so float fields read as their float32 values.
    const json = toJson(ClientMessageSchema, fromBinary(ClientMessageSchema, bytes));
    return { name, type: ClientMessageSchema.typeName, hex: hex(bytes), json };
  }),
  ...server.map(([name, init]) => {
    const bytes = toBinary(ServerMessageSchema, create(ServerMessageSchema, init));
    // JSON of the decoded message, so float fields read as their float32 values.
    const json = toJson(ServerMessageSchema, fromBinary(ServerMessageSchema, bytes));
    return { name, type: ServerMessageSchema.typeName, hex: hex(bytes), json };
  }),
];

const out = join(dirname(fileURLToPath(import.meta.url)), "vectors.json");
writeFileSync(out, JSON.stringify(vectors, null, 2) + "\n");
console.log(`wrote ${vectors.length} vectors to ${out}`);
