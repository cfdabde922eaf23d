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
                gap <= 0.0 || camera.focal_px() * error / gap > threshold_px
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
        for e in 0..4 {
            if !mid_in[e] {
                // The whole triangle from the centre to this edge.
                let k = 2 * e + 8;
                pieces.push(Piece { first_octant: ((k - 1) % 8) as u8, octants: 2, kind: PieceKind::Triangle([c, at(k - 1), at(k + 1)]) });
            }
        }
        for q in 0..4 {
            let (k, before, after) = (2 * q + 1, mid_in[q], mid_in[(q + 1) % 4]);
            if before && after {
                let corner = at(k);
                pieces.push(Piece { first_octant: (2 * q) as u8, octants: 2, kind: PieceKind::Square(corner.0.min(c.0), corner.1.min(c.1), h) });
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
    pub fn traverse(&self, tile: u32, refinement: Refinement, cull_to_view: bool, emit: &mut dyn FnMut([u32; 3])) -> Result<Stats, TerrainError> {
        let side = self.tiles_per_side();
        if tile >= side * side {
            return Err(TerrainError::NoSuchTile { tile, count: side * side });
        }
        let (camera, eye_grid) = match refinement {
            Refinement::Screen { camera, .. } => {
                (Some(camera), Some(((camera.eye.x - self.min_x) / self.spacing, (camera.eye.y - self.min_y) / self.spacing)))
            }
            Refinement::Vertical { .. } => (None, None),
        };
        let mut walk = Walk { tree: self, refinement, eye_grid, cull: camera.filter(|_| cull_to_view), stats: Stats::default(), emit };
        let (tx, ty) = ((tile % side) as usize, (tile / side) as usize);
        walk.square(tx * self.tile_cells, ty * self.tile_cells, self.tile_cells);
        Ok(walk.stats)
    }

    /// The level-of-detail mesh of one tile for `camera` at a screen-space
    /// error of `threshold_px` pixels, triangles back to front from the
    /// camera, with what lies outside its view frustum left out.
    pub fn tile_mesh(&self, tile: u32, camera: &Camera, threshold_px: f64) -> Result<Mesh, TerrainError> {
        let mut mesh = Mesh::default();
        let mut local = std::collections::HashMap::new();
        let mut triangles = Vec::new();
        self.traverse(tile, Refinement::Screen { camera, threshold_px }, true, &mut |t| triangles.push(t))?;
        for t in triangles {
            let tri = t.map(|v| {
                *local.entry(v).or_insert_with(|| {
                    mesh.vertices.push(self.position(v));
                    (mesh.vertices.len() - 1) as u32
                })
            });
            mesh.push_triangle(tri, Material::Terrain);
        }
        Ok(mesh)
    }
}
