struct Sky {
  forward: vec4<f32>,
  right: vec4<f32>,
  up: vec4<f32>,
  sun: vec4<f32>,        // xyz towards the sun, w = cos of its radius
  sun_color: vec4<f32>,  // rgb, w = 1 when the disk shows
  view: vec4<f32>,       // viewport w, h, tan(fov_y / 2), aspect
  glass: vec4<f32>,      // x = Fresnel reflectance of glass at normal incidence
};
@group(0) @binding(0) var<uniform> sky: Sky;
@group(0) @binding(1) var sky_map: texture_2d<f32>;

@vertex
fn sky_vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
  let p = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
  return vec4<f32>(p, 0.0, 1.0);
}

fn texel(i: i32, j: i32) -> vec3<f32> {
  return textureLoad(sky_map, vec2<i32>(i, j), 0).rgb;
}

// SKY_MAPPING_AZIMUTH_SQRT_ELEVATION, bilinear by hand as the browser's
// shader and cluster/core/src/sky/map.rs do.
fn sky_lookup(d: vec3<f32>) -> vec3<f32> {
  let size = vec2<f32>(textureDimensions(sky_map));
  let w = size.x;
  let h = size.y;
  let PI = 3.141592653589793;
  var u = atan2(d.y, d.x) / (2.0 * PI);
  u = u - floor(u);
  let s = u * w - 0.5;
  let t = clamp(sqrt(asin(clamp(d.z, 0.0, 1.0)) / (0.5 * PI)) * h - 0.5, 0.0, h - 1.0);
  let fs = floor(s);
  let ft = floor(t);
  let fx = s - fs;
  let fy = t - ft;
  let iw = i32(w);
  let ih = i32(h);
  let i0 = i32(fs - w * floor(fs / w));
  let i1 = (i0 + 1) % iw;
  let j0 = min(i32(ft), ih - 1);
  let j1 = min(j0 + 1, ih - 1);
  return mix(mix(texel(i0, j0), texel(i1, j0), fx), mix(texel(i0, j1), texel(i1, j1), fx), fy);
}

@fragment
fn sky_fs(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
  // Pixel centre -> NDC (y up) -> view direction, as the Viewpoint defines it.
  let ndc = vec2<f32>(frag.x / sky.view.x * 2.0 - 1.0, 1.0 - frag.y / sky.view.y * 2.0);
  let d = normalize(sky.forward.xyz + (ndc.x * sky.view.z * sky.view.w) * sky.right.xyz + (ndc.y * sky.view.z) * sky.up.xyz);
  var c = sky_lookup(d);
  if (sky.sun_color.w > 0.5 && dot(d, sky.sun.xyz) >= sky.sun.w) {
    c = sky.sun_color.rgb;
  }
  // Alpha 0: what the quads blend over it leaves their coverage in alpha
  // (the bench's measure of holes); colour blends with the source's alpha only.
  return vec4<f32>(c, 0.0);
}

// The quads draw with the sky's group 0 (its uniform and map, for the
// reflection) and their own images in group 1.
@group(1) @binding(0) var image: texture_2d<f32>;
@group(1) @binding(1) var linear: sampler;
// Glass fraction g and g (n * 0.5 + 0.5) for its normal n, premultiplied
// like the image; all zero where the impostor shows no glass.
@group(1) @binding(2) var reflectance: texture_2d<f32>;

struct QuadOut {
  @builtin(position) clip: vec4<f32>,
  @location(0) uv: vec2<f32>,
  @location(1) opacity: f32,
  // The point on the quad less the eye, in scene axes.
  @location(2) from_eye: vec3<f32>,
  // Ground patches: the point's xy less its patch's detail origin, and that
  // origin's cell (cluster/core/src/ground_detail.rs).
  @location(3) ground: vec2<f32>,
  @location(4) @interpolate(flat) cell: vec2<u32>,
};

@vertex
fn quad_vs(
  @location(0) clip: vec4<f32>,
  @location(1) uv: vec2<f32>,
  @location(2) opacity: f32,
  @location(3) from_eye: vec3<f32>,
  @location(4) ground: vec2<f32>,
  @location(5) cell: vec2<u32>,
) -> QuadOut {
  return QuadOut(clip, uv, opacity, from_eye, ground, cell);
}

// REFLECTING_FRAGMENT in web/src/compositor.ts (QUAD_FRAGMENT where g is
// 0): the texel as is, already premultiplied and display-encoded, plus g
// times the sky map along the mirror direction of the view ray by
// Schlick's Fresnel term; the fade scales all four channels.
@fragment
fn quad_fs(v: QuadOut) -> @location(0) vec4<f32> {
  var c = textureSample(image, linear, v.uv);
  let r = textureSample(reflectance, linear, v.uv);
  let f0 = sky.glass.x;
  if (r.r > 0.0 && f0 > 0.0) {
    let n = normalize(r.gba / r.r * 2.0 - 1.0);
    let d = normalize(v.from_eye);
    let f = f0 + (1.0 - f0) * pow(1.0 - clamp(-dot(d, n), 0.0, 1.0), 5.0);
    c = vec4<f32>(c.rgb + r.r * f * sky_lookup(reflect(d, n)), c.a);
  }
  return c * v.opacity;
}

// The ground detail texture, as cluster/core/src/ground_detail.rs
// detail_from_origin computes it (and web/src/ground-detail.ts in GLSL);
// DETAIL_OCTAVES, (wavelength, amplitude, seed, cells per period) per
// octave, two per kind, is prepended from the Rust table.
fn lowbias32(x0: u32) -> u32 {
  var x = x0;
  x = x ^ (x >> 16u);
  x = x * 0x7feb352du;
  x = x ^ (x >> 15u);
  x = x * 0x846ca68bu;
  return x ^ (x >> 16u);
}

