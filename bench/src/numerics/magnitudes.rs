//! Magnitudes: the same patch with its origin at UTM-like coordinates
//! (500 km east; 500 km, 4,500 km and 10,000 km north), its content far
//! from that origin (2 km out, as in a 4 km scene, and 50 km out, as in a
//! 100 km one) and its ground from -430 m to 8,800 m. The server's frames
//! must not change with the origin at all; with the content's distance
//! from it the ground's texture changes (it is a function of position),
//! so there the composite is held to its own reference, no worse than at
//! the origin. Quad corners stay on the render camera's pixel lattice, and
//! the browser's float32 transform of them (three.js: the model-view
//! matrix in double, uploaded as float32, positions float32 relative to
//! each quad's own corner) within 0.1 px.

use super::frames::frame;
use super::scenes::{self, Content, Placement};
use super::{worst, Case};
use glam::{DVec2, DVec3};
use trompe_core::camera::Camera;
use trompe_core::target::RenderTarget;

const W: u32 = 96;
const H: u32 = 72;

/// Jitter of a quad corner in the browser, pixels.
pub const CORNER_JITTER_PX: f64 = 0.1;

/// The views the placements are compared at (relative to the patch).
fn views(at: &Placement) -> Vec<Camera> {
    vec![
        scenes::camera(at, DVec3::new(0.0, -120.0, 15.0), 90.0, -8.0, W, H),
        scenes::camera(at, DVec3::new(-50.0, 60.0, 12.0), -40.0, -4.0, W, H),
    ]
}

pub fn cases() -> anyhow::Result<Vec<Case>> {
    let local = Placement::LOCAL;
    let origins = [500e3, 4.5e6, 10e6].map(|n| Placement { origin: DVec3::new(500e3, n, 0.0), ..local });
    let far = [2e3, 50e3].map(|d| Placement { centre: DVec2::splat(d / std::f64::consts::SQRT_2), ..local });
    let heights = [-430.0, 8800.0].map(|h| Placement { base: h, ..local });
    let base = placed(&local)?;
    let (utm, extents, high) = (compare(&base, &origins)?, compare(&base, &far)?, compare(&base, &heights)?);
    let utm_name = "UTM origin 500 km E, 500 / 4,500 / 10,000 km N";
    let (far_name, high_name) = ("content 2 km and 50 km from the origin", "ground at -430 m and 8,800 m");
    Ok(vec![
        Case::at_most(&format!("{utm_name}: frames"), "worst RMS against the local origin's frames (0-255)", utm.between, 0.0),
        Case::at_most(
            &format!("{far_name}: frames"),
            "worst RMS of the composite against its reference, above the origin's (0-255)",
            extents.growth,
            1.0,
        ),
        Case::at_most(
            &format!("{high_name}: frames"),
            "worst RMS of the composite against its reference, above 0 m's (0-255)",
            high.growth,
            1.0,
        ),
        Case::at_most(
            "quad corners at every placement",
            "worst corner off the render camera's pixel lattice, px",
            worst([base.lattice, utm.lattice, extents.lattice, high.lattice]),
            1e-6,
        ),
        browser_corners(2e3, 2.0),
        browser_corners(50e3, 2.0),
        browser_corners(50e3, 50.0),
    ])
}

/// One placement's frames at the suite's views: the composites and
/// references, the worst RMS between them, and how far a quad corner
/// lies off the render camera's pixel lattice (a plan snaps its
/// rectangle to whole pixels; precision lost at large coordinates moves
/// the corners off it).
struct Placed {
    frames: Vec<super::frames::Frame>,
    rms: f64,
    lattice: f64,
}

fn placed(at: &Placement) -> anyhow::Result<Placed> {
    let r = scenes::renderer(at, Content::Campus, None)?;
    let (mut frames, mut lattice) = (Vec::new(), Vec::new());
    for cam in views(at) {
        let f = frame(&r, &cam)?;
        for q in &f.decision.requests {
            if let RenderTarget::Impostor(p) = &q.target {
                for c in p.corners.iter().filter_map(|c| cam.project(*c, 1e-3)) {
                    lattice.push((c.0 - c.0.round()).abs().max((c.1 - c.1.round()).abs()));
                }
            }
        }
        frames.push(f);
    }
    let rms = worst(frames.iter().map(|f| f.rms()));
    Ok(Placed { frames, rms, lattice: worst(lattice) })
}

