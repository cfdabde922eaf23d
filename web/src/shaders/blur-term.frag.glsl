precision highp float;
uniform sampler2D uSrc;
uniform vec2 uViewport;
uniform mat3 uShift;
uniform float uWeight;
out vec4 fragColor;
void main() {
  vec2 q = (uShift * vec3(gl_FragCoord.xy, 1.0)).xy;
  fragColor = uWeight * texture(uSrc, q / uViewport);
}
