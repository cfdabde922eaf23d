//! The paper's equations at their edges: eq. 3 (allowed motion) as the
//! eye reaches the content's depth and as the content flattens, eq. 4
//! (frames of reuse) at no speed and at absurd ones, the key-point error
//! of a box shrinking to a point, the penumbra limit map's L(z) as the
//! receiver nears its occluder and the penumbra's start, and the sky at
//! the horizon, into the sun, at the zenith, below the horizon, in polar
//! night and under the midnight sun.

use super::scenes::{self, Content, Placement};
use super::{worst, Case};
use glam::DVec3;
use trompe_core::camera::{Camera, Pose};
use trompe_core::geometry::Aabb;
use trompe_core::impostor::{ImpostorPlane, Resolution};
use trompe_core::sky::{SkyConditions, UtcTime};
use trompe_director::{allowed_motion, reuse_frames};

/// The paper's focal length (1024 pixels across 90 degrees) and threshold.
const K: f64 = 512.0;
const DS: f64 = 1.0;

pub fn cases() -> anyhow::Result<Vec<Case>> {
    let mut cases = vec![
        paper_tables(),
        eq3_as_z_nears_d(),
        eq3_as_d_nears_zero(),
        eq4_at_any_speed(),
        key_points_of_a_vanishing_box(),
        key_points_as_the_eye_reaches_the_box(),
        sky_edges(),
    ];
    cases.extend(penumbra_edges()?);
    Ok(cases)
}

/// Table 1 and 2 entries (f in metres, R in whole frames).
fn paper_tables() -> Case {
    let v = 20.0 / 3.6;
    let f = [(5.0, 0.05, 0.97), (100.0, 5.0, 3.71)].map(|(z, d, want)| (allowed_motion(z, d, DS, K) - want).abs());
    let r = [(25.0, 0.25, 52.0), (100.0, 0.05, 4216.0)]
        .map(|(z, d, want): (f64, f64, f64)| (reuse_frames(allowed_motion(z, d, DS, K), 60.0, v).floor() - want).abs());
    // Two decimals in metres, whole frames: 0.005 m covers the printed rounding.
    Case::at_most(
        "eq. 3/4: the paper's Tables 1 and 2",
        "worst error in f (m) and R (frames) against the printed values",
        worst(f.into_iter().chain(r)),
        0.005,
    )
}

/// z = d (1 + 10^-k) down to the next float above d, and z = d and below:
/// f never NaN or negative, zero from z <= d, and decreasing towards it.
fn eq3_as_z_nears_d() -> Case {
    let mut bad = 0;
    for d in [0.05, 1.0, 5.0, 100.0, 1e4] {
        let mut zs: Vec<f64> = (1..=16).map(|k| d * (1.0 + 10f64.powi(-k))).collect();
        zs.extend([f64::from_bits(d.to_bits() + 1), d, f64::from_bits(d.to_bits() - 1), 0.0]);
        zs.sort_by(|a, b| b.total_cmp(a));
        zs.dedup();
        let fs: Vec<f64> = zs.iter().map(|z| allowed_motion(*z, d, DS, K)).collect();
        bad += fs.iter().filter(|f| !(**f >= 0.0) || f.is_infinite()).count();
        bad += fs.windows(2).filter(|w| !(w[1] <= w[0])).count();
        bad += zs.iter().zip(&fs).filter(|(z, f)| **z <= d && **f != 0.0).count();
    }
    Case::none("eq. 3 as z -> d", "values NaN, negative, infinite, not falling to 0 at z = d", bad)
}

/// d = 10^-k down to the smallest subnormal, 0 and -0: f never NaN, never
/// smaller for thinner content, infinite for flat content.
fn eq3_as_d_nears_zero() -> Case {
    let mut bad = 0;
    for z in [0.5, 25.0, 1e5] {
        let mut ds: Vec<f64> = (0..=300).step_by(5).map(|k| 10f64.powi(-k)).collect();
        ds.extend([f64::MIN_POSITIVE, 5e-324, 0.0, -0.0]);
        let fs: Vec<f64> = ds.iter().map(|d| allowed_motion(z, *d, DS, K)).collect();
        bad += fs.iter().filter(|f| f.is_nan() || **f < 0.0).count();
        bad += fs.windows(2).filter(|w| !(w[1] >= w[0])).count();
        bad += ds.iter().zip(&fs).filter(|(d, f)| **d <= 0.0 && **f != f64::INFINITY).count();
    }
    Case::none("eq. 3 as d -> 0", "values NaN, negative, or not growing as d falls", bad)
}

