//! What a render makes: an impostor of an object seen from its plane's eye,
//! or the top-down ground patch of a near-field terrain tile.

use crate::camera::Camera;
use crate::geometry::Aabb;
use crate::impostor::ImpostorPlane;
use crate::scene::{NodeKind, Scene};
use glam::DVec3;
use trompe_proto::v1 as pb;

/// Ground size of a patch texel, metres: about a screen pixel at 1024x768
/// and 60 degrees from 70 m up, and a few pixels at a walker's feet, where
/// the ground's own detail is smooth (only class edges and shadow edges
/// soften).
pub const PATCH_TEXEL_M: f64 = 0.125;
/// Longest side of a patch texture.
const MAX_PATCH_SIDE: u32 = 2048;
/// The level a tile entering the near field is first drawn at: texels
/// 2^2 = 4 times the finest (50 cm), a sixteenth of its render, so the
/// ground under the eye arrives in a fraction of the time and the finest
/// patch follows behind what is visible now.
pub const FIRST_PATCH_LEVEL: u32 = 2;

/// What a render makes of its object: the one type every job, request,
/// cache entry and result carries.
// Impostors are most targets: a boxed plane would cost an allocation per job for nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum RenderTarget {
    /// An impostor: the object seen from the plane's eye.
    Impostor(ImpostorPlane),
    /// A terrain tile's ground seen from straight above.
    Ground(GroundPatch),
}

impl RenderTarget {
    /// Texels the render fills.
    pub fn texels(&self) -> u32 {
        match self {
            RenderTarget::Impostor(p) => p.width * p.height,
            RenderTarget::Ground(g) => g.texels(),
        }
    }

    /// The impostor plane; none for a ground patch.
    pub fn plane(&self) -> Option<&ImpostorPlane> {
        match self {
            RenderTarget::Impostor(p) => Some(p),
            RenderTarget::Ground(_) => None,
        }
    }

    pub fn is_ground(&self) -> bool {
        matches!(self, RenderTarget::Ground(_))
    }

    /// The image's corners in the scene, TL, TR, BR, BL (the wire order):
    /// the plane's, or the patch's on the terrain.
    pub fn corners(&self, scene: &Scene) -> [DVec3; 4] {
        match self {
            RenderTarget::Impostor(p) => p.corners,
            RenderTarget::Ground(g) => g.corners(scene),
        }
    }

    /// The key-point error it shows to `cam`, in pixels (eq. 3's parallax
    /// at the plane's key points); none for a ground patch, which has no
    /// parallax.
    pub fn error_px(&self, bounds: &Aabb, cam: &Camera) -> f64 {
        match self {
            RenderTarget::Impostor(p) => p.staleness(bounds, cam).error_px(),
            RenderTarget::Ground(_) => 0.0,
        }
    }
}

/// The top-down image of one terrain tile: texel (i, j) covers
/// x in `min_x + [i, i + 1) * texel`, y in `max_y - [j + 1, j) * texel`
/// (rows from north to south, as the wire's rows go top to bottom).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroundPatch {
    pub object: u32,
    pub min_x: f64,
    pub max_y: f64,
    pub texel_x: f64,
    pub texel_y: f64,
    pub width: u32,
    pub height: u32,
    /// Texels are 2^level times [`PATCH_TEXEL_M`] (0: the finest).
    pub level: u32,
    /// The tile's grid of terrain samples: first column and row, and count.
    grid: (usize, usize, usize, usize),
}

impl GroundPatch {
    /// The finest patch of terrain tile `object`; `None` for anything else.
    pub fn of(scene: &Scene, object: u32) -> Option<GroundPatch> {
        GroundPatch::at_level(scene, object, 0)
    }

    /// The patch of terrain tile `object` with texels 2^`level` times the
    /// finest; `None` for anything but a tile.
    pub fn at_level(scene: &Scene, object: u32, level: u32) -> Option<GroundPatch> {
        let o = scene.object(object).filter(|o| o.kind == NodeKind::Tile)?;
        let t = &scene.terrain;
        let (lo, hi) = (o.bounds.min, o.bounds.max);
        let i0 = ((lo.x - t.min_x) / t.spacing).round() as usize;
        let j0 = ((lo.y - t.min_y) / t.spacing).round() as usize;
        let nx = ((hi.x - lo.x) / t.spacing).round() as usize + 1;
        let ny = ((hi.y - lo.y) / t.spacing).round() as usize + 1;
        let texel = PATCH_TEXEL_M * f64::from(1u32 << level.min(16));
        let side = |len: f64| ((len / texel).ceil() as u32).clamp(1, MAX_PATCH_SIDE);
        let (width, height) = (side(hi.x - lo.x), side(hi.y - lo.y));
        Some(GroundPatch {
            object,
            min_x: lo.x,
            max_y: hi.y,
            texel_x: (hi.x - lo.x) / width as f64,
            texel_y: (hi.y - lo.y) / height as f64,
            width,
            height,
            level,
            grid: (i0, j0, nx, ny),
        })
    }

    pub fn texels(&self) -> u32 {
        self.width * self.height
    }

    /// The ground point (x, y) of offset (sx, sy) in [0, 1)^2 within texel (i, j).
    pub fn sample(&self, i: u32, j: u32, sx: f64, sy: f64) -> (f64, f64) {
        (self.min_x + (i as f64 + sx) * self.texel_x, self.max_y - (j as f64 + sy) * self.texel_y)
    }

    /// The texture's corners on the ground, TL, TR, BR, BL (the wire order),
    /// at the terrain's height there.
    pub fn corners(&self, scene: &Scene) -> [DVec3; 4] {
        let (x0, x1) = (self.min_x, self.min_x + self.width as f64 * self.texel_x);
        let (y0, y1) = (self.max_y - self.height as f64 * self.texel_y, self.max_y);
        [(x0, y1), (x1, y1), (x1, y0), (x0, y0)].map(|(x, y)| DVec3::new(x, y, scene.terrain.sample(x, y)))
    }

    /// The tile's terrain samples, which the client drapes the image over
    /// (the same vertices the renderer's tile mesh has).
    pub fn drape(&self, scene: &Scene) -> pb::HeightGrid {
        let t = &scene.terrain;
        let (i0, j0, nx, ny) = self.grid;
        let heights = (0..ny).flat_map(|j| (0..nx).map(move |i| t.at(i0 + i, j0 + j))).collect();
        pb::HeightGrid {
            min_x: t.min_x + i0 as f64 * t.spacing,
            min_y: t.min_y + j0 as f64 * t.spacing,
            spacing: t.spacing,
            nx: nx as u32,
            ny: ny as u32,
            heights,
        }
    }
}
