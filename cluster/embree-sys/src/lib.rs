//! Raw FFI bindings to the part of Embree 3.13 that Trompe's renderer uses:
//! devices, scenes, triangle geometry, instances, filter functions,
//! single-ray intersect/occluded queries and their 8-wide packets. The safe wrapper lives in
//! `trompe_render::embree`.
//!
//! Layouts follow `embree3/rtcore_*.h` as built by Debian
//! (`RTC_MAX_INSTANCE_LEVEL_COUNT == 1`, `RTC_MIN_WIDTH == 0`); the tests
//! below pin sizes and alignments against those headers.
#![allow(non_camel_case_types, non_snake_case)]

use std::os::raw::{c_char, c_int, c_uint, c_void};

pub type RTCDevice = *mut c_void;
pub type RTCScene = *mut c_void;
pub type RTCGeometry = *mut c_void;

pub const RTC_INVALID_GEOMETRY_ID: c_uint = u32::MAX;

pub const RTC_GEOMETRY_TYPE_TRIANGLE: c_int = 0;
pub const RTC_GEOMETRY_TYPE_INSTANCE: c_int = 121;
pub const RTC_BUFFER_TYPE_INDEX: c_int = 0;
pub const RTC_BUFFER_TYPE_VERTEX: c_int = 1;
pub const RTC_FORMAT_UINT3: c_int = 0x5003;
pub const RTC_FORMAT_FLOAT3: c_int = 0x9003;
/// Instance transforms: 12 floats, the columns of the 3x3 linear part, then the translation.
pub const RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR: c_int = 0x9234;
pub const RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED: c_int = 66;
pub const RTC_BUILD_QUALITY_LOW: c_int = 0;
pub const RTC_BUILD_QUALITY_MEDIUM: c_int = 1;
pub const RTC_BUILD_QUALITY_HIGH: c_int = 2;
pub const RTC_SCENE_FLAG_NONE: c_int = 0;
pub const RTC_SCENE_FLAG_COMPACT: c_int = 1 << 1;
pub const RTC_SCENE_FLAG_ROBUST: c_int = 1 << 2;
pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: c_int = 0;
pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: c_int = 1;

pub const RTC_ERROR_NONE: c_int = 0;
pub const RTC_ERROR_UNKNOWN: c_int = 1;
pub const RTC_ERROR_INVALID_ARGUMENT: c_int = 2;
pub const RTC_ERROR_INVALID_OPERATION: c_int = 3;
pub const RTC_ERROR_OUT_OF_MEMORY: c_int = 4;
pub const RTC_ERROR_UNSUPPORTED_CPU: c_int = 5;
pub const RTC_ERROR_CANCELLED: c_int = 6;

#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRay {
    pub org_x: f32,
    pub org_y: f32,
    pub org_z: f32,
    pub tnear: f32,
    pub dir_x: f32,
    pub dir_y: f32,
    pub dir_z: f32,
    pub time: f32,
    pub tfar: f32,
    pub mask: c_uint,
    pub id: c_uint,
    pub flags: c_uint,
}

#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCHit {
    pub Ng_x: f32,
    pub Ng_y: f32,
    pub Ng_z: f32,
    pub u: f32,
    pub v: f32,
    pub primID: c_uint,
    pub geomID: c_uint,
    pub instID: [c_uint; 1],
}

#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRayHit {
    pub ray: RTCRay,
    pub hit: RTCHit,
}

/// Eight rays as a structure of arrays (`RTCRay8`).
#[repr(C, align(32))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRay8 {
    pub org_x: [f32; 8],
    pub org_y: [f32; 8],
    pub org_z: [f32; 8],
    pub tnear: [f32; 8],
    pub dir_x: [f32; 8],
    pub dir_y: [f32; 8],
    pub dir_z: [f32; 8],
    pub time: [f32; 8],
    pub tfar: [f32; 8],
    pub mask: [c_uint; 8],
    pub id: [c_uint; 8],
    pub flags: [c_uint; 8],
}

/// Eight hits as a structure of arrays (`RTCHit8`).
#[repr(C, align(32))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCHit8 {
    pub Ng_x: [f32; 8],
    pub Ng_y: [f32; 8],
    pub Ng_z: [f32; 8],
    pub u: [f32; 8],
    pub v: [f32; 8],
    pub primID: [c_uint; 8],
    pub geomID: [c_uint; 8],
    pub instID: [[c_uint; 8]; 1],
}

