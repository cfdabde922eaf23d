//! The scene: everything the director can make an impostor of. A scene is a
//! graph of nodes over a heightfield terrain cut into square tiles: tiles,
//! buildings (whose children are their walls and roof), groves of trees,
//! and blocks of tiles over all of them, and so on; plus the
//! classified ground, a sun and a sky map. Positions are metres relative to
//! `origin`. Scenes are built from a [`source::SceneSource`] by
//! [`build::from_source`].

pub mod blocks;
pub mod build;
pub mod file;
pub mod ground;
pub mod source;
pub mod synthetic;
pub mod trees;

use crate::camera::vec3;
use crate::geometry::{Aabb, Mesh};
use crate::sky::SkyMap;
pub use crate::terrain::{HeightField, TileGrid};
use glam::DVec3;
use trompe_proto::v1 as pb;

/// Fresnel reflectance of window glass at normal incidence, ((1.5 - 1) /
/// (1.5 + 1))^2; the browser reads it from SceneInfo.glass_f0.
pub const GLASS_F0: f32 = 0.04;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeKind {
    Tile,
    Building,
    Wall,
    Roof,
    Tree,
    /// The trees standing on one tile, as one node: what distant trees
    /// merge into (sec. 4.4.1, 5.4).
    Grove,
    /// A square set of tiles and everything on them, as one node: what
    /// distant terrain merges into ([`blocks`]).
    Block,
}

/// A node of the scene graph: something the director can make an impostor
/// of. Leaves carry geometry; a group's geometry is its descendants'.
#[derive(Clone, Debug)]
pub struct SceneObject {
    pub id: u32,
    pub name: String,
    pub kind: NodeKind,
    pub bounds: Aabb,
    /// Index of the terrain tile this object is, or stands on.
    pub tile: u32,
    /// Every tile it stands on or overhangs (empty for tiles).
    pub tiles: Vec<u32>,
    /// 0 for a terrain tile, 1 for an object standing on a tile.
    pub layer: u32,
    pub parent: Option<u32>,
    pub children: Vec<u32>,
    pub mesh: Mesh,
    /// A placed tree prototype (instead of a mesh of its own).
    pub instance: Option<trees::Placement>,
}

impl SceneObject {
    pub fn leaf(id: u32, name: String, kind: NodeKind, tile: u32, layer: u32, mesh: Mesh) -> Self {
        let bounds = mesh.bounds();
        SceneObject { id, name, kind, bounds, tile, tiles: Vec::new(), layer, parent: None, children: Vec::new(), mesh, instance: None }
    }

    pub fn group(id: u32, name: String, kind: NodeKind, tile: u32, layer: u32) -> Self {
        SceneObject {
            id,
            name,
            kind,
            bounds: Aabb::EMPTY,
            tile,
            tiles: Vec::new(),
            layer,
            parent: None,
            children: Vec::new(),
            mesh: Mesh::default(),
            instance: None,
        }
    }

    pub fn draw_order(&self) -> pb::DrawOrder {
        pb::DrawOrder { tile: self.tile, layer: self.layer, anchor: Some(vec3(self.bounds.center())), tiles: self.tiles.clone() }
    }
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub id: String,
    pub name: String,
    /// Absolute position of the scene origin in its projected system.
    pub origin: DVec3,
    pub bounds: Aabb,
    pub terrain: HeightField,
    pub tiles: TileGrid,
    /// The scene graph's nodes, indexed by id.
    pub objects: Vec<SceneObject>,
    /// The nodes that get impostors by default (a cut through the graph:
    /// every leaf below it is covered exactly once): the tiles and what
    /// stands on them.
    pub cut: Vec<u32>,
    /// The top of the graph, which a view's cut descends from: the block
    /// over the whole tile grid ([`blocks`]), or `cut` where there is one
    /// tile.
    pub roots: Vec<u32>,
    pub ground: ground::GroundMap,
    /// An aerial photo the terrain takes its albedo from, where it covers.
    pub orthophoto: Option<source::Orthophoto>,
    /// The tree models every placed tree is an instance of.
    pub trees: std::sync::Arc<trees::Prototypes>,
    /// Unit vector towards the sun (its apparent position).
    pub sun: DVec3,
    /// The sky map, drawn where rays miss and lighting every surface.
    pub sky: std::sync::Arc<SkyMap>,
    /// Where a new client starts.
    pub start: crate::camera::Pose,
    /// The terrain's LP02 quadtree, preprocessed the first time level of
    /// detail or occlusion culling asks for it; `None` when the height map
    /// is not a (2^k+1)-square grid tiled as the scene is.
    pub terrain_tree: std::sync::OnceLock<Option<std::sync::Arc<crate::terrain::TerrainTree>>>,
}

impl Scene {
    /// The terrain quadtree ([`Scene::terrain_tree`]), built on first use.
    pub fn terrain_tree(&self) -> Option<&crate::terrain::TerrainTree> {
        self.terrain_tree
            .get_or_init(|| crate::terrain::TerrainTree::for_tiles(&self.terrain, &self.tiles).ok().map(std::sync::Arc::new))
            .as_deref()
    }

    pub fn object(&self, id: u32) -> Option<&SceneObject> {
        self.objects.get(id as usize)
    }

    /// The leaves under `id` (itself if it is one).
    pub fn leaves(&self, id: u32) -> Vec<u32> {
        let mut out = Vec::new();
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            let o = &self.objects[n as usize];
            if o.children.is_empty() {
                out.push(n);
            } else {
                stack.extend(o.children.iter().rev());
            }
        }
        out
    }

    /// Every node under `id`, not `id` itself: its parts, their parts and
    /// so on.
    pub fn descendants(&self, id: u32) -> impl Iterator<Item = u32> + '_ {
        let mut stack = self.objects[id as usize].children.clone();
        std::iter::from_fn(move || {
            let n = stack.pop()?;
            stack.extend_from_slice(&self.objects[n as usize].children);
            Some(n)
        })
    }

    /// The groups above `id`, nearest first.
    pub fn ancestors(&self, id: u32) -> impl Iterator<Item = u32> + '_ {
        std::iter::successors(self.objects[id as usize].parent, |p| self.objects[*p as usize].parent)
    }

    /// Triangles stored: meshes, plus each tree model once.
    pub fn triangle_count(&self) -> usize {
        self.objects.iter().map(|o| o.mesh.triangles.len()).sum::<usize>() + self.trees.triangles()
    }

    /// Whether a node has geometry of its own (a mesh or a placed tree).
    pub fn has_geometry(&self, id: u32) -> bool {
        let o = &self.objects[id as usize];
        o.instance.is_some() || !o.mesh.triangles.is_empty()
    }

    pub fn info(&self, start: &crate::camera::Camera, error_threshold_px: f64) -> pb::SceneInfo {
        pb::SceneInfo {
            scene_id: self.id.clone(),
            name: self.name.clone(),
            origin: Some(vec3(self.origin)),
            bounds_min: Some(vec3(self.bounds.min)),
            bounds_max: Some(vec3(self.bounds.max)),
            tiles: Some(pb::TileGrid {
                min_x: self.tiles.min_x,
                min_y: self.tiles.min_y,
                tile_size: self.tiles.tile_size,
                nx: self.tiles.nx,
                ny: self.tiles.ny,
            }),
            sun_direction: Some(vec3(self.sun)),
            ground: Some(self.terrain.coarse(4)),
            initial_viewpoint: Some(start.to_viewpoint(0)),
            object_count: self.cut.len() as u32,
            error_threshold_px,
            sky_map: Some(self.sky.to_proto()),
            glass_f0: GLASS_F0,
        }
    }
}