/// `others` against `base`: the worst RMS between their frames (composite
/// and reference alike), the worst growth of the composite's RMS against
/// its own reference, and the worst corner off the pixel lattice.
struct Compared {
    between: f64,
    growth: f64,
    lattice: f64,
}

fn compare(base: &Placed, others: &[Placement]) -> anyhow::Result<Compared> {
    let (mut between, mut growth, mut lattice) = (Vec::new(), Vec::new(), Vec::new());
    for at in others {
        let p = placed(at)?;
        for (f0, f) in base.frames.iter().zip(&p.frames) {
            between.push(crate::measure::rms(&f0.shown, &f.shown).max(crate::measure::rms(&f0.reference, &f.reference)));
        }
        growth.push((p.rms - base.rms).max(0.0));
        lattice.push(p.lattice);
    }
    Ok(Compared { between: worst(between), growth: worst(growth), lattice: worst(lattice) })
}

/// A 4x4 matrix applied as a vertex shader applies it, in float32.
fn apply_f32(m: &[f32; 16], p: [f32; 3]) -> [f32; 4] {
    let mut out = [0f32; 4];
    for (r, o) in out.iter_mut().enumerate() {
        *o = m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r];
    }
    out
}

/// The browser's projection of points `distance` metres from the eye,
/// with the scene's content `offset` metres from its origin, as
/// web/src/impostor-cache.ts places a quad: its vertices float32 relative
/// to its first corner (here a few metres from the point), the mesh at that
/// corner, and three.js forming the model-view matrix in double before it
/// is uploaded as float32 and applied in float32 by the vertex shader. The
/// worst displacement against the exact projection, in pixels of a
/// 1024x768 view at 60 degrees.
fn browser_corners(offset: f64, distance: f64) -> Case {
    let jitter = browser_jitter(offset, distance);
    Case::at_most(
        &format!("browser float32 corners, content {} km out, {distance} m away", offset / 1e3),
        "worst corner off its exact projection, px (1024x768, 60 degrees)",
        jitter,
        CORNER_JITTER_PX,
    )
}

pub fn browser_jitter(offset: f64, distance: f64) -> f64 {
    let mut errors = Vec::new();
    for k in 0..64 {
        let a = k as f64 * 0.37;
        let eye = DVec3::new(
            offset / std::f64::consts::SQRT_2 + 13.7 * a.sin(),
            offset / std::f64::consts::SQRT_2 + 7.3 * a.cos(),
            1.7 + k as f64,
        );
        let cam = Camera::from_pose(&trompe_core::camera::Pose { eye, yaw_deg: 37.0 * a, pitch_deg: -10.0 }, 60.0, 1024, 768)
            .expect("a valid camera");
        let p = cam.eye + cam.ray_dir(300.0 + 5.0 * k as f64, 200.0 + 3.0 * k as f64).normalize() * distance;
        // The quad's first corner, where its mesh is placed.
        let origin = p + DVec3::new(1.3 * a.cos(), -2.1 * a.sin(), 0.7);
        // World to camera (x right, y up, z back) times the mesh's
        // translation, in double; column-major as WebGL takes it.
        let (r, u, f) = (cam.right, cam.up, cam.forward);
        let t = [r.dot(origin - cam.eye), u.dot(origin - cam.eye), -f.dot(origin - cam.eye)];
        let model_view = [r.x, u.x, -f.x, 0.0, r.y, u.y, -f.y, 0.0, r.z, u.z, -f.z, 0.0, t[0], t[1], t[2], 1.0].map(|v| v as f32);
        let local = p - origin;
        let q = apply_f32(&model_view, [local.x as f32, local.y as f32, local.z as f32]);
        let k_px = cam.focal_px() as f32;
        let (x, y) = (512.0 + k_px * q[0] / -q[2], 384.0 - k_px * q[1] / -q[2]);
        let exact = cam.project(p, 1e-9).expect("a point in front");
        errors.push((x as f64 - exact.0).hypot(y as f64 - exact.1));
    }
    worst(errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quad_at_arms_length_50_km_out_stays_within_a_tenth_of_a_pixel() {
        assert!(browser_jitter(50e3, 2.0) < CORNER_JITTER_PX);
        assert!(browser_jitter(2e3, 0.5) < CORNER_JITTER_PX);
    }
}
