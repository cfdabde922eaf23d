// Appendix A.2 measured through WebGL2, as the native bench
// (bench/src/gpu/native.rs) measures it through wgpu: right triangles of
// each side, target-filling triangles in each pixel mode, and texture
// uploads each followed by a draw that samples the texture (ANGLE defers an
// upload until the texture is drawn). Everything draws into a 1024 px
// framebuffer; `gl.readPixels` of one pixel is the point where the GPU has
// finished. The result is the JSON `trompe bench gpu --browser` fits
// (bench/src/gpu/samples.rs).
import { rightTriangles, type Mesh } from "./mesh";

export const TARGET = 1024;
/** Side of the texture the textured modes repeat across the target. */
const PATTERN = 256;
/** Side of the quad each uploaded texture is drawn on. */
const UPLOAD_QUAD = 8;
/** Most instances of one mesh in one draw. */
const MAX_INSTANCES = 1 << 16;
/**
 * Fewest and most textures uploaded in one run: enough small ones that a
 * run outlasts the timer's resolution (100 us in a page).
 */
const UPLOADS = [16, 4096];

export type PixelMode = "plain" | "textured" | "blended" | "textured_blended";
const MODES: PixelMode[] = ["plain", "textured", "blended", "textured_blended"];

export interface Draw {
  side_px: number;
  triangles: number;
  seconds: number[];
}

export interface Measurements {
  key: string;
  device: string;
  api: string;
  target_px: number;
  triangles: Draw[];
  pixels: (Draw & { mode: PixelMode })[];
  uploads: { size_px: number; mipmaps: boolean; textures: number; seconds: number[] }[];
}

/** What to measure, and for how long: the native bench's `Plan::new`. */
export interface Plan {
  sides: number[];
  runs: number;
  drawS: number;
  uploadSizes: number[];
  uploadBytes: number;
}

export function plan(quick: boolean): Plan {
  const steps = quick ? 1 : 4;
  const sides = [...new Set(Array.from({ length: 8 * steps + 1 }, (_, k) => Math.round(2 ** (k / steps))))];
  return {
    sides,
    runs: quick ? 5 : 9,
    drawS: quick ? 0.015 : 0.06,
    uploadSizes: [16, 32, 64, 128, 256],
    uploadBytes: quick ? 16 << 20 : 32 << 20,
  };
}

const VERTEX = `#version 300 es
layout(location = 0) in vec2 pixel;
uniform vec2 size;
out vec2 uv;
void main() {
  uv = pixel / ${PATTERN.toFixed(1)};
  gl_Position = vec4(pixel / size * vec2(2.0, -2.0) + vec2(-1.0, 1.0), 0.0, 1.0);
}`;
const PLAIN = `#version 300 es
precision mediump float;
out vec4 color;
void main() { color = vec4(0.4, 0.2, 0.2, 0.6); }`;
const TEXTURED = `#version 300 es
precision mediump float;
uniform sampler2D image;
in vec2 uv;
out vec4 color;
void main() { color = texture(image, uv); }`;

interface GlMesh {
  vao: WebGLVertexArrayObject;
  buffers: WebGLBuffer[];
  indexCount: number;
  triangles: number;
}

