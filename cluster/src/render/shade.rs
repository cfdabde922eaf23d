//! Surface shading: albedo by material, sunlight with a shadow ray, and
//! the sky's light from the scene's sky map (its irradiance for the
//! surface's normal, ground-reflected light included); lambertian, in the
//! sky map's display-linear units, so that surfaces and sky share one
//! exposure. The result is display-encoded (sRGB curve), the space in which
//! samples are averaged and impostors composited.

use super::embree::Bvh;
use crate::geometry::Material;
use crate::scene::source::GroundClass;
use crate::scene::Scene;
use crate::sky::srgb_encode;
use glam::{DVec3, Vec3};
use noise::{NoiseFn, Perlin};
use std::f32::consts::PI;
use std::sync::OnceLock;

fn perlin() -> &'static Perlin {
    static P: OnceLock<Perlin> = OnceLock::new();
    P.get_or_init(|| Perlin::new(7))
}

/// Linear albedo of a material at point `p` with unit normal `n`.
fn albedo(scene: &Scene, material: Material, p: DVec3, n: Vec3) -> Vec3 {
    match material {
        Material::Terrain => {
            // A stationary texture model (slow patches of colour) times a
            // per-class base (sec. 5.4).
            let patch = (0.5 + 0.5 * perlin().get([p.x / 45.0, p.y / 45.0])) as f32;
            let fine = 1.0 + 0.08 * perlin().get([p.x / 3.1, p.y / 3.1]) as f32;
            let base = match scene.ground.class_at(p.x, p.y) {
                GroundClass::Grass | GroundClass::Footprint => {
                    let grass = Vec3::new(0.10, 0.20, 0.05);
                    let dry = Vec3::new(0.22, 0.23, 0.09);
                    let rock = Vec3::new(0.26, 0.24, 0.21);
                    let steep = ((0.93 - n.z) / 0.12).clamp(0.0, 1.0);
                    grass.lerp(dry, (patch * 1.4 - 0.3).clamp(0.0, 1.0)).lerp(rock, steep)
                }
                GroundClass::Sidewalk => Vec3::new(0.30, 0.29, 0.27) * (0.92 + 0.08 * patch),
                GroundClass::Road => Vec3::new(0.07, 0.07, 0.075) * (0.9 + 0.2 * patch),
                GroundClass::Parking => Vec3::new(0.11, 0.11, 0.115) * (0.9 + 0.2 * patch),
            };
            base * fine
        }
        Material::Brick => Vec3::new(0.24, 0.075, 0.045),
        Material::Roof => Vec3::new(0.16, 0.16, 0.18),
        // Typical values; a tree's own colours are `TreeModel::albedo`.
        Material::Bark => Vec3::new(0.09, 0.065, 0.045),
        Material::Leaf => Vec3::new(0.06, 0.13, 0.03),
    }
}

/// What was hit: its material, and an albedo where the geometry carries
/// its own (tree models colour each leaf).
#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub material: Material,
    pub albedo: Option<Vec3>,
}

/// Display-encoded colour of the surface hit at distance `t` along unit
/// direction `d` from `eye`, with geometric normal `ng` (any length, either
/// side).
pub fn shade(scene: &Scene, world: &Bvh, eye: DVec3, d: DVec3, t: f32, ng: Vec3, surface: Surface) -> [f32; 3] {
    let p = eye + d * t as f64;
    let mut n = ng.normalize_or_zero();
    if n.dot(d.as_vec3()) > 0.0 {
        n = -n;
    }
    let material = surface.material;
    let a = surface.albedo.unwrap_or_else(|| albedo(scene, material, p, n));
    let sun = scene.sun.as_vec3();
    let cos = n.dot(sun);
    // No shadow ray where the sun is down or behind the surface.
    let direct = if scene.sun.z > 0.0 && cos > 0.0 {
        let origin = (p + n.as_dvec3() * 0.02).as_vec3();
        if world.occluded(origin, sun, 0.0, f32::INFINITY) { Vec3::ZERO } else { scene.sky.sunlight * cos }
    } else {
        Vec3::ZERO
    };
    let lin = a / PI * (direct + scene.sky.irradiance(n));
    [srgb_encode(lin.x), srgb_encode(lin.y), srgb_encode(lin.z)]
}
