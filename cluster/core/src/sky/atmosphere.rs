//! The clear sky: single scattering of sunlight by air molecules (Rayleigh)
//! and aerosols (Mie), in the manner of Nishita et al. 1993. A view ray is
//! integrated through a spherical atmosphere whose densities fall off
//! exponentially with altitude; at each sample the sunlight that reaches it
//! is attenuated by the optical depth towards the sun (zero in the Earth's
//! shadow), scattered by the Rayleigh and Cornette-Shanks phase functions,
//! and attenuated again on its way to the eye. An ozone layer absorbs (it
//! keeps the twilight zenith blue). The optical depth towards the sun comes
//! from a table over altitude and zenith angle (Bruneton & Neyret 2008's
//! parametrization, dense near the horizon), computed once per atmosphere.
//!
//! Single scattering alone leaves the horizon away from the sun dark and
//! grey once there is haze: aerosols take most of the light out of a
//! long low path and send little of it backwards. Real haze is lit from
//! all directions by light scattered more than once, so by default an
//! isotropic multiple-scattering term is added at each sample, Hillaire's
//! (2020) approximation: a small table over altitude and sun zenith angle of
//! the second-order scattered light, summed as a geometric series
//! (1 / (1 - f_ms)). [`Atmosphere::single_scattering`] turns it off.
//!
//! Three wavelengths stand for the red, green and blue primaries (680, 550
//! and 440 nm). Radiance is per steradian relative to the solar irradiance
//! at the top of the atmosphere, which is 1 in every channel (a white sun).
//! The aerosol load comes from the turbidity T (Preetham et al. 1999): the
//! ratio of the total vertical optical depth to the Rayleigh one at 550 nm,
//! so T = 1 is pure air, 2 a very clear day, 3 a clear one, 6 hazy; its
//! wavelength dependence follows Angstrom's law with exponent 1.3.

use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::Arc;

/// Wavelengths of the three channels, nanometres.
pub const WAVELENGTHS_NM: [f64; 3] = [680.0, 550.0, 440.0];

/// Samples along a view ray.
const VIEW_SAMPLES: usize = 48;

#[derive(Clone, Debug, PartialEq)]
pub struct Atmosphere {
    pub ground_radius_m: f64,
    pub top_radius_m: f64,
    /// Rayleigh scattering coefficient at sea level, per metre, R G B.
    pub rayleigh_scattering: [f64; 3],
    pub rayleigh_scale_height_m: f64,
    /// Mie scattering and extinction coefficients at sea level, per metre.
    pub mie_scattering: [f64; 3],
    pub mie_extinction: [f64; 3],
    pub mie_scale_height_m: f64,
    /// Asymmetry of the Cornette-Shanks phase function.
    pub mie_g: f64,
    /// Ozone absorption at the layer's peak, per metre; the density is a
    /// tent of half-width `ozone_half_width_m` around `ozone_center_m`.
    pub ozone_absorption: [f64; 3],
    pub ozone_center_m: f64,
    pub ozone_half_width_m: f64,
    pub turbidity: f64,
    /// Albedo of the ground under the atmosphere (for multiply scattered
    /// light and for surfaces facing down).
    pub ground_albedo: f64,
    /// Whether to add the multiple-scattering term.
    pub multiple_scattering: bool,
    /// Tables made by [`Atmosphere::prepare`] from the fields above.
    tables: Option<Arc<Tables>>,
}

#[derive(Debug, PartialEq)]
struct Tables {
    transmittance: Transmittance,
    multiple: Option<MultipleScattering>,
}

impl Atmosphere {
    /// The Earth's atmosphere with turbidity `t` (at least 1), prepared.
    pub fn earth(turbidity: f64) -> Self {
        let t = turbidity.max(1.0);
        let rayleigh = [5.802e-6, 13.558e-6, 33.1e-6];
        let (hr, hm) = (8000.0, 1200.0);
        // Vertical Mie optical depth at 550 nm is (T - 1) times Rayleigh's.
        let mie_550 = (t - 1.0) * rayleigh[1] * hr / hm;
        let mie_scattering = WAVELENGTHS_NM.map(|l| mie_550 * (l / 550.0).powf(-1.3));
        // Single-scattering albedo of continental aerosol, about 0.9.
        let mie_extinction = mie_scattering.map(|s| s / 0.9);
        Atmosphere {
            ground_radius_m: 6_360_000.0,
            top_radius_m: 6_460_000.0,
            rayleigh_scattering: rayleigh,
            rayleigh_scale_height_m: hr,
            mie_scattering,
            mie_extinction,
            mie_scale_height_m: hm,
            mie_g: 0.76,
            ozone_absorption: [0.650e-6, 1.881e-6, 0.085e-6],
            ozone_center_m: 25_000.0,
            ozone_half_width_m: 15_000.0,
            turbidity: t,
            ground_albedo: 0.15,
            multiple_scattering: true,
            tables: None,
        }
        .prepare()
    }

