//! The ground's detail texture (grass blades, asphalt grain, paving grit):
//! value noise at wavelengths of a centimetre or a few, mean 1, multiplying
//! the ground's albedo. It is finer than any texel the server sends (every
//! octave has faded out at a footprint of [`FINEST_SHIPPED_M`]), so the
//! server leaves it out of ground patches and the client adds it per pixel,
//! from the same model: the renderer here, the browser's GLSL
//! (`web/src/ground-detail.ts`) and the bench compositor's WGSL
//! (`bench/src/shaders/compositor.wgsl`) compute the same function, pinned
//! by the golden vectors in `proto/golden/ground-detail.json`.
//!
//! Everything here is what a GPU computes exactly: 32-bit integer hashing
//! of the lattice (no 64-bit products), lattice cells wrapped to 32 bits, so
//! a client can split a point into a patch origin's cell (computed in
//! double precision) and a small offset (single precision) and land on the
//! same cells at any coordinate magnitude.

use crate::scene::source::GroundClass;
use glam::DVec2;

/// Which detail texture a piece of ground takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DetailKind {
    /// Blades, and the tufts they stand in (grass, and ground under buildings).
    Grass = 1,
    /// Aggregate grain (roads, parking).
    Asphalt = 2,
    /// Fine grit on paving slabs.
    Paving = 3,
}

/// One octave: value noise of lattice spacing `wavelength` metres, scaled by
/// `amplitude`, on the lattice of `seed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Octave {
    pub wavelength: f64,
    pub amplitude: f32,
    pub seed: u32,
}

const fn octave(wavelength: f64, amplitude: f32, seed: u32) -> Octave {
    Octave { wavelength, amplitude, seed }
}

/// The octaves of each kind, in [`DetailKind`] order (kind `k` is row `k - 1`).
pub const OCTAVES: [[Octave; 2]; 3] = [
    [octave(0.05, 0.3, 11), octave(0.015, 0.2, 12)],
    [octave(0.012, 0.25, 13), octave(0.04, 0.12, 14)],
    [octave(0.01, 0.1, 15), octave(0.05, 0.06, 16)],
];

/// The alpha byte of a ground patch's water texels: no detail kind (so no
/// grain), and the mark by which a client that mirrors the sky in window
/// glass may mirror it in water too (level, by the same Fresnel term).
pub const WATER_ALPHA: u8 = 128;

/// Footprint (metres) from which every octave has faded out: a third of the
/// longest wavelength. A sample this coarse has detail exactly 1.
pub const FINEST_SHIPPED_M: f64 = 0.05 / 3.0;

impl DetailKind {
    pub const ALL: [DetailKind; 3] = [DetailKind::Grass, DetailKind::Asphalt, DetailKind::Paving];

    /// The detail texture of ground class `class`, if it has one: water
    /// has no grain (its texels carry [`WATER_ALPHA`]).
    pub fn of(class: GroundClass) -> Option<Self> {
        match class {
            GroundClass::Grass | GroundClass::Footprint => Some(DetailKind::Grass),
            GroundClass::Road | GroundClass::Parking => Some(DetailKind::Asphalt),
            GroundClass::Sidewalk => Some(DetailKind::Paving),
            GroundClass::Water => None,
        }
    }

    /// The alpha byte of a ground patch's texel of ground class `class`:
    /// its detail kind's, or [`WATER_ALPHA`] for water.
    pub fn alpha_of_class(class: GroundClass) -> u8 {
        match (class, DetailKind::of(class)) {
            (GroundClass::Water, _) => WATER_ALPHA,
            (_, Some(kind)) => kind.alpha(),
            (_, None) => 255,
        }
    }

    pub fn octaves(self) -> &'static [Octave; 2] {
        &OCTAVES[self as usize - 1]
    }

    /// The alpha byte a ground patch's texel carries for this kind
    /// (ImpostorUpdate.drape): patches are opaque, so their alpha is free
    /// to name the detail texture; 255 is none.
    pub fn alpha(self) -> u8 {
        255 - self as u8
    }

    /// The kind a ground patch's alpha byte names, if any.
    pub fn from_alpha(a: u8) -> Option<Self> {
        DetailKind::ALL.into_iter().find(|k| k.alpha() == a)
    }
}

