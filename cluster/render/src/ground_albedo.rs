//! Procedural ground albedo by ground class (sec. 5.4): a stationary
//! texture model (the class's mean colour modulated by value noise at a few
//! octaves: patches of dry grass and clumps, asphalt patching, paving slabs
//! in their joints) times a detail texture (grass blades, asphalt grain).
//!
//! Every octave is filtered by the sample's pixel footprint: it fades out
//! as the footprint approaches a third of its wavelength, and slab joints are
//! box-filtered exactly, so a distant lawn or road is its class mean rather
//! than a shimmer of undersampled noise, while at 10 cm the texture is all
//! there. The noise is hash-based, so a point has one albedo whoever
//! renders it.

use glam::{DVec2, Vec3};
use trompe_core::ground_detail::{self, fade, DetailKind};
use trompe_core::hash::mix64;
use trompe_core::scene::source::GroundClass;

const GRASS: Vec3 = Vec3::new(0.13, 0.20, 0.06);
/// The direction from green towards dry grass; patches move along it.
const DRY: Vec3 = Vec3::new(0.09, 0.025, 0.03);
const ROCK: Vec3 = Vec3::new(0.26, 0.24, 0.21);
const ROAD: Vec3 = Vec3::new(0.07, 0.07, 0.075);
const PARKING: Vec3 = Vec3::new(0.11, 0.11, 0.115);
/// Open water's own colour, without the sky it mirrors: a deep, slightly
/// green blue (what a lake scatters back from below its surface).
const WATER: Vec3 = Vec3::new(0.015, 0.035, 0.045);
const SLAB: Vec3 = Vec3::new(0.31, 0.30, 0.28);
const JOINT: Vec3 = Vec3::new(0.16, 0.155, 0.145);
/// Paving slabs: 0.6 m square, in 8 mm joints.
const SLAB_SIZE: f64 = 0.6;
const JOINT_WIDTH: f64 = 0.008;

/// Linear albedo of ground of `class` at `p` (metres), unit normal `n`
/// (steep grass turns to rock), seen with a pixel `footprint` (metres).
pub fn albedo(class: GroundClass, p: DVec2, n: Vec3, footprint: f64) -> Vec3 {
    let o = Octaves { p, footprint };
    let stationary = match class {
        GroundClass::Grass | GroundClass::Footprint => {
            let steep = ((0.93 - n.z) / 0.12).clamp(0.0, 1.0);
            let patches = 0.5 * o.noise(45.0, 1) + 0.35 * o.noise(7.0, 2);
            let clumps = 1.0 + 0.15 * o.noise(0.7, 3);
            ((GRASS + DRY * patches) * clumps).lerp(ROCK, steep)
        }
        GroundClass::Road => ROAD * asphalt(&o),
        GroundClass::Parking => PARKING * asphalt(&o),
        GroundClass::Sidewalk => paving(p, footprint) * (1.0 + 0.06 * o.noise(20.0, 4)),
        // Level and even: what varies on water is the sky it mirrors.
        GroundClass::Water => WATER,
    };
    stationary * detail(class, p, footprint)
}

/// The detail texture alone (mean 1, wavelengths of a centimetre or a
/// few): what an orthophoto, whose texels are larger, is multiplied by. The
/// client adds it to ground patches itself ([`trompe_core::ground_detail`]).
pub fn detail(class: GroundClass, p: DVec2, footprint: f64) -> f32 {
    DetailKind::of(class).map_or(1.0, |kind| ground_detail::detail(kind, p, footprint))
}

/// Asphalt: slow wear, and patches of newer or older surface with sharp
/// edges (an odd, saturating transfer of the noise, so still mean 1).
fn asphalt(o: &Octaves) -> f32 {
    let patching = (2.5 * o.noise_sharp(3.0, 5)).clamp(-1.0, 1.0);
    1.0 + 0.12 * o.noise(30.0, 6) + 0.18 * patching
}

