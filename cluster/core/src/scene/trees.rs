//! Procedural trees (paper sec. 6.5): a tree's seed picks the maps of an
//! iterated function system, which is grown into bark cylinders and leaf
//! quads with a conservative bound for every branch subtree; a few
//! prototypes per species stand in for thousands of trees, each placed by a
//! seeded transform (`render::embree::SceneBuilder` instances them).
//!
//! **IFS tree.** The base shape is the trunk, a tapered cylinder from
//! (0,0,0) to (0,0,1) in its own frame; a tree is the set `A = B ∪ ⋃ f_i(A)`
//! for a handful of similarity maps `f_i(x) = t_i + s_i R_i x` (contraction
//! `s_i < 1`). Every node of the tree is one composition of maps (its
//! frame); its own geometry is the trunk seen through that frame.
//!
//! **Expansion and leaf clusters.** The IFS is expanded explicitly only
//! while a branch is longer than `expand_to` trunk lengths. A child map too
//! small to expand becomes a *leaf cluster*: the leaf positions of map `j`'s
//! whole subtree are computed once per tree (`clusters[j]`, in the frame of
//! the map) and placed through the parent's frame, so the image is the same
//! as expanding the IFS further, at a fraction of the matrix products.
//!
//! **Bounds** (after Lawlor and Hart, "Bounding iterated function systems
//! using convex optimization"). A ball `(c, r)` that contains `B` and
//! satisfies `|f_i(c) - c| + s_i r <= r` for every map contains each
//! `f_i(ball)`, hence the whole attractor. We minimise the smallest such
//! `r(c) = max(max_i |f_i(c) - c| / (1 - s_i), max_{p in B} |p - c|)`, a
//! convex function of `c`, by pattern search; a node's subtree then lies in
//! its frame's image of that ball, grown by the reach of a leaf.
//!
//! Same seed, same tree, on every machine: ChaCha8 draws, `libm` for the
//! trigonometry, no threads, and only +, -, *, / and sqrt on the results.

use super::source::{Species, Tree};
use crate::geometry::{Aabb, Material, Mesh};
use crate::hash::splitmix64;
use glam::{DAffine3, DMat3, DVec3, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use std::ops::Range;

/// Fraction of a leaf quad inside the leaf outline: the area of
/// `|2s - 1| <= sin(pi t)` over the unit square, `2 / pi`.
pub const LEAF_AREA_FRACTION: f64 = 2.0 / PI;

/// Whether point `(s, t)` of a leaf quad (s across the leaf, t from stalk
/// to tip, both in [0, 1]) lies inside the leaf outline: a pointed leaf,
/// widest in the middle. The renderer's intersection filter calls this for
/// every ray that meets a leaf quad, so leaves have their shape up close and
/// average to [`LEAF_AREA_FRACTION`] of the quad far away (sec. 6.5's
/// "single splat with alpha scaled to the leaf's area coverage").
#[inline]
pub fn leaf_covers(s: f32, t: f32) -> bool {
    (2.0 * s - 1.0).abs() < (std::f32::consts::PI * t).sin()
}

/// Point `(s, t)` on a leaf quad from Embree's barycentrics `(u, v)` on one
/// of its two triangles, as [`Mesh::push_quad`] splits corners
/// `[c0, c1, c2, c3]` into `[c0, c1, c2]` (first) and `[c0, c2, c3]`
/// (second). Leaf quads are laid out `c0` stalk-left, `c1` stalk-right,
/// `c2` tip-right, `c3` tip-left.
#[inline]
pub fn leaf_quad_point(second_half: bool, u: f32, v: f32) -> (f32, f32) {
    if second_half {
        (u, u + v)
    } else {
        (u + v, v)
    }
}

/// A similarity `x -> offset + scale * rot * x`: one map of the IFS, or the
/// frame of a node (a composition of maps).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    pub rot: DMat3,
    pub scale: f64,
    pub offset: DVec3,
}

