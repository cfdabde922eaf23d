//! What a render makes: an impostor of an object seen from its plane's eye,
//! or the top-down ground patch of a near-field terrain tile, or of one
//! block of it in finer detail.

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
/// The level of the detail blocks drawn over a near tile's patch close to
/// the eye ([`DetailBlocks`]): the finest.
pub const DETAIL_LEVEL: u32 = 0;
/// About how many texels a detail block has on a side: 16 m at 12.5 cm,
/// a job of a few tens of milliseconds.
const DETAIL_BLOCK_TEXELS: f64 = 128.0;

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
    /// The id the client keeps the image under: the tile's own for its
    /// whole patch, a [`DetailBlocks`] id for a block of it.
    pub object: u32,
    /// The terrain tile whose ground it shows.
    pub tile: u32,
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
        let (lo, hi) = (o.bounds.min, o.bounds.max);
        let (i0, j0, cx, cy) = tile_cells(scene, object)?;
        let texel = level_texel(level);
        let side = |len: f64| ((len / texel).ceil() as u32).clamp(1, MAX_PATCH_SIDE);
        let (width, height) = (side(hi.x - lo.x), side(hi.y - lo.y));
        Some(GroundPatch {
            object,
            tile: object,
            min_x: lo.x,
            max_y: hi.y,
            texel_x: (hi.x - lo.x) / width as f64,
            texel_y: (hi.y - lo.y) / height as f64,
            width,
            height,
            level,
            grid: (i0, j0, cx + 1, cy + 1),
        })
    }

    /// The patch the client keeps under `id` at `level`: a tile's whole
    /// patch at any level, or a detail block at [`DETAIL_LEVEL`]; `None`
    /// for anything else.
    pub fn for_object(scene: &Scene, id: u32, level: u32) -> Option<GroundPatch> {
        let blocks = DetailBlocks::of(scene);
        match blocks.tile_of(id) {
            Some(_) if level == DETAIL_LEVEL => blocks.patch(scene, id),
            Some(_) => None,
            None => GroundPatch::at_level(scene, id, level),
        }
    }

    /// The ground it covers, with the terrain's heights on it.
    pub fn bounds(&self, scene: &Scene) -> Aabb {
        let t = &scene.terrain;
        let (i0, j0, nx, ny) = self.grid;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for j in j0..j0 + ny {
            for i in i0..i0 + nx {
                let h = f64::from(t.at(i, j));
                (lo, hi) = (lo.min(h), hi.max(h));
            }
        }
        let (x1, y0) = (self.min_x + self.width as f64 * self.texel_x, self.max_y - self.height as f64 * self.texel_y);
        Aabb { min: DVec3::new(self.min_x, y0, lo), max: DVec3::new(x1, self.max_y, hi) }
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

/// Ground size of a texel of patch level `level`, metres.
pub fn level_texel(level: u32) -> f64 {
    PATCH_TEXEL_M * f64::from(1u32 << level.min(16))
}

/// Terrain tile `tile`'s cells on the height grid: first column and row,
/// and how many across and up.
fn tile_cells(scene: &Scene, tile: u32) -> Option<(usize, usize, usize, usize)> {
    let o = scene.object(tile).filter(|o| o.kind == NodeKind::Tile)?;
    let t = &scene.terrain;
    let (lo, hi) = (o.bounds.min, o.bounds.max);
    let i0 = ((lo.x - t.min_x) / t.spacing).round() as usize;
    let j0 = ((lo.y - t.min_y) / t.spacing).round() as usize;
    Some((i0, j0, ((hi.x - lo.x) / t.spacing).round() as usize, ((hi.y - lo.y) / t.spacing).round() as usize))
}

/// The near field's detail: each terrain tile cut into square blocks of
/// whole height-grid cells (so a block's drape is the tile's own surface,
/// vertex for vertex), each a patch of its own at [`DETAIL_LEVEL`] under an
/// id of its own past the scene's objects. The director asks for the
/// blocks close enough to the eye that the tile's coarse patch would show
/// magnified; the client draws them over that patch, in the same place of
/// the back-to-front order ([`draw_order`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DetailBlocks {
    /// The first block's id: the scene's object count.
    first: u32,
    /// Terrain tiles: their ids are the ones below this.
    tiles: u32,
    /// Height-grid cells on a block's side.
    cells: usize,
    /// Blocks on a full tile's side.
    per_side: usize,
}

impl DetailBlocks {
    pub fn of(scene: &Scene) -> DetailBlocks {
        let t = &scene.terrain;
        let cells = ((DETAIL_BLOCK_TEXELS * level_texel(DETAIL_LEVEL) / t.spacing).floor() as usize).max(1);
        let cells_per_tile = ((scene.tiles.tile_size / t.spacing).round() as usize).max(1);
        DetailBlocks {
            first: scene.objects.len() as u32,
            tiles: scene.tiles.nx * scene.tiles.ny,
            cells,
            per_side: cells_per_tile.div_ceil(cells),
        }
    }

    fn per_tile(&self) -> u32 {
        (self.per_side * self.per_side) as u32
    }

    /// The tile that detail block `id` is part of; `None` for any other id.
    pub fn tile_of(&self, id: u32) -> Option<u32> {
        let k = id.checked_sub(self.first)?;
        Some(k / self.per_tile()).filter(|t| *t < self.tiles)
    }

    /// The ids of `tile`'s blocks (on a small edge tile, those past its
    /// extent have no patch).
    pub fn ids(&self, tile: u32) -> std::ops::Range<u32> {
        let first = self.first + tile * self.per_tile();
        first..first + self.per_tile()
    }

