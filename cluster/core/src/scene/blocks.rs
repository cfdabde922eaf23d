//! Blocks: the scene graph's groups over square sets of terrain tiles, what
//! distant terrain and everything on it merges into (sec. 4.4.1). They are
//! exactly the rectangles the draw order's BSP recursion visits
//! (`web/src/order.ts`, `bench/src/order.rs`): the tile rectangle split at
//! its middle tile on each axis more than one tile wide. The rectangles do
//! not depend on the eye, only the order they are visited in does, so a
//! block's tiles are contiguous in every eye's back-to-front order and one
//! impostor drawn where its last tile would be is as correct as its tiles
//! drawn one by one.
//!
//! A node belongs to the blocks over the tile it stands on, even where it
//! overhangs a neighbour in another block. Were it put in the smallest
//! block holding every tile it touches, it would show as its own impostor
//! beside a merged block holding the tile it stands on, drawn where the
//! last of its tiles is, which may come before the block's last tile, whose
//! ground then paints over it (whole groves along block edges vanished from
//! far views so). In the block, only the part over the neighbour can be
//! painted over, and only where the neighbour is drawn after the block.

use super::{NodeKind, SceneObject, TileGrid};
use crate::geometry::Aabb;

/// A rectangle of tile indices, `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileRect {
    pub x0: u32,
    pub x1: u32,
    pub y0: u32,
    pub y1: u32,
}

impl TileRect {
    fn single(&self) -> bool {
        self.x1 - self.x0 == 1 && self.y1 - self.y0 == 1
    }

    fn holds(&self, tile: u32, nx: u32) -> bool {
        let (tx, ty) = (tile % nx, tile / nx);
        (self.x0..self.x1).contains(&tx) && (self.y0..self.y1).contains(&ty)
    }

    /// Its tile indices, row by row.
    pub fn tiles(&self, nx: u32) -> Vec<u32> {
        (self.y0..self.y1).flat_map(|y| (self.x0..self.x1).map(move |x| y * nx + x)).collect()
    }

    /// The BSP's children: split at the middle tile on each axis more than
    /// one tile wide.
    pub fn halves(&self) -> Vec<TileRect> {
        let split = |a0: u32, a1: u32| if a1 - a0 <= 1 { vec![(a0, a1)] } else { vec![(a0, a0 + (a1 - a0) / 2), (a0 + (a1 - a0) / 2, a1)] };
        let xs = split(self.x0, self.x1);
        split(self.y0, self.y1).into_iter().flat_map(|(y0, y1)| xs.iter().map(move |&(x0, x1)| TileRect { x0, x1, y0, y1 })).collect()
    }
}

/// Adds a block node for every BSP rectangle of more than one tile over
/// `cut` (the tiles and what stands on them) and returns the top of the
/// graph: the whole grid's block, or `cut` itself for a one-tile grid.
pub fn add_blocks(objects: &mut Vec<SceneObject>, grid: &TileGrid, cut: &[u32]) -> Vec<u32> {
    let whole = TileRect { x0: 0, x1: grid.nx, y0: 0, y1: grid.ny };
    if grid.nx == 0 || grid.ny == 0 || whole.single() {
        return cut.to_vec();
    }
    vec![add_block(objects, grid, whole, cut.to_vec())]
}

fn add_block(objects: &mut Vec<SceneObject>, grid: &TileGrid, rect: TileRect, members: Vec<u32>) -> u32 {
    let mut children = Vec::new();
    let mut rest = members;
    for sub in rect.halves() {
        let (inside, outside): (Vec<u32>, Vec<u32>) = rest.into_iter().partition(|m| sub.holds(objects[*m as usize].tile, grid.nx));
        rest = outside;
        if sub.single() {
            children.extend(inside);
        } else {
            children.push(add_block(objects, grid, sub, inside));
        }
    }
    let id = objects.len() as u32;
    let tiles = rect.tiles(grid.nx);
    let mut block =
        SceneObject::group(id, format!("block {},{} to {},{}", rect.x0, rect.y0, rect.x1 - 1, rect.y1 - 1), NodeKind::Block, tiles[0], 0);
    let mut b = Aabb::EMPTY;
    for c in &children {
        let o = &mut objects[*c as usize];
        o.parent = Some(id);
        b.grow(o.bounds.min);
        b.grow(o.bounds.max);
    }
    block.bounds = b;
    block.tiles = tiles;
    block.children = children;
    objects.push(block);
    id
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rectangles_split_at_the_middle_tile_down_to_single_tiles() {
        let r = TileRect { x0: 0, x1: 7, y0: 0, y1: 1 };
        assert_eq!(r.halves(), vec![TileRect { x0: 0, x1: 3, y0: 0, y1: 1 }, TileRect { x0: 3, x1: 7, y0: 0, y1: 1 }]);
        let sq = TileRect { x0: 4, x1: 8, y0: 0, y1: 4 };
        let h = sq.halves();
        assert_eq!(h.len(), 4);
        let mut tiles: Vec<u32> = h.iter().flat_map(|q| q.tiles(8)).collect();
        tiles.sort();
        let mut want = sq.tiles(8);
        want.sort();
        assert_eq!(tiles, want, "the halves partition the rectangle");
    }
}