/// R = f H / V over speeds 0 to infinity and motions 0 to infinity: never
/// NaN or negative, never more frames at a higher speed.
fn eq4_at_any_speed() -> Case {
    let speeds = [0.0, -0.0, 1e-300, 1e-3, 1.0, 20.0 / 3.6, 3e8, 1e300, f64::INFINITY];
    let motions = [0.0, 1e-300, 1e-3, 1.0, 1e300, f64::INFINITY];
    let mut bad = 0;
    for f in motions {
        let rs: Vec<f64> = speeds.iter().map(|v| reuse_frames(f, 60.0, *v)).collect();
        bad += rs.iter().filter(|r| r.is_nan() || **r < 0.0).count();
        bad += rs.windows(2).filter(|w| !(w[1] <= w[0])).count();
    }
    for v in speeds {
        let rs: Vec<f64> = motions.iter().map(|f| reuse_frames(*f, 60.0, v)).collect();
        bad += rs.windows(2).filter(|w| !(w[1] >= w[0])).count();
    }
    Case::none("eq. 4 at V = 0 .. infinity", "values NaN, negative, or not monotone in f and V", bad)
}

fn camera_at(eye: DVec3, yaw: f64) -> Camera {
    Camera::from_pose(&Pose { eye, yaw_deg: yaw, pitch_deg: 0.0 }, 90.0, 1024, 1024).expect("a level camera")
}

/// A cube of half-side r, 25 m ahead, shrinking to a point; the camera
/// steps 1 m sideways. Eq. 3 solved for the error, k f r / (z (z - r)),
/// is what its key points must show (the cube's front face at z - r).
fn key_points_of_a_vanishing_box() -> Case {
    let (z, f) = (25.0, 1.0);
    let cam = camera_at(DVec3::ZERO, 0.0);
    let moved = camera_at(DVec3::new(0.0, f, 0.0), 0.0);
    let errors = (0..=12).map(|k| 10f64.powi(-k)).chain([0.0]).map(|r| {
        let b = Aabb::new(DVec3::new(z - r, -r, -r), DVec3::new(z + r, r, r));
        let k = cam.focal_px();
        let want = if r > 0.0 { k * f * r / (z * (z - r)) } else { 0.0 };
        match ImpostorPlane::plan(&b, &cam, &Resolution::default()) {
            Some(p) => (p.parallax_px(&b, &moved) - want).abs(),
            // A box of no size shows nothing: no impostor is planned.
            None if r == 0.0 => 0.0,
            None => f64::NAN,
        }
    });
    Case::at_most("key points as r -> 0", "worst key-point error off eq. 3's, px, r = 1 m .. 0", worst(errors), 1e-6)
}

/// The eye walks up to a 10 m cube and into it; the impostor is the one
/// planned 1 mm back from each step. The error is a number (finite, or
/// infinite when a key point passes behind the eye), never NaN.
fn key_points_as_the_eye_reaches_the_box() -> Case {
    let b = Aabb::new(DVec3::new(10.0, -5.0, -5.0), DVec3::new(20.0, 5.0, 5.0));
    let mut bad = 0;
    for gap in (0..=15).map(|k| 10f64.powi(-k)).chain([0.0, -1e-9, -1.0, -5.0]) {
        let x = 10.0 - gap;
        let before = camera_at(DVec3::new(x - 1e-3, 0.3, 0.2), 0.0);
        let now = camera_at(DVec3::new(x, 0.3, 0.2), 0.0);
        if let Some(p) = ImpostorPlane::plan(&b, &before, &Resolution::default()) {
            let s = p.staleness(&b, &now);
            bad += [s.parallax_px, s.magnification, s.error_px()].iter().filter(|e| e.is_nan() || **e < 0.0).count();
        }
    }
    Case::none("key points as z -> d (eye at the box)", "errors NaN or negative, eye 1 m out .. 5 m inside", bad)
}

/// Flat ground with a row of flat-roofed blocks 20 m down to 2.5 m tall
/// (a building is at least 2 m over its ground), under a sun 40 degrees up
/// from the west; the receiver is the ground east of each block, its light
/// what shading sees ([`Renderer::sun_fraction`], the finest map). Towards
/// the foot of the shaded wall the occluder's depth c meets the
/// receiver's (z -> c); at the shadow's far edge the receiver crosses the
/// penumbra to its limits s = -1 and 1 (z -> p). Every fraction is a
/// number in [0, 1]; the shadow's far edge (where half the sun shows)
/// lies within a texel of the exact one; and the light leaking in at the
/// wall's foot, where the bias counts the ground as on the occluder, is
/// at most a texel wide.
fn penumbra_edges() -> anyhow::Result<Vec<Case>> {
    let p = penumbra()?;
    Ok(vec![
        Case::none("penumbra L(z) as z -> c and z -> p: numbers", "fractions NaN or outside [0, 1]", p.bad),
        Case::at_most(
            "penumbra L(z) as z -> p: shadow edge",
            "worst distance of the half-lit line from the exact far edge, texels",
            p.edge_texels,
            1.0,
        ),
        Case::at_most("penumbra L(z) as z -> c: wall foot", "widest lit gap at the foot of a shaded wall, texels", p.foot_leak_texels, 1.0),
    ])
}

/// What [`penumbra_edges`] measures.
pub struct Penumbra {
    pub bad: usize,
    pub edge_texels: f64,
    pub foot_leak_texels: f64,
}

