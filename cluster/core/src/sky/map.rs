//! The sky map: the atmosphere model evaluated once per scene on an azimuth
//! x sqrt(elevation) grid, exposed, clamped and display-encoded into RGB8
//! (`SkyMap` in `proto/trompe.proto`), plus the sun's disk. The renderer's
//! misses ([`SkyMap::color`]) and the browser's background (`web/src/
//! compositor.ts`) sample the same bytes with the same bilinear weights, so
//! the two skies agree to float rounding. The light the sky sheds on
//! surfaces ([`SkyMap::irradiance`]) comes from the same bytes: their
//! radiance, projected on nine spherical harmonics and convolved with the
//! cosine lobe (Ramamoorthi & Hanrahan 2001), with ground-reflected light
//! below the horizon.
//!
//! Units: "display-linear" radiance is the model's radiance times
//! [`Exposure`]; a pixel is the sRGB encoding of display-linear radiance
//! clamped to 0..1, for the sky as for a lit surface.

use super::atmosphere::Atmosphere;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use trompe_proto::v1 as pb;

/// Angular radius of the sun's disk (0.533 degrees across).
pub const SUN_RADIUS_DEG: f64 = 0.2665;

/// How a sky map is made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapSettings {
    pub width: u32,
    pub height: u32,
    /// Display-linear units per unit of model radiance (the model's
    /// radiance is relative to the solar irradiance above the atmosphere).
    pub exposure: f64,
    /// Altitude of the eye above sea level, metres (a scene sets it to
    /// its origin's).
    pub altitude_m: f64,
}

impl Default for MapSettings {
    fn default() -> Self {
        MapSettings { width: 256, height: 128, exposure: 8.0, altitude_m: 0.0 }
    }
}

pub fn srgb_encode(l: f32) -> f32 {
    let l = l.clamp(0.0, 1.0);
    if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

pub fn srgb_decode(v: f32) -> f32 {
    if v <= 0.040_45 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// Second-order spherical harmonics at unit `d` (real, orthonormal).
fn sh9(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_095,
        0.488_603 * y,
        0.488_603 * z,
        0.488_603 * x,
        1.092_548 * x * y,
        1.092_548 * y * z,
        0.315_392 * (3.0 * z * z - 1.0),
        1.092_548 * x * z,
        0.546_274 * (x * x - y * y),
    ]
}

/// Cosine-lobe convolution per band (l = 0, 1, 1, 1, 2, ...).
const BAND: [f64; 9] = [PI, 2.0 * PI / 3.0, 2.0 * PI / 3.0, 2.0 * PI / 3.0, PI / 4.0, PI / 4.0, PI / 4.0, PI / 4.0, PI / 4.0];

/// The sky of one scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SkyMap {
    pub width: u32,
    pub height: u32,
    /// Display-encoded RGB8, row 0 next to the horizon.
    pub rgb: Vec<u8>,
    /// Unit vector towards the sun.
    pub sun: DVec3,
    /// 0 when the sun is down.
    pub sun_radius_deg: f64,
    /// Display-encoded colour of the disk.
    pub sun_color: [f32; 3],
    /// Display-linear irradiance from the sun on a surface facing it.
    pub sunlight: Vec3,
    /// Cosine-convolved SH coefficients of the display-linear radiance.
    irradiance_sh: [Vec3; 9],
}

/// The unit direction at azimuth `az` (counter-clockwise from east) and
/// elevation `el`, radians.
fn direction(az: f64, el: f64) -> DVec3 {
    DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
}

