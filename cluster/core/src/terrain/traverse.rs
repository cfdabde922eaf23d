//! The top-down pass of sec. 5.1-5.2: decide per vertex whether the view
//! needs it, expand the quadtree of one tile accordingly, skip subtrees
//! outside the view frustum, and emit triangles strictly back to front by
//! visiting each node's pieces in an order taken from where the eye lies
//! relative to the node's split lines (figs. 8-9).

use super::grid::{level, quad_triangles};
use super::{TerrainError, TerrainTree};
use crate::camera::Camera;
use crate::geometry::{Aabb, Material, Mesh};
use glam::DVec3;
use std::f64::consts::{FRAC_PI_4, PI, TAU};

/// Which vertices a traversal keeps.
#[derive(Clone, Copy, Debug)]
pub enum Refinement<'a> {
    /// Keep vertex v when its screen-space error `k ε(v) / (|eye - p_v| -
    /// r_v)` exceeds `threshold_px`: `k` is the focal length in pixels (eq.
    /// 3's k, [`Camera::focal_px`]), ε the saturated vertical error and the
    /// denominator the distance from the eye to v's bounding sphere (a vertex
    /// whose sphere holds the eye is kept). A threshold of 0 keeps every
    /// vertex: the full grid. Triangles come back to front from the eye.
    Screen { camera: &'a Camera, threshold_px: f64 },
    /// View-independent: keep v when ε(v) exceeds `max_error_m`, so no grid
    /// sample is further than that from the surface, vertically. A bound of
    /// 0 keeps every vertex. The triangle order is fixed.
    Vertical { max_error_m: f64 },
}

/// What a traversal did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Quadtree nodes (squares) looked at, culled ones included.
    pub visited: usize,
    /// Nodes found outside the view frustum and not expanded.
    pub culled: usize,
    pub triangles: usize,
}

/// One piece of a refined node, as seen from its centre: an arc of octants
/// (45° each, counted counter-clockwise from +x) and what fills it.
#[derive(Clone, Copy, Debug)]
struct Piece {
    first_octant: u8,
    octants: u8,
    kind: PieceKind,
}

#[derive(Clone, Copy, Debug)]
enum PieceKind {
    Triangle([(usize, usize); 3]),
    /// A sub-square: corner (i0, j0), side.
    Square(usize, usize, usize),
}

/// The order key of an arc of directions around a node centre, for an eye
/// in direction `towards_eye` from that centre: 0 for the arc that holds the
/// opposite direction (furthest back), then growing with the angle from
/// that direction, and infinity for the arc that holds the eye direction.
///
/// Why this is a painter's order: every piece is the node's square cut by a
/// wedge of at most 90° at the centre, so any two pieces lie on opposite
/// sides of a vertical plane through the centre along a boundary ray of one
/// of them. A region behind such a plane, seen from the eye, can never hide
/// one in front of it; pieces on opposite sides of the plane through eye and
/// centre cannot hide each other at all. Sorting by this key puts every
/// piece after all pieces that lie behind it.
fn arc_key(first_octant: u8, octants: u8, towards_eye: f64) -> f64 {
    let wrap = |a: f64| {
        let a = a.rem_euclid(TAU);
        if a > PI {
            a - TAU
        } else {
            a
        }
    };
    let (a0, a1) = (first_octant as f64 * FRAC_PI_4, (first_octant + octants) as f64 * FRAC_PI_4);
    if wrap(a0 - towards_eye) < 0.0 && wrap(a1 - towards_eye) > 0.0 {
        return f64::INFINITY;
    }
    let back = towards_eye + PI;
    let (b0, b1) = (wrap(a0 - back), wrap(a1 - back));
    if b0 <= 0.0 && b1 >= 0.0 {
        0.0
    } else {
        b0.abs().min(b1.abs())
    }
}

struct Walk<'a, 'e> {
    tree: &'a TerrainTree,
    refinement: Refinement<'a>,
    /// The eye in grid units (cells, from the grid origin), for ordering.
    eye_grid: Option<(f64, f64)>,
    cull: Option<&'a Camera>,
    /// k of eq. 3, for the screen-space test.
    focal_px: f64,
    stats: Stats,
    emit: &'e mut dyn FnMut([u32; 3]),
}