/// The texel of the finest penumbra limit map, metres.
pub const SHADOW_TEXEL: f64 = 0.05;

pub fn penumbra() -> anyhow::Result<Penumbra> {
    let heights = [20.0, 14.0, 10.0, 7.0, 5.0, 3.5, 2.5];
    let row = |k: usize| -130.0 + 22.0 * k as f64;
    let mut src = scenes::source(&Placement::LOCAL, Content::Flat);
    src.buildings = heights
        .iter()
        .enumerate()
        .map(|(k, h)| scenes::block(&format!("block {k}"), -30.0, row(k) - 8.0, -10.0, row(k) + 8.0, *h))
        .collect();
    let e = 40f64.to_radians();
    let r = scenes::renderer_of(&src, Some(scenes::sun(270.0, 40.0)))?;
    let tan_radius = (0.5 * trompe_render::SUN_DIAMETER_DEG).to_radians().tan();
    let seen = |x: f64, y: f64| r.sun_fraction(DVec3::new(x, y, 0.0), DVec3::Z, 0.5 * SHADOW_TEXEL);
    let mut out = Penumbra { bad: 0, edge_texels: 0.0, foot_leak_texels: 0.0 };
    for (k, h) in heights.iter().enumerate() {
        // The shadow's far edge on the ground, and its distance to the roof along the light.
        let (edge, t) = (-10.0 + h / e.tan(), h / e.sin());
        for y in [row(k) - 0.3, row(k), row(k) + 0.11] {
            for s in [-1.5, -1.0 - 1e-9, -1.0, -0.5, -1e-6, 0.0, 1e-6, 0.5, 1.0, 1.0 + 1e-9, 1.5] {
                // Across the edge on the ground, e = dx sin(elevation).
                out.bad += !(0.0..=1.0).contains(&seen(edge + s * t * tan_radius / e.sin(), y)) as usize;
            }
            let (mut a, mut b) = (edge - 8.0 * SHADOW_TEXEL, edge + 8.0 * SHADOW_TEXEL);
            for _ in 0..40 {
                let m = 0.5 * (a + b);
                (a, b) = if seen(m, y) < 0.5 { (m, b) } else { (a, m) };
            }
            out.edge_texels = out.edge_texels.max((0.5 * (a + b) - edge).abs() / SHADOW_TEXEL);
            for gap in (0..=12).map(|k| 10f64.powi(-k)).chain([0.0]) {
                let got = seen(-10.0 + gap, y);
                out.bad += !(0.0..=1.0).contains(&got) as usize;
                if got > 0.5 {
                    out.foot_leak_texels = out.foot_leak_texels.max(gap / SHADOW_TEXEL);
                }
            }
        }
    }
    Ok(out)
}

/// Sky maps of five skies, looked up over a grid of directions and at the
/// horizon, the zenith, the nadir and the sun itself: every value finite
/// and in [0, 1]; the sun where the place and time put it.
fn sky_edges() -> Case {
    let at = |month, hour, lat, lon, alt, elevation: (f64, f64)| {
        (UtcTime { year: 2025, month, day: 21, hour, minute: 0, second: 0.0 }, lat, lon, alt, elevation)
    };
    // The sun's expected elevation range, degrees.
    let (up, down, any) = ((0.0, 90.0), (-90.0, 0.0), (-90.0, 90.0));
    let skies = [
        at(6, 21, 40.107, -88.227, 200.0, up),
        at(6, 12, 23.44, 0.0, 0.0, (88.0, 90.0)),
        at(6, 7, 40.107, -88.227, 200.0, down),
        at(12, 12, 80.0, 0.0, 0.0, down),
        at(6, 0, 80.0, 0.0, 0.0, up),
        at(6, 21, 31.5, 35.5, -430.0, any),
        at(6, 6, 27.99, 86.92, 8800.0, any),
    ];
    let mut bad = 0;
    for (time, lat, lon, alt, (lo, hi)) in skies {
        let sky = SkyConditions { time, ..SkyConditions::default() };
        let Ok((sun, map)) = sky.build(lat, lon, alt) else {
            bad += 1;
            continue;
        };
        let dir = sun.direction();
        bad += !(lo..=hi).contains(&sun.elevation_deg) as usize;
        let mut dirs = vec![DVec3::Z, -DVec3::Z, dir, DVec3::new(1.0, 0.0, 1e-12), DVec3::new(0.0, 1.0, -1e-12)];
        for j in 0..=32 {
            for i in 0..64 {
                let (az, el) = (i as f64 * std::f64::consts::TAU / 64.0, (j as f64 / 16.0 - 1.0) * std::f64::consts::FRAC_PI_2);
                dirs.push(DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()));
            }
        }
        bad += dirs.iter().flat_map(|d| map.color(*d)).filter(|c| !(0.0..=1.0).contains(c)).count();
    }
    Case::none("sky: horizon, sun, zenith, night, polar night, midnight sun, -430 .. 8800 m", "values not in [0, 1], suns misplaced", bad)
}
