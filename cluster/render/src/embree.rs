//! A thin safe wrapper over Embree 3: a device, and committed triangle
//! BVHs that answer closest-hit and any-hit queries from many threads.
//! Scenes with leaves and instances come from [`SceneBuilder`].

mod builder;
pub mod census;
pub use builder::{SceneBuilder, SceneError, SceneHit};

use glam::Vec3;
use std::ffi::CStr;
use std::os::raw::{c_char, c_int, c_void};
use std::sync::Arc;
use trompe_core::geometry::Mesh;
use trompe_embree_sys as sys;

#[derive(Debug, thiserror::Error)]
pub enum EmbreeError {
    #[error("Embree could not create a device (is libembree3 installed and the CPU supported?)")]
    NoDevice,
    #[error("Embree reported error {code} while {doing}")]
    Call { code: i32, doing: &'static str },
}

struct DeviceHandle(sys::RTCDevice);
// Embree devices are thread safe.
unsafe impl Send for DeviceHandle {}
unsafe impl Sync for DeviceHandle {}

impl Drop for DeviceHandle {
    fn drop(&mut self) {
        unsafe { sys::rtcReleaseDevice(self.0) }
    }
}

unsafe extern "C" fn log_error(_user: *mut c_void, code: c_int, message: *const c_char) {
    let text = if message.is_null() { "".into() } else { CStr::from_ptr(message).to_string_lossy() };
    tracing::error!(code, "embree: {text}");
}

#[derive(Clone)]
pub struct Device(Arc<DeviceHandle>);

impl Device {
    pub fn new() -> Result<Self, EmbreeError> {
        let d = unsafe { sys::rtcNewDevice(std::ptr::null()) };
        if d.is_null() {
            return Err(EmbreeError::NoDevice);
        }
        unsafe { sys::rtcSetDeviceErrorFunction(d, Some(log_error), std::ptr::null_mut()) };
        Ok(Device(Arc::new(DeviceHandle(d))))
    }

    fn check(&self, doing: &'static str) -> Result<(), EmbreeError> {
        match unsafe { sys::rtcGetDeviceError(self.0 .0) } {
            sys::RTC_ERROR_NONE => Ok(()),
            code => Err(EmbreeError::Call { code, doing }),
        }
    }

    /// Builds a BVH over the meshes; a hit's `geom` is the index of its mesh.
    pub fn build<'a>(&self, meshes: impl IntoIterator<Item = &'a Mesh>, quality: BuildQuality) -> Result<Bvh, EmbreeError> {
        let dev = self.0 .0;
        unsafe {
            let scene = sys::rtcNewScene(dev);
            sys::rtcSetSceneBuildQuality(scene, quality as c_int);
            sys::rtcSetSceneFlags(scene, sys::RTC_SCENE_FLAG_ROBUST);
            for mesh in meshes {
                let g = sys::rtcNewGeometry(dev, sys::RTC_GEOMETRY_TYPE_TRIANGLE);
                sys::rtcSetGeometryBuildQuality(g, quality as c_int);
                // Embree may read 16 bytes at the last vertex: one spare slot.
                let vb =
                    sys::rtcSetNewGeometryBuffer(g, sys::RTC_BUFFER_TYPE_VERTEX, 0, sys::RTC_FORMAT_FLOAT3, 12, mesh.vertices.len() + 1)
                        as *mut [f32; 3];
                let ib = sys::rtcSetNewGeometryBuffer(g, sys::RTC_BUFFER_TYPE_INDEX, 0, sys::RTC_FORMAT_UINT3, 12, mesh.triangles.len())
                    as *mut [u32; 3];
                if vb.is_null() || ib.is_null() {
                    self.check("allocating geometry buffers")?;
                    return Err(EmbreeError::Call { code: sys::RTC_ERROR_OUT_OF_MEMORY, doing: "allocating geometry buffers" });
                }
                for (k, v) in mesh.vertices.iter().enumerate() {
                    *vb.add(k) = v.to_array();
                }
                *vb.add(mesh.vertices.len()) = [0.0; 3];
                std::ptr::copy_nonoverlapping(mesh.triangles.as_ptr(), ib, mesh.triangles.len());
                sys::rtcCommitGeometry(g);
                sys::rtcAttachGeometry(scene, g);
                sys::rtcReleaseGeometry(g);
            }
            sys::rtcCommitScene(scene);
            let bvh = Bvh { scene, _device: self.0.clone(), extra: None };
            self.check("building a BVH")?;
            Ok(bvh)
        }
    }
}

#[derive(Clone, Copy, Debug)]
#[repr(i32)]
pub enum BuildQuality {
    Low = sys::RTC_BUILD_QUALITY_LOW,
    Medium = sys::RTC_BUILD_QUALITY_MEDIUM,
    High = sys::RTC_BUILD_QUALITY_HIGH,
}

/// A committed Embree scene.
pub struct Bvh {
    scene: sys::RTCScene,
    _device: Arc<DeviceHandle>,
    /// What a [`SceneBuilder`] scene keeps alive and knows about itself.
    extra: Option<Box<builder::Extra>>,
}
// A committed Embree scene may be queried from any number of threads.
unsafe impl Send for Bvh {}
unsafe impl Sync for Bvh {}

impl Drop for Bvh {
    fn drop(&mut self) {
        unsafe { sys::rtcReleaseScene(self.scene) }
    }
}

/// A single ray for `rtcIntersect1`/`rtcOccluded1`.
pub(crate) fn ray(org: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> sys::RTCRay {
    sys::RTCRay {
        org_x: org.x,
        org_y: org.y,
        org_z: org.z,
        tnear,
        dir_x: dir.x,
        dir_y: dir.y,
        dir_z: dir.z,
        time: 0.0,
        tfar,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

impl Bvh {
    /// Whether anything lies along `org + t dir` for t in (tnear, tfar).
    pub fn occluded(&self, org: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> bool {
        let mut ray = ray(org, dir, tnear, tfar);
        let mut ctx = sys::RTCIntersectContext::new(sys::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        census::note(self.scene, &ray, true);
        unsafe { sys::rtcOccluded1(self.scene, &mut ctx, &mut ray) };
        ray.tfar == f32::NEG_INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use trompe_core::geometry::{Aabb, Material};

    #[test]
    fn rays_hit_a_box_where_geometry_says() {
        let dev = Device::new().unwrap();
        let mut m = Mesh::default();
        m.push_box(Aabb::new(DVec3::new(-1.0, -1.0, -1.0), DVec3::new(1.0, 1.0, 1.0)), Material::Brick, Material::Roof);
        let bvh = dev.build([&m], BuildQuality::High).unwrap();
        let hit = bvh.trace(Vec3::new(-5.0, 0.1, 0.2), Vec3::X, 0.0, f32::INFINITY).unwrap();
        assert!((hit.t - 4.0).abs() < 1e-5);
        assert!(hit.ng.normalize().dot(-Vec3::X) > 0.999, "normal {:?} faces the ray", hit.ng);
        assert_eq!(hit.geom, 0);
        assert!(bvh.trace(Vec3::new(-5.0, 3.0, 0.0), Vec3::X, 0.0, f32::INFINITY).is_none());
        assert!(bvh.occluded(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 0.0, 10.0));
        assert!(!bvh.occluded(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 0.0, 3.9));
    }
}
