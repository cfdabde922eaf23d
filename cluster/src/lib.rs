//! The render cluster: the scene, the Embree renderer that makes impostors,
//! the director that decides which impostors each viewpoint needs, and the
//! job queue and workers between them.
//!
//! A viewpoint reaches [`director::decide`], which returns render jobs for
//! the stale impostors; they go through a [`queue::JobQueue`] to
//! [`worker::WorkerPool`] threads, which call [`render::Renderer`] and hand
//! finished images back to the session that asked.
//!
//! ```no_run
//! use std::sync::Arc;
//! use trompe_cluster::{camera::{Camera, Pose}, render::{Quality, Renderer}, scene::synthetic};
//!
//! let scene = Arc::new(synthetic::generate(&synthetic::Params::default()));
//! let renderer = Renderer::new(scene.clone(), Quality::default()).unwrap();
//! let cam = Camera::from_pose(&scene.start, 60.0, 640, 480).unwrap();
//! renderer.render_frame(&cam).write_png("ref.png".as_ref()).unwrap();
//! ```

pub mod camera;
pub mod cull;
pub mod director;
pub mod geometry;
pub mod import;
pub mod impostor;
pub mod nearfield;
pub mod queue;
pub mod redis_queue;
pub mod render;
pub mod scene;
pub mod sky;
pub mod terrain;
pub mod worker;
