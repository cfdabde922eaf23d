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