#[repr(C, align(32))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRayHit8 {
    pub ray: RTCRay8,
    pub hit: RTCHit8,
}

/// A packet's lanes: -1 for a ray to trace, 0 for none.
#[repr(C, align(32))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCValid8(pub [c_int; 8]);

pub type RTCFilterFunctionN = Option<unsafe extern "C" fn(args: *const c_void)>;

/// What a geometry's filter function receives (`rtcore_common.h`). `ray`
/// and `hit` are SOA packets of width `N`; for single rays (`N == 1`) they
/// have exactly the layout of [`RTCRay`] and [`RTCHit`]. Clearing
/// `valid[i]` rejects the candidate hit of ray `i`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RTCFilterFunctionNArguments {
    pub valid: *mut c_int,
    pub geometryUserPtr: *mut c_void,
    pub context: *mut RTCIntersectContext,
    pub ray: *mut c_void,
    pub hit: *mut c_void,
    pub N: c_uint,
}

/// `RTCHitN_*` accessors of `rtcore_ray.h`: member `field` (0 = Ng_x ..
/// 7 = instID[0]) of ray `i` in a hit packet of width `n`.
///
/// # Safety
/// `hit` must point at a hit packet of width `n` and `i < n`.
pub unsafe fn rtc_hit_n_u32(hit: *mut c_void, n: c_uint, i: c_uint, field: c_uint) -> *mut c_uint {
    (hit as *mut c_uint).add((field * n + i) as usize)
}

/// Field indices of an `RTCHitN` packet.
pub const RTC_HITN_NG_X: c_uint = 0;
pub const RTC_HITN_U: c_uint = 3;
pub const RTC_HITN_V: c_uint = 4;
pub const RTC_HITN_PRIM_ID: c_uint = 5;
pub const RTC_HITN_GEOM_ID: c_uint = 6;
pub const RTC_HITN_INST_ID: c_uint = 7;

/// `(ptr, bytes, post)`: Embree is about to allocate (`bytes > 0`) or has
/// freed (`bytes < 0`) memory; returning false makes an allocation fail.
pub type RTCMemoryMonitorFunction = Option<unsafe extern "C" fn(user_ptr: *mut c_void, bytes: isize, post: bool) -> bool>;

#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RTCIntersectContext {
    pub flags: c_int,
    pub filter: RTCFilterFunctionN,
    pub instID: [c_uint; 1],
}

impl RTCIntersectContext {
    /// The header's inline `rtcInitIntersectContext`.
    pub fn new(flags: c_int) -> Self {
        RTCIntersectContext { flags, filter: None, instID: [RTC_INVALID_GEOMETRY_ID] }
    }
}

#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCBounds {
    pub lower_x: f32,
    pub lower_y: f32,
    pub lower_z: f32,
    pub align0: f32,
    pub upper_x: f32,
    pub upper_y: f32,
    pub upper_z: f32,
    pub align1: f32,
}

pub type RTCErrorFunction = Option<unsafe extern "C" fn(user_ptr: *mut c_void, code: c_int, message: *const c_char)>;

