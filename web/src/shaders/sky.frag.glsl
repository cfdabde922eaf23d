uniform vec2 uViewport;
uniform vec3 uForward;
uniform vec3 uRight;
uniform vec3 uUp;
uniform float uTanHalfY;
uniform float uAspect;
uniform vec3 uSunDirection;
uniform float uSunCos;
uniform float uSunDisk;
uniform vec3 uSunColor;
out vec4 fragColor;
void main() {
  vec2 ndc = gl_FragCoord.xy / uViewport * 2.0 - 1.0;
  vec3 d = normalize(uForward + (ndc.x * uTanHalfY * uAspect) * uRight + (ndc.y * uTanHalfY) * uUp);
  vec3 c = (uSunDisk > 0.5 && dot(d, uSunDirection) >= uSunCos) ? uSunColor : skyMap(d);
  fragColor = vec4(c, 1.0);
}
