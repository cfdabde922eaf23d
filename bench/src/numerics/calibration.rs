//! Calibration of the error estimate (sec. 3.3): for random objects of
//! every kind and random camera moves, the key-point error the director
//! computes ([`ImpostorPlane::parallax_px`]) against the true displacement
//! of the object's own pixels. The true displacement is measured per
//! texel: the render camera's ray through the texel's centre is traced
//! against the object's geometry (its leaves, trees as instances, as the
//! renderer traces them); the surface point it meets is where the
//! impostor shows it, on its plane, and the new camera sees the two apart
//! by exactly the parallax that texel shows. Reported per kind: the ratio
//! of the worst texel's displacement to the estimate, its distribution,
//! and the fraction of cases the estimate bounds.

use super::scenes::{self, Content, Placement};
use super::{worst, Case};
use glam::DVec3;
use std::fmt::Write as _;
use std::sync::Arc;
use trompe_core::camera::Camera;
use trompe_core::hash::{mix64, GOLDEN_GAMMA};
use trompe_core::impostor::{ImpostorPlane, Resolution};
use trompe_core::scene::{NodeKind, Scene};
use trompe_render::embree::{BuildQuality, Bvh, Device, SceneBuilder};

/// How many cases, and the seed of their draws.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    pub cases_per_kind: usize,
    pub seed: u64,
}

impl Default for Options {
    fn default() -> Self {
        Options { cases_per_kind: 60, seed: 18 }
    }
}

/// The kinds calibrated, and whether the estimate is held to bound them
/// in [`BOUNDED`] of cases. A block is not: it spans the view, and where
/// its surface reaches the screen's edge a pixel is smaller (by up to
/// 1 / cos^2 of half the field of view) than at any key point, so the
/// true parallax there can exceed the key points' (by 9% at most here).
const KINDS: [(NodeKind, &str, bool); 5] = [
    (NodeKind::Tile, "tile", true),
    (NodeKind::Building, "building", true),
    (NodeKind::Tree, "tree", true),
    (NodeKind::Grove, "grove", true),
    (NodeKind::Block, "block", false),
];
pub const BOUNDED: f64 = 0.99;

/// Estimates under this many pixels are not ratioed (a ratio of noise).
const MIN_ESTIMATE_PX: f64 = 0.05;

/// One kind's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct KindFigures {
    pub kind: String,
    /// Whether the estimate is held to bound this kind (a case of the suite).
    pub held: bool,
    pub cases: usize,
    /// Fraction of cases where the worst texel's displacement is at most the estimate.
    pub bounded: f64,
    /// Percentiles 50, 90, 99 and the maximum of (worst texel displacement / estimate).
    pub ratio_p50: f64,
    pub ratio_p90: f64,
    pub ratio_p99: f64,
    pub ratio_max: f64,
    /// Median of (RMS texel displacement / estimate).
    pub rms_ratio_p50: f64,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Calibration {
    pub kinds: Vec<KindFigures>,
}