    /// Recomputes the tables from the public fields: call it after changing
    /// any of them.
    pub fn prepare(mut self) -> Self {
        self.tables = None;
        let transmittance = Transmittance::compute(&self);
        self.tables = Some(Arc::new(Tables { transmittance, multiple: None }));
        if self.multiple_scattering {
            let multiple = MultipleScattering::compute(&self);
            let transmittance = Arc::try_unwrap(self.tables.take().unwrap()).unwrap().transmittance;
            self.tables = Some(Arc::new(Tables { transmittance, multiple: Some(multiple) }));
        }
        self
    }

    /// The same atmosphere over ground of another albedo.
    pub fn with_ground_albedo(mut self, albedo: f64) -> Self {
        self.ground_albedo = albedo;
        self.prepare()
    }

    /// The same atmosphere with only single scattering.
    pub fn single_scattering(mut self) -> Self {
        self.multiple_scattering = false;
        self.prepare()
    }

    fn tables(&self) -> &Tables {
        self.tables.as_deref().expect("Atmosphere::prepare")
    }

    fn scattering(&self, (r, m, _): (f64, f64, f64)) -> [f64; 3] {
        [0, 1, 2].map(|c| self.rayleigh_scattering[c] * r + self.mie_scattering[c] * m)
    }

    /// Relative densities (Rayleigh, Mie, ozone) at altitude `h`.
    fn density(&self, h: f64) -> (f64, f64, f64) {
        let h = h.max(0.0);
        (
            (-h / self.rayleigh_scale_height_m).exp(),
            (-h / self.mie_scale_height_m).exp(),
            (1.0 - (h - self.ozone_center_m).abs() / self.ozone_half_width_m).max(0.0),
        )
    }

    fn extinction(&self, (r, m, o): (f64, f64, f64)) -> [f64; 3] {
        [0, 1, 2].map(|c| self.rayleigh_scattering[c] * r + self.mie_extinction[c] * m + self.ozone_absorption[c] * o)
    }

    /// Distance from `p` (relative to the Earth's centre) along unit `d` to
    /// the top of the atmosphere, and to the ground if the ray hits it.
    fn distances(&self, p: DVec3, d: DVec3) -> (f64, Option<f64>) {
        let b = p.dot(d);
        let c_top = p.length_squared() - self.top_radius_m * self.top_radius_m;
        let top = -b + (b * b - c_top).max(0.0).sqrt();
        let c_ground = p.length_squared() - self.ground_radius_m * self.ground_radius_m;
        let disc = b * b - c_ground;
        let ground = (b < 0.0 && disc >= 0.0).then(|| (-b - disc.sqrt()).max(0.0));
        (top.max(0.0), ground)
    }

    /// Transmittance from `p` (relative to the Earth's centre) to space
    /// along unit `d`, integrated with `n` samples: 0 where the ground is
    /// in the way.
    fn transmittance_n(&self, p: DVec3, d: DVec3, n: usize) -> [f64; 3] {
        let (top, ground) = self.distances(p, d);
        if ground.is_some() {
            return [0.0; 3];
        }
        let mut depth = [0.0; 3];
        for (t, dt) in quadratic_steps(top, n) {
            let e = self.extinction(self.density((p + d * t).length() - self.ground_radius_m));
            for c in 0..3 {
                depth[c] += e[c] * dt;
            }
        }
        depth.map(|x| (-x).exp())
    }

    /// The same from the table: at radius `r` with the ray's zenith cosine `mu`.
    fn transmittance_at(&self, r: f64, mu: f64) -> [f64; 3] {
        self.tables().transmittance.at(self, r, mu)
    }

    fn observer(&self, altitude_m: f64) -> DVec3 {
        DVec3::new(0.0, 0.0, self.ground_radius_m + altitude_m.max(0.0))
    }

    /// Transmittance of sunlight from the top of the atmosphere down to an
    /// observer at `altitude_m`, the sun along unit `sun` (0 when it is
    /// below the horizon of the spherical Earth).
    pub fn sun_transmittance(&self, altitude_m: f64, sun: DVec3) -> [f64; 3] {
        self.transmittance_n(self.observer(altitude_m), sun.normalize(), 64)
    }

