in vec3 position;
in vec2 uv;
uniform mat4 modelViewMatrix;
uniform mat4 projectionMatrix;
uniform mat4 viewMatrix;
out vec2 vUv;
// The direction from the eye, in scene axes (unnormalized).
out vec3 vFromEye;
void main() {
  vUv = uv;
  // Positions are relative to the quad's own origin, and the model-view
  // matrix was formed in double: the eye-space point is exact where
  // scene coordinates in float32 would not be, so the direction comes
  // from it, turned back into scene axes by the view's rotation.
  vec4 view = modelViewMatrix * vec4(position, 1.0);
  vFromEye = transpose(mat3(viewMatrix)) * view.xyz;
  gl_Position = projectionMatrix * view;
}
