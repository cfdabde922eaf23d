//! Degenerate views: straight down and up, roll, fields of view and
//! viewports at their limits, and the eye on a tile (and block, and BSP)
//! boundary, on a terrain vertex, on the ground, inside an object's box,
//! on an impostor's plane and at the near plane. Each gives a correct
//! frame (the composite against the reference render) or a clear refusal;
//! never NaN, a panic or holes.

use super::frames::{bad_numbers, frame};
use super::scenes::{self, Content, Placement};
use super::{worst, Case};
use crate::measure::missing_area;
use glam::DVec3;
use trompe_core::camera::{Camera, CameraError, Pose};
use trompe_core::impostor::{ImpostorPlane, Resolution};
use trompe_director::{decide, ImpostorCache, Settings, View};
use trompe_render::Renderer;

/// The suite's frames: small, so the whole suite stays within CI's budget.
const W: u32 = 96;
const H: u32 = 72;

/// RMS (0..255) a fresh composite of the suite's scene may differ from
/// its reference by: resampling, sampling noise at one sample per pixel,
/// painter's order. Measured 0.3 to 5.1 at the suite's views (96x72).
pub const FRAME_RMS: f64 = 8.0;
/// The fraction of a frame that may show holes (measured up to 0.0016:
/// 11 pixels of thin edges).
pub const HOLES: f64 = 0.005;

pub fn cases() -> anyhow::Result<Vec<Case>> {
    let r = scenes::renderer(&Placement::LOCAL, Content::Campus, None)?;
    let mut cases = vec![vertical_frames(), roll(), field_of_view(), viewport_limits(&r)];
    cases.extend(frames_of(&r, "straight down and up", &vertical_poses())?);
    cases.extend(frames_of(&r, "eye on tile and block boundary, over a vertex, in a box, at the near plane", &boundary_poses(&r))?);
    cases.push(eye_on_a_surface(&r)?);
    cases.push(eye_on_an_impostor_plane(&r));
    Ok(cases)
}

fn pose(eye: DVec3, yaw: f64, pitch: f64) -> Pose {
    Pose { eye, yaw_deg: yaw, pitch_deg: pitch }
}

/// The frame's worst departure from orthonormal, right-handed.
fn frame_error(c: &Camera) -> f64 {
    let (f, u, r) = (c.forward, c.up, c.right);
    worst([f.length() - 1.0, u.length() - 1.0, r.length() - 1.0, f.dot(u), f.dot(r), u.dot(r), (r.cross(u) + f).length()].map(f64::abs))
}

/// Pitch -90 and 90, and approaching them by 10^-k degrees (across the
/// switch to the pitched frame's own up near the vertical): the frame is
/// orthonormal and its up and right move no more than the pitch does.
fn vertical_frames() -> Case {
    let mut errors = Vec::new();
    for yaw in [0.0, 33.0, 90.0, 180.0, 271.5] {
        for vertical in [-90.0, 90.0] {
            let at = |p: f64| Camera::from_pose(&pose(DVec3::ZERO, yaw, p), 60.0, W, H);
            let Ok(limit) = at(vertical) else {
                errors.push(f64::NAN);
                continue;
            };
            errors.push(frame_error(&limit));
            for k in 1..=12 {
                let step = 10f64.powi(-k);
                let Ok(c) = at(vertical - step * f64::signum(vertical)) else {
                    errors.push(f64::NAN);
                    continue;
                };
                let moved = (c.up - limit.up).length().max((c.right - limit.right).length());
                errors.push(frame_error(&c).max(moved - 1.01 * step.to_radians()));
            }
        }
    }
    Case::at_most(
        "straight down and up: the camera frame",
        "worst orthonormality error, frame jump beyond the pitch step",
        worst(errors),
        1e-9,
    )
}

/// A ray through a pixel projects back to that pixel, at the viewport's
/// corners and centre.
fn round_trip(c: &Camera) -> f64 {
    let (w, h) = (c.width as f64, c.height as f64);
    worst([(0.5, 0.5), (w - 0.5, 0.5), (0.5 * w, 0.5 * h), (w - 0.5, h - 0.5), (0.5, h - 0.5)].map(|(x, y)| {
        let p = c.eye + c.ray_dir(x, y) * 37.0;
        c.project(p, 1e-12).map_or(f64::NAN, |(px, py)| (px - x).hypot(py - y))
    }))
}