    /// Sky radiance (per steradian, relative to the solar irradiance) seen
    /// from `altitude_m` along unit `view`, with the sun along unit `sun`;
    /// the frame is x east, y north, z up at the observer. The sun's disk
    /// itself is not included. Views below the horizon see the in-scattered
    /// light up to the ground (the ground itself is black).
    pub fn radiance(&self, altitude_m: f64, view: DVec3, sun: DVec3) -> [f64; 3] {
        let (v, s) = (view.normalize(), sun.normalize());
        let o = self.observer(altitude_m);
        let (top, ground) = self.distances(o, v);
        let length = ground.unwrap_or(top);
        let mu = v.dot(s);
        let phase_r = 3.0 / (16.0 * PI) * (1.0 + mu * mu);
        let g = self.mie_g;
        let phase_m = 3.0 / (8.0 * PI) * (1.0 - g * g) * (1.0 + mu * mu) / ((2.0 + g * g) * (1.0 + g * g - 2.0 * g * mu).powf(1.5));
        let tables = self.tables();
        let mut depth = [0.0; 3];
        let mut sum = [0.0; 3];
        for (t, dt) in quadratic_steps(length, VIEW_SAMPLES) {
            let p = o + v * t;
            let r = p.length();
            let mu_s = p.dot(s) / r;
            let dens = self.density(r - self.ground_radius_m);
            let e = self.extinction(dens);
            let sunlight = tables.transmittance.at(self, r, mu_s);
            let multiple = match &tables.multiple {
                Some(ms) => ms.at(r - self.ground_radius_m, mu_s, self),
                None => [0.0; 3],
            };
            let total = self.scattering(dens);
            for c in 0..3 {
                // Optical depth from the eye to the middle of this step.
                let to_eye = (-(depth[c] + 0.5 * e[c] * dt)).exp();
                let scatter = self.rayleigh_scattering[c] * dens.0 * phase_r + self.mie_scattering[c] * dens.1 * phase_m;
                sum[c] += to_eye * (scatter * sunlight[c] + total[c] * multiple[c]) * dt;
                depth[c] += e[c] * dt;
            }
        }
        sum
    }
}

/// Transmittance to space over (altitude, zenith angle), with Bruneton's
/// mapping: x_r = rho / H, x_mu = (d - d_min) / (d_max - d_min), where rho
/// is the distance to the horizon, H its value at the top, and d the
/// distance to the top along the ray. Rays into the ground are 0.
#[derive(Debug, PartialEq)]
struct Transmittance {
    data: Vec<[f64; 3]>,
}

const T_RADII: usize = 64;
const T_ZENITHS: usize = 256;
const T_STEPS: usize = 40;

impl Transmittance {
    fn compute(a: &Atmosphere) -> Self {
        let (rg, rt) = (a.ground_radius_m, a.top_radius_m);
        let big_h = (rt * rt - rg * rg).sqrt();
        let data = (0..T_RADII * T_ZENITHS)
            .into_par_iter()
            .map(|k| {
                let (ir, imu) = (k / T_ZENITHS, k % T_ZENITHS);
                let rho = big_h * ir as f64 / (T_RADII - 1) as f64;
                let r = (rho * rho + rg * rg).sqrt();
                let (d_min, d_max) = (rt - r, rho + big_h);
                let d = d_min + (d_max - d_min) * imu as f64 / (T_ZENITHS - 1) as f64;
                let mu = if d <= 0.0 { 1.0 } else { ((big_h * big_h - rho * rho - d * d) / (2.0 * r * d)).clamp(-1.0, 1.0) };
                let p = DVec3::new(0.0, 0.0, r);
                let dir = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
                // Nudge the grazing ray off the ground it touches.
                let (top, _) = a.distances(p, dir);
                let mut depth = [0.0; 3];
                for (t, dt) in quadratic_steps(top, T_STEPS) {
                    let e = a.extinction(a.density((p + dir * t).length() - rg));
                    for c in 0..3 {
                        depth[c] += e[c] * dt;
                    }
                }
                depth.map(|x| (-x).exp())
            })
            .collect();
        Transmittance { data }
    }

