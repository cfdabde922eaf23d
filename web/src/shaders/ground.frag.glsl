// A draped ground patch (nearfield.ts): opaque, its alpha naming each
// texel's detail texture (255 - kind), which multiplies the texel's albedo,
// hence its linear radiance, at the pixel's footprint on the ground: the
// distance over the focal length in pixels, as the renderer's. The detail
// functions (GROUND_DETAIL_GLSL, ground-detail.ts) are prepended.
uniform sampler2D map;
uniform float uOpacity;
// The patch's detail origin cell, and the view's radians per pixel.
uniform ivec2 uDetailCell;
uniform float uPixelAngle;
in vec2 vUv;
in vec2 vGround;
in vec3 vView;
out vec4 fragColor;
void main() {
  vec4 c = texture(map, vUv);
  ivec2 size = textureSize(map, 0);
  ivec2 at = clamp(ivec2(floor(vUv * vec2(size))), ivec2(0), size - 1);
  uint kind = uint(round((1.0 - texelFetch(map, at, 0).a) * 255.0));
  float d = groundDetail(kind, uvec2(uDetailCell), vGround, length(vView) * uPixelAngle);
  fragColor = vec4(srgbEncode(srgbDecode(c.rgb) * d), 1.0) * uOpacity;
}