impl Walk<'_, '_> {
    /// Whether the view needs vertex (i, j). Vertices at or above tile level
    /// are always in: a tile is drawn whole, so its corners must be there.
    fn active(&self, i: usize, j: usize) -> bool {
        if level(i, j) >= self.tree.tile_cells {
            return true;
        }
        let k = self.tree.vertex(i, j);
        let error = self.tree.error[k] as f64;
        match self.refinement {
            Refinement::Vertical { max_error_m } => max_error_m <= 0.0 || error > max_error_m,
            Refinement::Screen { camera, threshold_px } => {
                if threshold_px <= 0.0 {
                    return true;
                }
                if error == 0.0 {
                    return false;
                }
                let t = self.tree;
                let p = DVec3::new(t.min_x + i as f64 * t.spacing, t.min_y + j as f64 * t.spacing, t.height(i, j) as f64);
                let gap = (camera.eye - p).length() - t.radius[k] as f64;
                gap <= 0.0 || self.focal_px * error / gap > threshold_px
            }
        }
    }

    fn bounds(&self, i0: usize, j0: usize, size: usize) -> Aabb {
        let t = self.tree;
        let (lo, hi) = if size == 1 {
            let z = [t.height(i0, j0), t.height(i0 + 1, j0), t.height(i0, j0 + 1), t.height(i0 + 1, j0 + 1)];
            (z.iter().copied().fold(f32::INFINITY, f32::min), z.iter().copied().fold(f32::NEG_INFINITY, f32::max))
        } else {
            let k = t.vertex(i0 + size / 2, j0 + size / 2);
            (t.z_min[k], t.z_max[k])
        };
        let x = |i: usize| t.min_x + i as f64 * t.spacing;
        let y = |j: usize| t.min_y + j as f64 * t.spacing;
        Aabb::new(DVec3::new(x(i0), y(j0), lo as f64), DVec3::new(x(i0 + size), y(j0 + size), hi as f64))
    }

    fn triangle(&mut self, t: [(usize, usize); 3]) {
        self.stats.triangles += 1;
        (self.emit)(t.map(|(i, j)| self.tree.vertex(i, j) as u32));
    }

    /// Expands the square with corner (i0, j0) and side `size`, whose four
    /// corners are present (both its halves are part of the mesh).
    fn square(&mut self, i0: usize, j0: usize, size: usize) {
        self.stats.visited += 1;
        if let Some(camera) = self.cull {
            if !camera.may_see(&self.bounds(i0, j0, size), 1.0) {
                self.stats.culled += 1;
                return;
            }
        }
        let h = size / 2;
        if size == 1 || !self.active(i0 + h, j0 + h) {
            return self.quad(i0, j0, size);
        }
        let c = (i0 + h, j0 + h);
        // Around the centre, counter-clockwise from +x: E, NE, N, NW, W, SW, S, SE.
        let ring = [
            (i0 + size, j0 + h),
            (i0 + size, j0 + size),
            (i0 + h, j0 + size),
            (i0, j0 + size),
            (i0, j0 + h),
            (i0, j0),
            (i0 + h, j0),
            (i0 + size, j0),
        ];
        let at = |k: usize| ring[k % 8];
        let mid_in: [bool; 4] = std::array::from_fn(|e| self.active(ring[2 * e].0, ring[2 * e].1));
        let mut pieces: Vec<Piece> = Vec::with_capacity(8);
        for (e, &present) in mid_in.iter().enumerate() {
            if !present {
                // The whole triangle from the centre to this edge.
                let k = 2 * e + 8;
                pieces.push(Piece { first_octant: ((k - 1) % 8) as u8, octants: 2, kind: PieceKind::Triangle([c, at(k - 1), at(k + 1)]) });
            }
        }
        for q in 0..4 {
            let (k, before, after) = (2 * q + 1, mid_in[q], mid_in[(q + 1) % 4]);
            if before && after {
                let corner = at(k);
                pieces.push(Piece {
                    first_octant: (2 * q) as u8,
                    octants: 2,
                    kind: PieceKind::Square(corner.0.min(c.0), corner.1.min(c.1), h),
                });
                continue;
            }
            if before {
                pieces.push(Piece { first_octant: (k - 1) as u8, octants: 1, kind: PieceKind::Triangle([c, at(k - 1), at(k)]) });
            }
            if after {
                pieces.push(Piece { first_octant: k as u8, octants: 1, kind: PieceKind::Triangle([c, at(k), at(k + 1)]) });
            }
        }
        let towards_eye = self.eye_grid.map_or(0.0, |(x, y)| (y - c.1 as f64).atan2(x - c.0 as f64));
        pieces.sort_by(|a, b| arc_key(a.first_octant, a.octants, towards_eye).total_cmp(&arc_key(b.first_octant, b.octants, towards_eye)));
        for p in pieces {
            match p.kind {
                PieceKind::Triangle(t) => self.triangle(t),
                PieceKind::Square(i, j, s) => self.square(i, j, s),
            }
        }
    }