impl SkyMap {
    /// The sky of `atmosphere` with the sun along unit `sun`.
    pub fn build(atmosphere: &Atmosphere, sun: DVec3, settings: &MapSettings) -> SkyMap {
        let (w, h) = (settings.width.max(1), settings.height.max(2));
        let sun = sun.normalize();
        let exposure = settings.exposure;
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        rgb.par_chunks_mut((w * 3) as usize).enumerate().for_each(|(j, row)| {
            let v = (j as f64 + 0.5) / h as f64;
            let el = FRAC_PI_2 * v * v;
            for i in 0..w as usize {
                let az = TAU * (i as f64 + 0.5) / w as f64;
                let l = atmosphere.radiance(settings.altitude_m, direction(az, el), sun);
                for c in 0..3 {
                    row[i * 3 + c] = to_u8(srgb_encode((l[c] * exposure) as f32));
                }
            }
        });
        let t = atmosphere.sun_transmittance(settings.altitude_m, sun);
        let sunlight = Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32) * exposure as f32;
        // The disk keeps the sunlight's hue at full brightness (its radiance
        // is far beyond the display's range).
        let peak = sunlight.max_element();
        let (sun_radius_deg, sun_color) = if sun.z > -SUN_RADIUS_DEG.to_radians().sin() && peak > 0.0 {
            let c = sunlight / peak;
            (SUN_RADIUS_DEG, [srgb_encode(c.x), srgb_encode(c.y), srgb_encode(c.z)])
        } else {
            (0.0, [0.0; 3])
        };
        let mut map = SkyMap { width: w, height: h, rgb, sun, sun_radius_deg, sun_color, sunlight, irradiance_sh: [Vec3::ZERO; 9] };
        // Never darker than the glare around it (where that is clipped
        // white, the disk is white too).
        let around = map.lookup(sun);
        map.sun_color = [0, 1, 2].map(|c| if sun_radius_deg > 0.0 { map.sun_color[c].max(around[c]) } else { 0.0 });
        map.irradiance_sh = map.project_irradiance(atmosphere.ground_albedo);
        map
    }

    fn texel(&self, i: u32, j: u32) -> [f32; 3] {
        let k = ((j * self.width + i) * 3) as usize;
        [0, 1, 2].map(|c| self.rgb[k + c] as f32 / 255.0)
    }

    /// The map alone (no sun disk) along unit `d`, display-encoded: the
    /// bilinear lookup of `SKY_MAPPING_AZIMUTH_SQRT_ELEVATION`.
    pub fn lookup(&self, d: DVec3) -> [f32; 3] {
        let (w, h) = (self.width as f64, self.height as f64);
        let s = (d.y.atan2(d.x) / TAU).rem_euclid(1.0) * w - 0.5;
        let t = ((d.z.clamp(0.0, 1.0).asin() / FRAC_PI_2).sqrt() * h - 0.5).clamp(0.0, h - 1.0);
        let (fs, ft) = (s.floor(), t.floor());
        let (fx, fy) = ((s - fs) as f32, (t - ft) as f32);
        let i0 = (fs as i64).rem_euclid(self.width as i64) as u32;
        let i1 = (i0 + 1) % self.width;
        let j0 = (ft as u32).min(self.height - 1);
        let j1 = (j0 + 1).min(self.height - 1);
        let (c00, c10, c01, c11) = (self.texel(i0, j0), self.texel(i1, j0), self.texel(i0, j1), self.texel(i1, j1));
        let mix = |a: f32, b: f32, t: f32| a * (1.0 - t) + b * t;
        [0, 1, 2].map(|c| mix(mix(c00[c], c10[c], fx), mix(c01[c], c11[c], fx), fy))
    }

    /// The sky seen along unit `d`, display-encoded: the sun's disk or the map.
    pub fn color(&self, d: DVec3) -> [f32; 3] {
        if self.sun_radius_deg > 0.0 && d.dot(self.sun) >= self.sun_radius_deg.to_radians().cos() {
            self.sun_color
        } else {
            self.lookup(d)
        }
    }

    /// Display-linear radiance of the map along `d` (upper hemisphere).
    fn linear(&self, d: DVec3) -> DVec3 {
        let c = self.lookup(d).map(srgb_decode);
        DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64)
    }

    /// Quadrature over a hemisphere: directions and solid angles, on a
    /// regular azimuth x elevation grid (elevation `lo`..`hi`).
    fn quadrature(lo: f64, hi: f64, na: usize, ne: usize) -> impl Iterator<Item = (DVec3, f64)> {
        let (da, de) = (TAU / na as f64, (hi - lo) / ne as f64);
        (0..ne).flat_map(move |j| {
            let el = lo + (j as f64 + 0.5) * de;
            (0..na).map(move |i| (direction((i as f64 + 0.5) * da, el), el.cos() * da * de))
        })
    }

    /// Display-linear irradiance of the sky alone (no sun, no ground) on a
    /// surface with unit normal `n`, integrated directly from the map.
    pub fn sky_irradiance_direct(&self, n: DVec3) -> DVec3 {
        Self::quadrature(0.0, FRAC_PI_2, 512, 256).map(|(d, w)| self.linear(d) * (n.dot(d).max(0.0) * w)).sum()
    }

    fn project_irradiance(&self, ground_albedo: f64) -> [Vec3; 9] {
        let mut sh = [DVec3::ZERO; 9];
        let mut horizontal = DVec3::ZERO;
        for (d, w) in Self::quadrature(0.0, FRAC_PI_2, 512, 256) {
            let l = self.linear(d);
            horizontal += l * (d.z * w);
            for (k, y) in sh9(d).iter().enumerate() {
                sh[k] += l * (y * w);
            }
        }
        // Below the horizon: lambertian ground lit by the sun and the sky.
        let sun = self.sunlight.as_dvec3() * self.sun.z.max(0.0);
        let ground = (horizontal + sun) * (ground_albedo / PI);
        for (d, w) in Self::quadrature(-FRAC_PI_2, 0.0, 64, 32) {
            for (k, y) in sh9(d).iter().enumerate() {
                sh[k] += ground * (y * w);
            }
        }
        [0, 1, 2, 3, 4, 5, 6, 7, 8].map(|k| (sh[k] * BAND[k]).as_vec3())
    }

    /// Display-linear irradiance from the sky and the ground (not the sun's
    /// disk) on a surface with unit normal `n`.
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        let y = sh9(n.as_dvec3());
        let mut e = Vec3::ZERO;
        for k in 0..9 {
            e += self.irradiance_sh[k] * y[k] as f32;
        }
        e.max(Vec3::ZERO)
    }

    pub fn to_proto(&self) -> pb::SkyMap {
        let [r, g, b] = self.sun_color;
        pb::SkyMap {
            width: self.width,
            height: self.height,
            mapping: pb::SkyMapping::AzimuthSqrtElevation as i32,
            rgb: self.rgb.clone(),
            sun_radius_deg: self.sun_radius_deg,
            sun_color: Some(pb::Color { r, g, b }),
        }
    }

    /// The map as an RGB image, zenith at the top, east at the left
    /// (azimuth increasing to the right): for looking at.
    pub fn image(&self) -> crate::image::Image {
        let (w, h) = (self.width, self.height);
        let mut rgba = Vec::with_capacity((w * h * 4) as usize);
        for j in (0..h).rev() {
            for i in 0..w {
                let k = ((j * w + i) * 3) as usize;
                rgba.extend_from_slice(&self.rgb[k..k + 3]);
                rgba.push(255);
            }
        }
        crate::image::Image { width: w, height: h, rgba, reflectance: None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn dir_deg(az: f64, el: f64) -> DVec3 {
        direction(az.to_radians(), el.to_radians())
    }

    fn june_afternoon() -> (Atmosphere, DVec3) {
        (Atmosphere::earth(2.5), dir_deg(200.0, 45.0))
    }

    /// Display-encoded sky straight from the model, for comparison.
    fn direct(a: &Atmosphere, sun: DVec3, s: &MapSettings, d: DVec3) -> [f32; 3] {
        a.radiance(s.altitude_m, d, sun).map(|l| srgb_encode((l * s.exposure) as f32))
    }

    #[test]
    fn a_texel_centre_holds_the_model_at_its_direction() {
        let (a, sun) = june_afternoon();
        let s = MapSettings { width: 32, height: 16, ..MapSettings::default() };
        let m = SkyMap::build(&a, sun, &s);
        for (i, j) in [(0, 0), (5, 3), (31, 15), (17, 9)] {
            let v = (j as f64 + 0.5) / 16.0;
            let d = direction(TAU * (i as f64 + 0.5) / 32.0, FRAC_PI_2 * v * v);
            let want = direct(&a, sun, &s, d);
            let got = m.lookup(d);
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() <= 0.5 / 255.0 + 1e-4, "texel {i},{j}: {got:?} vs {want:?}");
            }
        }
        // Wrapping in azimuth and clamping below the horizon.
        assert_eq!(m.lookup(dir_deg(0.0, 20.0)), m.lookup(dir_deg(360.0, 20.0)));
        assert_eq!(m.lookup(dir_deg(80.0, -30.0)), m.lookup(dir_deg(80.0, 0.0)));
    }

    /// Interpolation error of the default map against direct evaluation,
    /// in display units (0..255, largest channel), over random directions
    /// of the upper hemisphere more than 1 degree from the sun: max, rms,
    /// and max beyond 20 degrees of the sun.
    fn interpolation_error(settings: &MapSettings, a: &Atmosphere, sun: DVec3, n: usize) -> (f64, f64, f64) {
        let m = SkyMap::build(a, sun, settings);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut max, mut sq, mut max_far) = (0f64, 0f64, 0f64);
        for _ in 0..n {
            let d = dir_deg(rng.gen_range(0.0..360.0), rng.gen_range(0.0f64..1.0).asin().to_degrees());
            if d.dot(sun) > 1.0f64.to_radians().cos() {
                continue;
            }
            let (got, want) = (m.lookup(d), direct(a, sun, settings, d));
            let e = (0..3).map(|c| ((got[c] - want[c]) * 255.0).abs() as f64).fold(0.0, f64::max);
            max = max.max(e);
            // Away from the clipped glare around the sun, whose edge is a kink.
            if d.dot(sun) < 20.0f64.to_radians().cos() {
                max_far = max_far.max(e);
            }
            sq += e * e;
        }
        (max, (sq / n as f64).sqrt(), max_far)
    }

    #[test]
    fn the_default_map_is_close_to_the_model() {
        let s = MapSettings::default();
        let a = Atmosphere::earth(2.5);
        let t0 = std::time::Instant::now();
        let _ = SkyMap::build(&a, dir_deg(200.0, 45.0), &s);
        println!(
            "building a {}x{} map: {:.0} ms ({} threads)",
            s.width,
            s.height,
            t0.elapsed().as_secs_f64() * 1e3,
            rayon::current_num_threads()
        );
        let t0 = std::time::Instant::now();
        let _ = Atmosphere::earth(2.5);
        println!("the multiple-scattering table: {:.0} ms", t0.elapsed().as_secs_f64() * 1e3);
        for (a, sun, what) in
            [(Atmosphere::earth(2.5), dir_deg(200.0, 45.0), "afternoon"), (Atmosphere::earth(2.5), dir_deg(280.0, 3.0), "sunset")]
        {
            let (max, rms, far) = interpolation_error(&s, &a, sun, 4000);
            println!("{what}: {}x{} interpolation error (0..255, with the 8-bit rounding): max {max:.2} (beyond 20 deg of the sun {far:.2}), rms {rms:.3}", s.width, s.height);
            assert!(rms < 0.75, "{what}: rms {rms}");
            assert!(far < 1.5, "{what}: max beyond 20 degrees of the sun {far}");
            assert!(max < 12.0, "{what}: max {max}");
        }
    }

    #[test]
    fn the_disk_is_drawn_where_the_sun_is_and_only_when_it_is_up() {
        let (a, sun) = june_afternoon();
        let s = MapSettings { width: 64, height: 32, ..MapSettings::default() };
        let m = SkyMap::build(&a, sun, &s);
        assert_eq!(m.sun_radius_deg, SUN_RADIUS_DEG);
        assert_eq!(m.color(sun), m.sun_color);
        let beside = (sun + DVec3::Z * 0.01).normalize();
        assert_eq!(m.color(beside), m.lookup(beside));
        // A white sun at 45 degrees, no darker than the glare around it.
        assert!(m.sun_color[0] > 0.999 && m.sun_color[2] > 0.8, "{:?}", m.sun_color);
        let glare = m.lookup(sun);
        assert!((0..3).all(|c| m.sun_color[c] >= glare[c]));
        // A setting sun is orange, brighter than the sky around it.
        let low = SkyMap::build(&a, dir_deg(200.0, 1.0), &s);
        assert!(low.sun_color[0] > 0.99 && low.sun_color[2] < 0.8 * low.sun_color[0], "{:?}", low.sun_color);
        let night = SkyMap::build(&a, dir_deg(0.0, -10.0), &s);
        assert_eq!(night.sun_radius_deg, 0.0);
        assert_eq!(night.sunlight, Vec3::ZERO);
        assert!(night.rgb.iter().all(|&b| b < 40), "a dark sky at night");
        let e = night.irradiance(Vec3::Z);
        assert!(e.is_finite() && e.max_element() < 0.05, "{e}");
    }

    #[test]
    fn the_sh_irradiance_follows_the_direct_integral() {
        let (a, sun) = june_afternoon();
        let a = a.with_ground_albedo(0.0);
        let m = SkyMap::build(&a, sun, &MapSettings::default());
        let up = m.sky_irradiance_direct(DVec3::Z).as_vec3();
        for n in [DVec3::Z, dir_deg(200.0, 0.0), dir_deg(20.0, 0.0), dir_deg(110.0, 30.0), dir_deg(300.0, -20.0)] {
            let sh = m.irradiance(n.as_vec3());
            let want = m.sky_irradiance_direct(n).as_vec3();
            let err = (sh - want).abs().max_element() / up.max_element();
            assert!(err < 0.05, "normal {n}: sh {sh} direct {want} (relative to the horizontal {up})");
        }
        // Walls facing the sun's side of the sky get more sky light.
        assert!(m.irradiance(dir_deg(200.0, 0.0).as_vec3()).y > m.irradiance(dir_deg(20.0, 0.0).as_vec3()).y);
        // The sky lights in blue more than in red, and the sun outshines it.
        assert!(up.z > up.x);
        assert!(m.sunlight.y * sun.z as f32 > 2.0 * up.y, "sun {} sky {up}", m.sunlight);
    }

    #[test]
    fn the_ground_lights_surfaces_facing_down() {
        let (a, sun) = june_afternoon();
        let s = MapSettings { width: 64, height: 32, ..MapSettings::default() };
        let dark = SkyMap::build(&a.clone().with_ground_albedo(0.0), sun, &s);
        let lit = SkyMap::build(&a.with_ground_albedo(0.2), sun, &s);
        let down = -Vec3::Z;
        assert!(dark.irradiance(down).max_element() < 0.02 * dark.irradiance(Vec3::Z).max_element());
        // A surface facing down sees the ground: albedo times the horizontal
        // irradiance (sun and sky).
        let horizontal = lit.irradiance(Vec3::Z) + lit.sunlight * sun.z as f32;
        let want = horizontal * 0.2;
        let got = lit.irradiance(down);
        assert!((got - want).abs().max_element() < 0.1 * want.max_element(), "{got} vs {want}");
    }

    #[test]
    fn the_proto_carries_the_bytes() {
        let (a, sun) = june_afternoon();
        let m = SkyMap::build(&a, sun, &MapSettings { width: 16, height: 8, ..MapSettings::default() });
        let p = m.to_proto();
        assert_eq!((p.width, p.height, p.rgb.len()), (16, 8, 16 * 8 * 3));
        assert_eq!(p.mapping, pb::SkyMapping::AzimuthSqrtElevation as i32);
        assert_eq!(p.sun_radius_deg, SUN_RADIUS_DEG);
        let img = m.image();
        // Image row 0 is the zenith row.
        assert_eq!(&img.rgba[..3], &m.rgb[(7 * 16 * 3)..(7 * 16 * 3 + 3)]);
    }
}
