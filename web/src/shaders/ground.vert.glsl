in vec3 position;
in vec2 uv;
// The point's xy less its patch's detail origin (ground-detail.ts).
in vec2 ground;
uniform mat4 modelViewMatrix;
uniform mat4 projectionMatrix;
out vec2 vUv;
out vec2 vGround;
out vec3 vView;
void main() {
  vUv = uv;
  vGround = ground;
  vec4 view = modelViewMatrix * vec4(position, 1.0);
  vView = view.xyz;
  gl_Position = projectionMatrix * view;
}