/// The detail factor (mean 1) of ground of `kind` at `p` (metres), seen
/// with a pixel `footprint` (metres): each octave faded out as the footprint
/// approaches a third of its wavelength ([`fade`]).
pub fn detail(kind: DetailKind, p: DVec2, footprint: f64) -> f32 {
    kind.octaves().iter().fold(1.0, |d, o| {
        let w = fade(footprint, o.wavelength);
        if w == 0.0 {
            d
        } else {
            d + o.amplitude * w * value_noise(p / o.wavelength, o.seed)
        }
    })
}

/// Weight of detail of size `wavelength` seen with a pixel `footprint`:
/// 1 while a pixel is under an eighth of it, 0 from a third of it (short
/// of the Nyquist limit, so what is left is well resolved), smoothstep
/// between.
pub fn fade(footprint: f64, wavelength: f64) -> f32 {
    let t = ((footprint / wavelength - 0.125) / (1.0 / 3.0 - 0.125)).clamp(0.0, 1.0) as f32;
    1.0 - t * t * (3.0 - 2.0 * t)
}

/// Value noise at lattice coordinates `q`: lattice values in [-1, 1) at
/// integer points, quintic interpolation between (continuous in value and
/// slope).
pub fn value_noise(q: DVec2, seed: u32) -> f32 {
    let c = q.floor();
    // Cells wrap to 32 bits, as a GPU's do.
    let (i, j) = (c.x as i64 as u32, c.y as i64 as u32);
    let (u, v) = (quintic((q.x - c.x) as f32), quintic((q.y - c.y) as f32));
    let h = |di: u32, dj: u32| lattice(i.wrapping_add(di), j.wrapping_add(dj), seed);
    let lo = h(0, 0) + u * (h(1, 0) - h(0, 0));
    let hi = h(0, 1) + u * (h(1, 1) - h(0, 1));
    lo + v * (hi - lo)
}

/// A lattice point's value in [-1, 1): 24 bits of a 32-bit hash of the cell
/// and seed, so exact in single precision.
pub fn lattice(i: u32, j: u32, seed: u32) -> f32 {
    let h = lowbias32(i ^ lowbias32(j ^ lowbias32(seed)));
    (h >> 8) as f32 / (1u32 << 23) as f32 - 1.0
}

/// A bijective 32-bit integer mix with low bias (Wellons, "Prospecting for
/// hash functions", 2018: the two-round xorshift-multiply "lowbias32").
pub fn lowbias32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// The period (metres) on which every octave's lattice lines up: a
/// multiple of each wavelength. A client draws a patch relative to an
/// origin on this grid, `cell * PERIOD_M`, so each octave's lattice cell
/// there is the integer `cell * PERIOD_M / wavelength` (wrapped to 32 bits)
/// and the point's offset from the origin is small: single precision is
/// enough at any coordinate magnitude.
pub const PERIOD_M: f64 = 0.6;

/// The origin cell (in [`PERIOD_M`] units) at or below coordinate `x`.
pub fn origin_cell(x: f64) -> i64 {
    (x / PERIOD_M).floor() as i64
}

/// Lattice cells of `octave` per [`PERIOD_M`].
pub fn cells_per_period(octave: &Octave) -> u32 {
    (PERIOD_M / octave.wavelength).round() as u32
}

/// [`detail`] as a GPU computes it: at `local` metres (single precision)
/// from the origin of cell `origin` ([`origin_cell`], wrapped to 32 bits),
/// every step in single precision. The shaders are this function.
pub fn detail_from_origin(kind: DetailKind, origin: [u32; 2], local: [f32; 2], footprint: f32) -> f32 {
    kind.octaves().iter().fold(1.0, |d, o| {
        let wl = o.wavelength as f32;
        let w = fade32(footprint, wl);
        if w == 0.0 {
            return d;
        }
        let q = [local[0] / wl, local[1] / wl];
        let c = [q[0].floor(), q[1].floor()];
        let m = cells_per_period(o);
        let i = origin[0].wrapping_mul(m).wrapping_add(c[0] as i32 as u32);
        let j = origin[1].wrapping_mul(m).wrapping_add(c[1] as i32 as u32);
        let (u, v) = (quintic(q[0] - c[0]), quintic(q[1] - c[1]));
        let h = |di: u32, dj: u32| lattice(i.wrapping_add(di), j.wrapping_add(dj), o.seed);
        let lo = h(0, 0) + u * (h(1, 0) - h(0, 0));
        let hi = h(0, 1) + u * (h(1, 1) - h(0, 1));
        d + o.amplitude * w * (lo + v * (hi - lo))
    })
}