    fn at(&self, a: &Atmosphere, r: f64, mu: f64) -> [f64; 3] {
        let (rg, rt) = (a.ground_radius_m, a.top_radius_m);
        let r = r.clamp(rg, rt);
        // Into the ground: no sunlight.
        if mu < 0.0 && r * r * (mu * mu - 1.0) + rg * rg >= 0.0 {
            return [0.0; 3];
        }
        let big_h = (rt * rt - rg * rg).sqrt();
        let rho = (r * r - rg * rg).max(0.0).sqrt();
        let d = (-r * mu + (r * r * (mu * mu - 1.0) + rt * rt).max(0.0).sqrt()).max(0.0);
        let (d_min, d_max) = (rt - r, rho + big_h);
        let xmu = if d_max > d_min { ((d - d_min) / (d_max - d_min)).clamp(0.0, 1.0) } else { 0.0 };
        let x = (rho / big_h).clamp(0.0, 1.0) * (T_RADII - 1) as f64;
        let y = xmu * (T_ZENITHS - 1) as f64;
        let (i, j) = ((x as usize).min(T_RADII - 2), (y as usize).min(T_ZENITHS - 2));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let v = |i: usize, j: usize| self.data[i * T_ZENITHS + j];
        let (a00, a01, a10, a11) = (v(i, j), v(i, j + 1), v(i + 1, j), v(i + 1, j + 1));
        [0, 1, 2].map(|c| (a00[c] * (1.0 - fy) + a01[c] * fy) * (1.0 - fx) + (a10[c] * (1.0 - fy) + a11[c] * fy) * fx)
    }
}

/// Hillaire's multiple-scattering transfer Psi_ms over altitude
/// (sqrt-spaced) and the cosine of the sun's zenith angle: the radiance of
/// all orders but the first, per unit scattering coefficient, isotropic.
#[derive(Debug, PartialEq)]
struct MultipleScattering {
    data: Vec<[f64; 3]>,
}

const MS_ALTITUDES: usize = 16;
const MS_ZENITHS: usize = 32;
const MS_DIRECTIONS: usize = 48;
const MS_STEPS: usize = 16;