/// Slabs, each its own shade, in darker joints; the joint fraction is the
/// exact box filter of the joint grid over the footprint.
fn paving(p: DVec2, footprint: f64) -> Vec3 {
    let f = footprint.clamp(1e-4, 1e3);
    let (jx, jy) = (joint_fraction(p.x, f), joint_fraction(p.y, f));
    let slab_share = ((1.0 - jx) * (1.0 - jy)) as f32;
    let cell = (p / SLAB_SIZE).floor();
    let shade = 1.0 + 0.08 * fade(footprint, SLAB_SIZE) * signed_hash(cell.x as i64, cell.y as i64, 7);
    JOINT.lerp(SLAB * shade, slab_share)
}

/// Fraction of `[x - f/2, x + f/2]` covered by joints `JOINT_WIDTH` wide
/// starting at every multiple of `SLAB_SIZE`.
fn joint_fraction(x: f64, f: f64) -> f64 {
    // Joint length in [0, x]: whole periods plus the part of this one.
    let covered = |x: f64| (x / SLAB_SIZE).floor() * JOINT_WIDTH + x.rem_euclid(SLAB_SIZE).min(JOINT_WIDTH);
    (covered(x + 0.5 * f) - covered(x - 0.5 * f)) / f
}

/// Noise octaves at one point, each faded by the footprint.
struct Octaves {
    p: DVec2,
    footprint: f64,
}

impl Octaves {
    /// Value noise of `wavelength` (metres; lattice spacing), in [-1, 1],
    /// faded out as the footprint grows; 0 once it is gone.
    fn noise(&self, wavelength: f64, seed: u64) -> f32 {
        let w = fade(self.footprint, wavelength);
        if w == 0.0 {
            0.0
        } else {
            w * value_noise(self.p / wavelength, seed)
        }
    }

    /// As [`Octaves::noise`], for noise put through a sharpening transfer:
    /// its edges are a few times finer than the wavelength, so it fades
    /// out sooner.
    fn noise_sharp(&self, wavelength: f64, seed: u64) -> f32 {
        let w = fade(self.footprint, wavelength / 4.0);
        if w == 0.0 {
            0.0
        } else {
            w * value_noise(self.p / wavelength, seed)
        }
    }
}

/// Value noise: lattice values in [-1, 1] at integer points, quintic
/// interpolation between (so continuous in value and slope).
fn value_noise(q: DVec2, seed: u64) -> f32 {
    let c = q.floor();
    let (i, j) = (c.x as i64, c.y as i64);
    let s = |t: f64| (t * t * t * (t * (t * 6.0 - 15.0) + 10.0)) as f32;
    let (u, v) = (s(q.x - c.x), s(q.y - c.y));
    let lo = signed_hash(i, j, seed) + u * (signed_hash(i + 1, j, seed) - signed_hash(i, j, seed));
    let hi = signed_hash(i, j + 1, seed) + u * (signed_hash(i + 1, j + 1, seed) - signed_hash(i, j + 1, seed));
    lo + v * (hi - lo)
}

