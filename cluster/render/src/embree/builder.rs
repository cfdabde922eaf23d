//! Scenes of meshes and instances, for trees (sec. 6.5) and anything else
//! placed many times: a [`SceneBuilder`] attaches meshes (leaf quads cut to
//! the leaf outline by an Embree filter) and instances of prototype BVHs,
//! and builds one [`Bvh`] whose [`Bvh::trace`] reports world-space hits.
//!
//! ```no_run
//! use std::sync::Arc;
//! use trompe_render::embree::{BuildQuality, Device, SceneBuilder};
//! use trompe_core::scene::{source::{Species, Tree}, trees::Prototypes};
//!
//! let device = Device::new().unwrap();
//! let protos = Prototypes::generate(6);
//! // One BVH per prototype, built once.
//! let bvhs: Vec<Arc<_>> = protos.models.iter()
//!     .map(|m| Arc::new(SceneBuilder::single(&device, &m.mesh, BuildQuality::High).unwrap()))
//!     .collect();
//! let tree = Tree { position: glam::DVec2::new(5.0, 7.0), species: Species::Conifer, height: 18.0, seed: 9 };
//! let mut scene = SceneBuilder::new(&device, BuildQuality::Medium);
//! let at = protos.place(&tree, 0.0);
//! let inst = scene.add_instance(&bvhs[at.prototype], &at.transform).unwrap();
//! let bvh = scene.build().unwrap();
//! if let Some(hit) = bvh.trace(glam::Vec3::new(-50.0, 7.0, 6.0), glam::Vec3::X, 0.0, f32::INFINITY) {
//!     assert_eq!(hit.instance, Some(inst));
//!     let _albedo = protos.models[at.prototype].albedo[hit.prim as usize];
//! }
//! ```

use super::{BuildQuality, Bvh, Device, EmbreeError};
use glam::{DAffine3, Mat3, Vec3};
use std::os::raw::{c_int, c_void};
use std::sync::Arc;
use trompe_core::geometry::{Material, Mesh};
use trompe_core::scene::trees::{leaf_covers, leaf_quad_point};
use trompe_embree_sys as sys;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    Embree(#[from] EmbreeError),
    #[error(
        "triangle {triangle} {tri:?} is a leaf but not one half of a quad as Mesh::push_quad makes them \
         ([b, b+1, b+2] or [b, b+2, b+3])"
    )]
    UnpairedLeaf { triangle: usize, tri: [u32; 3] },
    #[error("a prototype may not itself hold instances (Embree here instances one level deep)")]
    NestedInstance,
    #[error("instance transform {0:?} is singular or not finite")]
    BadTransform(DAffine3),
}

/// How the leaf filter treats a triangle; one byte per triangle, read by
/// the filter through the geometry's user pointer.
const SOLID: u8 = 0;
const LEAF_FIRST: u8 = 1;
const LEAF_SECOND: u8 = 2;

/// What a [`Bvh`] built here keeps besides its Embree scene.
pub(crate) struct Extra {
    /// Per top-level geometry id: the matrix that takes its geometric
    /// normals to world space (inverse transpose of an instance's linear
    /// part; identity for meshes).
    normal: Vec<Mat3>,
    /// Instanced prototypes, alive as long as the scene that uses them.
    _prototypes: Vec<Arc<Bvh>>,
    /// Leaf codes of each filtered mesh: the filters' user pointers point
    /// into these boxes, so they must not move or drop before the scene.
    _codes: Vec<Box<[u8]>>,
    /// Triangles stored in this scene and its prototypes, each counted once.
    triangles: usize,
    instances: usize,
}

/// Builds a [`Bvh`] of meshes and instances. Geometry ids (a hit's `geom`
/// for meshes, its `instance` for instances) count up from 0 in the order
/// things are added.
pub struct SceneBuilder {
    device: Device,
    scene: sys::RTCScene,
    quality: BuildQuality,
    extra: Extra,
    /// Prototypes already counted, by scene pointer.
    counted: Vec<usize>,
}

// The scene is only touched through &mut self until it is built.
unsafe impl Send for SceneBuilder {}