impl MultipleScattering {
    fn compute(a: &Atmosphere) -> Self {
        let height = a.top_radius_m - a.ground_radius_m;
        // Spherical Fibonacci directions, uniform over the sphere.
        let golden = PI * (3.0 - 5f64.sqrt());
        let dirs: Vec<DVec3> = (0..MS_DIRECTIONS)
            .map(|k| {
                let z = 1.0 - (2 * k + 1) as f64 / MS_DIRECTIONS as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * k as f64;
                DVec3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        let data = (0..MS_ALTITUDES * MS_ZENITHS)
            .into_par_iter()
            .map(|k| {
                let (ih, imu) = (k / MS_ZENITHS, k % MS_ZENITHS);
                let u = ih as f64 / (MS_ALTITUDES - 1) as f64;
                let h = height * u * u;
                let mu = -1.0 + 2.0 * imu as f64 / (MS_ZENITHS - 1) as f64;
                let p = DVec3::new(0.0, 0.0, a.ground_radius_m + h);
                let s = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
                let (mut second, mut transfer) = ([0.0; 3], [0.0; 3]);
                for &d in &dirs {
                    let (top, ground) = a.distances(p, d);
                    let length = ground.unwrap_or(top);
                    let mut depth = [0.0; 3];
                    for (t, dt) in quadratic_steps(length, MS_STEPS) {
                        let x = p + d * t;
                        let dens = a.density(x.length() - a.ground_radius_m);
                        let (e, sc) = (a.extinction(dens), a.scattering(dens));
                        let sun = a.transmittance_at(x.length(), x.dot(s) / x.length());
                        for c in 0..3 {
                            let to_p = (-(depth[c] + 0.5 * e[c] * dt)).exp();
                            second[c] += to_p * sc[c] * sun[c] * dt / (4.0 * PI);
                            transfer[c] += to_p * sc[c] * dt;
                            depth[c] += e[c] * dt;
                        }
                    }
                    if let Some(g) = ground {
                        let x = p + d * g;
                        let up = x.normalize();
                        let sun = a.transmittance_at(x.length(), x.dot(s) / x.length());
                        for c in 0..3 {
                            let to_p = (-depth[c]).exp();
                            second[c] += to_p * sun[c] * up.dot(s).max(0.0) * a.ground_albedo / PI;
                        }
                    }
                }
                // Isotropic phase at p: the mean over directions.
                let n = MS_DIRECTIONS as f64;
                [0, 1, 2].map(|c| (second[c] / n) / (1.0 - transfer[c] / n).max(1e-3))
            })
            .collect();
        MultipleScattering { data }
    }

    /// Psi_ms at altitude `h` with the sun's zenith cosine `mu`.
    fn at(&self, h: f64, mu: f64, a: &Atmosphere) -> [f64; 3] {
        let height = a.top_radius_m - a.ground_radius_m;
        let x = (h.clamp(0.0, height) / height).sqrt() * (MS_ALTITUDES - 1) as f64;
        let y = (mu.clamp(-1.0, 1.0) + 1.0) * 0.5 * (MS_ZENITHS - 1) as f64;
        let (i, j) = ((x as usize).min(MS_ALTITUDES - 2), (y as usize).min(MS_ZENITHS - 2));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let v = |i: usize, j: usize| self.data[i * MS_ZENITHS + j];
        let (a00, a01, a10, a11) = (v(i, j), v(i, j + 1), v(i + 1, j), v(i + 1, j + 1));
        [0, 1, 2].map(|c| (a00[c] * (1.0 - fy) + a01[c] * fy) * (1.0 - fx) + (a10[c] * (1.0 - fy) + a11[c] * fy) * fx)
    }
}

/// `n` steps over [0, length], denser near 0 (where the air is thickest for
/// rays from the ground): midpoints and widths of t = length (k / n)^2.
fn quadratic_steps(length: f64, n: usize) -> impl Iterator<Item = (f64, f64)> {
    (0..n).map(move |k| {
        let (a, b) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
        let (ta, tb) = (length * a * a, length * b * b);
        (0.5 * (ta + tb), tb - ta)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(azimuth_deg: f64, elevation_deg: f64) -> DVec3 {
        // Azimuth counter-clockwise from east, as the scene's yaw.
        let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    }

    fn luminance(c: [f64; 3]) -> f64 {
        0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    }

    /// Blue over red: how blue a colour is.
    fn blueness(c: [f64; 3]) -> f64 {
        c[2] / c[0]
    }

    #[test]
    fn the_noon_zenith_is_bluer_than_the_horizon() {
        let a = Atmosphere::earth(2.5);
        let sun = dir(-90.0, 60.0);
        let zenith = a.radiance(0.0, DVec3::Z, sun);
        let horizon = a.radiance(0.0, dir(90.0, 1.0), sun);
        assert!(zenith[2] > zenith[1] && zenith[1] > zenith[0], "zenith {zenith:?}");
        assert!(blueness(zenith) > 1.5 * blueness(horizon), "zenith {zenith:?} horizon {horizon:?}");
        // Away from the sun the horizon is brighter than the sky above it
        // (a longer path through the air).
        let above = a.radiance(0.0, dir(90.0, 45.0), sun);
        assert!(luminance(horizon) > 1.3 * luminance(above), "horizon {horizon:?} above {above:?}");
        // Single scattering alone leaves that horizon dark and grey.
        let single = a.clone().single_scattering().radiance(0.0, dir(90.0, 1.0), sun);
        assert!(luminance(single) < 0.5 * luminance(horizon), "single {single:?} vs {horizon:?}");
    }

    #[test]
    fn at_sunset_the_horizon_towards_the_sun_reddens() {
        let a = Atmosphere::earth(2.5);
        let noon = dir(0.0, 60.0);
        let sunset = dir(0.0, 2.0);
        let towards = dir(0.0, 3.0);
        let at_noon = a.radiance(0.0, towards, noon);
        let at_sunset = a.radiance(0.0, towards, sunset);
        assert!(blueness(at_sunset) < 0.6 * blueness(at_noon), "noon {at_noon:?} sunset {at_sunset:?}");
        assert!(at_sunset[0] > at_sunset[2], "red over blue towards the setting sun: {at_sunset:?}");
        // Away from the sun the sky stays bluer than towards it.
        let away = a.radiance(0.0, dir(180.0, 3.0), sunset);
        assert!(blueness(away) > blueness(at_sunset), "away {away:?} towards {at_sunset:?}");
        // The sunlight itself reddens.
        let t = a.sun_transmittance(0.0, sunset);
        assert!(t[0] > 2.0 * t[2], "{t:?}");
    }

    #[test]
    fn the_sky_brightens_towards_the_sun() {
        let a = Atmosphere::earth(2.5);
        let sun = dir(30.0, 35.0);
        let mut last = f64::INFINITY;
        for off in [1.0, 3.0, 10.0, 30.0, 60.0] {
            let l = luminance(a.radiance(0.0, dir(30.0, 35.0 + off), sun));
            assert!(l < last, "radiance at {off} degrees from the sun is not below that closer in");
            last = l;
        }
        let near = luminance(a.radiance(0.0, dir(30.0, 36.0), sun));
        let far = luminance(a.radiance(0.0, dir(210.0, 35.0), sun));
        assert!(near > 10.0 * far, "near {near} far {far}");
    }

    #[test]
    fn radiance_scales_with_the_scatterers_and_haze_whitens_the_sky() {
        let sun = dir(0.0, 45.0);
        let view = dir(120.0, 40.0);
        // Optically thin: doubling the Rayleigh coefficient in pure air about
        // doubles the red radiance (little extinction at 680 nm).
        let pure = Atmosphere::earth(1.0).single_scattering();
        let mut double = pure.clone();
        double.rayleigh_scattering = pure.rayleigh_scattering.map(|b| 2.0 * b);
        let double = double.prepare();
        let (l1, l2) = (pure.radiance(0.0, view, sun), double.radiance(0.0, view, sun));
        assert!((l2[0] / l1[0] - 2.0).abs() < 0.25, "{l1:?} {l2:?}");
        // More turbidity: more light and less blue.
        let (clear, hazy) = (Atmosphere::earth(2.0).radiance(0.0, view, sun), Atmosphere::earth(6.0).radiance(0.0, view, sun));
        assert!(luminance(hazy) > luminance(clear));
        assert!(blueness(hazy) < blueness(clear));
        // Sky radiance stays well below what a white surface facing the sun sends.
        assert!(luminance(clear) < 0.2 / PI);
    }

    #[test]
    fn the_transmittance_table_matches_direct_integration() {
        let a = Atmosphere::earth(3.0);
        for alt in [0.0, 220.0, 1500.0, 12_000.0, 60_000.0] {
            for el in [-2.0, -0.5, 0.0, 0.3, 1.0, 3.0, 10.0, 30.0, 90.0] {
                let (p, d) = (a.observer(alt), dir(0.0, el));
                let exact = a.transmittance_n(p, d, 400);
                let table = a.transmittance_at(p.length(), d.z);
                for c in 0..3 {
                    assert!((exact[c] - table[c]).abs() < 0.01 + 0.02 * exact[c], "alt {alt} el {el}: {exact:?} vs {table:?}");
                }
            }
        }
    }

    #[test]
    fn nothing_is_nan_with_the_sun_below_the_horizon() {
        let a = Atmosphere::earth(3.0);
        for sun_el in [-90.0, -18.0, -6.0, -0.5, 0.0] {
            let sun = dir(10.0, sun_el);
            for el in [-90.0, -10.0, -0.01, 0.0, 0.01, 5.0, 45.0, 90.0] {
                for az in [0.0, 10.0, 100.0, 190.0] {
                    let l = a.radiance(0.0, dir(az, el), sun);
                    assert!(l.iter().all(|v| v.is_finite() && *v >= 0.0), "sun {sun_el} view {az},{el}: {l:?}");
                }
            }
            let t = a.sun_transmittance(0.0, sun);
            assert!(t.iter().all(|v| v.is_finite() && *v >= 0.0));
        }
        // Deep night: dark; civil twilight: the zenith is still lit, and blue.
        assert!(luminance(a.radiance(0.0, DVec3::Z, dir(0.0, -30.0))) < 1e-9);
        let twilight = a.radiance(0.0, DVec3::Z, dir(0.0, -4.0));
        assert!(luminance(twilight) > 0.0 && twilight[2] > twilight[0], "{twilight:?}");
    }
}

/// A side-by-side with three.js's `examples/jsm/objects/Sky.js` (the
/// Preetham model as three.js ships it, r187, default uniforms: turbidity
/// 2, rayleigh 1, mieCoefficient 0.005, mieDirectionalG 0.8), ported below
/// without its clouds and sun disc. Its units are arbitrary, so only hues
/// and ratios are compared. `cargo test --release -p trompe-core
/// preetham -- --nocapture` prints the table; at turbidity 2:
///
/// | quantity (linear radiance)                      | sun 45: ours | Sky.js | sun 4: ours | Sky.js |
/// |-------------------------------------------------|------|-------|------|-------|
/// | zenith, blue / red                              | 2.92 | 9.99  | 2.25 | 7.60  |
/// | horizon (2 deg) opposite the sun, blue / red    | 1.30 | 2.35  | 0.40 | 0.90  |
/// | horizon (2 deg) towards the sun, blue / red     | 0.91 | 2.02  | 0.04 | 0.14  |
/// | horizon / sky 45 deg up, opposite the sun, lum. | 2.82 | 9.47  | 1.38 | 5.37  |
/// | 5 deg from the sun / 90 deg from it, lum.       | 12.9 | 13.9  | 17.8 | 43.1  |
///
/// What agrees: a blue zenith that is bluer than the horizon, a horizon
/// brighter than the sky above it, an aureole around the sun about as
/// strong at 45 degrees, and a sunset whose horizon towards the sun turns
/// red (blue/red falling tenfold or more) while the sky opposite stays
/// bluer. What differs: Sky.js is two to three times more saturated
/// throughout, mostly because it raises in-scattered light to the power
/// 1.5 (which raises every colour ratio to that power: 2.92^1.5 = 5.0) and
/// because its Mie term is tiny at these defaults (mieCoefficient 0.005
/// scales its turbidity's aerosol down 200 times), which keeps its horizon
/// blue and makes its horizon-to-sky contrast larger; it has no Earth
/// shadow, ozone or multiple scattering, and its sunset terms (`sunfade`,
/// the `mix` towards `sqrt`) have no physical counterpart. Ours, in
/// display units after the exposure, is the map's paler, greyer horizon.
#[cfg(test)]
mod preetham {
    use super::*;

    // Sky.js's constants and uniform defaults, as its source spells them
    // ([`the_port_carries_three_js_sky_constants`] reads them there).
    const RAYLEIGH: f64 = 1.0;
    const MIE_COEFFICIENT: f64 = 0.005;
    const MIE_DIRECTIONAL_G: f64 = 0.8;
    const TOTAL_RAYLEIGH: [f64; 3] = [5.804542996261093e-6, 1.3562911419845635e-5, 3.0265902468824876e-5];
    const MIE_CONST: [f64; 3] = [1.8399918514433978e14, 2.7798023919660528e14, 4.0790479543861094e14];
    const CUTOFF_ANGLE: f64 = 1.6110731556870734;
    const STEEPNESS: f64 = 1.5;
    const EE: f64 = 1000.0;
    const RAYLEIGH_ZENITH_LENGTH: f64 = 8.4e3;
    const MIE_ZENITH_LENGTH: f64 = 1.25e3;

    /// A port of Sky.js's fragment colour before tone mapping, z up.
    fn sky_js(d: DVec3, sun: DVec3, turbidity: f64) -> [f64; 3] {
        let (rayleigh, mie_coefficient, g) = (RAYLEIGH, MIE_COEFFICIENT, MIE_DIRECTIONAL_G);
        let (total_rayleigh, mie_const) = (TOTAL_RAYLEIGH, MIE_CONST);
        let (cutoff, steepness, ee) = (CUTOFF_ANGLE, STEEPNESS, EE);
        let sun_e = ee * (1.0 - (-(cutoff - sun.z.clamp(-1.0, 1.0).acos()) / steepness).exp()).max(0.0);
        let beta_r = total_rayleigh.map(|b| b * rayleigh);
        let c = 0.2 * turbidity * 10e-18;
        let beta_m = mie_const.map(|m| 0.434 * c * m * mie_coefficient);
        let zenith = d.z.max(0.0).acos();
        let inverse = 1.0 / (zenith.cos() + 0.15 * (93.885 - zenith.to_degrees()).powf(-1.253));
        let (sr, sm) = (RAYLEIGH_ZENITH_LENGTH * inverse, MIE_ZENITH_LENGTH * inverse);
        let cos_theta = d.dot(sun);
        let r_phase = 3.0 / (16.0 * PI) * (1.0 + (cos_theta * 0.5 + 0.5).powi(2));
        let hg = 1.0 / (4.0 * PI) * (1.0 - g * g) / (1.0 - 2.0 * g * cos_theta + g * g).powf(1.5);
        let mix_t = (1.0 - sun.z).powi(5).clamp(0.0, 1.0);
        [0, 1, 2].map(|k| {
            let fex = (-(beta_r[k] * sr + beta_m[k] * sm)).exp();
            let ratio = (beta_r[k] * r_phase + beta_m[k] * hg) / (beta_r[k] + beta_m[k]);
            let mut lin = (sun_e * ratio * (1.0 - fex)).powf(1.5);
            lin *= 1.0 * (1.0 - mix_t) + (sun_e * ratio * fex).sqrt() * mix_t;
            let l0 = 0.1 * fex;
            let night = [0.0, 0.0003, 0.00075][k];
            (lin + l0) * 0.04 + night
        })
    }

    fn dir(az: f64, el: f64) -> DVec3 {
        let (a, e) = (az.to_radians(), el.to_radians());
        DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
    }

    fn lum(c: [f64; 3]) -> f64 {
        0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
    }

    /// The port's numbers are three.js's: every constant and uniform
    /// default above, and the shader's fixed terms, appear in the Sky.js
    /// that the web client ships (node_modules, installed by
    /// scripts/setup.sh).
    #[test]
    fn the_port_carries_three_js_sky_constants() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../node_modules/three/examples/jsm/objects/Sky.js");
        let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e} (scripts/setup.sh installs the npm modules)"));
        let src: String = src.split_whitespace().collect::<Vec<_>>().join(" ");
        // The numbers after the first `key` in the source, up to `;` or `}`.
        let numbers = |key: &str| -> Vec<f64> {
            let at = src.find(key).unwrap_or_else(|| panic!("{path} has no {key:?}")) + key.len();
            let text = &src[at..at + src[at..].find([';', '}']).unwrap()];
            text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '-')).filter_map(|t| t.parse().ok()).collect()
        };
        let checks: [(&str, Vec<f64>); 10] = [
            ("'rayleigh': { value:", vec![RAYLEIGH]),
            ("'mieCoefficient': { value:", vec![MIE_COEFFICIENT]),
            ("'mieDirectionalG': { value:", vec![MIE_DIRECTIONAL_G]),
            ("vec3 totalRayleigh =", TOTAL_RAYLEIGH.to_vec()),
            ("vec3 MieConst =", MIE_CONST.to_vec()),
            ("float cutoffAngle =", vec![CUTOFF_ANGLE]),
            ("float steepness =", vec![STEEPNESS]),
            ("float EE =", vec![EE]),
            ("float rayleighZenithLength =", vec![RAYLEIGH_ZENITH_LENGTH]),
            ("float mieZenithLength =", vec![MIE_ZENITH_LENGTH]),
        ];
        for (key, want) in checks {
            assert_eq!(numbers(key), want, "{path}: {key}");
        }
        // The shader's fixed terms the port spells out.
        for term in
            ["( 1.0 - Fex ), vec3( 1.5 ) )", "vec3( 0.1 ) * Fex", "( Lin + L0 ) * 0.04 + sundiscColor + vec3( 0.0, 0.0003, 0.00075 )"]
        {
            assert!(src.contains(term), "{path} does not say {term:?}");
        }
    }