const median = (xs: number[]) => {
  const v = [...xs].sort((a, b) => a - b);
  const n = v.length;
  return n % 2 ? v[(n - 1) / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
};

/** Lets the page breathe between measurements. */
const yieldToPage = () => new Promise((resolve) => setTimeout(resolve, 0));

export class Bench {
  private readonly gl: WebGL2RenderingContext;
  private readonly programs: Map<PixelMode, WebGLProgram>;
  private readonly pattern: WebGLTexture;
  private readonly pixel = new Uint8Array(4);

  constructor(canvas: HTMLCanvasElement | OffscreenCanvas) {
    const gl = canvas.getContext("webgl2", { antialias: false, depth: false, stencil: false, powerPreference: "high-performance" });
    if (!gl) throw new Error("this browser gives no WebGL2 context");
    this.gl = gl as WebGL2RenderingContext;
    const fbo = this.gl.createFramebuffer();
    const rb = this.gl.createRenderbuffer();
    this.gl.bindRenderbuffer(this.gl.RENDERBUFFER, rb);
    this.gl.renderbufferStorage(this.gl.RENDERBUFFER, this.gl.RGBA8, TARGET, TARGET);
    this.gl.bindFramebuffer(this.gl.FRAMEBUFFER, fbo);
    this.gl.framebufferRenderbuffer(this.gl.FRAMEBUFFER, this.gl.COLOR_ATTACHMENT0, this.gl.RENDERBUFFER, rb);
    this.gl.viewport(0, 0, TARGET, TARGET);
    this.gl.clearColor(0, 0, 0, 0);
    this.gl.blendFunc(this.gl.ONE, this.gl.ONE_MINUS_SRC_ALPHA);
    const plain = this.program(PLAIN);
    const textured = this.program(TEXTURED);
    this.programs = new Map([
      ["plain", plain],
      ["textured", textured],
      ["blended", plain],
      ["textured_blended", textured],
    ]);
    this.pattern = this.texture(PATTERN, 1);
    this.gl.texSubImage2D(this.gl.TEXTURE_2D, 0, 0, 0, PATTERN, PATTERN, this.gl.RGBA, this.gl.UNSIGNED_BYTE, texels(PATTERN));
    this.gl.texParameteri(this.gl.TEXTURE_2D, this.gl.TEXTURE_WRAP_S, this.gl.REPEAT);
    this.gl.texParameteri(this.gl.TEXTURE_2D, this.gl.TEXTURE_WRAP_T, this.gl.REPEAT);
  }

  /** The renderer WebGL reports (unmasked where the browser allows). */
  renderer(): string {
    const gl = this.gl;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    return String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  }

  async measure(p: Plan, progress: (what: string) => void = () => {}): Promise<Measurements> {
    const baseline = await this.baseline(p.runs);
    const triangles: Draw[] = [];
    for (const side of p.sides) {
      progress(`triangles ${side} px`);
      triangles.push(await this.draw(p, baseline, side, "plain"));
    }
    const pixels: Measurements["pixels"] = [];
    for (const mode of MODES) {
      progress(`pixels ${mode}`);
      pixels.push({ mode, ...(await this.draw(p, baseline, TARGET, mode)) });
    }
    const uploads: Measurements["uploads"] = [];
    for (const mipmaps of [false, true]) {
      for (const size of p.uploadSizes) {
        progress(`uploads ${size} px${mipmaps ? " mipmapped" : ""}`);
        uploads.push(await this.upload(p, size, mipmaps));
      }
    }
    return { key: "webgl2", device: "webgl2 (browser)", api: `WebGL2, ${this.renderer()}`, target_px: TARGET, triangles, pixels, uploads };
  }

  /**
   * The fixed cost of a timed run (the finish and readback with nothing
   * drawn): the fastest of several, since a busy machine only ever adds
   * time. A median taken while the machine was busy could exceed a later
   * draw's whole run and give it negative seconds.
   */
  private async baseline(runs: number): Promise<number> {
    this.timed(() => {});
    const times = [];
    for (let k = 0; k < 2 * runs; k++) times.push(this.timed(() => {}));
    return Math.min(...times);
  }

  /** Right triangles of `side` in `mode`, grown to about `p.drawS` of work. */
  private async draw(p: Plan, baseline: number, side: number, mode: PixelMode): Promise<Draw> {
    const mesh = this.mesh(rightTriangles(side, TARGET));
    const run = (instances: number) => this.timed(() => this.record(mesh, mode, instances)) - baseline;
    let instances = 1;
    for (;;) {
      // The fastest of three: a busy machine only ever adds time, and one
      // slow run must not stop the growth early.
      const fastest = Math.min(run(instances), run(instances), run(instances));
      const grow = p.drawS / Math.max(fastest, p.drawS / 64);
      if (grow < 2 || instances === MAX_INSTANCES) {
        instances = Math.min(MAX_INSTANCES, Math.max(1, Math.ceil(instances * grow)));
        break;
      }
      instances = Math.min(MAX_INSTANCES, Math.floor(instances * Math.min(grow, 64)));
      await yieldToPage();
    }
    const measure = async () => {
      const seconds = [];
      for (let k = 0; k < p.runs; k++) {
        seconds.push(run(instances));
        await yieldToPage();
      }
      return seconds;
    };
    let seconds = await measure();
    // A growth cut short by a busy spell leaves runs so short that the
    // baseline's noise outweighs them (their median can even fall below
    // zero): grow them until the median is a good part of the target.
    for (let tries = 0; median(seconds) < p.drawS / 4 && instances < MAX_INSTANCES && tries < 4; tries++) {
      instances = Math.min(MAX_INSTANCES, 4 * instances);
      seconds = await measure();
    }
    this.dispose(mesh);
    return { side_px: side, triangles: mesh.triangles * instances, seconds };
  }

  /**
   * `count` distinct textures of `size` uploaded (and mipmapped) and each
   * drawn once, less the median of the same draws of textures already there.
   */
  private async upload(p: Plan, size: number, mipmaps: boolean): Promise<Measurements["uploads"][number]> {
    const gl = this.gl;
    const count = Math.min(UPLOADS[1], Math.max(UPLOADS[0], Math.floor(p.uploadBytes / (4 * size * size))));
    const levels = mipmaps ? Math.log2(size) + 1 : 1;
    const textures = Array.from({ length: count }, () => this.texture(size, levels));
    const data = texels(size);
    const quad = this.mesh(rightTriangles(UPLOAD_QUAD, TARGET));
    const drawAll = () => {
      this.bind(quad, "textured");
      for (const t of textures) {
        gl.bindTexture(gl.TEXTURE_2D, t);
        gl.drawElements(gl.TRIANGLES, 6, gl.UNSIGNED_INT, 0);
      }
    };
    const uploadAll = () => {
      for (const t of textures) {
        gl.bindTexture(gl.TEXTURE_2D, t);
        gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, size, size, gl.RGBA, gl.UNSIGNED_BYTE, data);
        if (mipmaps) gl.generateMipmap(gl.TEXTURE_2D);
      }
      drawAll();
    };
    // The draws alone first, then the uploads: an upload run leaves work
    // behind (staging memory to free) that the next run pays for, so runs
    // of one kind follow each other.
    this.timed(drawAll);
    const drawn = [];
    for (let k = 0; k < p.runs; k++) drawn.push(this.timed(drawAll));
    const baseline = median(drawn);
    this.timed(uploadAll);
    const seconds = [];
    for (let k = 0; k < p.runs; k++) {
      seconds.push(this.timed(uploadAll) - baseline);
      await yieldToPage();
    }
    for (const t of textures) gl.deleteTexture(t);
    this.dispose(quad);
    return { size_px: size, mipmaps, textures: count, seconds };
  }

  /** Seconds from a clear through `record` until one pixel reads back. */
  private timed(record: () => void): number {
    const gl = this.gl;
    const t0 = performance.now();
    gl.clear(gl.COLOR_BUFFER_BIT);
    record();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, this.pixel);
    return (performance.now() - t0) / 1000;
  }

  private bind(mesh: GlMesh, mode: PixelMode) {
    const gl = this.gl;
    const program = this.programs.get(mode)!;
    gl.useProgram(program);
    gl.uniform2f(gl.getUniformLocation(program, "size"), TARGET, TARGET);
    if (mode === "blended" || mode === "textured_blended") gl.enable(gl.BLEND);
    else gl.disable(gl.BLEND);
    gl.bindTexture(gl.TEXTURE_2D, this.pattern);
    gl.bindVertexArray(mesh.vao);
  }

  private record(mesh: GlMesh, mode: PixelMode, instances: number) {
    this.bind(mesh, mode);
    this.gl.drawElementsInstanced(this.gl.TRIANGLES, mesh.indexCount, this.gl.UNSIGNED_INT, 0, instances);
  }

  private program(fragment: string): WebGLProgram {
    const gl = this.gl;
    const program = gl.createProgram()!;
    for (const [type, source] of [
      [gl.VERTEX_SHADER, VERTEX],
      [gl.FRAGMENT_SHADER, fragment],
    ] as const) {
      const shader = gl.createShader(type)!;
      gl.shaderSource(shader, source);
      gl.compileShader(shader);
      if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(shader)}`);
      gl.attachShader(program, shader);
    }
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(program)}`);
    return program;
  }

  private mesh(m: Mesh): GlMesh {
    const gl = this.gl;
    const vao = gl.createVertexArray()!;
    const buffers = [gl.createBuffer()!, gl.createBuffer()!];
    gl.bindVertexArray(vao);
    gl.bindBuffer(gl.ARRAY_BUFFER, buffers[0]);
    gl.bufferData(gl.ARRAY_BUFFER, m.vertices, gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 8, 0);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, buffers[1]);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, m.indices, gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    return { vao, buffers, indexCount: m.indices.length, triangles: m.triangles };
  }

  private dispose(mesh: GlMesh) {
    this.gl.deleteVertexArray(mesh.vao);
    for (const b of mesh.buffers) this.gl.deleteBuffer(b);
  }

  /** An RGBA8 texture of `levels` mip levels, filtered linearly. */
  private texture(size: number, levels: number): WebGLTexture {
    const gl = this.gl;
    const t = gl.createTexture()!;
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texStorage2D(gl.TEXTURE_2D, levels, gl.RGBA8, size, size);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, levels > 1 ? gl.LINEAR_MIPMAP_LINEAR : gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    return t;
  }
}

/** The native bench's premultiplied pattern: alpha 1/4 to 1 across a row. */
function texels(size: number): Uint8Array {
  const out = new Uint8Array(4 * size * size);
  for (let k = 0; k < size * size; k++) {
    const x = k % size;
    const y = Math.floor(k / size);
    const a = 64 + Math.floor((x * 191) / Math.max(size, 2));
    const premul = (c: number) => Math.floor(((c % 256) * a) / 255);
    out.set([premul(x * 7), premul(y * 5), premul(x ^ y), a], 4 * k);
  }
  return out;
}
