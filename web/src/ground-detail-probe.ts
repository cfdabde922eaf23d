// Runs GROUND_DETAIL_GLSL itself on this browser's GPU at given points, for
// the end-to-end check against the golden vectors (e2e/frame.spec.ts): one
// pixel per sample, the detail factor written as a 16-bit fraction of 2 over
// two 8-bit channels and read back.
import { GROUND_DETAIL_GLSL } from "./ground-detail";

export interface DetailSample {
  kind: number;
  cell: [number, number];
  local: [number, number];
  footprint: number;
}

const VERTEX = `#version 300 es
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2)) * 2.0 - 1.0;
  gl_Position = vec4(p, 0.0, 1.0);
}`;

const FRAGMENT = `#version 300 es
precision highp float;
precision highp int;
${GROUND_DETAIL_GLSL}
uniform uint uKind;
uniform ivec2 uCell;
uniform vec2 uLocal;
uniform float uFootprint;
out vec4 fragColor;
void main() {
  float v = floor(clamp(groundDetail(uKind, uvec2(uCell), uLocal, uFootprint) * 0.5, 0.0, 1.0) * 65535.0 + 0.5);
  float hi = floor(v / 256.0);
  fragColor = vec4(hi / 255.0, (v - hi * 256.0) / 255.0, 0.0, 1.0);
}`;

function compile(gl: WebGL2RenderingContext, type: number, source: string): WebGLShader {
  const s = gl.createShader(type)!;
  gl.shaderSource(s, source);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`ground detail shader: ${gl.getShaderInfoLog(s)}`);
  return s;
}

/** The GLSL detail factor at each sample, to 2 / 65535. */
export function evalGroundDetailGlsl(samples: readonly DetailSample[]): number[] {
  const canvas = document.createElement("canvas");
  canvas.width = Math.max(1, samples.length);
  canvas.height = 1;
  const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true });
  if (!gl) throw new Error("no WebGL2 context for the ground detail probe");
  const program = gl.createProgram()!;
  gl.attachShader(program, compile(gl, gl.VERTEX_SHADER, VERTEX));
  gl.attachShader(program, compile(gl, gl.FRAGMENT_SHADER, FRAGMENT));
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(`ground detail program: ${gl.getProgramInfoLog(program)}`);
  gl.useProgram(program);
  const at = (name: string) => gl.getUniformLocation(program, name);
  const [kind, cell, local, footprint] = ["uKind", "uCell", "uLocal", "uFootprint"].map(at);
  gl.enable(gl.SCISSOR_TEST);
  samples.forEach((s, k) => {
    gl.viewport(k, 0, 1, 1);
    gl.scissor(k, 0, 1, 1);
    gl.uniform1ui(kind, s.kind);
    gl.uniform2i(cell, s.cell[0] | 0, s.cell[1] | 0);
    gl.uniform2f(local, s.local[0], s.local[1]);
    gl.uniform1f(footprint, s.footprint);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  });
  const px = new Uint8Array(4 * canvas.width);
  gl.readPixels(0, 0, canvas.width, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return samples.map((_, k) => ((px[4 * k] * 256 + px[4 * k + 1]) / 65535) * 2);
}