impl Drop for SceneBuilder {
    fn drop(&mut self) {
        if !self.scene.is_null() {
            unsafe { sys::rtcReleaseScene(self.scene) }
        }
    }
}

/// Embree calls this for every candidate hit on a mesh with leaves, for
/// closest-hit and shadow rays alike: a hit on a leaf quad outside the leaf
/// outline is rejected, and the ray goes on as if the quad were not there.
unsafe extern "C" fn leaf_filter(args: *const c_void) {
    let a = &*(args as *const sys::RTCFilterFunctionNArguments);
    let codes = a.geometryUserPtr as *const u8;
    for i in 0..a.N {
        let valid = a.valid.add(i as usize);
        if *valid == 0 {
            continue;
        }
        let prim = *sys::rtc_hit_n_u32(a.hit, a.N, i, sys::RTC_HITN_PRIM_ID);
        let code = *codes.add(prim as usize);
        if code == SOLID {
            continue;
        }
        let u = f32::from_bits(*sys::rtc_hit_n_u32(a.hit, a.N, i, sys::RTC_HITN_U));
        let v = f32::from_bits(*sys::rtc_hit_n_u32(a.hit, a.N, i, sys::RTC_HITN_V));
        let (s, t) = leaf_quad_point(code == LEAF_SECOND, u, v);
        if !leaf_covers(s, t) {
            *valid = 0;
        }
    }
}

/// Leaf codes of a mesh, or `None` if it has no leaves.
fn leaf_codes(mesh: &Mesh) -> Result<Option<Box<[u8]>>, SceneError> {
    if !mesh.materials.contains(&Material::Leaf) {
        return Ok(None);
    }
    let codes = mesh
        .triangles
        .iter()
        .zip(&mesh.materials)
        .enumerate()
        .map(|(k, (t, m))| match m {
            Material::Leaf if t[1] == t[0] + 1 && t[2] == t[0] + 2 => Ok(LEAF_FIRST),
            Material::Leaf if t[1] == t[0] + 2 && t[2] == t[0] + 3 => Ok(LEAF_SECOND),
            Material::Leaf => Err(SceneError::UnpairedLeaf { triangle: k, tri: *t }),
            _ => Ok(SOLID),
        })
        .collect::<Result<Vec<u8>, _>>()?;
    Ok(Some(codes.into_boxed_slice()))
}

impl SceneBuilder {
    pub fn new(device: &Device, quality: BuildQuality) -> SceneBuilder {
        let scene = unsafe { sys::rtcNewScene(device.0 .0) };
        unsafe {
            sys::rtcSetSceneBuildQuality(scene, quality as c_int);
            sys::rtcSetSceneFlags(scene, sys::RTC_SCENE_FLAG_ROBUST);
        }
        SceneBuilder {
            device: device.clone(),
            scene,
            quality,
            extra: Extra { normal: Vec::new(), _prototypes: Vec::new(), _codes: Vec::new(), triangles: 0, instances: 0 },
            counted: Vec::new(),
        }
    }

    /// A BVH of one mesh: what a prototype is.
    pub fn single(device: &Device, mesh: &Mesh, quality: BuildQuality) -> Result<Bvh, SceneError> {
        let mut b = SceneBuilder::new(device, quality);
        b.add_mesh(mesh)?;
        Ok(b.build()?)
    }

