// A draped ground patch (nearfield.ts): opaque, its alpha naming each
// texel's detail texture (255 - kind), which multiplies the texel's albedo,
// hence its linear radiance, at the pixel's footprint on the ground: the
// distance over the focal length in pixels, as the renderer's. The detail
// functions (GROUND_DETAIL_GLSL, ground-detail.ts), the sky map
// (sky-map.glsl) and the footprint filter (footprint.glsl) are prepended,
// and WATER_ALPHA defined.
//
// Water texels (alpha WATER_ALPHA) have no detail, and mirror the sky about
// the vertical as window glass does (reflecting.frag.glsl: Schlick's term of
// uGlassF0, added in display space, as the renderer's reference frame adds
// it); uGlassF0 0 leaves reflections out.
uniform sampler2D map;
uniform float uOpacity;
// The patch's detail origin cell, and the view's radians per pixel.
uniform ivec2 uDetailCell;
uniform float uPixelAngle;
uniform float uGlassF0;
in vec2 vUv;
in vec2 vGround;
in vec3 vView;
in vec3 vFromEye;
out vec4 fragColor;
void main() {
  vec4 c = footprintSample(map, vUv);
  ivec2 size = textureSize(map, 0);
  ivec2 at = clamp(ivec2(floor(vUv * vec2(size))), ivec2(0), size - 1);
  float alpha = round(texelFetch(map, at, 0).a * 255.0);
  uint kind = uint(255.0 - alpha);
  float d = groundDetail(kind, uvec2(uDetailCell), vGround, length(vView) * uPixelAngle);
  vec3 rgb = srgbEncode(srgbDecode(c.rgb) * d);
  if (alpha == WATER_ALPHA && uGlassF0 > 0.0) {
    vec3 v = normalize(vFromEye);
    float f = uGlassF0 + (1.0 - uGlassF0) * pow(1.0 - clamp(-v.z, 0.0, 1.0), 5.0);
    rgb += f * skyMap(vec3(v.xy, -v.z));
  }
  fragColor = vec4(rgb, 1.0) * uOpacity;
}