    #[test]
    fn hues_and_ratios_against_a_port_of_three_js_sky() {
        let ours = Atmosphere::earth(2.0);
        println!("| quantity | sun 45: ours | Sky.js | sun 4: ours | Sky.js |");
        let mut rows: Vec<(&str, [f64; 4])> = Vec::new();
        // A quantity of a sky model (a radiance function of view and sun) at a sun direction.
        type Quantity<'a> = &'a dyn Fn(&dyn Fn(DVec3, DVec3) -> [f64; 3], DVec3) -> f64;
        let mut table = |name: &'static str, f: Quantity| {
            let mut v = [0.0; 4];
            for (k, sun_el) in [45.0, 4.0].into_iter().enumerate() {
                let sun = dir(0.0, sun_el);
                v[2 * k] = f(&|d, s| ours.radiance(0.0, d, s), sun);
                v[2 * k + 1] = f(&|d, s| sky_js(d, s, 2.0), sun);
            }
            println!("| {name} | {:.2} | {:.2} | {:.2} | {:.2} |", v[0], v[1], v[2], v[3]);
            rows.push((name, v));
        };
        table("zenith blue / red", &|m, s| {
            let c = m(DVec3::Z, s);
            c[2] / c[0]
        });
        table("horizon (2 deg) opposite the sun, blue / red", &|m, s| {
            let c = m(dir(180.0, 2.0), s);
            c[2] / c[0]
        });
        table("horizon (2 deg) towards the sun, blue / red", &|m, s| {
            let c = m(dir(0.0, 2.0), s);
            c[2] / c[0]
        });
        table("horizon opposite / sky 45 deg up opposite, luminance", &|m, s| lum(m(dir(180.0, 2.0), s)) / lum(m(dir(180.0, 45.0), s)));
        table("5 deg from the sun / 90 deg from it, luminance", &|m, s| {
            let near = dir(0.0, s.z.asin().to_degrees() + 5.0);
            lum(m(near, s)) / lum(m(dir(90.0, s.z.asin().to_degrees()), s))
        });
        let get = |name: &str| rows.iter().find(|r| r.0 == name).unwrap().1;
        let zen = get("zenith blue / red");
        let opp = get("horizon (2 deg) opposite the sun, blue / red");
        let towards = get("horizon (2 deg) towards the sun, blue / red");
        let bright = get("horizon opposite / sky 45 deg up opposite, luminance");
        let aureole = get("5 deg from the sun / 90 deg from it, luminance");
        for k in 0..4 {
            // Both: blue zenith, bluer than the horizon; horizon brighter
            // than the sky above it; the sky brightest near the sun.
            assert!(zen[k] > 1.5, "column {k}: zenith {zen:?}");
            assert!(opp[k] < zen[k], "column {k}: {opp:?} vs {zen:?}");
            assert!(bright[k] > 1.0, "column {k}: {bright:?}");
            assert!(aureole[k] > 2.0, "column {k}: {aureole:?}");
        }
        // Both redden the horizon towards a low sun, and more than a high one.
        assert!(towards[2] < towards[0] && towards[3] < towards[1], "{towards:?}");
        assert!(towards[2] < 1.0 && towards[3] < 1.0, "{towards:?}");
    }
}