    /// Attaches a triangle mesh; a hit's `prim` is its triangle index.
    /// `Material::Leaf` triangles are cut to the leaf outline.
    pub fn add_mesh(&mut self, mesh: &Mesh) -> Result<u32, SceneError> {
        let codes = leaf_codes(mesh)?;
        let dev = self.device.0 .0;
        let id = unsafe {
            let g = sys::rtcNewGeometry(dev, sys::RTC_GEOMETRY_TYPE_TRIANGLE);
            sys::rtcSetGeometryBuildQuality(g, self.quality as c_int);
            // Embree may read 16 bytes at the last vertex: one spare slot.
            let vb = sys::rtcSetNewGeometryBuffer(g, sys::RTC_BUFFER_TYPE_VERTEX, 0, sys::RTC_FORMAT_FLOAT3, 12, mesh.vertices.len() + 1)
                as *mut [f32; 3];
            let ib = sys::rtcSetNewGeometryBuffer(g, sys::RTC_BUFFER_TYPE_INDEX, 0, sys::RTC_FORMAT_UINT3, 12, mesh.triangles.len())
                as *mut [u32; 3];
            if vb.is_null() || ib.is_null() {
                sys::rtcReleaseGeometry(g);
                self.device.check("allocating geometry buffers")?;
                return Err(EmbreeError::Call { code: sys::RTC_ERROR_OUT_OF_MEMORY, doing: "allocating geometry buffers" }.into());
            }
            for (k, v) in mesh.vertices.iter().enumerate() {
                *vb.add(k) = v.to_array();
            }
            *vb.add(mesh.vertices.len()) = [0.0; 3];
            std::ptr::copy_nonoverlapping(mesh.triangles.as_ptr(), ib, mesh.triangles.len());
            if let Some(codes) = codes {
                sys::rtcSetGeometryUserData(g, codes.as_ptr() as *mut c_void);
                sys::rtcSetGeometryIntersectFilterFunction(g, Some(leaf_filter));
                sys::rtcSetGeometryOccludedFilterFunction(g, Some(leaf_filter));
                self.extra._codes.push(codes);
            }
            sys::rtcCommitGeometry(g);
            let id = sys::rtcAttachGeometry(self.scene, g);
            sys::rtcReleaseGeometry(g);
            id
        };
        self.device.check("attaching a mesh")?;
        self.set_normal(id, Mat3::IDENTITY);
        self.extra.triangles += mesh.triangles.len();
        Ok(id)
    }

    /// Places `prototype` with `transform` (prototype coordinates to this
    /// scene's); a hit on it reports `instance: Some(id)` with `geom` and
    /// `prim` as in the prototype. The prototype's triangles are stored
    /// once however often it is placed.
    pub fn add_instance(&mut self, prototype: &Arc<Bvh>, transform: &DAffine3) -> Result<u32, SceneError> {
        let linear = transform.matrix3.as_mat3();
        let det = linear.determinant();
        if !det.is_finite() || det.abs() < 1e-12 || !transform.translation.is_finite() {
            return Err(SceneError::BadTransform(*transform));
        }
        if prototype.extra.as_ref().is_some_and(|e| e.instances > 0) {
            return Err(SceneError::NestedInstance);
        }
        // Column-major 3x4: the three columns of the linear part, then the
        // translation (RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR).
        let t = transform.translation.as_vec3();
        let mut xfm = [0f32; 12];
        xfm[0..3].copy_from_slice(&linear.x_axis.to_array());
        xfm[3..6].copy_from_slice(&linear.y_axis.to_array());
        xfm[6..9].copy_from_slice(&linear.z_axis.to_array());
        xfm[9..12].copy_from_slice(&t.to_array());
        let id = unsafe {
            let g = sys::rtcNewGeometry(self.device.0 .0, sys::RTC_GEOMETRY_TYPE_INSTANCE);
            sys::rtcSetGeometryInstancedScene(g, prototype.scene);
            sys::rtcSetGeometryTransform(g, 0, sys::RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xfm.as_ptr() as *const c_void);
            sys::rtcCommitGeometry(g);
            let id = sys::rtcAttachGeometry(self.scene, g);
            sys::rtcReleaseGeometry(g);
            id
        };
        self.device.check("attaching an instance")?;
        self.set_normal(id, linear.inverse().transpose());
        let key = prototype.scene as usize;
        if !self.counted.contains(&key) {
            self.counted.push(key);
            self.extra.triangles += prototype.triangle_count();
            self.extra._prototypes.push(prototype.clone());
        }
        self.extra.instances += 1;
        Ok(id)
    }

    fn set_normal(&mut self, id: u32, m: Mat3) {
        let id = id as usize;
        if self.extra.normal.len() <= id {
            self.extra.normal.resize(id + 1, Mat3::IDENTITY);
        }
        self.extra.normal[id] = m;
    }