impl Similarity {
    pub const IDENTITY: Similarity = Similarity { rot: DMat3::IDENTITY, scale: 1.0, offset: DVec3::ZERO };

    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.offset + self.rot * p * self.scale
    }

    /// `self ∘ inner`: first `inner`, then `self`.
    pub fn then_after(&self, inner: &Similarity) -> Similarity {
        Similarity { rot: self.rot * inner.rot, scale: self.scale * inner.scale, offset: self.apply(inner.offset) }
    }
}

/// A sphere, the shape of an IFS bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub center: DVec3,
    pub radius: f64,
}

impl Sphere {
    pub fn aabb(&self) -> Aabb {
        Aabb::new(self.center - DVec3::splat(self.radius), self.center + DVec3::splat(self.radius))
    }
}

/// One node of a tree: a branch and everything that grows from it.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeNode {
    pub parent: Option<u32>,
    pub children: Vec<u32>,
    /// Maps composed from the trunk (the root is 0).
    pub depth: u32,
    /// The IFS bound of the subtree, in model coordinates (metres).
    pub sphere: Sphere,
    /// A conservative box of the subtree: the sphere's box, cut down to the
    /// parent's box (both contain the subtree, so their intersection does).
    pub bounds: Aabb,
    /// The subtree's triangles in `TreeModel::mesh` (nodes are emitted in
    /// pre-order, so a subtree's triangles are contiguous).
    pub triangles: Range<u32>,
    /// Leaf clusters placed at this node (its children too small to expand).
    pub clusters: u32,
}

/// One generated tree, in model coordinates: metres, the base of the trunk
/// at the origin, z up.
#[derive(Clone, Debug)]
pub struct TreeModel {
    pub species: Species,
    pub seed: u64,
    /// Bark cylinders and leaf quads; every leaf quad is two consecutive
    /// `Material::Leaf` triangles laid out as [`leaf_quad_point`] says.
    pub mesh: Mesh,
    /// Linear albedo of each triangle: bark by species, leaves drawn from
    /// the species' leaf colour distribution with one seed per leaf cluster
    /// (`cluster_seed(tree seed, cluster id)`).
    pub albedo: Vec<Vec3>,
    /// Pre-order: `nodes[0]` is the trunk, the whole tree.
    pub nodes: Vec<TreeNode>,
    /// The exact box of the mesh.
    pub bounds: Aabb,
    /// Height of the highest branch tip or leaf stalk above the base.
    pub height: f64,
    pub leaves: usize,
}

impl TreeModel {
    pub fn bark_triangles(&self) -> usize {
        self.mesh.materials.iter().filter(|m| **m == Material::Bark).count()
    }

    pub fn leaf_triangles(&self) -> usize {
        self.mesh.materials.iter().filter(|m| **m == Material::Leaf).count()
    }
}

/// The seed of leaf cluster `cluster` of the tree seeded `tree`: its leaves'
/// colours are drawn from a ChaCha stream with this seed (sec. 6.5: "the
/// pseudorandom seed value set consistently for each leaf cluster").
pub fn cluster_seed(tree: u64, cluster: u32) -> u64 {
    splitmix64(tree ^ splitmix64(cluster as u64 ^ 0x6c65_6166))
}

/// How a species grows, in trunk lengths (the trunk is 1 long) unless
/// stated in metres.
#[derive(Clone, Copy, Debug)]
struct Habit {
    /// A leader map continuing the stem upwards: (scale, tilt in degrees).
    leader: Option<([f64; 2], [f64; 2])>,
    /// Side branches: count, where along the parent they start, scale, tilt.
    laterals: usize,
    along: [f64; 2],
    scale: [f64; 2],
    tilt: [f64; 2],
    /// Trunk radius at the base, and top radius over base radius.
    radius: f64,
    taper: f64,
    /// About how many leaves a tree has: branches are expanded down to the
    /// length at which the leaf clusters add up to this.
    leaves: usize,
    /// A cluster holds a leaf at the tip of every sub-branch at least this
    /// fraction of the cluster's own length.
    cluster_to: f64,
    /// Leaf length and width in metres.
    leaf: [f64; 2],
    /// How far leaves turn from their branch's direction.
    leaf_spread: f64,
    /// Linear albedo of bark, and the two ends of the leaf colour range.
    bark: [f32; 3],
    leaf_lo: [f32; 3],
    leaf_hi: [f32; 3],
    /// Typical heights in metres.
    heights: [f64; 2],
}

