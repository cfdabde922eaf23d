precision highp float;
uniform sampler2D uSrc;
uniform vec2 uViewport;
uniform mat3 uShift;
out vec4 fragColor;
void main() {
  vec2 p = gl_FragCoord.xy;
  vec2 q = (uShift * vec3(p, 1.0)).xy;
  fragColor = 0.5 * (texture(uSrc, p / uViewport) + texture(uSrc, q / uViewport));
}