extern "C" {
    pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
    pub fn rtcReleaseDevice(device: RTCDevice);
    pub fn rtcGetDeviceError(device: RTCDevice) -> c_int;
    pub fn rtcSetDeviceErrorFunction(device: RTCDevice, f: RTCErrorFunction, user_ptr: *mut c_void);
    pub fn rtcSetDeviceMemoryMonitorFunction(device: RTCDevice, f: RTCMemoryMonitorFunction, user_ptr: *mut c_void);
    pub fn rtcGetDeviceProperty(device: RTCDevice, prop: c_int) -> isize;

    pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
    pub fn rtcRetainScene(scene: RTCScene);
    pub fn rtcReleaseScene(scene: RTCScene);
    pub fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> c_uint;
    pub fn rtcCommitScene(scene: RTCScene);
    pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: c_int);
    pub fn rtcSetSceneFlags(scene: RTCScene, flags: c_int);
    pub fn rtcGetSceneBounds(scene: RTCScene, bounds: *mut RTCBounds);
    pub fn rtcIntersect1(scene: RTCScene, context: *mut RTCIntersectContext, rayhit: *mut RTCRayHit);
    pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
    pub fn rtcIntersect8(valid: *const RTCValid8, scene: RTCScene, context: *mut RTCIntersectContext, rayhit: *mut RTCRayHit8);
    pub fn rtcOccluded8(valid: *const RTCValid8, scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay8);

    pub fn rtcNewGeometry(device: RTCDevice, kind: c_int) -> RTCGeometry;
    pub fn rtcReleaseGeometry(geometry: RTCGeometry);
    pub fn rtcCommitGeometry(geometry: RTCGeometry);
    pub fn rtcSetGeometryBuildQuality(geometry: RTCGeometry, quality: c_int);
    pub fn rtcSetNewGeometryBuffer(
        geometry: RTCGeometry,
        kind: c_int,
        slot: c_uint,
        format: c_int,
        byte_stride: usize,
        item_count: usize,
    ) -> *mut c_void;
    pub fn rtcSetGeometryUserData(geometry: RTCGeometry, ptr: *mut c_void);
    pub fn rtcSetGeometryIntersectFilterFunction(geometry: RTCGeometry, filter: RTCFilterFunctionN);
    pub fn rtcSetGeometryOccludedFilterFunction(geometry: RTCGeometry, filter: RTCFilterFunctionN);
    pub fn rtcSetGeometryInstancedScene(geometry: RTCGeometry, scene: RTCScene);
    pub fn rtcSetGeometryTransform(geometry: RTCGeometry, time_step: c_uint, format: c_int, xfm: *const c_void);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, size_of};

    #[test]
    fn layouts_match_the_headers() {
        assert_eq!(size_of::<RTCRay>(), 48);
        assert_eq!(size_of::<RTCHit>(), 32);
        assert_eq!(size_of::<RTCRayHit>(), 80);
        assert_eq!(align_of::<RTCRayHit>(), 16);
        assert_eq!(size_of::<RTCIntersectContext>(), 24);
        assert_eq!(size_of::<RTCRay8>(), 12 * 32);
        assert_eq!(size_of::<RTCHit8>(), 8 * 32);
        assert_eq!(size_of::<RTCRayHit8>(), 20 * 32);
        assert_eq!(align_of::<RTCRayHit8>(), 32);
        assert_eq!(std::mem::offset_of!(RTCRayHit8, hit), 12 * 32);
        assert_eq!(size_of::<RTCBounds>(), 32);
        // Six members, pointers and an int padded to pointer size.
        assert_eq!(size_of::<RTCFilterFunctionNArguments>(), 48);
        assert_eq!(std::mem::offset_of!(RTCFilterFunctionNArguments, N), 40);
        // A width-1 hit packet is an RTCHit: the accessors find its members.
        let mut hit = RTCHit { u: 0.25, v: 0.5, primID: 7, geomID: 3, instID: [9], ..Default::default() };
        let p = &mut hit as *mut RTCHit as *mut c_void;
        unsafe {
            assert_eq!(*(rtc_hit_n_u32(p, 1, 0, RTC_HITN_U) as *const f32), 0.25);
            assert_eq!(*(rtc_hit_n_u32(p, 1, 0, RTC_HITN_V) as *const f32), 0.5);
            assert_eq!(*rtc_hit_n_u32(p, 1, 0, RTC_HITN_PRIM_ID), 7);
            assert_eq!(*rtc_hit_n_u32(p, 1, 0, RTC_HITN_GEOM_ID), 3);
            assert_eq!(*rtc_hit_n_u32(p, 1, 0, RTC_HITN_INST_ID), 9);
        }
    }

    #[test]
    fn this_embree_runs_filter_functions() {
        unsafe {
            let device = rtcNewDevice(std::ptr::null());
            assert_eq!(rtcGetDeviceProperty(device, RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED), 1);
            rtcReleaseDevice(device);
        }
    }

    #[test]
    fn a_device_opens_and_closes() {
        unsafe {
            let device = rtcNewDevice(std::ptr::null());
            assert!(!device.is_null());
            assert_eq!(rtcGetDeviceError(device), RTC_ERROR_NONE);
            rtcReleaseDevice(device);
        }
    }
}