    /// A leaf quad: its two triangles, the one across the diagonal from the
    /// eye first.
    fn quad(&mut self, i0: usize, j0: usize, size: usize) {
        let d = self.tree.quad_diagonal(i0, j0, size);
        let [a, b] = quad_triangles(i0, j0, size, d);
        // The diagonal runs from `from` to `to`; `b` lies to its left.
        let (from, to) = if d == 0 { ((i0, j0), (i0 + size, j0 + size)) } else { ((i0 + size, j0), (i0, j0 + size)) };
        let (a, b) = if d == 0 { (a, b) } else { (b, a) };
        let eye_left = self.eye_grid.is_some_and(|(x, y)| {
            let (dx, dy) = (to.0 as f64 - from.0 as f64, to.1 as f64 - from.1 as f64);
            dx * (y - from.1 as f64) - dy * (x - from.0 as f64) > 0.0
        });
        let (first, last) = if eye_left { (a, b) } else { (b, a) };
        self.triangle(first);
        self.triangle(last);
    }
}

impl TerrainTree {
    /// The diagonal the quad with corner (i0, j0) and side `size` is split along.
    pub(super) fn quad_diagonal(&self, i0: usize, j0: usize, size: usize) -> u8 {
        if size == 1 {
            self.cell_diagonal[j0 * self.cells + i0]
        } else {
            self.diagonal[self.vertex(i0 + size / 2, j0 + size / 2)]
        }
    }

    /// Refines tile `tile` (numbered `ty * tiles_per_side + tx`, as the
    /// scene's tile grid is) and hands each triangle, as three grid vertex
    /// indices counter-clockwise from above, to `emit`. With
    /// `cull_to_view`, a screen-space traversal leaves out nodes whose
    /// bounding box lies outside the camera's frustum.
    pub fn traverse(
        &self,
        tile: u32,
        refinement: Refinement,
        cull_to_view: bool,
        emit: &mut dyn FnMut([u32; 3]),
    ) -> Result<Stats, TerrainError> {
        let side = self.tiles_per_side();
        if tile >= side * side {
            return Err(TerrainError::NoSuchTile { tile, count: side * side });
        }
        let (field, value) = match refinement {
            Refinement::Screen { threshold_px, .. } => ("threshold_px", threshold_px),
            Refinement::Vertical { max_error_m } => ("max_error_m", max_error_m),
        };
        if !(value >= 0.0 && value.is_finite()) {
            return Err(TerrainError::Threshold { field, value });
        }
        let (camera, eye_grid) = match refinement {
            Refinement::Screen { camera, .. } => {
                (Some(camera), Some(((camera.eye.x - self.min_x) / self.spacing, (camera.eye.y - self.min_y) / self.spacing)))
            }
            Refinement::Vertical { .. } => (None, None),
        };
        let focal_px = camera.map_or(0.0, |c| c.focal_px());
        let mut walk =
            Walk { tree: self, refinement, eye_grid, cull: camera.filter(|_| cull_to_view), focal_px, stats: Stats::default(), emit };
        let (tx, ty) = ((tile % side) as usize, (tile / side) as usize);
        walk.square(tx * self.tile_cells, ty * self.tile_cells, self.tile_cells);
        Ok(walk.stats)
    }

    /// The level-of-detail mesh of one tile for `camera` at a screen-space
    /// error of `threshold_px` pixels, triangles back to front from the
    /// camera, with what lies outside its view frustum left out.
    pub fn tile_mesh(&self, tile: u32, camera: &Camera, threshold_px: f64) -> Result<Mesh, TerrainError> {
        let mut triangles = Vec::new();
        self.traverse(tile, Refinement::Screen { camera, threshold_px }, true, &mut |t| triangles.push(t))?;
        Ok(self.mesh_of(&triangles))
    }

