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

impl SkyConditions {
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