/// Roll through a full turn about a forward that looks down 40 degrees.
fn roll() -> Case {
    let f = DVec3::new(40f64.to_radians().cos(), 0.0, -40f64.to_radians().sin());
    let errors = (0..24).map(|k| {
        let a = (k as f64 * 15.0 + 0.5).to_radians();
        let level = f.cross(DVec3::Z).cross(f).normalize();
        let side = f.cross(level);
        let hint = level * a.cos() + side * a.sin();
        match Camera::look(DVec3::new(1e3, -2e3, 50.0), f, hint, 60.0, W, H) {
            Ok(c) => round_trip(&c).max(frame_error(&c)).max((c.up - hint).length()),
            Err(_) => f64::NAN,
        }
    });
    Case::at_most("roll through 360 degrees", "worst pixel round trip (px), frame error, up off its hint", worst(errors), 1e-9)
}

/// 1 and 170 degrees are refused by name; just inside them the camera is
/// exact and an impostor's plan stays within its resolution limits.
fn field_of_view() -> Case {
    let p = pose(DVec3::new(0.0, -300.0, 20.0), 90.0, -2.0);
    let mut bad = 0;
    for fov in [1.0, 170.0, 0.0, 180.0, f64::NAN] {
        bad += !matches!(Camera::from_pose(&p, fov, W, H), Err(CameraError::FieldOfView(_))) as usize;
    }
    let mut errors = vec![bad as f64];
    let b = trompe_core::geometry::Aabb::new(DVec3::new(-30.0, 10.0, 0.0), DVec3::new(10.0, 30.0, 15.0));
    for fov in [1.0 + 1e-9, 1.5, 169.5, 170.0 - 1e-9] {
        match Camera::from_pose(&p, fov, W, H) {
            Ok(c) => {
                errors.push(round_trip(&c) / 1e-6);
                errors.push(ImpostorPlane::plan(&b, &c, &Resolution::default()).map_or(0.0, |q| plan_excess(&q)));
            }
            Err(_) => errors.push(f64::NAN),
        }
    }
    Case::at_most("field of view 1 and 170 degrees", "wrong refusals + round trip in micro-px + plan past its limits", worst(errors), 1.0)
}

/// How far a plan lies past the default resolution limits (0 within),
/// NaN where a corner is not finite.
fn plan_excess(p: &ImpostorPlane) -> f64 {
    if p.corners.iter().any(|c| !c.is_finite()) {
        return f64::NAN;
    }
    let r = Resolution::default();
    let over = |v: f64, max: f64| (v / max - 1.0).max(0.0);
    over(p.width as f64, r.max_side as f64)
        .max(over(p.height as f64, r.max_side as f64))
        .max(over(p.width as f64 * p.height as f64, r.max_texels as f64))
}

/// 0 and 8193 pixels are refused; 1x1 and 8192x8192 cameras are exact,
/// and the director's decision for 8192x8192 is all finite numbers with
/// every plan within the resolution limits.
fn viewport_limits(r: &Renderer) -> Case {
    let p = pose(DVec3::new(0.0, -150.0, 10.0), 90.0, -5.0);
    let mut errors = Vec::new();
    for (w, h) in [(0, 1), (1, 0), (8193, 8192), (8192, 8193)] {
        errors.push(!matches!(Camera::from_pose(&p, 60.0, w, h), Err(CameraError::Viewport(..))) as u32 as f64);
    }
    for (w, h) in [(1, 1), (8192, 8192), (1, 8192), (8192, 1)] {
        let Ok(c) = Camera::from_pose(&p, 60.0, w, h) else {
            errors.push(f64::NAN);
            continue;
        };
        errors.push(round_trip(&c) / 1e-6);
        let d = decide(r.scene(), &View::still(c), &ImpostorCache::default(), &Settings::default());
        errors.push(bad_numbers(&d) as f64);
        for q in &d.requests {
            if let trompe_core::target::RenderTarget::Impostor(plan) = &q.target {
                errors.push(plan_excess(plan));
            }
        }
    }
    Case::at_most(
        "viewport 1x1 and 8192x8192",
        "wrong refusals + round trip in micro-px + bad numbers + plans past limits",
        worst(errors),
        1.0,
    )
}

fn vertical_poses() -> Vec<Pose> {
    vec![
        pose(DVec3::new(5.0, 0.0, 60.0), 30.0, -90.0),
        pose(DVec3::new(5.0, 0.0, 1.7), 0.0, 90.0),
        pose(DVec3::new(0.0, 0.0, 25.0), 0.0, -89.97),
    ]
}