    /// The mesh of one tile with no grid sample further than `max_error_m`
    /// from it vertically, whatever the view: tiles meshed with the same
    /// bound meet without cracks, so a terrain of them is watertight.
    pub fn tile_mesh_within(&self, tile: u32, max_error_m: f64) -> Result<Mesh, TerrainError> {
        let mut triangles = Vec::new();
        self.traverse(tile, Refinement::Vertical { max_error_m }, false, &mut |t| triangles.push(t))?;
        Ok(self.mesh_of(&triangles))
    }

    /// Triangles of grid vertex indices as a terrain mesh in the scene frame.
    fn mesh_of(&self, triangles: &[[u32; 3]]) -> Mesh {
        let mut mesh = Mesh::default();
        let mut local = std::collections::HashMap::new();
        for t in triangles {
            let tri = t.map(|v| {
                *local.entry(v).or_insert_with(|| {
                    mesh.vertices.push(self.position(v));
                    (mesh.vertices.len() - 1) as u32
                })
            });
            mesh.push_triangle(tri, Material::Terrain);
        }
        mesh
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::rough;
    use super::super::Diagonals;
    use super::*;
    use crate::scene::synthetic;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::{HashMap, HashSet};

    fn collect(t: &TerrainTree, tile: u32, r: Refinement, cull: bool) -> (Vec<[u32; 3]>, Stats) {
        let mut tris = Vec::new();
        let stats = t.traverse(tile, r, cull, &mut |x| tris.push(x)).unwrap();
        assert_eq!(stats.triangles, tris.len());
        (tris, stats)
    }

    fn everything(t: &TerrainTree, r: Refinement) -> Vec<[u32; 3]> {
        let n = t.tiles_per_side();
        (0..n * n).flat_map(|tile| collect(t, tile, r, false).0).collect()
    }

    /// A camera anywhere in a box around the terrain, looking anywhere.
    fn random_camera(t: &TerrainTree, rng: &mut ChaCha8Rng) -> Camera {
        let extent = t.cells as f64 * t.spacing;
        let (lo, hi) = t.heights.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &h| (a.min(h), b.max(h)));
        let eye = DVec3::new(
            t.min_x + rng.gen_range(-0.3..1.3) * extent,
            t.min_y + rng.gen_range(-0.3..1.3) * extent,
            rng.gen_range(lo as f64 - 5.0..hi as f64 + 0.5 * extent),
        );
        let forward = DVec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..0.5));
        let up = if forward.normalize().z.abs() > 0.95 { DVec3::X } else { DVec3::Z };
        Camera::look(eye, forward, up, rng.gen_range(30.0..100.0), 640, 480).unwrap()
    }

    /// Every edge inside the grid is shared by exactly two triangles that
    /// run along it in opposite directions, every edge on the grid's border
    /// by one, and the triangles cover the grid once: no crack, no
    /// T-junction, no overlap.
    fn assert_watertight(t: &TerrainTree, tris: &[[u32; 3]], what: &str) {
        let ij = |v: u32| t.ij(v as usize);
        let mut edges: HashMap<(u32, u32), Vec<bool>> = HashMap::new();
        let mut area2 = 0i64;
        for tri in tris {
            let p = tri.map(ij).map(|(i, j)| (i as i64, j as i64));
            let cross = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[1].1 - p[0].1) * (p[2].0 - p[0].0);
            assert!(cross > 0, "{what}: triangle {tri:?} is not counter-clockwise from above");
            area2 += cross;
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                edges.entry((a.min(b), a.max(b))).or_default().push(a < b);
            }
        }
        assert_eq!(area2, 2 * (t.cells * t.cells) as i64, "{what}: the triangles do not cover the grid once");
        let n = t.cells;
        for ((a, b), uses) in edges {
            let ((ia, ja), (ib, jb)) = (ij(a), ij(b));
            let border = (ia == ib && (ia == 0 || ia == n)) || (ja == jb && (ja == 0 || ja == n));
            if border {
                assert_eq!(uses.len(), 1, "{what}: border edge {:?}-{:?} used {} times", ij(a), ij(b), uses.len());
            } else {
                assert!(uses.len() == 2 && uses[0] != uses[1], "{what}: edge {:?}-{:?} is a crack or T-junction ({uses:?})", ij(a), ij(b));
            }
        }
    }

    #[test]
    fn no_cracks_inside_or_between_tiles_from_random_viewpoints() {
        let t = TerrainTree::new(&rough(129, 4.0, 7), 32, Diagonals::BestFit).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut fewest, mut most) = (usize::MAX, 0);
        for k in 0..48 {
            let cam = random_camera(&t, &mut rng);
            let threshold_px = [0.25, 1.0, 4.0, 16.0, rng.gen_range(0.1..40.0)][k % 5];
            let tris = everything(&t, Refinement::Screen { camera: &cam, threshold_px });
            assert_watertight(&t, &tris, &format!("eye {:?}, {threshold_px} px", cam.eye));
            (fewest, most) = (fewest.min(tris.len()), most.max(tris.len()));
        }
        // The views really were adaptive: neither all coarse nor all fine.
        assert!(fewest < 4000 && most > 6000 && most < 2 * 128 * 128, "{fewest}..{most} triangles");
        for bound in [0.0, 0.5, 2.0, 8.0] {
            assert_watertight(&t, &everything(&t, Refinement::Vertical { max_error_m: bound }), &format!("vertical {bound} m"));
        }
    }

    #[test]
    fn the_campus_terrain_has_no_cracks_between_its_256_tiles() {
        let scene = synthetic::generate(&synthetic::Params::default());
        let t = TerrainTree::for_tiles(&scene.terrain, &scene.tiles).unwrap();
        assert_eq!(t.tiles_per_side(), 16);
        let high = Camera::from_pose(&"-900,-1100,400,50,-25".parse().unwrap(), 60.0, 1024, 768).unwrap();
        let start = Camera::from_pose(&scene.start, 60.0, 1024, 768).unwrap();
        for (cam, px) in [(&start, 1.0), (&start, 4.0), (&high, 0.5), (&high, 16.0)] {
            assert_watertight(
                &t,
                &everything(&t, Refinement::Screen { camera: cam, threshold_px: px }),
                &format!("{:?} at {px} px", cam.eye),
            );
        }
    }

    /// Every ray from the eye meets the triangles in reverse output order:
    /// if it hits A before B, A was emitted after B.
    fn assert_back_to_front(t: &TerrainTree, tris: &[[u32; 3]], eye: DVec3, rng: &mut ChaCha8Rng, what: &str) -> usize {
        let p = |v: u32| t.position(v).as_dvec3();
        let corners: Vec<[DVec3; 3]> = tris.iter().map(|tri| tri.map(p)).collect();
        let mut pairs = 0;
        for _ in 0..400 {
            // Aimed through a random point of a random triangle, so most rays
            // hit something and the grazing ones pierce several folds.
            let [a, b, c] = corners[rng.gen_range(0..corners.len())];
            let (u, v) = (rng.gen_range(0.0..0.5), rng.gen_range(0.0..0.5));
            let dir = (a + (b - a) * u + (c - a) * v - eye).normalize();
            let mut hits: Vec<(f64, usize)> = Vec::new();
            for (k, [a, b, c]) in corners.iter().enumerate() {
                // Moller-Trumbore, in f64.
                let (e1, e2) = (*b - *a, *c - *a);
                let q = dir.cross(e2);
                let det = e1.dot(q);
                if det.abs() < 1e-12 {
                    continue;
                }
                let s = eye - *a;
                let u = s.dot(q) / det;
                let r = s.cross(e1);
                let v = dir.dot(r) / det;
                let d = e2.dot(r) / det;
                if u > 0.0 && v > 0.0 && u + v < 1.0 && d > 1e-9 {
                    hits.push((d, k));
                }
            }
            hits.sort_by(|a, b| a.0.total_cmp(&b.0));
            for x in 0..hits.len() {
                for y in x + 1..hits.len() {
                    let ((tn, near), (tf, far)) = (hits[x], hits[y]);
                    if tf - tn > 1e-7 * (1.0 + tn) {
                        pairs += 1;
                        assert!(
                            near > far,
                            "{what}: the ray {dir:?} meets triangle #{near} at {tn} before #{far} at {tf}, but #{near} was drawn first"
                        );
                    }
                }
            }
        }
        pairs
    }

    #[test]
    fn painters_order_agrees_with_ray_cast_depth() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let one_tile = TerrainTree::new(&rough(65, 3.0, 11), 64, Diagonals::BestFit).unwrap();
        let tiled = TerrainTree::new(&rough(129, 4.0, 4), 32, Diagonals::BestFit).unwrap();
        let mut pairs = 0;
        for k in 0..40 {
            let (t, tile) = if k % 2 == 0 { (&one_tile, 0) } else { (&tiled, rng.gen_range(0..16)) };
            let mut cam = random_camera(t, &mut rng);
            if k % 4 < 3 {
                // Mostly low eyes, in and just over the relief.
                cam.eye.z = rng.gen_range(-15.0..30.0);
            }
            let threshold_px = [0.0, 0.5, 2.0, 8.0][k % 4];
            let (tris, _) = collect(t, tile, Refinement::Screen { camera: &cam, threshold_px }, false);
            pairs += assert_back_to_front(t, &tris, cam.eye, &mut rng, &format!("eye {:?}, tile {tile}, {threshold_px} px", cam.eye));
        }
        // Eyes inside a tile's footprint and low over it, above it, outside it.
        for (eye, look) in
            [((96.0, 96.0, 2.0), (1.0, 0.3, -0.1)), ((96.0, 96.0, 300.0), (0.1, 0.2, -1.0)), ((-60.0, 90.0, 15.0), (1.0, 0.0, -0.2))]
        {
            let t = &one_tile;
            let eye = DVec3::new(t.min_x + eye.0, t.min_y + eye.1, eye.2);
            let cam = Camera::look(eye, DVec3::new(look.0, look.1, look.2), DVec3::Z, 90.0, 800, 600).unwrap();
            let (tris, _) = collect(t, 0, Refinement::Screen { camera: &cam, threshold_px: 1.0 }, false);
            pairs += assert_back_to_front(t, &tris, eye, &mut rng, &format!("eye {eye:?}"));
        }
        assert!(pairs > 5000, "only {pairs} ordered pairs were tested");
    }

    #[test]
    fn threshold_zero_gives_the_full_grid() {
        let t = TerrainTree::new(&rough(129, 4.0, 7), 32, Diagonals::BestFit).unwrap();
        let cam = Camera::from_pose(&"0,0,5000,0,-80".parse().unwrap(), 60.0, 640, 480).unwrap();
        for r in [Refinement::Screen { camera: &cam, threshold_px: 0.0 }, Refinement::Vertical { max_error_m: 0.0 }] {
            let tris = everything(&t, r);
            assert_eq!(tris.len(), 2 * 128 * 128);
            let mut cells = HashMap::new();
            for tri in &tris {
                let p = tri.map(|v| t.ij(v as usize));
                let (i0, j0) = (p.iter().map(|q| q.0).min().unwrap(), p.iter().map(|q| q.1).min().unwrap());
                assert!(p.iter().all(|q| q.0 <= i0 + 1 && q.1 <= j0 + 1), "{p:?} is not inside one cell");
                cells.entry((i0, j0)).or_insert_with(Vec::new).push(p);
            }
            assert_eq!(cells.len(), 128 * 128);
            for ((i0, j0), halves) in cells {
                let want = quad_triangles(i0, j0, 1, t.quad_diagonal(i0, j0, 1));
                let mut got = halves.clone();
                got.sort();
                let mut want = want.to_vec();
                want.sort();
                assert_eq!(got, want, "cell ({i0},{j0})");
            }
        }
    }

    #[test]
    fn a_larger_threshold_keeps_a_subset_of_the_vertices() {
        let scene = synthetic::generate(&synthetic::Params { tiles: 4, size: 640.0, ..Default::default() });
        let t = TerrainTree::for_tiles(&scene.terrain, &scene.tiles).unwrap();
        let cam = Camera::from_pose(&"-300,-300,60,45,-10".parse().unwrap(), 60.0, 1024, 768).unwrap();
        let mut last: Option<HashSet<u32>> = None;
        let mut counts = Vec::new();
        for px in [16.0, 4.0, 1.0, 0.0] {
            let tris = everything(&t, Refinement::Screen { camera: &cam, threshold_px: px });
            let verts: HashSet<u32> = tris.iter().flatten().copied().collect();
            if let Some(coarser) = &last {
                assert!(coarser.is_subset(&verts), "{px} px lost vertices of the coarser mesh");
            }
            counts.push(tris.len());
            last = Some(verts);
        }
        assert!(counts.windows(2).all(|w| w[0] < w[1]), "triangles at 16, 4, 1, 0 px: {counts:?}");
        assert_eq!(counts[3], 2 * 128 * 128);
    }

    #[test]
    fn subtrees_off_screen_are_not_expanded() {
        let t = TerrainTree::new(&rough(129, 4.0, 7), 32, Diagonals::BestFit).unwrap();
        // Looking up into the sky from above the terrain: only the root is looked at.
        let up = Camera::from_pose(&"0,0,200,30,60".parse().unwrap(), 60.0, 640, 480).unwrap();
        for tile in 0..16 {
            let (tris, s) = collect(&t, tile, Refinement::Screen { camera: &up, threshold_px: 1.0 }, true);
            assert_eq!((tris.len(), s.visited, s.culled), (0, 1, 1), "tile {tile}");
        }
        // Low over one tile corner, looking out over a corner of the grid.
        let cam =
            Camera::from_pose(&format!("{},{},25,225,-20", t.min_x + 140.0, t.min_y + 130.0).parse().unwrap(), 50.0, 640, 480).unwrap();
        let r = Refinement::Screen { camera: &cam, threshold_px: 1.0 };
        let (mut seen, mut all) = (0, 0);
        for tile in 0..16 {
            let (culled, sc) = collect(&t, tile, r, true);
            let (full, sf) = collect(&t, tile, r, false);
            assert!(sc.visited <= sf.visited);
            let kept: HashSet<[u32; 3]> = culled.iter().copied().collect();
            assert!(kept.is_subset(&full.iter().copied().collect()), "culling changed the refinement of tile {tile}");
            for tri in &full {
                let on_screen = tri.iter().any(|&v| {
                    cam.project(t.position(v).as_dvec3(), 1e-3).is_some_and(|(x, y)| x > 0.0 && y > 0.0 && x < 640.0 && y < 480.0)
                });
                assert!(!on_screen || kept.contains(tri), "tile {tile}: triangle {tri:?} is on screen but was culled");
            }
            (seen, all) = (seen + sc.visited, all + sf.visited);
        }
        assert!(seen * 3 < all, "culling looked at {seen} of {all} nodes");
    }

    #[test]
    fn a_tile_mesh_is_terrain_in_the_scene_frame() {
        let scene = synthetic::generate(&synthetic::Params { tiles: 4, size: 640.0, ..Default::default() });
        let t = TerrainTree::for_tiles(&scene.terrain, &scene.tiles).unwrap();
        let cam = Camera::from_pose(&"0,0,3000,0,-89".parse().unwrap(), 60.0, 640, 480).unwrap();
        for tile in [0u32, 5, 15] {
            let mesh = t.tile_mesh(tile, &cam, 0.0).unwrap();
            assert_eq!(mesh.triangles.len(), 2 * 32 * 32);
            assert!(mesh.materials.iter().all(|m| *m == Material::Terrain));
            let key = |v: &glam::Vec3| v.to_array().map(f32::to_bits);
            let ours: HashSet<_> = mesh.vertices.iter().map(key).collect();
            let theirs: HashSet<_> = scene.objects[tile as usize].mesh.vertices.iter().map(key).collect();
            assert_eq!(ours, theirs, "tile {tile}: vertices differ from the scene's tile mesh");
            assert_eq!(mesh.vertices.len(), 33 * 33);
        }
        assert_eq!(t.tile_mesh(16, &cam, 1.0).unwrap_err(), TerrainError::NoSuchTile { tile: 16, count: 16 });
        assert_eq!(t.tile_mesh(0, &cam, -1.0).unwrap_err(), TerrainError::Threshold { field: "threshold_px", value: -1.0 });
        let e = t.traverse(0, Refinement::Vertical { max_error_m: f64::NAN }, false, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("max_error_m is NaN"), "{e}");
    }

    #[test]
    fn the_order_key_puts_the_far_arc_first_and_the_eye_arc_last() {
        // Eye due east of the centre: the western arcs first, the eastern last.
        let east = 0.0;
        assert_eq!(arc_key(3, 2, east), 0.0); // W edge, spanning 135°..225°
        assert_eq!(arc_key(7, 2, east), f64::INFINITY); // E edge, spanning -45°..45°
        assert!(arc_key(1, 1, east) > arc_key(2, 1, east)); // north side: nearer the east, later
        assert!(arc_key(6, 1, east) > arc_key(5, 1, east)); // south side likewise
    }
}