fn habit(species: Species) -> Habit {
    match species {
        Species::Broadleaf => Habit {
            leader: None,
            laterals: 3,
            along: [0.82, 1.0],
            scale: [0.58, 0.70],
            tilt: [26.0, 46.0],
            radius: 0.075,
            taper: 0.7,
            leaves: 3000,
            cluster_to: 0.3,
            leaf: [0.42, 0.30],
            leaf_spread: 0.9,
            bark: [0.10, 0.075, 0.05],
            leaf_lo: [0.040, 0.100, 0.018],
            leaf_hi: [0.110, 0.150, 0.035],
            heights: [8.0, 20.0],
        },
        Species::Conifer => Habit {
            leader: Some(([0.80, 0.84], [0.0, 3.0])),
            laterals: 3,
            along: [0.85, 1.0],
            scale: [0.27, 0.33],
            tilt: [78.0, 100.0],
            radius: 0.05,
            taper: 0.85,
            leaves: 6000,
            cluster_to: 0.35,
            leaf: [0.5, 0.11],
            leaf_spread: 0.5,
            bark: [0.085, 0.055, 0.04],
            leaf_lo: [0.018, 0.045, 0.020],
            leaf_hi: [0.035, 0.075, 0.030],
            heights: [10.0, 25.0],
        },
        Species::Columnar => Habit {
            leader: Some(([0.74, 0.79], [0.0, 4.0])),
            laterals: 3,
            along: [0.45, 1.0],
            scale: [0.42, 0.50],
            tilt: [14.0, 26.0],
            radius: 0.06,
            taper: 0.8,
            leaves: 3000,
            cluster_to: 0.45,
            leaf: [0.30, 0.20],
            leaf_spread: 0.8,
            bark: [0.13, 0.12, 0.10],
            leaf_lo: [0.035, 0.085, 0.025],
            leaf_hi: [0.070, 0.125, 0.035],
            heights: [6.0, 12.0],
        },
    }
}

/// The typical height range of a species, in metres.
pub fn height_range(species: Species) -> [f64; 2] {
    habit(species).heights
}

fn rot_z(a: f64) -> DMat3 {
    let (s, c) = (libm::sin(a), libm::cos(a));
    DMat3::from_cols(DVec3::new(c, s, 0.0), DVec3::new(-s, c, 0.0), DVec3::Z)
}

fn rot_x(a: f64) -> DMat3 {
    let (s, c) = (libm::sin(a), libm::cos(a));
    DMat3::from_cols(DVec3::X, DVec3::new(0.0, c, s), DVec3::new(0.0, -s, c))
}

/// A branch map: start `along` the parent's axis, turn by `azimuth` about
/// it, tilt away from it by `tilt`, and spin about the new axis by `spin`.
fn branch(along: f64, azimuth: f64, tilt: f64, spin: f64, scale: f64) -> Similarity {
    Similarity { rot: rot_z(azimuth) * rot_x(tilt) * rot_z(spin), scale, offset: DVec3::new(0.0, 0.0, along) }
}

fn range(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    if r[1] > r[0] {
        rng.gen_range(r[0]..r[1])
    } else {
        r[0]
    }
}

/// The IFS maps of one tree.
fn maps(h: &Habit, rng: &mut ChaCha8Rng) -> Vec<Similarity> {
    let mut maps = Vec::new();
    // The golden angle between successive whorls keeps branches of
    // neighbouring levels from lining up.
    let golden = PI * (3.0 - libm::sqrt(5.0));
    if let Some((scale, tilt)) = h.leader {
        let s = range(rng, scale);
        let t = range(rng, tilt).to_radians();
        maps.push(branch(1.0, rng.gen_range(0.0..2.0 * PI), t, golden, s));
    }
    let phase = rng.gen_range(0.0..2.0 * PI);
    for k in 0..h.laterals {
        let azimuth = phase + 2.0 * PI * (k as f64 + rng.gen_range(-0.15..0.15)) / h.laterals as f64;
        let along = range(rng, h.along);
        let tilt = range(rng, h.tilt).to_radians();
        let scale = range(rng, h.scale);
        maps.push(branch(along, azimuth, tilt, rng.gen_range(0.0..2.0 * PI), scale));
    }
    maps
}

