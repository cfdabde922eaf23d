//! Rays and shadows: shadow acne on flat, open ground under a sun 0.3 to 2
//! degrees up (lower, the horizon cuts the sun's disk: [`horizon_error`]), at the origin, 50 km from it and 8,800 m up (float32 rays
//! and depths lose millimetres there), as the fraction of ground samples
//! that shading sees as shadowed where nothing can shadow them; and the
//! penumbra limit map's shadow mask on the patch's relief and buildings
//! at low sun against exact shadow rays, outside a one-texel band around
//! the exact mask's edges.

use super::scenes::{self, Content, Placement};
use super::{worst, Case};
use glam::{DVec2, DVec3};
use trompe_core::scene::Scene;
use trompe_render::embree::{BuildQuality, Bvh, Device, SceneBuilder};

/// Ground samples per side of the acne grid, and its spacing in metres.
const ACNE_SAMPLES: usize = 48;
const ACNE_SPACING: f64 = 2.1;

pub fn cases() -> anyhow::Result<Vec<Case>> {
    let places = [
        Placement::LOCAL,
        Placement { centre: DVec2::splat(50e3 / std::f64::consts::SQRT_2), ..Placement::LOCAL },
        Placement { base: 8800.0, ..Placement::LOCAL },
    ];
    let mut acne = Vec::new();
    for at in &places {
        for elevation in [0.3, 0.5, 1.0, 2.0] {
            acne.push(open_ground(at, elevation)?.0);
        }
    }
    // Beside the tower's foot, and 60 to 100 m down its shadow.
    let mask = worst(
        [mask_agreement(25.0, 52.0, -15.0)?, mask_agreement(10.0, 52.0, -15.0)?, mask_agreement(10.0, 112.0, 45.0)?].map(|a| 1.0 - a),
    );
    Ok(vec![
        Case::at_most(
            "shadow acne, sun 0.3 .. 2 degrees, at 0 km, 50 km, 8,800 m",
            "worst fraction of open flat ground seen shadowed",
            worst(acne),
            0.0,
        ),
        Case::at_least(
            "shadow mask against exact rays, sun 10 and 25 degrees",
            "agreeing fraction of ground samples outside a 1-texel band",
            1.0 - mask,
            0.995,
        ),
    ])
}

/// Over a grid of samples on open flat ground (the patch with nothing on
/// it): the fraction that see less of the sun than lies above the
/// horizon, by more than 0.02 of its disk; and the worst error of what
/// they see against that.
fn open_ground(at: &Placement, elevation_deg: f64) -> anyhow::Result<(f64, f64)> {
    let r = scenes::renderer(at, Content::Flat, Some(scenes::sun(250.0, elevation_deg)))?;
    let half = 0.5 * (ACNE_SAMPLES - 1) as f64 * ACNE_SPACING;
    // What open ground sees of a sun lower than its radius: the disk above
    // the horizon.
    let open = trompe_render::penumbra::disk_fraction(elevation_deg / (0.5 * trompe_render::SUN_DIAMETER_DEG));
    let (mut shadowed, mut error) = (0, 0.0f64);
    for j in 0..ACNE_SAMPLES {
        for i in 0..ACNE_SAMPLES {
            let (x, y) = (at.centre.x - half + i as f64 * ACNE_SPACING + 0.013 * j as f64, at.centre.y - half + j as f64 * ACNE_SPACING);
            let p = DVec3::new(x, y, r.scene().terrain.sample(x, y));
            let seen = r.sun_fraction(p, DVec3::Z, 0.05);
            shadowed += !(seen >= open - 0.02) as usize;
            error = error.max((seen - open).abs());
        }
    }
    Ok((shadowed as f64 / (ACNE_SAMPLES * ACNE_SAMPLES) as f64, error))
}

