precision highp float;
uniform sampler2D map;
uniform float uOpacity;
in vec2 vUv;
out vec4 fragColor;
void main() {
  fragColor = texture(map, vUv) * uOpacity;
}