/// The eye on the tile boundary (the patch's 2 x 2 tiles meet at its
/// centre, where its block and the draw order's BSP split too), over a
/// terrain vertex, inside the hall's box, and 5 cm from the tower's wall.
fn boundary_poses(r: &Renderer) -> Vec<Pose> {
    let ground = |x: f64, y: f64| r.scene().terrain.sample(x, y);
    vec![
        pose(DVec3::new(0.0, 0.0, ground(0.0, 0.0) + 1.7), 45.0, -5.0),
        pose(DVec3::new(0.0, -60.0, ground(0.0, -60.0) + 1.7), 90.0, 0.0),
        pose(DVec3::new(5.0, 5.0, ground(5.0, 5.0) + 1.7), 10.0, -10.0),
        pose(DVec3::new(-10.0, 20.0, ground(-10.0, 20.0) + 5.0), 180.0, 0.0),
        pose(DVec3::new(40.0 - 0.05, -14.0, ground(40.0, -14.0) + 3.0), 0.0, 0.0),
    ]
}

/// The eye exactly on a surface: on the ground over a terrain vertex, on
/// the tower's corner edge (1e-9 m off it, which float32 rays round
/// away). Half the view is then the surface seen edge-on, and the
/// reference itself is degenerate (its rays start on the surface), so
/// only the decision and the composite are checked: no NaN, no panic.
fn eye_on_a_surface(r: &Renderer) -> anyhow::Result<Case> {
    let ground = |x: f64, y: f64| r.scene().terrain.sample(x, y);
    let poses = [
        pose(DVec3::new(5.0, 5.0, ground(5.0, 5.0)), 10.0, -10.0),
        pose(DVec3::new(40.0, -20.0 - 1e-9, ground(40.0, -20.0) + 3.0), 180.0, 0.0),
        pose(DVec3::new(40.0, -20.0, ground(40.0, -20.0) + 3.0), 225.0, -30.0),
    ];
    let mut bad = 0;
    for p in poses {
        let f = frame(r, &Camera::from_pose(&p, 60.0, W, H)?)?;
        bad += bad_numbers(&f.decision);
    }
    Ok(Case::none("eye exactly on the ground and on a wall's edge", "NaN or infinite numbers in the decisions (no panic)", bad))
}

/// The frames of `poses`: worst RMS against the reference, holes, and
/// NaN or infinite numbers in the decisions.
fn frames_of(r: &Renderer, what: &str, poses: &[Pose]) -> anyhow::Result<Vec<Case>> {
    let (mut rms, mut holes, mut bad) = (Vec::new(), Vec::new(), 0);
    for p in poses {
        let cam = Camera::from_pose(p, 60.0, W, H)?;
        let f = frame(r, &cam)?;
        bad += bad_numbers(&f.decision);
        rms.push(f.rms());
        holes.push(missing_area(&f.shown, &f.reference));
    }
    Ok(vec![
        Case::at_most(&format!("{what}: frames"), "worst RMS of the composite against the reference (0-255)", worst(rms), FRAME_RMS),
        Case::at_most(&format!("{what}: holes"), "worst fraction of the frame showing holes", worst(holes), HOLES),
        Case::none(&format!("{what}: numbers"), "NaN or infinite numbers in the decisions", bad),
    ])
}

/// The eye steps onto the plane of the tower's impostor (and 1e-9 m
/// either side of it): the impostor's error is a number or infinite, and
/// the decision with it in the cache is all finite numbers.
fn eye_on_an_impostor_plane(r: &Renderer) -> Case {
    let scene = r.scene();
    let tower = scene.objects.iter().find(|o| o.name.contains("tower")).expect("the suite's scene has a tower");
    let cam = Camera::from_pose(&pose(DVec3::new(46.0, -120.0, 20.0), 90.0, 0.0), 60.0, W, H).expect("a level camera");
    let Some(plane) = ImpostorPlane::plan(&tower.bounds, &cam, &Resolution::default()) else {
        return Case::none("eye on an impostor's plane", "errors NaN, NaN numbers in the decision", 1);
    };
    let on = cam.depth(plane.corners[0]);
    let mut bad = 0;
    for dy in [-1e-9, 0.0, 1e-9] {
        let mut c = cam;
        c.eye.y += on + dy;
        bad += plane.staleness(&tower.bounds, &c).error_px().is_nan() as usize;
        let mut cache = ImpostorCache::default();
        let d0 = decide(scene, &View::still(cam), &cache, &Settings::default());
        for q in &d0.requests {
            let generation = cache.request(q, 0.0);
            cache.deliver(q.object, generation, q.target);
        }
        bad += bad_numbers(&decide(scene, &View::still(c), &cache, &Settings::default()));
    }
    Case::none("eye on an impostor's plane", "errors NaN, NaN or infinite numbers in the decision", bad)
}