/// The smallest ball (by pattern search over its centre) that contains the
/// thick trunk and is mapped into itself by every map.
fn ifs_bound(maps: &[Similarity], radius: f64) -> Sphere {
    let r = |c: DVec3| {
        let trunk = c.length().max((c - DVec3::Z).length()) + radius;
        maps.iter().fold(trunk, |r, m| r.max((m.apply(c) - c).length() / (1.0 - m.scale)))
    };
    let mut c = DVec3::new(0.0, 0.0, 1.0);
    let mut best = r(c);
    let mut step = 0.5;
    let dirs: Vec<DVec3> =
        (0..27).filter(|&k| k != 13).map(|k| DVec3::new((k % 3) as f64 - 1.0, ((k / 3) % 3) as f64 - 1.0, (k / 9) as f64 - 1.0)).collect();
    while step > 1e-4 {
        let mut moved = false;
        for d in &dirs {
            let p = c + *d * step;
            let v = r(p);
            if v < best {
                (c, best, moved) = (p, v, true);
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    Sphere { center: c, radius: best }
}

/// A leaf of a cluster: where its stalk is and which way it points, in the
/// frame of the cluster's map.
#[derive(Clone, Copy, Debug)]
struct LeafSpot {
    at: DVec3,
    axis: DVec3,
    side: DVec3,
}

fn unit(rng: &mut ChaCha8Rng) -> DVec3 {
    loop {
        let v = DVec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let l2 = v.length_squared();
        if l2 > 1e-4 && l2 <= 1.0 {
            return v / libm::sqrt(l2);
        }
    }
}

/// Cluster `j`: a leaf at the tip of every sub-branch of map `j`'s subtree
/// at least `cluster_to` of the map's own scale, in the frame of map `j`'s
/// parent (so a parent frame places it directly).
fn cluster(maps: &[Similarity], j: usize, h: &Habit, rng: &mut ChaCha8Rng) -> Vec<LeafSpot> {
    let mut spots = Vec::new();
    let min = maps[j].scale * h.cluster_to;
    let mut stack = vec![maps[j]];
    while let Some(f) = stack.pop() {
        let tip = f.apply(DVec3::Z);
        let dir = f.rot * DVec3::Z;
        let axis = (dir + unit(rng) * h.leaf_spread - DVec3::Z * 0.25).normalize_or(dir);
        let side = axis.cross(unit(rng)).normalize_or(axis.any_orthonormal_vector());
        spots.push(LeafSpot { at: tip, axis, side });
        for m in maps {
            let g = f.then_after(m);
            if g.scale >= min {
                stack.push(g);
            }
        }
    }
    spots
}

struct Grower<'a> {
    h: &'a Habit,
    maps: &'a [Similarity],
    clusters: &'a [Vec<LeafSpot>],
    bound: Sphere,
    /// Model metres per trunk length.
    k: f64,
    /// Branches shorter than this many trunk lengths become leaf clusters.
    expand_to: f64,
    /// Farthest a leaf reaches from its stalk, in metres.
    leaf_reach: f64,
    seed: u64,
    mesh: Mesh,
    albedo: Vec<Vec3>,
    nodes: Vec<TreeNode>,
    next_cluster: u32,
}

impl Grower<'_> {
    fn to_model(&self, p: DVec3) -> Vec3 {
        (p * self.k).as_vec3()
    }

    fn grow(&mut self, frame: Similarity, parent: Option<u32>, depth: u32) -> u32 {
        let id = self.nodes.len() as u32;
        let sphere = Sphere {
            center: frame.apply(self.bound.center) * self.k,
            // A millimetre for the float32 rounding of vertices.
            radius: frame.scale * self.bound.radius * self.k + self.leaf_reach + 1e-3,
        };
        let mut bounds = sphere.aabb();
        if let Some(p) = parent {
            let pb = self.nodes[p as usize].bounds;
            bounds = Aabb::new(bounds.min.max(pb.min), bounds.max.min(pb.max));
        }
        let first = self.mesh.triangles.len() as u32;
        self.nodes.push(TreeNode { parent, children: Vec::new(), depth, sphere, bounds, triangles: first..first, clusters: 0 });
        self.bark(&frame);
        for (j, m) in self.maps.iter().enumerate() {
            let child = frame.then_after(m);
            if child.scale < self.expand_to {
                self.leaf_cluster(&frame, j);
                self.nodes[id as usize].clusters += 1;
            }
        }
        for m in self.maps {
            let child = frame.then_after(m);
            if child.scale >= self.expand_to {
                let c = self.grow(child, Some(id), depth + 1);
                self.nodes[id as usize].children.push(c);
            }
        }
        self.nodes[id as usize].triangles.end = self.mesh.triangles.len() as u32;
        id
    }

    /// The node's trunk: a tapered tube with fewer sides on thinner branches.
    fn bark(&mut self, f: &Similarity) {
        let r0 = self.h.radius;
        let r1 = r0 * self.h.taper;
        let metres = f.scale * r0 * self.k;
        let sides = if metres > 0.12 {
            7
        } else if metres > 0.04 {
            5
        } else {
            3
        };
        let base = self.mesh.vertices.len() as u32;
        for k in 0..sides {
            let a = 2.0 * PI * k as f64 / sides as f64;
            let (s, c) = (libm::sin(a), libm::cos(a));
            let v0 = self.to_model(f.apply(DVec3::new(c * r0, s * r0, 0.0)));
            let v1 = self.to_model(f.apply(DVec3::new(c * r1, s * r1, 1.0)));
            self.mesh.vertices.push(v0);
            self.mesh.vertices.push(v1);
        }
        let bark = Vec3::from_array(self.h.bark);
        for k in 0..sides {
            let (a0, a1) = (base + 2 * k, base + 2 * k + 1);
            let (b0, b1) = (base + 2 * ((k + 1) % sides), base + 2 * ((k + 1) % sides) + 1);
            self.mesh.push_triangle([a0, b0, b1], Material::Bark);
            self.mesh.push_triangle([a0, b1, a1], Material::Bark);
            self.albedo.extend([bark, bark]);
        }
    }

    /// Places cluster `j` through `frame`, leaves sized in metres, colours
    /// from the cluster's own seeded stream.
    fn leaf_cluster(&mut self, frame: &Similarity, j: usize) {
        let id = self.next_cluster;
        self.next_cluster += 1;
        let mut rng = ChaCha8Rng::seed_from_u64(cluster_seed(self.seed, id));
        let (lo, hi) = (Vec3::from_array(self.h.leaf_lo), Vec3::from_array(self.h.leaf_hi));
        let tone = lo.lerp(hi, rng.gen_range(0.0..1.0));
        let [len, wid] = self.h.leaf;
        for spot in &self.clusters[j] {
            let at = frame.apply(spot.at) * self.k;
            let axis = frame.rot * spot.axis * len;
            let side = frame.rot * spot.side * (0.5 * wid);
            let corners = [at - side, at + side, at + side + axis, at - side + axis].map(|p| p.as_vec3());
            self.mesh.push_quad(corners, Material::Leaf);
            let c = tone * rng.gen_range(0.8..1.2) + (hi - lo) * rng.gen_range(-0.15..0.15);
            let c = c.max(Vec3::splat(0.005));
            self.albedo.extend([c, c]);
        }
    }
}

/// Grows the tree of `species` from `seed`, `height` metres tall (to its
/// highest branch tip or leaf stalk; a leaf may reach a leaf length higher).
pub fn generate(species: Species, seed: u64, height: f64) -> TreeModel {
    let h = habit(species);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let maps = maps(&h, &mut rng);
    let bound = ifs_bound(&maps, h.radius);
    let clusters: Vec<_> = (0..maps.len()).map(|j| cluster(&maps, j, &h, &mut rng)).collect();
    let expand_to = expansion_for(&maps, &clusters, h.leaves);
    let top = skeleton_top(&maps, &clusters, expand_to);
    let [len, wid] = h.leaf;
    let mut g = Grower {
        h: &h,
        maps: &maps,
        clusters: &clusters,
        bound,
        k: height / top,
        expand_to,
        leaf_reach: libm::sqrt(len * len + 0.25 * wid * wid),
        seed,
        mesh: Mesh::default(),
        albedo: Vec::new(),
        nodes: Vec::new(),
        next_cluster: 0,
    };
    g.grow(Similarity::IDENTITY, None, 0);
    let bounds = g.mesh.bounds();
    let leaves = g.mesh.materials.iter().filter(|m| **m == Material::Leaf).count() / 2;
    TreeModel { species, seed, mesh: g.mesh, albedo: g.albedo, nodes: g.nodes, bounds, height, leaves }
}

/// Leaves of the tree whose branches are expanded down to `expand_to`.
fn leaf_count(maps: &[Similarity], clusters: &[Vec<LeafSpot>], expand_to: f64) -> usize {
    let mut n = 0;
    let mut stack = vec![Similarity::IDENTITY];
    while let Some(f) = stack.pop() {
        for (j, m) in maps.iter().enumerate() {
            let g = f.then_after(m);
            if g.scale >= expand_to {
                stack.push(g);
            } else {
                n += clusters[j].len();
            }
        }
    }
    n
}

/// The expansion length that gives about `target` leaves: bisection on a
/// log scale (fewer leaves as fewer branches are expanded).
fn expansion_for(maps: &[Similarity], clusters: &[Vec<LeafSpot>], target: usize) -> f64 {
    let (mut lo, mut hi) = (libm::log(0.01), libm::log(0.6));
    for _ in 0..20 {
        let mid = 0.5 * (lo + hi);
        if leaf_count(maps, clusters, libm::exp(mid)) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    libm::exp(hi)
}

/// Height of the highest branch tip or leaf stalk, in trunk lengths.
fn skeleton_top(maps: &[Similarity], clusters: &[Vec<LeafSpot>], expand_to: f64) -> f64 {
    let mut top: f64 = 1.0;
    let mut stack = vec![Similarity::IDENTITY];
    while let Some(f) = stack.pop() {
        top = top.max(f.apply(DVec3::Z).z);
        for (j, m) in maps.iter().enumerate() {
            let g = f.then_after(m);
            if g.scale >= expand_to {
                stack.push(g);
            } else {
                top = clusters[j].iter().fold(top, |t, s| t.max(f.apply(s.at).z));
            }
        }
    }
    top
}

/// How many prototypes each species gets by default.
pub const PROTOTYPE_VARIANTS: usize = 6;

/// A few trees per species that stand in for every tree of the scene: a
/// tree's seed picks one and a transform for it ([`Prototypes::place`]),
/// so 10,000 trees cost the triangles of `3 * variants` models.
#[derive(Clone, Debug)]
pub struct Prototypes {
    /// `models[species_index(s) * variants + v]`.
    pub models: Vec<TreeModel>,
    pub variants: usize,
}

/// Where and how one tree stands: which prototype, and the model-to-scene
/// transform (rotation about z by a seeded angle, uniform scale to the
/// tree's height, translation to its base).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub prototype: usize,
    pub transform: DAffine3,
}

impl Placement {
    /// A conservative scene-space box: the prototype's box, transformed.
    pub fn bounds(&self, model: &TreeModel) -> Aabb {
        let mut b = Aabb::EMPTY;
        for c in model.bounds.corners() {
            b.grow(self.transform.transform_point3(c));
        }
        b
    }
}

pub const SPECIES: [Species; 3] = [Species::Broadleaf, Species::Conifer, Species::Columnar];

fn species_index(s: Species) -> usize {
    match s {
        Species::Broadleaf => 0,
        Species::Conifer => 1,
        Species::Columnar => 2,
    }
}

impl Prototypes {
    /// `variants` trees of each species, from fixed variant seeds, each
    /// the middle of its species' height range.
    pub fn generate(variants: usize) -> Prototypes {
        let mut models = Vec::with_capacity(3 * variants);
        for s in SPECIES {
            let [lo, hi] = habit(s).heights;
            for v in 0..variants {
                let seed = splitmix64(0x7072_6f74 ^ ((species_index(s) as u64) << 32) ^ v as u64);
                models.push(generate(s, seed, 0.5 * (lo + hi)));
            }
        }
        Prototypes { models, variants }
    }

    pub fn model(&self, species: Species, variant: usize) -> &TreeModel {
        &self.models[species_index(species) * self.variants + variant]
    }

    /// The prototype and transform of `tree`, standing on ground at
    /// height `ground_z`: a function of its seed, species and height only.
    pub fn place(&self, tree: &Tree, ground_z: f64) -> Placement {
        let mut rng = ChaCha8Rng::seed_from_u64(splitmix64(tree.seed ^ 0x0070_6c61_6365));
        let variant = rng.gen_range(0..self.variants);
        let angle = rng.gen_range(0.0..2.0 * PI);
        let prototype = species_index(tree.species) * self.variants + variant;
        let scale = tree.height / self.models[prototype].height;
        let linear = rot_z(angle) * scale;
        let transform = DAffine3::from_mat3_translation(linear, DVec3::new(tree.position.x, tree.position.y, ground_z));
        Placement { prototype, transform }
    }

    pub fn triangles(&self) -> usize {
        self.models.iter().map(|m| m.mesh.triangles.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn mesh_bytes(m: &TreeModel) -> Vec<u8> {
        let mut b = Vec::new();
        for v in &m.mesh.vertices {
            for c in v.to_array() {
                b.extend(c.to_le_bytes());
            }
        }
        for t in &m.mesh.triangles {
            for i in t {
                b.extend(i.to_le_bytes());
            }
        }
        b.extend(m.mesh.materials.iter().map(|m| *m as u8));
        for a in &m.albedo {
            for c in a.to_array() {
                b.extend(c.to_le_bytes());
            }
        }
        b
    }

    #[test]
    fn the_same_seed_grows_the_same_tree() {
        for s in SPECIES {
            let a = generate(s, 42, 14.0);
            let b = generate(s, 42, 14.0);
            assert_eq!(mesh_bytes(&a), mesh_bytes(&b));
            assert_eq!(a.nodes, b.nodes);
            let c = generate(s, 43, 14.0);
            assert_ne!(mesh_bytes(&a), mesh_bytes(&c), "{s:?}: another seed, another tree");
        }
    }

    #[test]
    fn sizes_are_those_of_trees() {
        for s in SPECIES {
            let [lo, hi] = height_range(s);
            for seed in 0..4 {
                let t = generate(s, seed, 0.5 * (lo + hi));
                let top = t.bounds.max.z;
                assert!(top > t.height - 0.01 && top < t.height + 0.6, "{s:?} {seed}: top {top} for {}", t.height);
                assert!(t.bounds.min.z > -0.1 * t.height, "{s:?} {seed}: reaches {} below ground", t.bounds.min.z);
                assert!((1000..8000).contains(&t.leaves), "{s:?} {seed}: {} leaves", t.leaves);
                assert_eq!(t.albedo.len(), t.mesh.triangles.len());
                assert_eq!(t.mesh.materials.len(), t.mesh.triangles.len());
            }
        }
    }

    #[test]
    fn species_have_their_own_shapes() {
        // Crown width over height, averaged over seeds: conifers and
        // columnar trees are narrower than broadleaves, columnar the most.
        let ratio = |s: Species| {
            (0..4)
                .map(|seed| {
                    let t = generate(s, seed, 15.0);
                    let size = t.bounds.size();
                    0.5 * (size.x + size.y) / size.z
                })
                .sum::<f64>()
                / 4.0
        };
        let (b, c, k) = (ratio(Species::Broadleaf), ratio(Species::Conifer), ratio(Species::Columnar));
        assert!(b > c && c > k, "width/height: broadleaf {b:.2}, conifer {c:.2}, columnar {k:.2}");
        assert!(k < 0.45, "columnar {k:.2}");
        assert!(b > 0.6, "broadleaf {b:.2}");
    }

    #[test]
    fn every_node_bound_contains_its_subtree() {
        for s in SPECIES {
            for seed in 0..3 {
                let t = generate(s, seed, 15.0);
                assert!(t.nodes.len() > 10);
                for (i, n) in t.nodes.iter().enumerate() {
                    for tri in &t.mesh.triangles[n.triangles.start as usize..n.triangles.end as usize] {
                        for &v in tri {
                            let p = t.mesh.vertices[v as usize].as_dvec3();
                            assert!(n.bounds.contains(p), "{s:?} {seed} node {i}: {p} outside {:?}", n.bounds);
                            assert!((p - n.sphere.center).length() <= n.sphere.radius);
                        }
                    }
                    for &c in &n.children {
                        let child = &t.nodes[c as usize];
                        assert_eq!(child.parent, Some(i as u32));
                        assert!(child.triangles.start >= n.triangles.start && child.triangles.end <= n.triangles.end);
                    }
                }
                assert_eq!(t.nodes[0].triangles, 0..t.mesh.triangles.len() as u32);
            }
        }
    }

    #[test]
    fn the_bound_is_not_loose_beyond_reason() {
        // The root's sphere against the mesh's exact box: a sphere around a
        // crown is larger, but not by orders of magnitude.
        for s in SPECIES {
            let t = generate(s, 7, 15.0);
            let r = t.nodes[0].sphere.radius;
            let half = 0.5 * t.bounds.size().max_element();
            assert!(r >= half, "{s:?}: radius {r} under half the longest side {half}");
            assert!(r < 2.0 * half, "{s:?}: radius {r} vs half the longest side {half}");
        }
    }

    #[test]
    fn a_broken_bound_would_be_caught() {
        // The containment test above can fail: shrink the IFS ball and
        // some vertex falls outside.
        let t = generate(Species::Broadleaf, 3, 15.0);
        let n = &t.nodes[0];
        let small = Sphere { center: n.sphere.center, radius: 0.6 * n.sphere.radius };
        assert!(t.mesh.vertices.iter().any(|v| (v.as_dvec3() - small.center).length() > small.radius));
    }

    #[test]
    fn leaf_outline_covers_two_over_pi_of_the_quad() {
        let n = 400;
        let mut inside = 0;
        for j in 0..n {
            for i in 0..n {
                let (s, t) = ((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                inside += leaf_covers(s, t) as u32;
            }
        }
        let f = inside as f64 / (n * n) as f64;
        assert!((f - LEAF_AREA_FRACTION).abs() < 2e-3, "{f}");
    }

    #[test]
    fn leaf_quad_points_match_push_quad() {
        // The barycentrics of each half map back onto the quad's corners.
        assert_eq!(leaf_quad_point(false, 0.0, 0.0), (0.0, 0.0));
        assert_eq!(leaf_quad_point(false, 1.0, 0.0), (1.0, 0.0));
        assert_eq!(leaf_quad_point(false, 0.0, 1.0), (1.0, 1.0));
        assert_eq!(leaf_quad_point(true, 1.0, 0.0), (1.0, 1.0));
        assert_eq!(leaf_quad_point(true, 0.0, 1.0), (0.0, 1.0));
    }

    #[test]
    fn placement_follows_the_seed() {
        let p = Prototypes::generate(2);
        let tree = |seed| Tree { position: DVec2::new(10.0, -4.0), species: Species::Conifer, height: 18.0, seed };
        let a = p.place(&tree(5), 3.0);
        assert_eq!(a, p.place(&tree(5), 3.0));
        assert!(p.models[a.prototype].species == Species::Conifer);
        let others: Vec<_> = (6..30).map(|s| p.place(&tree(s), 3.0)).collect();
        assert!(others.iter().any(|o| o.transform != a.transform));
        assert!(others.iter().any(|o| o.prototype != a.prototype));
        // The base lands on the ground at the tree's position; the top at
        // the tree's height.
        let base = a.transform.transform_point3(DVec3::ZERO);
        assert!((base - DVec3::new(10.0, -4.0, 3.0)).length() < 1e-9);
        let m = &p.models[a.prototype];
        let top = a.transform.transform_point3(DVec3::new(0.0, 0.0, m.height));
        assert!((top.z - 21.0).abs() < 1e-9);
        let b = a.bounds(m);
        for v in m.mesh.vertices.iter().step_by(7) {
            assert!(b.contains(a.transform.transform_point3(v.as_dvec3())));
        }
    }
}