/// A lattice point's value in [-1, 1] (splitmix64 finaliser).
fn signed_hash(i: i64, j: i64, seed: u64) -> f32 {
    let h = mix64(
        (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
            ^ (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
            ^ seed.wrapping_mul(0x1656_67b1_9e37_79f9),
    );
    (h >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLASSES: [GroundClass; 4] = [GroundClass::Grass, GroundClass::Sidewalk, GroundClass::Road, GroundClass::Parking];
    const UP: Vec3 = Vec3::Z;

    /// The average albedo of a class over a large flat area: what a far view
    /// converges to.
    fn mean(class: GroundClass) -> Vec3 {
        match class {
            GroundClass::Grass | GroundClass::Footprint => GRASS,
            GroundClass::Sidewalk => {
                let slab = (1.0 - JOINT_WIDTH / SLAB_SIZE).powi(2) as f32;
                JOINT.lerp(SLAB, slab)
            }
            GroundClass::Road => ROAD,
            GroundClass::Parking => PARKING,
            GroundClass::Water => WATER,
        }
    }

    #[test]
    fn water_is_one_dark_blue_green_at_every_point_and_footprint() {
        for footprint in [0.0005, 0.01, 0.1, 2.0, 50.0] {
            for p in grid(20, 0.37) {
                assert_eq!(albedo(GroundClass::Water, p, UP, footprint), WATER, "at {p}, {footprint} m");
                assert_eq!(detail(GroundClass::Water, p, footprint), 1.0, "no grain at {p}, {footprint} m");
            }
        }
        let w = albedo(GroundClass::Water, DVec2::new(3.0, 4.0), UP, 0.1);
        assert!(w.z > w.y && w.y > w.x && w.z < 0.1, "{w}: dark, blue over green over red");
    }

    /// Luminance-like brightness: the channel sum.
    fn level(c: Vec3) -> f64 {
        (c.x + c.y + c.z) as f64
    }

    /// Points on a jittered `n` x `n` grid of spacing `step` metres.
    fn grid(n: usize, step: f64) -> impl Iterator<Item = DVec2> {
        (0..n * n).map(move |k| {
            let (i, j) = ((k % n) as f64, (k / n) as f64);
            let jitter = DVec2::new(signed_hash(k as i64, 1, 99) as f64, signed_hash(k as i64, 2, 99) as f64) * 0.5;
            (DVec2::new(i, j) + jitter + 0.5) * step - 3000.0
        })
    }

    fn stats(v: impl Iterator<Item = f64>) -> (f64, f64) {
        let v: Vec<f64> = v.collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt())
    }

    #[test]
    fn large_areas_average_to_the_class_mean_at_any_footprint() {
        for class in CLASSES {
            let want = level(mean(class));
            for footprint in [0.002, 0.05, 0.5, 5.0] {
                // 4 km square: some 90 x 90 cells of the slowest octave.
                let (got, _) = stats(grid(300, 13.3).map(|p| level(albedo(class, p, UP, footprint))));
                assert!((got / want - 1.0).abs() < 0.02, "{class:?} at {footprint} m: mean {got} vs {want}");
            }
        }
    }

    #[test]
    fn at_ten_centimetres_the_texture_is_there() {
        for class in CLASSES {
            // A 20 m patch, sampled every 4 cm.
            let (m, sd) = stats(grid(500, 0.04).map(|p| level(albedo(class, p, UP, 0.1))));
            assert!(sd / m > 0.05, "{class:?}: relative deviation {} at 10 cm", sd / m);
        }
    }

    #[test]
    fn far_away_samples_within_a_texel_agree() {
        // At 2 m texels, samples jittered across one texel differ by less
        // than 3% of the class mean: nothing finer than the texel aliases.
        let footprint = 2.0;
        for class in CLASSES {
            let m = level(mean(class));
            let mut worst: f64 = 0.0;
            for centre in grid(40, 97.0) {
                let at = |d: DVec2| level(albedo(class, centre + d * footprint, UP, footprint));
                let c = at(DVec2::ZERO);
                for k in 0..16 {
                    let d = DVec2::new(signed_hash(k, 3, 5) as f64, signed_hash(k, 4, 5) as f64) * 0.5;
                    worst = worst.max((at(d) - c).abs() / m);
                }
            }
            assert!(worst < 0.03, "{class:?}: samples within a 2 m texel differ by {worst}");
        }
    }

    #[test]
    fn albedo_changes_smoothly_with_footprint() {
        // Neighbouring footprints, 5% apart, from 1 mm to 100 m: no jump
        // over 4% of the class mean anywhere.
        for class in CLASSES {
            let m = level(mean(class));
            for p in grid(30, 3.7) {
                let mut f = 0.001;
                let mut last = level(albedo(class, p, UP, f));
                while f < 100.0 {
                    f *= 1.05;
                    let a = level(albedo(class, p, UP, f));
                    assert!((a - last).abs() / m < 0.04, "{class:?} at {p} jumps by {} at {f} m", (a - last).abs() / m);
                    last = a;
                }
            }
        }
    }

    #[test]
    fn near_sidewalks_show_joints_and_far_ones_their_average() {
        let on_joint = DVec2::new(0.004, 0.3);
        let on_slab = DVec2::new(0.3, 0.3);
        assert!(level(paving(on_joint, 0.001)) < 0.6 * level(paving(on_slab, 0.001)));
        let far = paving(on_joint, 50.0);
        assert!((level(far) / level(mean(GroundClass::Sidewalk)) - 1.0).abs() < 0.01);
    }
}
