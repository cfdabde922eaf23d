uniform sampler2D map;
uniform sampler2D uReflectance;
uniform float uOpacity;
uniform float uGlassF0;
in vec2 vUv;
in vec3 vFromEye;
out vec4 fragColor;
void main() {
  vec4 c = texture(map, vUv);
  vec4 r = texture(uReflectance, vUv);
  if (r.r > 0.0 && uGlassF0 > 0.0) {
    vec3 n = normalize(r.gba / r.r * 2.0 - 1.0);
    vec3 d = normalize(vFromEye);
    float f = uGlassF0 + (1.0 - uGlassF0) * pow(1.0 - clamp(-dot(d, n), 0.0, 1.0), 5.0);
    c.rgb += r.r * f * skyMap(d - 2.0 * dot(d, n) * n);
  }
  fragColor = c * uOpacity;
}
