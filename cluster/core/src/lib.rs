//! The scene and what it is made of: geometry, cameras, images, the scene
//! graph (tiles, buildings, groves, trees and the blocks over them), the
//! terrain and its quadtree, the sky, impostor planes and the two kinds of
//! render target. Everything else in the cluster builds on these types;
//! this crate depends on none of it.
//!
//! ```no_run
//! use trompe_core::{camera::Camera, scene::synthetic};
//!
//! let scene = synthetic::generate(&synthetic::Params::default());
//! let cam = Camera::from_pose(&scene.start, 60.0, 640, 480).unwrap();
//! println!("{} objects, eye at {}", scene.objects.len(), cam.eye);
//! ```

pub mod camera;
pub mod geometry;
pub mod ground_detail;
pub mod hash;
pub mod image;
pub mod impostor;
pub mod job;
pub mod scene;
pub mod sky;
pub mod target;
pub mod terrain;
