//! Surface shading: albedo by material, sunlight through the penumbra
//! limit map, and the sky's light from the scene's sky map (its
//! irradiance for the surface's normal, ground-reflected light included)
//! times what the sky-light grid lets through from above; lambertian, in the
//! sky map's display-linear units, so that surfaces and sky share one
//! exposure. The result is display-encoded (sRGB curve), the space in which
//! samples are averaged and impostors composited.

use super::ground_albedo;
use glam::{DVec3, Vec3};
use std::f32::consts::PI;
use trompe_core::geometry::Material;
use trompe_core::scene::build::FOUNDATION_DEPTH;
use trompe_core::scene::source::GroundClass;
use trompe_core::scene::Scene;
use trompe_core::sky::{srgb_decode, srgb_encode};

/// Linear albedo of a material at point `p` with unit normal `n`, seen with
/// a pixel `footprint` (metres) over which detail is averaged.
pub(super) fn albedo(scene: &Scene, material: Material, p: DVec3, n: Vec3, footprint: f64) -> Vec3 {
    match material {
        Material::Terrain => {
            let class = scene.ground.class_at(p.x, p.y);
            // An orthophoto, where there is one, is the albedo source: its
            // display colour taken as reflectance, with the class's detail
            // texture on top. (Its baked-in sun and shadows stay in it for
            // now.)
            match scene.orthophoto.as_ref().and_then(|o| o.sample(p.x, p.y)) {
                Some(c) => {
                    Vec3::new(srgb_decode(c[0]), srgb_decode(c[1]), srgb_decode(c[2]))
                        * 0.8
                        * ground_albedo::detail(class, p.truncate(), footprint)
                }
                None => ground_albedo::albedo(class, p.truncate(), n, footprint),
            }
        }
        Material::Brick => Vec3::new(0.24, 0.075, 0.045), // brick() does the pattern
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
    /// Height range of the wall it belongs to (for brick courses and
    /// window rows).
    pub wall_z: (f64, f64),
    /// Size of a pixel per metre of distance (radians per pixel): how much
    /// detail one sample stands for.
    pub pixel_angle: f64,
    /// The same for the light it receives (the sun's and the sky's
    /// visibility): finer where a texel's samples stand for less than the
    /// texel, as a ground patch's do.
    pub light_angle: f64,
}

/// Running-bond brick (sec. 6.6): 215 x 65 mm bricks in 10 mm mortar, each
/// course offset by half a brick; windows as dark recessed rectangles on a
/// 3.2 m x 3.5 m grid of bays and floors. Detail smaller than the pixel
/// `footprint` (metres) is replaced by its average, so mortar lines are
/// drawn only where wider than a pixel and distant walls do not shimmer.
fn brick(p: DVec3, n: Vec3, wall_z: (f64, f64), footprint: f64) -> Vec3 {
    const COURSE: f64 = 0.075;
    const LENGTH: f64 = 0.225;
    const MORTAR: f64 = 0.010;
    let brick_red = Vec3::new(0.24, 0.075, 0.045);
    let mortar = Vec3::new(0.30, 0.28, 0.25);
    let glass = Vec3::new(0.02, 0.025, 0.035);
    // Along the wall and up from its foot.
    let s = p.x * -(n.y as f64) + p.y * n.x as f64;
    let z = p.z - wall_z.0 - FOUNDATION_DEPTH;
    let mortar_fraction = 1.0 - ((LENGTH - MORTAR) * (COURSE - MORTAR)) / (LENGTH * COURSE);
    let wall = if footprint < MORTAR {
        let course = (z / COURSE).floor();
        let offset = if course.rem_euclid(2.0) == 1.0 { 0.5 * LENGTH } else { 0.0 };
        let (u, v) = ((s + offset).rem_euclid(LENGTH), z.rem_euclid(COURSE));
        if u < MORTAR || v < MORTAR {
            mortar
        } else {
            // Each brick its own shade.
            let k = (((s + offset) / LENGTH).floor() as i64 * 73_856_093) ^ (course as i64 * 19_349_663);
            let jitter = ((k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as f32 / (1u64 << 24) as f32;
            brick_red * (0.85 + 0.3 * jitter)
        }
    } else {
        brick_red.lerp(mortar, mortar_fraction as f32)
    };
    let g = window(p, n, wall_z, footprint);
    if g == 0.0 {
        wall
    } else if g == 1.0 {
        glass
    } else {
        wall.lerp(glass, g)
    }
}

/// The glass fraction of a brick wall at `p`: windows in rows on every
/// floor above the ground floor's sill, none in the top 1.5 m of the wall,
/// 1.4 m x 1.6 m on a 3.2 m x 3.5 m grid of bays and floors; where the pixel
/// `footprint` (metres) is wider than 0.3 m, their average over the grid.
fn window(p: DVec3, n: Vec3, wall_z: (f64, f64), footprint: f64) -> f32 {
    let s = p.x * -(n.y as f64) + p.y * n.x as f64;
    let z = p.z - wall_z.0 - FOUNDATION_DEPTH;
    let (bay, floor) = (3.2, 3.5);
    let (wx, wz) = (s.rem_euclid(bay), z.rem_euclid(floor));
    let in_rows = z > 0.8 && z < wall_z.1 - wall_z.0 - FOUNDATION_DEPTH - 1.5;
    if !in_rows {
        0.0
    } else if footprint < 0.3 {
        if (0.9..2.3).contains(&wx) && (1.0..2.6).contains(&wz) {
            1.0
        } else {
            0.0
        }
    } else {
        ((1.4 * 1.6) / (bay * floor)) as f32
    }
}

/// Display-encoded colour of the surface hit at distance `t` along unit
/// direction `d` from `eye`, with geometric normal `ng` (any length, either
/// side).
pub fn shade(scene: &Scene, light: &super::Renderer, eye: DVec3, d: DVec3, t: f32, ng: Vec3, surface: Surface) -> [f32; 3] {
    let p = eye + d * t as f64;
    let n = facing(ng, d);
    let material = surface.material;
    let footprint = t as f64 * surface.pixel_angle;
    let a = match (surface.albedo, material) {
        (Some(a), _) => a,
        (None, Material::Brick) => brick(p, n, surface.wall_z, footprint),
        (None, _) => albedo(scene, material, p, n, footprint),
    };
    let sun = scene.sun.as_vec3();
    let cos = n.dot(sun);
    // No shadow work where the sun is down or behind the surface.
    let lit = t as f64 * surface.light_angle;
    let direct = if scene.sun.z > 0.0 && cos > 0.0 { scene.sky.sunlight * cos * light.sun_visible(p, n, lit) } else { Vec3::ZERO };
    let lin = a / PI * (direct + scene.sky.irradiance(n) * light.sky_visible(p, n, lit));
    [srgb_encode(lin.x), srgb_encode(lin.y), srgb_encode(lin.z)]
}

/// The unit normal of geometric normal `ng` (any length, either side) on the
/// side facing a ray along `d`.
pub fn facing(ng: Vec3, d: DVec3) -> Vec3 {
    let n = ng.normalize_or_zero();
    if n.dot(d.as_vec3()) > 0.0 {
        -n
    } else {
        n
    }
}

pub use trompe_core::scene::GLASS_F0;

/// How much of the surface hit at distance `t` along `d` from `eye`
/// (facing normal `n`) mirrors the sky as glass does, and the normal it
/// mirrors it about: the windows of brick walls, about the wall's normal,
/// and the whole of open water, about the vertical (water lies level
/// whatever the elevation model's slope under it).
pub fn glass(scene: &Scene, eye: DVec3, d: DVec3, t: f32, n: Vec3, surface: Surface) -> (f32, Vec3) {
    let p = eye + d * t as f64;
    match (surface.albedo, surface.material) {
        (None, Material::Brick) => (window(p, n, surface.wall_z, t as f64 * surface.pixel_angle), n),
        (None, Material::Terrain) if scene.ground.class_at(p.x, p.y) == GroundClass::Water => (1.0, Vec3::Z),
        _ => (0.0, n),
    }
}

/// What a unit of glass with facing normal `n` reflects towards a viewer
/// looking along unit `d`, display-encoded: the sky map (no sun disk) along
/// the mirror direction, by Schlick's Fresnel term (SceneInfo.glass_f0 in
/// proto/trompe.proto; the browser adds the same, web/src/compositor.ts).
/// Water takes the same term: its own normal-incidence reflectance (0.02)
/// is glass's halved, a difference that shows only looking straight down,
/// where both reflect little.
pub fn reflection(scene: &Scene, d: DVec3, n: Vec3) -> [f32; 3] {
    let n = n.as_dvec3();
    let cos = (-d.dot(n)).clamp(0.0, 1.0) as f32;
    let f = GLASS_F0 + (1.0 - GLASS_F0) * (1.0 - cos).powi(5);
    scene.sky.lookup(d - 2.0 * d.dot(n) * n).map(|c| f * c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples a 4 m x 4 m patch of a south-facing wall, 3 m above its foot.
    fn patch(footprint: f64) -> Vec<Vec3> {
        let n = Vec3::new(0.0, -1.0, 0.0);
        let wall_z = (-FOUNDATION_DEPTH, 20.0);
        (0..400)
            .flat_map(|i| (0..400).map(move |j| (i, j)))
            .map(|(i, j)| brick(DVec3::new(0.01 * i as f64 + 0.003, 0.0, 3.0 + 0.01 * j as f64 + 0.003), n, wall_z, footprint))
            .collect()
    }

    fn mean(v: &[Vec3]) -> Vec3 {
        v.iter().copied().sum::<Vec3>() / v.len() as f32
    }

    #[test]
    fn near_walls_show_mortar_and_windows_and_far_ones_their_average() {
        let near = patch(0.001);
        let far = patch(1.0);
        let mortar = near.iter().filter(|c| c.x > 0.29 && c.y > 0.27).count() as f64 / near.len() as f64;
        let glass = near.iter().filter(|c| c.x < 0.03).count() as f64 / near.len() as f64;
        assert!(mortar > 0.05, "mortar lines show up close: {mortar}");
        assert!(glass > 0.05, "windows show up close: {glass}");
        // Far away every sample is the same average colour...
        assert!(far.iter().all(|c| (*c - far[0]).length() < 1e-6));
        // ...and close to the mean of the detailed pattern (within the
        // patch's sampling of whole bays).
        let (m_near, m_far) = (mean(&near), mean(&far));
        assert!((m_near - m_far).length() < 0.03, "{m_near} vs {m_far}");
    }

    #[test]
    fn courses_are_offset_by_half_a_brick() {
        let n = Vec3::new(0.0, -1.0, 0.0);
        let wall_z = (-FOUNDATION_DEPTH, 20.0);
        // A vertical joint at s = 0 in one course is the middle of a brick
        // in the next.
        let at = |s: f64, z: f64| brick(DVec3::new(s, 0.0, z), n, wall_z, 0.0001);
        let mortar = Vec3::new(0.30, 0.28, 0.25);
        assert_eq!(at(0.004, 0.04), mortar);
        assert_ne!(at(0.004, 0.04 + 0.075), mortar);
    }
}