fn lattice(i: u32, j: u32, seed: u32) -> f32 {
  let h = lowbias32(i ^ lowbias32(j ^ lowbias32(seed)));
  return f32(h >> 8u) / 8388608.0 - 1.0;
}

fn quintic(t: f32) -> f32 {
  return t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
}

fn detail_fade(footprint: f32, wavelength: f32) -> f32 {
  let t = clamp((footprint / wavelength - 0.125) / (1.0 / 3.0 - 0.125), 0.0, 1.0);
  return 1.0 - t * t * (3.0 - 2.0 * t);
}

fn ground_detail(kind: u32, cell: vec2<u32>, local: vec2<f32>, footprint: f32) -> f32 {
  var d = 1.0;
  if (kind < 1u || kind > 3u) {
    return d;
  }
  for (var k = 0u; k < 2u; k = k + 1u) {
    let o = DETAIL_OCTAVES[(kind - 1u) * 2u + k];
    let w = detail_fade(footprint, o.x);
    if (w == 0.0) {
      continue;
    }
    let q = local / o.x;
    let c = floor(q);
    let m = u32(o.w);
    let seed = u32(o.z);
    let i = cell.x * m + u32(i32(c.x));
    let j = cell.y * m + u32(i32(c.y));
    let u = quintic(q.x - c.x);
    let v = quintic(q.y - c.y);
    let h00 = lattice(i, j, seed);
    let h10 = lattice(i + 1u, j, seed);
    let h01 = lattice(i, j + 1u, seed);
    let h11 = lattice(i + 1u, j + 1u, seed);
    let lo = h00 + u * (h10 - h00);
    let hi = h01 + u * (h11 - h01);
    d = d + o.y * w * (lo + v * (hi - lo));
  }
  return d;
}

fn srgb_decode(c: vec3<f32>) -> vec3<f32> {
  return select(pow((c + 0.055) / 1.055, vec3<f32>(2.4)), c / 12.92, c <= vec3<f32>(0.04045));
}

fn srgb_encode(l0: vec3<f32>) -> vec3<f32> {
  let l = clamp(l0, vec3<f32>(0.0), vec3<f32>(1.0));
  return select(1.055 * pow(l, vec3<f32>(1.0 / 2.4)) - 0.055, 12.92 * l, l <= vec3<f32>(0.0031308));
}

// Taps of [`footprint_sample`] along a footprint.
const FOOTPRINT_TAPS: i32 = 8;

// The texture `t` averaged over a pixel's footprint at `uv`: seen at a
// grazing angle a pixel spans many texels along the view and a fraction of
// one across it, and the mip level of the longer side (a trilinear tap's)
// would blur the ground across the view as much as along it. Instead
// FOOTPRINT_TAPS trilinear taps spread evenly along the longer side, over
// its excess over the shorter, each at the level of the shorter side or of
// one tap's share of the spread, whichever is coarser: anisotropic
// filtering, by hand so that every GPU computes the same, and continuous in
// the footprint (a square one gives the trilinear tap). The browser's is
// web/src/shaders/footprint.glsl.
fn footprint_sample(t: texture_2d<f32>, uv: vec2<f32>) -> vec4<f32> {
  let size = vec2<f32>(textureDimensions(t, 0));
  let dx = dpdx(uv);
  let dy = dpdy(uv);
  let lx = length(dx * size);
  let ly = length(dy * size);
  let long_side = max(lx, ly);
  let short_side = min(lx, ly);
  // The spread along the longer side, in uv.
  let major = select(dy, dx, lx >= ly) * ((long_side - short_side) / max(long_side, 1e-12));
  let lod = max(log2(max(short_side, (long_side - short_side) / f32(FOOTPRINT_TAPS))), 0.0);
  var sum = vec4<f32>(0.0);
  for (var k = 0; k < FOOTPRINT_TAPS; k = k + 1) {
    let s = (f32(k) + 0.5) / f32(FOOTPRINT_TAPS) - 0.5;
    sum += textureSampleLevel(t, linear, uv + major * s, lod);
  }
  return sum / f32(FOOTPRINT_TAPS);
}

// A draped ground patch: opaque, its alpha naming each texel's detail
// texture (255 - kind), which multiplies the texel's albedo, hence its
// linear radiance, at the pixel's footprint on the ground (distance over
// the focal length in pixels, as the renderer's). Water texels (alpha
// WATER_ALPHA, prepended) add the sky along the mirror direction about the
// vertical as glass does (web/src/shaders/ground.frag.glsl).
@fragment
fn ground_fs(v: QuadOut) -> @location(0) vec4<f32> {
  let c = footprint_sample(image, v.uv);
  let size = vec2<i32>(textureDimensions(image));
  let at = clamp(vec2<i32>(floor(v.uv * vec2<f32>(size))), vec2<i32>(0), size - 1);
  let alpha = round(textureLoad(image, at, 0).a * 255.0);
  let kind = u32(255.0 - alpha);
  let footprint = length(v.from_eye) * 2.0 * sky.view.z / sky.view.y;
  let d = ground_detail(kind, v.cell, v.ground, footprint);
  var rgb = srgb_encode(srgb_decode(c.rgb) * d);
  let f0 = sky.glass.x;
  if (alpha == WATER_ALPHA && f0 > 0.0) {
    let e = normalize(v.from_eye);
    let f = f0 + (1.0 - f0) * pow(1.0 - clamp(-e.z, 0.0, 1.0), 5.0);
    rgb = rgb + f * sky_lookup(vec3<f32>(e.xy, -e.z));
  }
  return vec4<f32>(rgb, 1.0) * v.opacity;
}
