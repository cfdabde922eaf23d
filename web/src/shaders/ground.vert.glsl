in vec3 position;
in vec2 uv;
// The point's xy less its patch's detail origin (ground-detail.ts).
in vec2 ground;
uniform mat4 modelViewMatrix;
uniform mat4 projectionMatrix;
uniform mat4 viewMatrix;
out vec2 vUv;
out vec2 vGround;
out vec3 vView;
// The direction from the eye, in scene axes (unnormalized).
out vec3 vFromEye;
void main() {
  vUv = uv;
  vGround = ground;
  // Positions are relative to the patches' shared origin and the
  // model-view matrix was formed in double (impostor-cache.ts): the
  // eye-space point is exact, and the view's rotation turns it back.
  vec4 view = modelViewMatrix * vec4(position, 1.0);
  vView = view.xyz;
  vFromEye = transpose(mat3(viewMatrix)) * view.xyz;
  gl_Position = projectionMatrix * view;
}
