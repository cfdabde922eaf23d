//! Geometry that knows nothing of rendering: axis-aligned boxes and
//! triangle meshes in scene coordinates (metres, relative to the scene
//! origin, so float32 keeps millimetres anywhere in a campus).

use glam::{DVec3, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb { min: DVec3::splat(f64::INFINITY), max: DVec3::splat(f64::NEG_INFINITY) };

    pub fn new(min: DVec3, max: DVec3) -> Self {
        Aabb { min, max }
    }

    pub fn grow(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }

    /// Distance from `p` to the nearest point of the box (0 inside it).
    pub fn distance(&self, p: DVec3) -> f64 {
        (self.min - p).max(p - self.max).max(DVec3::ZERO).length()
    }

    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// The eight corners: the default key points of an impostor (sec. 3.3).
    pub fn corners(&self) -> [DVec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            DVec3::new(a.x, a.y, a.z),
            DVec3::new(b.x, a.y, a.z),
            DVec3::new(a.x, b.y, a.z),
            DVec3::new(b.x, b.y, a.z),
            DVec3::new(a.x, a.y, b.z),
            DVec3::new(b.x, a.y, b.z),
            DVec3::new(a.x, b.y, b.z),
            DVec3::new(b.x, b.y, b.z),
        ]
    }

    /// The twelve edges, as pairs of corner indices.
    pub const EDGES: [(usize, usize); 12] =
        [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)];
}

/// What a surface is made of; the shader turns it into albedo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Material {
    Terrain = 0,
    Brick = 1,
    Roof = 2,
    /// Trunk and branches of a tree (sec. 6.5).
    Bark = 3,
    /// One half of a leaf quad: the renderer cuts the leaf outline out of
    /// the quad, so leaf triangles come in pairs as [`Mesh::push_quad`] makes them.
    Leaf = 4,
}

/// An indexed triangle mesh with one material per triangle.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    pub materials: Vec<Material>,
}

impl Mesh {
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for v in &self.vertices {
            b.grow(v.as_dvec3());
        }
        b
    }

    pub fn push_triangle(&mut self, tri: [u32; 3], material: Material) {
        self.triangles.push(tri);
        self.materials.push(material);
    }

    /// Appends a convex planar quad (counter-clockwise seen from outside).
    pub fn push_quad(&mut self, corners: [Vec3; 4], material: Material) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&corners);
        self.push_triangle([base, base + 1, base + 2], material);
        self.push_triangle([base, base + 2, base + 3], material);
    }

    /// An axis-aligned box with walls of one material and a roof of another.
    pub fn push_box(&mut self, b: Aabb, wall: Material, roof: Material) {
        let c = b.corners().map(|c| c.as_vec3());
        // Corner index bits: x = 1, y = 2, z = 4.
        self.push_quad([c[0], c[1], c[5], c[4]], wall); // south (-y)
        self.push_quad([c[1], c[3], c[7], c[5]], wall); // east (+x)
        self.push_quad([c[3], c[2], c[6], c[7]], wall); // north (+y)
        self.push_quad([c[2], c[0], c[4], c[6]], wall); // west (-x)
        self.push_quad([c[4], c[5], c[7], c[6]], roof); // top
        self.push_quad([c[0], c[2], c[3], c[1]], wall); // bottom
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_faces_point_outwards() {
        let b = Aabb::new(DVec3::new(-1.0, -2.0, 0.0), DVec3::new(3.0, 4.0, 5.0));
        let mut m = Mesh::default();
        m.push_box(b, Material::Brick, Material::Roof);
        assert_eq!(m.triangles.len(), 12);
        let c = b.center().as_vec3();
        for t in &m.triangles {
            let [a, b1, c1] = t.map(|i| m.vertices[i as usize]);
            let n = (b1 - a).cross(c1 - a);
            let centroid = (a + b1 + c1) / 3.0;
            assert!(n.dot(centroid - c) > 0.0, "inward face {t:?}");
        }
        assert_eq!(m.bounds(), b);
    }
}
