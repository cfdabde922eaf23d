//! Back-to-front draw order of the native compositor, the same as the
//! browser's (`web/src/order.ts`): terrain tiles by quadtree BSP over the
//! tile grid, far side of every split first; objects on a tile follow it,
//! farthest along the view first. `bench/golden/draw-order.json` holds
//! shared vectors that this module and the browser's both reproduce, blocks
//! of tiles (`trompe_core::scene::blocks`) among them.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use trompe_core::scene::TileGrid;

/// What an impostor tells the compositor about its place in the order
/// (the wire's `DrawOrder`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DrawOrder {
    pub tile: i64,
    pub layer: i64,
    #[serde(default)]
    pub anchor: Option<[f64; 3]>,
    /// Every tile the object stands on or overhangs: it follows the last.
    #[serde(default)]
    pub tiles: Vec<i64>,
}

impl DrawOrder {
    pub fn from_wire(o: &trompe_proto::v1::DrawOrder) -> Self {
        DrawOrder {
            tile: o.tile as i64,
            layer: o.layer as i64,
            anchor: o.anchor.as_ref().map(|a| [a.x, a.y, a.z]),
            tiles: o.tiles.iter().map(|t| *t as i64).collect(),
        }
    }
}

/// Tile indices (ty * nx + tx) back to front as seen from `eye` (x and y
/// only): the index rectangle is split at its middle tile on each axis more
/// than one tile wide, the far side of each split line visited first.
pub fn tile_order(eye: (f64, f64), grid: &TileGrid) -> Vec<u32> {
    let (nx, ny) = (grid.nx, grid.ny);
    let mut out = Vec::with_capacity((nx * ny) as usize);
    if nx == 0 || ny == 0 || !(grid.tile_size > 0.0) {
        return out;
    }
    let ex = (eye.0 - grid.min_x) / grid.tile_size;
    let ey = (eye.1 - grid.min_y) / grid.tile_size;
    fn halves(a0: u32, a1: u32, e: f64) -> Vec<(u32, u32)> {
        if a1 - a0 <= 1 {
            return vec![(a0, a1)];
        }
        let m = a0 + (a1 - a0) / 2;
        if e >= m as f64 {
            vec![(a0, m), (m, a1)]
        } else {
            vec![(m, a1), (a0, m)]
        }
    }
    fn visit(x: (u32, u32), y: (u32, u32), e: (f64, f64), nx: u32, out: &mut Vec<u32>) {
        if x.1 - x.0 == 1 && y.1 - y.0 == 1 {
            out.push(y.0 * nx + x.0);
            return;
        }
        for ys in halves(y.0, y.1, e.1) {
            for xs in halves(x.0, x.1, e.0) {
                visit(xs, ys, e, nx, out);
            }
        }
    }
    visit((0, nx), (0, ny), (ex, ey), nx, &mut out);
    out
}

