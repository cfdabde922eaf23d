//! A render job (one render target of one object, keyed by session and
//! object) and its result: what passes from a session through a queue to a
//! worker and back.

use crate::image::Image;
use crate::target::RenderTarget;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct JobKey {
    pub session: u64,
    pub object: u32,
}

/// One render.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Job {
    pub key: JobKey,
    /// Newer requests for the same object have higher generations.
    pub generation: u64,
    pub target: RenderTarget,
    /// Larger runs first.
    pub priority: f64,
    /// The viewpoint that asked for it.
    pub viewpoint_seq: u64,
    /// Stratified samples per texel side for an impostor (none: the
    /// renderer's quality): more for one that will be shown long.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strata: Option<u32>,
}

/// A finished job.
#[derive(Debug)]
pub struct JobResult {
    pub key: JobKey,
    pub generation: u64,
    pub target: RenderTarget,
    pub viewpoint_seq: u64,
    /// The image, or why it could not be made.
    pub image: Result<Image, String>,
    pub render_ms: f64,
    /// The renderer had made this image before (a ground patch, the same
    /// for every session), so `render_ms` is no render's cost.
    pub reused: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::geometry::Aabb;
    use crate::impostor::{ImpostorPlane, Resolution};
    use glam::DVec3;

    /// A job's samples travel with it through a queue, and a job written
    /// without them (by a gateway that sends none) takes the renderer's.
    #[test]
    fn strata_round_trip_and_default_to_the_renderers() {
        let cam = Camera::from_pose(&"0,0,0,0,0".parse().unwrap(), 60.0, 64, 48).unwrap();
        let b = Aabb::new(DVec3::new(10.0, -1.0, -1.0), DVec3::new(12.0, 1.0, 1.0));
        let plane = ImpostorPlane::plan(&b, &cam, &Resolution::default()).unwrap();
        let job = Job {
            key: JobKey { session: 3, object: 7 },
            generation: 2,
            target: RenderTarget::Impostor(plane),
            priority: 1.5,
            viewpoint_seq: 9,
            strata: Some(4),
        };
        let json = serde_json::to_string(&job).unwrap();
        assert_eq!(serde_json::from_str::<Job>(&json).unwrap(), job);
        let plain = Job { strata: None, ..job.clone() };
        let json = serde_json::to_string(&plain).unwrap();
        assert!(!json.contains("strata"), "{json}");
        assert_eq!(serde_json::from_str::<Job>(&json).unwrap().strata, None);
    }
}