fn quintic(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// [`fade`] in single precision.
fn fade32(footprint: f32, wavelength: f32) -> f32 {
    let t = ((footprint / wavelength - 0.125) / (1.0 / 3.0 - 0.125)).clamp(0.0, 1.0);
    1.0 - t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowbias32_matches_its_published_values() {
        // 0 is a fixed point, and the inverse published with it
        // (hash-prospector's lowbias32_r) undoes it.
        assert_eq!(lowbias32(0), 0);
        let inverse = |mut x: u32| {
            x ^= x >> 16;
            x = x.wrapping_mul(0x43021123);
            x ^= x >> 15 ^ x >> 30;
            x = x.wrapping_mul(0x1d69e2a5);
            x ^ (x >> 16)
        };
        for x in [1u32, 2, 0xdead_beef, u32::MAX, 123_456_789] {
            assert_eq!(inverse(lowbias32(x)), x, "lowbias32 is a bijection with the published inverse");
        }
    }

    #[test]
    fn lattice_values_fill_minus_one_to_one_evenly() {
        let v: Vec<f32> = (0..200_000u32).map(|k| lattice(k % 449, k / 449, 7)).collect();
        assert!(v.iter().all(|x| (-1.0..1.0).contains(x)));
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0 / 3.0).abs() < 0.01, "variance {var}, uniform's is 1/3");
    }

    #[test]
    fn a_coarse_footprint_has_no_detail_and_a_fine_one_all_of_it() {
        let p = DVec2::new(12.34, -56.78);
        for kind in DetailKind::ALL {
            assert_eq!(detail(kind, p, FINEST_SHIPPED_M), 1.0, "{kind:?}");
            assert_eq!(detail(kind, p, 0.125), 1.0, "{kind:?}");
            let spread: Vec<f32> = (0..400).map(|k| detail(kind, p + DVec2::new(k as f64 * 0.0031, k as f64 * 0.0017), 0.001)).collect();
            let (lo, hi) = spread.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &d| (lo.min(d), hi.max(d)));
            assert!(hi - lo > 0.2, "{kind:?}: detail at 1 mm spans only {lo}..{hi}");
        }
    }

    #[test]
    fn every_wavelength_divides_the_period() {
        for o in OCTAVES.iter().flatten() {
            let m = cells_per_period(o);
            assert!((m as f64 * o.wavelength - PERIOD_M).abs() < 1e-12, "{} m does not divide {PERIOD_M} m", o.wavelength);
        }
    }

    #[test]
    fn the_gpu_form_agrees_with_the_model_far_from_the_origin() {
        // Patch origins at UTM-like magnitudes: the origin's cell in double
        // precision plus a single-precision offset give the detail of the
        // whole coordinate.
        for origin in [DVec2::new(500_016.0, 4_500_032.0), DVec2::new(-3.0e6, 9.99e6), DVec2::new(-16.0, 32.0)] {
            let cell = [origin_cell(origin.x), origin_cell(origin.y)];
            let o = DVec2::new(cell[0] as f64, cell[1] as f64) * PERIOD_M;
            for kind in DetailKind::ALL {
                for k in 0..200 {
                    let local = [(k as f32 * 0.0813).rem_euclid(16.0), 15.9 - (k as f32 * 0.0291).rem_euclid(16.0)];
                    let footprint = 0.0004 + 0.00005 * k as f64;
                    let whole = detail(kind, o + DVec2::new(local[0] as f64, local[1] as f64), footprint);
                    let gpu = detail_from_origin(kind, cell.map(|c| c as u32), local, footprint as f32);
                    assert!((whole - gpu).abs() < 2e-3, "{kind:?} at {o} + {local:?}: {whole} vs {gpu}");
                }
            }
        }
    }

    #[test]
    fn alpha_names_each_kind_and_255_none() {
        for kind in DetailKind::ALL {
            assert_eq!(DetailKind::from_alpha(kind.alpha()), Some(kind));
        }
        assert_eq!(DetailKind::from_alpha(255), None);
        assert_eq!(DetailKind::from_alpha(WATER_ALPHA), None, "water has no grain");
        assert_eq!(DetailKind::alpha_of_class(GroundClass::Water), WATER_ALPHA);
        assert_eq!(DetailKind::alpha_of_class(GroundClass::Road), DetailKind::Asphalt.alpha());
    }

    /// The golden vectors every implementation is checked against: the
    /// octave table, lattice values, and the detail at points given as a
    /// patch origin (any magnitude) plus an offset exact in single
    /// precision, across footprints in and around the fade. Rewritten with
    /// TROMPE_BLESS=1 when the model changes on purpose.
    #[test]
    fn golden_vectors_are_current() {
        use crate::hash::splitmix64;
        use serde_json::json;
        let mut state = 0x5eed_u64;
        let mut next = || {
            state = splitmix64(state);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let octaves: Vec<_> = OCTAVES
            .iter()
            .map(|row| {
                row.iter().map(|o| json!({"wavelength": o.wavelength, "amplitude": o.amplitude, "seed": o.seed})).collect::<Vec<_>>()
            })
            .collect();
        let cells = [(0u32, 0u32, 11u32), (1, 0, 11), (0xffff_ffff, 7, 12), (123_456, 0x8000_0000, 16), (42, 42, 0)];
        let lattice_values: Vec<_> = cells.iter().map(|&(i, j, s)| json!([i, j, s, lattice(i, j, s)])).collect();
        // Origin cells (PERIOD_M units): the campus, and UTM-like magnitudes.
        let origins = [(0i64, 0i64), (-80, -214), (187, 26), (833_360, 7_500_053), (-5_000_000, 16_666_640)];
        let mut samples = Vec::new();
        for (k, &(cx, cy)) in origins.iter().enumerate() {
            let (ox, oy) = (cx as f64 * PERIOD_M, cy as f64 * PERIOD_M);
            for kind in DetailKind::ALL {
                for n in 0..12 {
                    // Offsets in 1/1024 m, within a 16 m block.
                    let local = [(next() * 16384.0).floor() / 1024.0, -(next() * 16384.0).floor() / 1024.0];
                    let footprint = [0.0005, 0.002, 0.004, 0.0065, 0.008, 0.012][(n + k) % 6] * (1.0 + 0.5 * next());
                    let d = detail(kind, DVec2::new(ox + local[0], oy + local[1]), footprint);
                    samples.push(json!({"kind": kind as u8, "cell": [cx, cy], "local": local, "footprint": footprint, "detail": d}));
                }
            }
        }
        let golden = json!({
            "about": "The ground detail texture (cluster/core/src/ground_detail.rs): golden values for its GLSL and WGSL ports. kind: 1 grass, 2 asphalt, 3 paving (a patch texel's alpha is 255 - kind, 255 none, water_alpha water: no grain); octaves[kind - 1]; lattice: [i, j, seed, value]; detail at cell * period + local (metres) with a pixel footprint (metres).",
            "period": PERIOD_M,
            "water_alpha": WATER_ALPHA,
            "octaves": octaves,
            "lattice": lattice_values,
            "samples": samples,
        });
        let text = serde_json::to_string_pretty(&golden).unwrap() + "\n";
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../proto/golden/ground-detail.json");
        if std::env::var_os("TROMPE_BLESS").is_some() {
            std::fs::write(path, &text).unwrap();
        }
        let stored = std::fs::read_to_string(path).unwrap_or_default();
        assert!(stored == text, "{path} is not what the model gives; rerun with TROMPE_BLESS=1 if the change is meant");
    }
}
