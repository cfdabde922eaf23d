//! The suite's scenes: a small patch of rolling ground (320 m square, 2 x 2
//! tiles) with a few buildings and trees, placed anywhere: its origin at
//! UTM-like magnitudes, its content far from that origin (a scene of 100 km
//! extent puts its edge 50 km out), its ground at any height. Its shape is
//! a function of position relative to its own centre, so every placement
//! holds the same geometry.

use glam::{DVec2, DVec3};
use std::sync::Arc;
use trompe_core::camera::{Camera, Pose};
use trompe_core::scene::build::{from_source, BuildParams};
use trompe_core::scene::source::{Building, Elevation, RoofShape, SceneSource, Species, Tree};
use trompe_core::scene::Scene;
use trompe_render::{Quality, Renderer};

/// Where the patch lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The scene origin's absolute position in its projected system.
    pub origin: DVec3,
    /// The patch's centre relative to the origin (x east, y north).
    pub centre: DVec2,
    /// Height of its mean ground relative to the origin.
    pub base: f64,
}

impl Placement {
    pub const LOCAL: Placement = Placement { origin: DVec3::ZERO, centre: DVec2::ZERO, base: 0.0 };

    /// A point given relative to the patch's centre and mean ground.
    pub fn at(&self, p: DVec3) -> DVec3 {
        DVec3::new(p.x + self.centre.x, p.y + self.centre.y, p.z + self.base)
    }
}

/// Samples along each side of the height grid, and their spacing.
const N: usize = 65;
const SPACING: f64 = 5.0;

/// What stands on the patch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Content {
    /// Rolling ground, three buildings, two trees.
    Campus,
    /// Flat ground and nothing on it.
    Flat,
}

/// The patch's ground height relative to its mean, at `(x, y)` from its centre.
fn relief(x: f64, y: f64) -> f64 {
    3.0 * (x / 37.0).sin() * (y / 23.0).cos() + 1.5 * ((x + 2.0 * y) / 71.0).sin()
}

pub fn source(at: &Placement, content: Content) -> SceneSource {
    let half = 0.5 * (N - 1) as f64 * SPACING;
    let heights = (0..N * N)
        .map(|k| {
            let (x, y) = ((k % N) as f64 * SPACING - half, (k / N) as f64 * SPACING - half);
            let h = if content == Content::Flat { 0.0 } else { relief(x, y) };
            (at.base + h) as f32
        })
        .collect();
    let c = at.centre;
    let rect = |x0: f64, y0: f64, x1: f64, y1: f64| [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].map(|(x, y)| c + DVec2::new(x, y)).to_vec();
    let building =
        |name: &str, footprint, height, roof| Building { name: name.into(), footprint, height, min_height: 0.0, roof, holes: Vec::new() };
    let tree = |x: f64, y: f64, species, height, seed| Tree { position: c + DVec2::new(x, y), species, height, seed };
    let campus = content == Content::Campus;
    SceneSource {
        name: "numerics".into(),
        origin: at.origin,
        epsg: 0,
        latitude_deg: 40.107,
        longitude_deg: -88.227,
        elevation: Elevation { min: c - DVec2::splat(half), spacing: SPACING, nx: N, ny: N, heights },
        buildings: if campus {
            vec![
                building("hall", rect(-30.0, 10.0, 10.0, 30.0), 15.0, RoofShape::Flat),
                building("tower", rect(40.0, -20.0, 52.0, -8.0), 40.0, RoofShape::Flat),
                building("house", rect(-60.0, -50.0, -45.0, -38.0), 8.0, RoofShape::Hipped),
            ]
        } else {
            Vec::new()
        },
        trees: if campus {
            vec![tree(20.0, 45.0, Species::Broadleaf, 14.0, 3), tree(-20.0, -20.0, Species::Conifer, 18.0, 5)]
        } else {
            Vec::new()
        },
        ground: Vec::new(),
        ways: Vec::new(),
        orthophoto: None,
    }
}

/// The scene of `src`, its sun along `sun` where given (the sky stays the
/// place's own).
pub fn scene_of(src: &SceneSource, sun: Option<DVec3>) -> anyhow::Result<Scene> {
    let mut s = from_source(src, &BuildParams { tree_variants: 1, ..Default::default() })?;
    if let Some(sun) = sun {
        s.sun = sun.normalize();
    }
    Ok(s)
}

/// A renderer of `src` at one sample per pixel.
pub fn renderer_of(src: &SceneSource, sun: Option<DVec3>) -> anyhow::Result<Renderer> {
    Ok(Renderer::new(Arc::new(scene_of(src, sun)?), Quality::uniform(1))?)
}

/// A renderer of the patch at one sample per pixel.
pub fn renderer(at: &Placement, content: Content, sun: Option<DVec3>) -> anyhow::Result<Renderer> {
    renderer_of(&source(at, content), sun)
}

/// A flat-roofed box standing on `[x0, x1] x [y0, y1]`, `height` tall.
pub fn block(name: &str, x0: f64, y0: f64, x1: f64, y1: f64, height: f64) -> Building {
    let footprint = vec![DVec2::new(x0, y0), DVec2::new(x1, y0), DVec2::new(x1, y1), DVec2::new(x0, y1)];
    Building { name: name.into(), footprint, height, min_height: 0.0, roof: RoofShape::Flat, holes: Vec::new() }
}

/// A camera at `eye` (relative to the patch's centre and mean ground).
pub fn camera(at: &Placement, eye: DVec3, yaw: f64, pitch: f64, width: u32, height: u32) -> Camera {
    Camera::from_pose(&Pose { eye: at.at(eye), yaw_deg: yaw, pitch_deg: pitch }, 60.0, width, height)
        .expect("the suite's cameras are valid")
}

/// The sun `elevation_deg` up, from `azimuth_deg` clockwise from north.
pub fn sun(azimuth_deg: f64, elevation_deg: f64) -> DVec3 {
    let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    DVec3::new(el.cos() * az.sin(), el.cos() * az.cos(), el.sin())
}