    pub fn build(mut self) -> Result<Bvh, EmbreeError> {
        let scene = std::mem::replace(&mut self.scene, std::ptr::null_mut());
        unsafe { sys::rtcCommitScene(scene) };
        let extra = std::mem::replace(
            &mut self.extra,
            Extra { normal: Vec::new(), _prototypes: Vec::new(), _codes: Vec::new(), triangles: 0, instances: 0 },
        );
        let bvh = Bvh { scene, _device: self.device.0.clone(), extra: Some(Box::new(extra)) };
        self.device.check("building a BVH")?;
        Ok(bvh)
    }
}

/// A hit in a scene of meshes and instances, in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneHit {
    pub t: f32,
    /// Geometric normal in world space, not normalized, in the winding's
    /// direction (an instance's object-space normal, transformed).
    pub ng: Vec3,
    /// Barycentrics on the hit triangle.
    pub u: f32,
    pub v: f32,
    /// The mesh hit: a top-level geometry id, or, inside an instance, the
    /// geometry id within the prototype.
    pub geom: u32,
    pub prim: u32,
    /// The instance hit, if any (its top-level geometry id).
    pub instance: Option<u32>,
}

impl Bvh {
    /// The closest hit along `org + t dir` for t in (tnear, tfar), leaves
    /// cut to their outline and instances resolved.
    pub fn trace(&self, org: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> Option<SceneHit> {
        let mut rh = sys::RTCRayHit {
            ray: super::ray(org, dir, tnear, tfar),
            hit: sys::RTCHit { geomID: sys::RTC_INVALID_GEOMETRY_ID, instID: [sys::RTC_INVALID_GEOMETRY_ID], ..Default::default() },
        };
        let mut ctx = sys::RTCIntersectContext::new(sys::RTC_INTERSECT_CONTEXT_FLAG_COHERENT);
        super::census::note(self.scene, &rh.ray, false);
        unsafe { sys::rtcIntersect1(self.scene, &mut ctx, &mut rh) };
        if rh.hit.geomID == sys::RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        let h = rh.hit;
        let instance = (h.instID[0] != sys::RTC_INVALID_GEOMETRY_ID).then_some(h.instID[0]);
        let ng = Vec3::new(h.Ng_x, h.Ng_y, h.Ng_z);
        let top = instance.unwrap_or(h.geomID) as usize;
        let ng = match self.extra.as_ref().and_then(|e| e.normal.get(top)) {
            Some(m) => *m * ng,
            None => ng,
        };
        Some(SceneHit { t: rh.ray.tfar, ng, u: h.u, v: h.v, geom: h.geomID, prim: h.primID, instance })
    }

    /// Triangles this BVH stores, each once: its meshes' and its
    /// prototypes' (however many times each is placed). Only known for
    /// BVHs from a [`SceneBuilder`]; 0 otherwise.
    pub fn triangle_count(&self) -> usize {
        self.extra.as_ref().map_or(0, |e| e.triangles)
    }

    /// Instances placed in this BVH.
    pub fn instance_count(&self) -> usize {
        self.extra.as_ref().map_or(0, |e| e.instances)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DVec2, DVec3};
    use trompe_core::geometry::Aabb;
    use trompe_core::scene::source::{Species, Tree};
    use trompe_core::scene::trees::{Prototypes, LEAF_AREA_FRACTION};

    fn leaf_quad(size: f32) -> Mesh {
        let mut m = Mesh::default();
        // In the plane x = 0, facing -x; s along y, t along z.
        let h = 0.5 * size;
        m.push_quad([Vec3::new(0.0, -h, -h), Vec3::new(0.0, h, -h), Vec3::new(0.0, h, h), Vec3::new(0.0, -h, h)], Material::Leaf);
        m
    }

    #[test]
    fn a_far_leaf_averages_to_its_area_and_a_near_one_has_its_shape() {
        let dev = Device::new().unwrap();
        let bvh = SceneBuilder::single(&dev, &leaf_quad(0.3), BuildQuality::High).unwrap();
        // Many jittered rays from far away through the quad's square: the
        // fraction that hits is the leaf's share of the quad.
        let n = 256;
        let mut state = 12345u64;
        let mut rnd = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let (mut hits, mut shadowed) = (0, 0);
        for j in 0..n {
            for i in 0..n {
                let y = -0.15 + 0.3 * (i as f32 + rnd()) / n as f32;
                let z = -0.15 + 0.3 * (j as f32 + rnd()) / n as f32;
                let eye = Vec3::new(-2000.0, 0.0, 0.0);
                let dir = (Vec3::new(0.0, y, z) - eye).normalize();
                hits += bvh.trace(eye, dir, 0.0, f32::INFINITY).is_some() as u32;
                shadowed += bvh.occluded(eye, dir, 0.0, f32::INFINITY) as u32;
            }
        }
        let alpha = hits as f64 / (n * n) as f64;
        assert!((alpha - LEAF_AREA_FRACTION).abs() < 0.01, "coverage {alpha} vs {LEAF_AREA_FRACTION}");
        assert_eq!(hits, shadowed, "shadow rays see the same leaf");
        // Up close: the middle is leaf, the corners are not.
        let o = Vec3::new(-1.0, 0.0, 0.0);
        assert!(bvh.trace(o, Vec3::X, 0.0, 10.0).is_some());
        for (y, z) in [(-0.14, -0.14), (0.14, 0.14), (0.14, -0.14), (-0.14, 0.14), (0.1, 0.12)] {
            assert!(bvh.trace(Vec3::new(-1.0, y, z), Vec3::X, 0.0, 10.0).is_none(), "corner ({y}, {z})");
            assert!(!bvh.occluded(Vec3::new(-1.0, y, z), Vec3::X, 0.0, 10.0), "shadow through corner ({y}, {z})");
        }
        // The same quad as bark is solid everywhere.
        let mut solid = leaf_quad(0.3);
        solid.materials.fill(Material::Bark);
        let bvh = SceneBuilder::single(&dev, &solid, BuildQuality::High).unwrap();
        assert!(bvh.trace(Vec3::new(-1.0, 0.14, 0.14), Vec3::X, 0.0, 10.0).is_some());
    }

    #[test]
    fn a_leaf_that_is_not_a_quad_half_is_refused() {
        let dev = Device::new().unwrap();
        let mut m = leaf_quad(1.0);
        m.triangles[1] = [0, 3, 1];
        assert!(matches!(SceneBuilder::single(&dev, &m, BuildQuality::Low), Err(SceneError::UnpairedLeaf { triangle: 1, .. })));
    }

    #[test]
    fn an_instance_is_hit_where_its_transformed_prototype_is() {
        let dev = Device::new().unwrap();
        let mut cube = Mesh::default();
        cube.push_box(Aabb::new(DVec3::splat(-1.0), DVec3::splat(1.0)), Material::Bark, Material::Bark);
        let proto = Arc::new(SceneBuilder::single(&dev, &cube, BuildQuality::High).unwrap());
        let angle = 30f64.to_radians();
        let xf = DAffine3::from_mat3_translation(DMat3::from_rotation_z(angle) * 2.0, DVec3::new(10.0, 20.0, 0.0));
        let mut b = SceneBuilder::new(&dev, BuildQuality::Medium);
        let ground = b.add_mesh(&cube).unwrap();
        let inst = b.add_instance(&proto, &xf).unwrap();
        let bvh = b.build().unwrap();
        // From far along the instance's rotated -x axis, towards its centre:
        // the face is 2 m (scale 2 x half-size 1) from the centre.
        let axis = (DMat3::from_rotation_z(angle) * DVec3::X).as_vec3();
        let c = Vec3::new(10.0, 20.0, 0.0);
        let hit = bvh.trace(c - axis * 20.0, axis, 0.0, f32::INFINITY).unwrap();
        assert_eq!(hit.instance, Some(inst));
        assert_eq!(hit.geom, 0, "the prototype's own mesh");
        assert!((hit.t - 18.0).abs() < 1e-4, "t {}", hit.t);
        assert!(hit.ng.normalize().dot(-axis) > 0.9999, "normal {:?} vs {:?}", hit.ng.normalize(), -axis);
        // The untransformed mesh is still at the origin.
        let h0 = bvh.trace(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY).unwrap();
        assert_eq!((h0.instance, h0.geom), (None, ground));
        assert!((h0.t - 4.0).abs() < 1e-5);
        assert!(bvh.occluded(c - axis * 20.0, axis, 0.0, 19.0));
        assert!(!bvh.occluded(c - axis * 20.0, axis, 0.0, 17.9));
        assert_eq!(bvh.triangle_count(), 24, "the cube, and the prototype's cube, once each");
    }

    #[test]
    fn instance_normals_use_the_inverse_transpose() {
        // A slanted face x + y = 1 stretched 2x along x becomes x/2 + y = 1:
        // its normal is (0.5, 1), not the stretched (2, 1).
        let dev = Device::new().unwrap();
        let mut m = Mesh {
            vertices: vec![Vec3::new(1.0, 0.0, -1.0), Vec3::new(0.0, 1.0, -1.0), Vec3::new(0.0, 1.0, 1.0), Vec3::new(1.0, 0.0, 1.0)],
            ..Default::default()
        };
        m.push_triangle([0, 1, 2], Material::Brick);
        m.push_triangle([0, 2, 3], Material::Brick);
        let proto = Arc::new(SceneBuilder::single(&dev, &m, BuildQuality::High).unwrap());
        let mut b = SceneBuilder::new(&dev, BuildQuality::Medium);
        b.add_instance(&proto, &DAffine3::from_scale(DVec3::new(2.0, 1.0, 1.0))).unwrap();
        let bvh = b.build().unwrap();
        let hit = bvh.trace(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0).normalize(), 0.0, f32::INFINITY).unwrap();
        let n = hit.ng.normalize();
        let want = Vec3::new(0.5, 1.0, 0.0).normalize();
        assert!(n.dot(want).abs() > 0.9999, "normal {n:?}, want ±{want:?}");
        // The hit point lies on the stretched plane.
        let p = Vec3::new(1.0, 1.0, 0.0).normalize() * hit.t;
        assert!((p.x / 2.0 + p.y - 1.0).abs() < 1e-5, "{p:?}");
    }