    /// Detail block `id`'s patch; `None` for an id that is no block, or
    /// one past its tile's edge.
    pub fn patch(&self, scene: &Scene, id: u32) -> Option<GroundPatch> {
        let tile = self.tile_of(id)?;
        let k = ((id - self.first) % self.per_tile()) as usize;
        let (di, dj) = ((k % self.per_side) * self.cells, (k / self.per_side) * self.cells);
        let (i0, j0, cx, cy) = tile_cells(scene, tile)?;
        if di >= cx || dj >= cy {
            return None;
        }
        let (nx, ny) = (self.cells.min(cx - di), self.cells.min(cy - dj));
        let t = &scene.terrain;
        let (gi, gj) = (i0 + di, j0 + dj);
        let side = |cells: usize| ((cells as f64 * t.spacing / level_texel(DETAIL_LEVEL)).ceil() as u32).clamp(1, MAX_PATCH_SIDE);
        let (width, height) = (side(nx), side(ny));
        Some(GroundPatch {
            object: id,
            tile,
            min_x: t.min_x + gi as f64 * t.spacing,
            max_y: t.min_y + (gj + ny) as f64 * t.spacing,
            texel_x: nx as f64 * t.spacing / width as f64,
            texel_y: ny as f64 * t.spacing / height as f64,
            width,
            height,
            level: DETAIL_LEVEL,
            grid: (gi, gj, nx + 1, ny + 1),
        })
    }
}

/// The box of what the client keeps under `id`: a scene object's, or a
/// detail block's ground.
pub fn bounds_of(scene: &Scene, id: u32) -> Option<Aabb> {
    match scene.object(id) {
        Some(o) => Some(o.bounds),
        None => DetailBlocks::of(scene).patch(scene, id).map(|p| p.bounds(scene)),
    }
}

/// Where the client draws what it keeps under `id`: a scene object's own
/// place, or for a detail block its tile's (ties in the order go to the
/// lower id, so a block is drawn over its tile's patch).
pub fn draw_order(scene: &Scene, id: u32) -> Option<pb::DrawOrder> {
    match scene.object(id) {
        Some(o) => Some(o.draw_order()),
        None => scene.object(DetailBlocks::of(scene).tile_of(id)?).map(|t| t.draw_order()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::synthetic;

    /// Detail blocks cut every tile into whole grid cells, covering it
    /// exactly once, each block's drape the tile's own height samples, and
    /// their ids resolve back; on a grid whose spacing divides nothing
    /// evenly, with part tiles at the edges.
    #[test]
    fn detail_blocks_tile_each_tile_on_its_own_grid() {
        let s =
            synthetic::generate(&synthetic::Params { size: 700.0, spacing: 3.7, tiles: 3, buildings: 0, trees: 0, ..Default::default() });
        let blocks = DetailBlocks::of(&s);
        let tiles: Vec<u32> = s.objects.iter().filter(|o| o.kind == NodeKind::Tile).map(|o| o.id).collect();
        assert!(tiles.len() > 1);
        let mut all = Vec::new();
        for &tile in &tiles {
            let b = s.objects[tile as usize].bounds;
            let whole = GroundPatch::at_level(&s, tile, FIRST_PATCH_LEVEL).unwrap().drape(&s);
            let mut area = 0.0;
            for id in blocks.ids(tile) {
                assert_eq!(blocks.tile_of(id), Some(tile));
                let Some(p) = blocks.patch(&s, id) else { continue };
                all.push(id);
                assert_eq!(GroundPatch::for_object(&s, id, DETAIL_LEVEL), Some(p));
                assert_eq!(GroundPatch::for_object(&s, id, FIRST_PATCH_LEVEL), None, "a block has one level");
                assert_eq!(draw_order(&s, id), Some(s.objects[tile as usize].draw_order()));
                assert!(p.texel_x <= PATCH_TEXEL_M && p.texel_y <= PATCH_TEXEL_M);
                let pb = p.bounds(&s);
                assert!(
                    pb.min.x >= b.min.x - 1e-3 && pb.max.x <= b.max.x + 1e-3 && pb.min.y >= b.min.y - 1e-3 && pb.max.y <= b.max.y + 1e-3
                );
                area += (pb.max.x - pb.min.x) * (pb.max.y - pb.min.y);
                // The block's drape is the tile's surface, sample for sample.
                let g = p.drape(&s);
                for j in 0..g.ny {
                    for i in 0..g.nx {
                        let (x, y) = (g.min_x + f64::from(i) * g.spacing, g.min_y + f64::from(j) * g.spacing);
                        let (wi, wj) =
                            (((x - whole.min_x) / whole.spacing).round() as u32, ((y - whole.min_y) / whole.spacing).round() as u32);
                        assert!((whole.min_x + f64::from(wi) * whole.spacing - x).abs() < 1e-6, "block {id} off the tile's grid");
                        assert_eq!(g.heights[(j * g.nx + i) as usize], whole.heights[(wj * whole.nx + wi) as usize]);
                    }
                }
            }
            let tile_area = (b.max.x - b.min.x) * (b.max.y - b.min.y);
            assert!((area - tile_area).abs() < 1e-3 * tile_area, "tile {tile}: blocks cover {area} of {tile_area} m2");
        }
        // Ids are the scene's objects' followers, and nothing else is a block.
        assert!(all.iter().all(|id| *id as usize >= s.objects.len()));
        assert_eq!(blocks.tile_of(0), None);
        assert_eq!(blocks.tile_of(blocks.ids(*tiles.last().unwrap()).end), None);
        assert_eq!(GroundPatch::for_object(&s, u32::MAX, DETAIL_LEVEL), None);
        assert_eq!(draw_order(&s, u32::MAX), None);
    }
}
