// The texture averaged over a pixel's footprint: seen at a grazing angle a
// pixel spans many texels along the view and a fraction of one across it,
// and the mip level of the longer side (a trilinear tap's) would blur the
// ground across the view as much as along it. Instead FOOTPRINT_TAPS
// trilinear taps spread evenly along the longer side, over its excess over
// the shorter, each at the level of the shorter side or of one tap's share
// of the spread, whichever is coarser: anisotropic filtering, by hand so
// that every GPU computes the same, and continuous in the footprint (a
// square one gives the trilinear tap). The native bench's compositor
// computes the same (bench/src/shaders/compositor.wgsl, footprint_sample).
const int FOOTPRINT_TAPS = 8;
vec4 footprintSample(sampler2D t, vec2 uv) {
  vec2 size = vec2(textureSize(t, 0));
  vec2 dx = dFdx(uv);
  vec2 dy = dFdy(uv);
  float lx = length(dx * size);
  float ly = length(dy * size);
  float longSide = max(lx, ly);
  float shortSide = min(lx, ly);
  // The spread along the longer side, in uv.
  vec2 major = (lx >= ly ? dx : dy) * ((longSide - shortSide) / max(longSide, 1e-12));
  float lod = max(log2(max(shortSide, (longSide - shortSide) / float(FOOTPRINT_TAPS))), 0.0);
  vec4 sum = vec4(0.0);
  for (int k = 0; k < FOOTPRINT_TAPS; k++) {
    float s = (float(k) + 0.5) / float(FOOTPRINT_TAPS) - 0.5;
    sum += textureLod(t, uv + major * s, lod);
  }
  return sum / float(FOOTPRINT_TAPS);
}
