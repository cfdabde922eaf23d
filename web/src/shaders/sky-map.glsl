precision highp float;
precision highp int;
precision highp sampler2D;
uniform sampler2D uSkyMap;
uniform vec2 uMapSize;
const float PI = 3.141592653589793;
vec3 texel(int i, int j) {
  return texelFetch(uSkyMap, ivec2(i, j), 0).rgb;
}
vec3 skyMap(vec3 d) {
  float w = uMapSize.x;
  float h = uMapSize.y;
  float u = atan(d.y, d.x) / (2.0 * PI);
  u -= floor(u);
  float s = u * w - 0.5;
  float t = clamp(sqrt(asin(clamp(d.z, 0.0, 1.0)) / (0.5 * PI)) * h - 0.5, 0.0, h - 1.0);
  float fs = floor(s);
  float ft = floor(t);
  float fx = s - fs;
  float fy = t - ft;
  int iw = int(w);
  int ih = int(h);
  int i0 = int(mod(fs, w));
  int i1 = (i0 + 1) % iw;
  int j0 = min(int(ft), ih - 1);
  int j1 = min(j0 + 1, ih - 1);
  return mix(mix(texel(i0, j0), texel(i1, j0), fx), mix(texel(i0, j1), texel(i1, j1), fx), fy);
}
