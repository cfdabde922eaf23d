//! A client frame for one view, as a new client gets it: the director's
//! decision from an empty cache, every request rendered, the impostors
//! composited natively as the browser composites them, and the reference
//! render of the same camera to compare with. What the suite calls "a
//! correct frame": no request with a NaN or infinite number in it, and an
//! RMS against the reference within the case's tolerance.

use crate::composite::{Compositor, Layer, Quad};
use crate::order::DrawOrder;
use glam::DVec3;
use std::sync::Arc;
use trompe_core::camera::Camera;
use trompe_core::target::{draw_order, RenderTarget};
use trompe_director::{decide, Decision, ImpostorCache, Settings, View};
use trompe_render::{Image, Renderer};

/// The numbers of a request that must be finite, or infinite only where
/// they may be (an error of what is not shown, a still camera's lifetime).
pub fn bad_numbers(d: &Decision) -> usize {
    d.requests
        .iter()
        .map(|r| {
            let corners: &[DVec3] = match &r.target {
                RenderTarget::Impostor(p) => &p.corners,
                RenderTarget::Ground(_) => &[],
            };
            let nan = [r.priority, r.error_px, r.expected_lifetime_s].iter().filter(|v| v.is_nan()).count();
            nan + (!r.priority.is_finite()) as usize + corners.iter().filter(|c| !c.is_finite()).count()
        })
        .sum()
}

/// What the frame of one view measured.
pub struct Frame {
    pub decision: Decision,
    /// The composite, and the reference render.
    pub shown: Image,
    pub reference: Image,
}

impl Frame {
    pub fn rms(&self) -> f64 {
        crate::measure::rms(&self.shown, &self.reference)
    }
}

/// The composite a new client at `cam` is sent, and the reference frame.
pub fn frame(renderer: &Renderer, cam: &Camera) -> anyhow::Result<Frame> {
    let scene = renderer.scene();
    let decision = decide(scene, &View::still(*cam), &ImpostorCache::default(), &Settings::default());
    let mut quads = Vec::new();
    for r in &decision.requests {
        let image = Arc::new(renderer.render_target(r.object, &r.target).map_err(anyhow::Error::msg)?);
        let current = match &r.target {
            RenderTarget::Impostor(plane) => Layer { corners: plane.corners, image, opacity: 1.0, drape: None },
            RenderTarget::Ground(patch) => {
                Layer { corners: patch.corners(scene), image, opacity: 1.0, drape: Some(Arc::new(patch.drape(scene))) }
            }
        };
        let order = DrawOrder::from_wire(&draw_order(scene, r.object).expect("a requested object is in the scene"));
        quads.push(Quad { object: r.object, order, current, outgoing: None });
    }
    quads.sort_by_key(|q| q.object);
    let mut compositor = Compositor::new(cam.width, cam.height, &scene.sky, scene.tiles)?;
    let shown = compositor.draw(cam, &quads)?;
    let reference = renderer.render_frame(cam);
    Ok(Frame { decision, shown, reference })
}
