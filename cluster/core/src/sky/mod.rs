//! The sky and the sun: where the sun is at a time and place ([`sun`]),
//! what the clear sky looks like with it ([`atmosphere`]), and the sky map
//! made from both once per scene ([`SkyMap`]), which the renderer and the
//! browser draw identically and which lights the scene.

pub mod atmosphere;
mod map;
pub mod sun;

pub use map::{srgb_decode, srgb_encode, MapSettings, SkyMap, SUN_RADIUS_DEG};
pub use sun::{sun_position, SunError, SunPosition, UtcTime};

use atmosphere::Atmosphere;

/// When a scene's sky is seen and through how much haze; the place comes
/// from the scene (its latitude, longitude and altitude).
#[derive(Clone, Debug, PartialEq)]
pub struct SkyConditions {
    /// UTC.
    pub time: UtcTime,
    /// Preetham's turbidity: 2 very clear, 3 clear, 6 hazy.
    pub turbidity: f64,
    pub map: MapSettings,
}

impl Default for SkyConditions {
    /// A June afternoon: 21 June 2025, 21:30 UTC (16:30 in Illinois, where
    /// the campus puts the sun in the west at about 42 degrees); very clear.
    fn default() -> Self {
        SkyConditions {
            time: UtcTime { year: 2025, month: 6, day: 21, hour: 21, minute: 30, second: 0.0 },
            turbidity: 2.0,
            map: MapSettings::default(),
        }
    }
}

/// Hours after local solar noon of [`SkyConditions::afternoon_at`].
pub const AFTERNOON_HOURS: f64 = 3.0;

impl SkyConditions {
    /// Very clear air at mid-afternoon of a place: [`AFTERNOON_HOURS`]
    /// after its local solar noon on the summer solstice of its hemisphere
    /// (21 June north of the equator, 21 December south of it, in 2025),
    /// so the sun is well up wherever the scene is.
    pub fn afternoon_at(latitude_deg: f64, longitude_deg: f64) -> Self {
        SkyConditions { time: local_afternoon(latitude_deg, longitude_deg), ..SkyConditions::default() }
    }

    /// The sun and the sky map seen from `latitude_deg`, `longitude_deg`
    /// at `altitude_m` above sea level.
    pub fn build(&self, latitude_deg: f64, longitude_deg: f64, altitude_m: f64) -> Result<(SunPosition, SkyMap), SunError> {
        let altitude_m = if altitude_m.is_finite() { altitude_m.max(0.0) } else { 0.0 };
        let sun = sun::sun_position_with(&self.time, latitude_deg, longitude_deg, altitude_m, sun::Weather::default(), None)?;
        let t0 = std::time::Instant::now();
        let atmosphere = Atmosphere::earth(self.turbidity);
        let t1 = std::time::Instant::now();
        let map = SkyMap::build(&atmosphere, sun.direction(), &MapSettings { altitude_m, ..self.map });
        tracing::info!(
            "sky: sun at azimuth {:.2}, elevation {:.2} degrees (apparent); atmosphere tables {:.0} ms, {}x{} sky map {:.0} ms",
            sun.azimuth_deg,
            sun.elevation_deg,
            (t1 - t0).as_secs_f64() * 1e3,
            map.width,
            map.height,
            t1.elapsed().as_secs_f64() * 1e3
        );
        Ok((sun, map))
    }
}

/// The UTC minute [`AFTERNOON_HOURS`] after solar noon at `longitude_deg`
/// on the summer solstice of `latitude_deg`'s hemisphere. Solar noon is
/// mean noon at the longitude corrected by the equation of time (the
/// NOAA approximation, good to about a minute).
pub fn local_afternoon(latitude_deg: f64, longitude_deg: f64) -> UtcTime {
    let (month, day, day_of_year) = if latitude_deg >= 0.0 { (6, 21, 172.0) } else { (12, 21, 355.0) };
    let b = 2.0 * std::f64::consts::PI * (day_of_year - 81.0) / 365.0;
    let equation_of_time_min = 9.87 * (2.0 * b).sin() - 7.53 * b.cos() - 1.5 * b.sin();
    let lon = (longitude_deg + 540.0).rem_euclid(360.0) - 180.0;
    let hours = 12.0 - lon / 15.0 - equation_of_time_min / 60.0 + AFTERNOON_HOURS;
    let minutes = (hours * 60.0).round() as i64;
    // The solstices are mid-month, so a day either side stays in it.
    let day = (day as i64 + minutes.div_euclid(24 * 60)) as u32;
    let minute_of_day = minutes.rem_euclid(24 * 60);
    UtcTime { year: 2025, month, day, hour: (minute_of_day / 60) as u32, minute: (minute_of_day % 60) as u32, second: 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Wherever a scene is, its default afternoon has the sun well up and
    /// in the west (in the afternoon half of the sky).
    #[test]
    fn the_local_afternoon_has_the_sun_well_up_everywhere() {
        for lat in [-70.0, -33.9, -8.0, 0.0, 12.0, 40.1, 52.5, 69.0] {
            for lon in [-179.5, -150.0, -88.2, -35.0, 0.0, 13.4, 100.0, 151.2, 179.9] {
                let t = local_afternoon(lat, lon);
                UtcTime::new(t.year, t.month, t.day, t.hour, t.minute, t.second).unwrap();
                let sun = sun_position(&t, lat, lon).unwrap();
                assert!(sun.elevation_deg > 15.0, "{lat}, {lon} at {t}: sun at {} degrees", sun.elevation_deg);
                assert!((180.0..360.0).contains(&sun.azimuth_deg) || lat.abs() < 24.0, "{lat}, {lon} at {t}: azimuth {}", sun.azimuth_deg);
            }
        }
    }

    /// Three hours before the afternoon the sun is due south (north in the
    /// southern hemisphere), to within a minute's travel near the zenith.
    #[test]
    fn the_afternoon_is_three_hours_past_solar_noon() {
        for (lat, lon) in [(40.107, -88.227), (-33.9, 151.2), (52.5, 13.4)] {
            let t = local_afternoon(lat, lon);
            let noon = UtcTime { hour: (t.hour + 21) % 24, ..t };
            let noon = if t.hour < 3 { UtcTime { day: t.day - 1, ..noon } } else { noon };
            let az = sun_position(&noon, lat, lon).unwrap().azimuth_deg;
            let due = if lat >= 0.0 { 180.0 } else { 0.0 };
            let off = (az - due + 540.0).rem_euclid(360.0) - 180.0;
            assert!(off.abs() < 3.0, "{lat}, {lon}: sun at azimuth {az} at {noon}");
        }
    }
}
