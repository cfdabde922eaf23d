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

/// What a scene's sky is made from.
#[derive(Clone, Debug, PartialEq)]
pub struct SkyParams {
    pub time: UtcTime,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Preetham's turbidity: 2 very clear, 3 clear, 6 hazy.
    pub turbidity: f64,
    pub map: MapSettings,
}

impl SkyParams {
    /// The sun and the sky map.
    pub fn build(&self) -> Result<(SunPosition, SkyMap), SunError> {
        let sun = sun::sun_position_with(
            &self.time,
            self.latitude_deg,
            self.longitude_deg,
            self.map.altitude_m,
            sun::Weather::default(),
            None,
        )?;
        let t0 = std::time::Instant::now();
        let atmosphere = Atmosphere::earth(self.turbidity);
        let t1 = std::time::Instant::now();
        let map = SkyMap::build(&atmosphere, sun.direction(), &self.map);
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
