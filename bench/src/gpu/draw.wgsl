// Appendix A.2's draws: triangles in pixel coordinates, filled with one
// premultiplied colour or with a repeating 256 px texture mapped one texel
// per pixel, the way an impostor covers its footprint.

struct Target {
    size: vec4<f32>,
}

@group(0) @binding(0) var<uniform> viewport: Target;
@group(1) @binding(0) var image: texture_2d<f32>;
@group(1) @binding(1) var image_sampler: sampler;

struct Varyings {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
}

@vertex
fn vs(@location(0) pixel: vec2<f32>) -> Varyings {
    let ndc = pixel / viewport.size.xy * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0);
    return Varyings(vec4<f32>(ndc, 0.0, 1.0), pixel / 256.0);
}

@fragment
fn fs_plain() -> @location(0) vec4<f32> {
    return vec4<f32>(0.4, 0.2, 0.2, 0.6);
}

@fragment
fn fs_textured(v: Varyings) -> @location(0) vec4<f32> {
    return textureSample(image, image_sampler, v.uv);
}