/// The whole scene for exact shadow rays: every leaf mesh, trees as
/// instances of their prototypes.
fn world(scene: &Scene) -> anyhow::Result<Bvh> {
    let device = Device::new()?;
    let prototypes: Vec<_> = scene
        .trees
        .models
        .iter()
        .map(|m| SceneBuilder::single(&device, &m.mesh, BuildQuality::High).map(std::sync::Arc::new))
        .collect::<Result<_, _>>()?;
    let mut b = SceneBuilder::new(&device, BuildQuality::Medium);
    for o in scene.objects.iter().filter(|o| o.children.is_empty() && scene.has_geometry(o.id)) {
        match &o.instance {
            Some(p) => b.add_instance(&prototypes[p.prototype], &p.transform)?,
            None => b.add_mesh(&o.mesh)?,
        };
    }
    Ok(b.build()?)
}

/// Open ground under a sun 0.1 degrees up, its disk cut by the horizon:
/// the worst error of the visible fraction against the part of the disk
/// above the horizon, at each placement of the acne case (for the report;
/// measured 0.15).
pub fn horizon_error() -> anyhow::Result<f64> {
    let places = [
        Placement::LOCAL,
        Placement { centre: DVec2::splat(50e3 / std::f64::consts::SQRT_2), ..Placement::LOCAL },
        Placement { base: 8800.0, ..Placement::LOCAL },
    ];
    Ok(worst(places.iter().map(|at| open_ground(at, 0.1).map_or(f64::NAN, |r| r.1))))
}

/// The terrain's surface and upward normal at (x, y), where its
/// triangles lie (a bilinear sample of the heights lies off them).
fn ground_at(terrain: &Bvh, x: f64, y: f64) -> Option<(DVec3, DVec3)> {
    let top = DVec3::new(x, y, 1e4);
    let hit = terrain.trace(top.as_vec3(), -glam::Vec3::Z, 0.0, f32::INFINITY)?;
    let n = hit.ng.as_dvec3().normalize();
    Some((top - DVec3::Z * hit.t as f64, if n.z < 0.0 { -n } else { n }))
}

/// Ground samples every texel over a 20 x 10 m rectangle of the patch
/// from `(x0, y0)`, the sun `elevation_deg` up from the south-west: the
/// map's mask (half the sun or more) against exact shadow rays to the
/// sun's centre (where a straight edge's penumbra is half lit), counted
/// where the exact mask is the same for every sample within a texel.
fn mask_agreement(elevation_deg: f64, x0: f64, y0: f64) -> anyhow::Result<f64> {
    let sun = scenes::sun(225.0, elevation_deg);
    let r = scenes::renderer(&Placement::LOCAL, Content::Campus, Some(sun))?;
    let scene = r.scene();
    let bvh = world(scene)?;
    let tiles = scene.objects.iter().filter(|o| o.kind == trompe_core::scene::NodeKind::Tile).map(|o| &o.mesh);
    let terrain = Device::new()?.build(tiles, BuildQuality::High)?;
    let texel = super::equations::SHADOW_TEXEL;
    let exact = |x: f64, y: f64| -> bool {
        let (p, n) = ground_at(&terrain, x, y).expect("the rectangle lies on the terrain");
        !bvh.occluded((p + n * 1e-3).as_vec3(), sun.as_vec3(), 0.0, f32::INFINITY)
    };
    let (nx, ny) = (400, 200);
    let grid: Vec<bool> = (0..nx * ny).map(|k| exact(x0 + (k % nx) as f64 * texel, y0 + (k / nx) as f64 * texel)).collect();
    let (mut agree, mut counted) = (0, 0);
    for j in 1..ny - 1 {
        for i in 1..nx - 1 {
            let lit = grid[j * nx + i];
            if (-1..=1).any(|dj: isize| (-1..=1).any(|di: isize| grid[(j as isize + dj) as usize * nx + (i as isize + di) as usize] != lit))
            {
                continue;
            }
            let (x, y) = (x0 + i as f64 * texel, y0 + j as f64 * texel);
            let (p, n) = ground_at(&terrain, x, y).expect("the rectangle lies on the terrain");
            counted += 1;
            let m = r.sun_fraction(p, n, 0.5 * texel) >= 0.5;
            agree += (m == lit) as usize;
        }
    }
    Ok(agree as f64 / counted.max(1) as f64)
}