    #[test]
    fn ten_thousand_trees_store_only_their_prototypes_triangles() {
        let dev = Device::new().unwrap();
        let protos = Prototypes::generate(2);
        let bvhs: Vec<Arc<Bvh>> =
            protos.models.iter().map(|m| Arc::new(SceneBuilder::single(&dev, &m.mesh, BuildQuality::Medium).unwrap())).collect();
        let mut b = SceneBuilder::new(&dev, BuildQuality::Medium);
        let mut placements = Vec::new();
        for k in 0..10_000u64 {
            let species = [Species::Broadleaf, Species::Conifer, Species::Columnar][(k % 3) as usize];
            let pos = DVec2::new((k % 100) as f64 * 12.0, (k / 100) as f64 * 12.0);
            let tree = Tree { position: pos, species, height: 8.0 + (k % 7) as f64, seed: k };
            let at = protos.place(&tree, 0.0);
            b.add_instance(&bvhs[at.prototype], &at.transform).unwrap();
            placements.push((tree, at));
        }
        let bvh = b.build().unwrap();
        assert_eq!(bvh.instance_count(), 10_000);
        assert_eq!(bvh.triangle_count(), protos.triangles(), "only the prototypes' triangles");
        assert!(protos.triangles() < 100_000);
        // A ray down onto a trunk's base region hits that tree's instance.
        let (tree, at) = &placements[4321];
        let hit = bvh
            .trace(Vec3::new(tree.position.x as f32 - 3.0, tree.position.y as f32, 0.6), Vec3::X, 0.0, 6.0)
            .expect("the trunk of tree 4321");
        assert_eq!(hit.instance, Some(4321), "{at:?}");
    }
}