/// A deterministic stream of numbers in [0, 1).
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(GOLDEN_GAMMA);
        (mix64(self.0) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// The object's own geometry, as its impostor's primary rays see it.
fn object_bvh(device: &Device, scene: &Scene, prototypes: &[Arc<Bvh>], id: u32) -> anyhow::Result<Bvh> {
    let mut b = SceneBuilder::new(device, BuildQuality::Medium);
    for leaf in scene.leaves(id).into_iter().filter(|l| scene.has_geometry(*l)) {
        let o = &scene.objects[leaf as usize];
        match &o.instance {
            Some(p) => b.add_instance(&prototypes[p.prototype], &p.transform)?,
            None => b.add_mesh(&o.mesh)?,
        };
    }
    Ok(b.build()?)
}

/// The worst and RMS displacement (px) under `moved` of the surface
/// points the impostor's texels show, tracing every `step`-th texel.
fn true_displacement(plane: &ImpostorPlane, bvh: &Bvh, moved: &Camera) -> Option<(f64, f64)> {
    let step = ((plane.width * plane.height) as f64 / 6000.0).sqrt().ceil().max(1.0) as u32;
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for j in (0..plane.height).step_by(step as usize) {
        for i in (0..plane.width).step_by(step as usize) {
            let dir = plane.sample(i, j, 0.5, 0.5).normalize();
            let Some(hit) = bvh.trace(plane.eye().as_vec3(), dir.as_vec3(), 0.0, f32::INFINITY) else { continue };
            let x = plane.eye() + dir * hit.t as f64;
            let y = plane.point((i as f64 + 0.5) / plane.width as f64, (j as f64 + 0.5) / plane.height as f64);
            let (Some(px), Some(py)) = (moved.project(x, 0.05), moved.project(y, 0.05)) else { continue };
            let d = (px.0 - py.0).hypot(px.1 - py.1);
            (max, sum, n) = (max.max(d), sum + d * d, n + 1);
        }
    }
    (n > 0).then(|| (max, (sum / n as f64).sqrt()))
}

/// A random view of `bounds` from 1.5 to 6 radii away, 2 to 40 m over its
/// middle, and a random move of the eye (up to a tenth of the distance)
/// with a turn of up to 5 degrees.
fn draw_views(d: &mut Draws, bounds: &trompe_core::geometry::Aabb) -> Option<(Camera, Camera)> {
    let c = bounds.center();
    let radius = 0.5 * bounds.size().length();
    let (dist, az, up) = (d.range(1.5, 6.0) * radius.max(5.0), d.range(0.0, std::f64::consts::TAU), d.range(2.0, 40.0));
    let eye = c + DVec3::new(dist * az.cos(), dist * az.sin(), up);
    let cam = Camera::look(eye, c - eye, DVec3::Z, 60.0, 256, 192).ok()?;
    let step = DVec3::new(d.range(-1.0, 1.0), d.range(-1.0, 1.0), d.range(-0.5, 0.5)) * (0.1 * dist * d.next());
    let turn = d.range(-5.0, 5.0).to_radians();
    let f = cam.forward;
    let turned = DVec3::new(f.x * turn.cos() - f.y * turn.sin(), f.x * turn.sin() + f.y * turn.cos(), f.z);
    Some((cam, Camera::look(eye + step, turned, DVec3::Z, 60.0, 256, 192).ok()?))
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((p * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

/// The calibration over the suite's patch.
pub fn calibrate(opts: &Options) -> anyhow::Result<Calibration> {
    let r = scenes::renderer(&Placement::LOCAL, Content::Campus, None)?;
    let scene = r.scene();
    let device = Device::new()?;
    let prototypes: Vec<_> = scene
        .trees
        .models
        .iter()
        .map(|m| SceneBuilder::single(&device, &m.mesh, BuildQuality::High).map(Arc::new))
        .collect::<Result<_, _>>()?;
    let mut d = Draws(opts.seed);
    let mut kinds = Vec::new();
    for (kind, name, held) in KINDS {
        let ids: Vec<u32> = scene
            .objects
            .iter()
            .filter(|o| o.kind == kind && scene.leaves(o.id).iter().any(|l| scene.has_geometry(*l)))
            .map(|o| o.id)
            .collect();
        if ids.is_empty() {
            continue;
        }
        let bvhs: Vec<Bvh> = ids.iter().map(|id| object_bvh(&device, scene, &prototypes, *id)).collect::<Result<_, _>>()?;
        let (mut ratios, mut rms_ratios, mut bounded) = (Vec::new(), Vec::new(), 0);
        for _ in 0..50 * opts.cases_per_kind {
            if ratios.len() == opts.cases_per_kind {
                break;
            }
            let k = (d.next() * ids.len() as f64) as usize % ids.len();
            let bounds = scene.objects[ids[k] as usize].bounds;
            let Some((cam, moved)) = draw_views(&mut d, &bounds) else { continue };
            let Some(plane) = ImpostorPlane::plan(&bounds, &cam, &Resolution::default()) else { continue };
            let estimate = plane.parallax_px(&bounds, &moved);
            let Some((max, rms)) = true_displacement(&plane, &bvhs[k], &moved) else { continue };
            if !(estimate.is_finite() && estimate >= MIN_ESTIMATE_PX) {
                continue;
            }
            bounded += (max <= estimate * (1.0 + 1e-9)) as usize;
            ratios.push(max / estimate);
            rms_ratios.push(rms / estimate);
        }
        ratios.sort_by(f64::total_cmp);
        rms_ratios.sort_by(f64::total_cmp);
        kinds.push(KindFigures {
            kind: name.into(),
            held,
            cases: ratios.len(),
            bounded: bounded as f64 / ratios.len() as f64,
            ratio_p50: percentile(&ratios, 0.5),
            ratio_p90: percentile(&ratios, 0.9),
            ratio_p99: percentile(&ratios, 0.99),
            ratio_max: worst(ratios.iter().copied()),
            rms_ratio_p50: percentile(&rms_ratios, 0.5),
        });
    }
    Ok(Calibration { kinds })
}

impl Calibration {
    /// One case per kind held to the bound: the fraction of cases the estimate bounds.
    pub fn cases(&self) -> Vec<Case> {
        self.kinds
            .iter()
            .filter(|k| k.held)
            .map(|k| {
                Case::at_least(
                    &format!("key-point error bounds the true parallax: {}", k.kind),
                    &format!("fraction of {} random views and moves bounded", k.cases),
                    k.bounded,
                    BOUNDED,
                )
            })
            .collect()
    }

    pub fn markdown(&self) -> String {
        let mut s = String::from(
            "Worst texel displacement (true parallax of the object's own surface points) over the key-point estimate, \
             per random view and move; a threshold of T px on the estimate means at most ratio x T px of true parallax.\n\n\
             Blocks are not held to the bound: they span the view, and at the screen's edge a pixel is up to \
             1 / cos^2 of half the field of view smaller than at any key point.\n\n\
             | kind | cases | bounded | ratio p50 | p90 | p99 | max | RMS ratio p50 |\n|---|---|---|---|---|---|---|---|\n",
        );
        for k in &self.kinds {
            let _ = writeln!(
                s,
                "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                k.kind, k.cases, k.bounded, k.ratio_p50, k.ratio_p90, k.ratio_p99, k.ratio_max, k.rms_ratio_p50
            );
        }
        s
    }
}