/// Indices of `items` back to front: by tile rank (an object on several
/// tiles takes the latest; tiles outside the grid after every tile), then
/// layer, then anchor distance along `forward`, farthest first; ties by
/// `tie` ascending. The sort is stable, as the browser's is.
pub fn back_to_front(items: &[(&DrawOrder, u32)], eye: DVec3, forward: DVec3, grid: Option<&TileGrid>) -> Vec<usize> {
    let n_tiles = grid.map_or(0, |g| (g.nx * g.ny) as i64);
    let mut rank = vec![0u32; n_tiles as usize];
    if let Some(g) = grid {
        for (i, t) in tile_order((eye.x, eye.y), g).into_iter().enumerate() {
            rank[t as usize] = i as u32;
        }
    }
    let in_grid = |t: i64| t >= 0 && t < n_tiles;
    let keys: Vec<(i64, i64, f64, u32)> = items
        .iter()
        .map(|(o, tie)| {
            let mut r = if in_grid(o.tile) { rank[o.tile as usize] as i64 } else { n_tiles };
            for t in &o.tiles {
                if in_grid(*t) {
                    r = r.max(rank[*t as usize] as i64);
                }
            }
            let dist = o.anchor.map_or(0.0, |a| (DVec3::from(a) - eye).dot(forward));
            (r, o.layer, dist, *tie)
        })
        .collect();
    let mut idx: Vec<usize> = (0..items.len()).collect();
    idx.sort_by(|&p, &q| {
        let (a, b) = (&keys[p], &keys[q]);
        a.0.cmp(&b.0).then(a.1.cmp(&b.1)).then(b.2.total_cmp(&a.2)).then(a.3.cmp(&b.3))
    });
    idx
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::scene::blocks::TileRect;
    use trompe_core::scene::NodeKind;

    #[derive(Deserialize)]
    struct Grid {
        #[serde(rename = "minX")]
        min_x: f64,
        #[serde(rename = "minY")]
        min_y: f64,
        #[serde(rename = "tileSize")]
        tile_size: f64,
        nx: u32,
        ny: u32,
    }

    #[derive(Deserialize)]
    struct Item {
        id: u32,
        order: DrawOrder,
    }

    #[derive(Deserialize)]
    struct Vector {
        name: String,
        grid: Grid,
        eye: [f64; 3],
        forward: [f64; 3],
        #[serde(rename = "tileOrder")]
        tile_order: Vec<u32>,
        items: Vec<Item>,
        /// Item ids, back to front.
        sorted: Vec<u32>,
    }

    /// Every BSP rectangle over the grid (the scene's blocks), as tile lists.
    fn rects(r: TileRect, nx: u32, out: &mut Vec<Vec<u32>>) {
        if r.x1 - r.x0 == 1 && r.y1 - r.y0 == 1 {
            return;
        }
        out.push(r.tiles(nx));
        for h in r.halves() {
            rects(h, nx, out);
        }
    }

    proptest::proptest! {
        /// Painter's order against a ray cast: from any eye (inside the
        /// grid, outside it, on tile boundaries and centres), along any ray
        /// over the ground, the tiles the ray crosses come in the order
        /// from last crossed to first, so what is nearer is drawn later.
        #[test]
        fn along_any_ray_from_any_eye_the_farther_tile_comes_first(
            nx in 1u32..10,
            ny in 1u32..10,
            eye in (-4.0..14.0f64, -4.0..14.0f64),
            snap in proptest::bool::ANY,
            angle in 0.0..std::f64::consts::TAU,
            steps in proptest::collection::vec(0.0..30.0f64, 2..6),
        ) {
            let grid = TileGrid { min_x: -3.0, min_y: 2.0, tile_size: 2.5, nx, ny };
            // Snapped, the eye sits on a tile corner, edge midpoint or centre.
            let snap_to = |v: f64, m: f64| if snap { m + ((v - m) / 1.25).round() * 1.25 } else { v };
            let e = (snap_to(grid.min_x + eye.0 * 2.5 * nx as f64 / 10.0, grid.min_x), snap_to(grid.min_y + eye.1 * 2.5 * ny as f64 / 10.0, grid.min_y));
            let order = tile_order(e, &grid);
            let mut rank = vec![usize::MAX; (nx * ny) as usize];
            for (k, t) in order.iter().enumerate() {
                rank[*t as usize] = k;
            }
            proptest::prop_assert!(rank.iter().all(|r| *r != usize::MAX), "every tile once: {:?}", order);
            let mut steps = steps;
            steps.sort_by(f64::total_cmp);
            let (dx, dy) = (angle.cos(), angle.sin());
            let crossed: Vec<u32> = steps.iter().filter_map(|s| grid.tile_at(e.0 + s * dx, e.1 + s * dy)).collect();
            for w in crossed.windows(2) {
                if w[0] != w[1] {
                    proptest::prop_assert!(rank[w[1] as usize] < rank[w[0] as usize], "eye {:?}, ray {angle}: tile {} (nearer) drawn before tile {}", e, w[0], w[1]);
                }
            }
        }
    }

    /// A block's tiles follow one another in every eye's order, so its one
    /// impostor, drawn where the last of them is, takes exactly their place;
    /// and the scene's block nodes are those rectangles.
    #[test]
    fn every_blocks_tiles_are_contiguous_in_every_eyes_order() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for (nx, ny) in [(16, 16), (7, 5), (9, 1), (13, 6), (2, 2)] {
            let g = TileGrid { min_x: -50.0, min_y: 20.0, tile_size: 10.0, nx, ny };
            let mut blocks = Vec::new();
            rects(TileRect { x0: 0, x1: nx, y0: 0, y1: ny }, nx, &mut blocks);
            for _ in 0..50 {
                let eye = (g.min_x + rng.gen_range(-1.0..2.0) * nx as f64 * 10.0, g.min_y + rng.gen_range(-1.0..2.0) * ny as f64 * 10.0);
                let order = tile_order(eye, &g);
                for b in &blocks {
                    let ranks: Vec<usize> = b.iter().map(|t| order.iter().position(|o| o == t).unwrap()).collect();
                    let (lo, hi) = (ranks.iter().min().unwrap(), ranks.iter().max().unwrap());
                    assert_eq!(hi - lo + 1, b.len(), "{nx}x{ny} from {eye:?}: block {b:?} is interleaved");
                }
            }
        }
        let scene = trompe_core::scene::synthetic::generate(&trompe_core::scene::synthetic::Params {
            size: 640.0,
            tiles: 4,
            buildings: 4,
            trees: 50,
            ..Default::default()
        });
        let mut blocks = Vec::new();
        rects(TileRect { x0: 0, x1: 4, y0: 0, y1: 4 }, 4, &mut blocks);
        let mut nodes: Vec<Vec<u32>> = scene.objects.iter().filter(|o| o.kind == NodeKind::Block).map(|o| o.tiles.clone()).collect();
        nodes.sort();
        blocks.sort();
        assert_eq!(nodes, blocks);
    }

    /// The browser's order (web/src/order.test.ts checks the same file).
    #[test]
    fn the_native_order_is_the_browsers_on_the_shared_vectors() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/golden/draw-order.json")).unwrap();
        let vectors: Vec<Vector> = serde_json::from_str(&text).unwrap();
        assert!(vectors.len() >= 4);
        for v in &vectors {
            let g = TileGrid { min_x: v.grid.min_x, min_y: v.grid.min_y, tile_size: v.grid.tile_size, nx: v.grid.nx, ny: v.grid.ny };
            assert_eq!(tile_order((v.eye[0], v.eye[1]), &g), v.tile_order, "{}: tile order", v.name);
            let items: Vec<(&DrawOrder, u32)> = v.items.iter().map(|i| (&i.order, i.id)).collect();
            let sorted: Vec<u32> =
                back_to_front(&items, DVec3::from(v.eye), DVec3::from(v.forward), Some(&g)).into_iter().map(|k| v.items[k].id).collect();
            assert_eq!(sorted, v.sorted, "{}: back to front", v.name);
        }
    }
}
