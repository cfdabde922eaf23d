//! Where the sun is: NREL's Solar Position Algorithm (Reda & Andreas 2003,
//! via the `solar-positioning` crate) for a UTC time and a place, turned
//! into a direction in the scene frame (x east, y north, z up).
//!
//! Elevations come in two kinds: *geometric* (topocentric, no atmosphere)
//! and *apparent* (raised by refraction, SPA's formula, with the pressure
//! and temperature of [`Weather`]). The scene lights and draws the sun at
//! its apparent position, where an observer sees it and where its light
//! comes from. `cluster/tests/oracles/sun_pvlib.py` checks both against
//! pvlib's SPA.

use glam::DVec3;
use solar_positioning::{time::JulianDate, Location, RefractionCorrection, SolarPositions};
use std::fmt;
use std::str::FromStr;

/// A UTC time of day on a Gregorian calendar date; serialized as its
/// `2025-06-21T20:30:00Z` text.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(into = "String", try_from = "String")]
pub struct UtcTime {
    pub year: i32,
    pub month: u32,
    pub day: u32,
    pub hour: u32,
    pub minute: u32,
    pub second: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SunError {
    #[error("bad time {0:?}: expected YYYY-MM-DDTHH:MM[:SS[.sss]][Z], in UTC")]
    BadTime(String),
    #[error("solar position: {0}")]
    Spa(String),
}

impl UtcTime {
    pub fn new(year: i32, month: u32, day: u32, hour: u32, minute: u32, second: f64) -> Result<Self, SunError> {
        let t = UtcTime { year, month, day, hour, minute, second };
        let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
        let days = match month {
            1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
            4 | 6 | 9 | 11 => 30,
            2 if leap => 29,
            2 => 28,
            _ => return Err(SunError::BadTime(t.to_string())),
        };
        if day == 0 || day > days || hour > 23 || minute > 59 || !(0.0..60.0).contains(&second) {
            return Err(SunError::BadTime(t.to_string()));
        }
        Ok(t)
    }

    /// The fraction of the year, for a delta T estimate (as SPA's
    /// references do: the middle of the month).
    fn decimal_year(&self) -> f64 {
        self.year as f64 + (self.month as f64 - 0.5) / 12.0
    }
}

impl fmt::Display for UtcTime {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}", self.year, self.month, self.day, self.hour, self.minute, self.second as u32)?;
        let frac = self.second.fract();
        if frac != 0.0 {
            write!(f, "{}", &format!("{frac:.6}")[1..])?;
        }
        write!(f, "Z")
    }
}

impl From<UtcTime> for String {
    fn from(t: UtcTime) -> String {
        t.to_string()
    }
}

impl TryFrom<String> for UtcTime {
    type Error = SunError;
    fn try_from(s: String) -> Result<Self, SunError> {
        s.parse()
    }
}

impl FromStr for UtcTime {
    type Err = SunError;

    /// `2025-06-21T20:30:00Z` (the `Z` and the seconds may be left out; a
    /// space may stand for the `T`). Only UTC: no offsets.
    fn from_str(s: &str) -> Result<Self, SunError> {
        let bad = || SunError::BadTime(s.to_string());
        let body = s.trim().strip_suffix(['Z', 'z']).unwrap_or(s.trim());
        let (date, time) = body.split_once(['T', 't', ' ']).ok_or_else(bad)?;
        let mut d = date.splitn(3, '-');
        let next = |it: &mut std::str::SplitN<'_, char>| it.next().ok_or_else(bad).map(str::to_string);
        let (y, mo, da) = (next(&mut d)?, next(&mut d)?, next(&mut d)?);
        let mut t = time.splitn(3, ':');
        let (h, mi) = (next(&mut t)?, next(&mut t)?);
        let sec = t.next().unwrap_or("0");
        let int = |v: &str| -> Result<u32, SunError> {
            if v.is_empty() || !v.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad());
            }
            v.parse().map_err(|_| bad())
        };
        let second: f64 = if sec.bytes().all(|b| b.is_ascii_digit() || b == b'.') && !sec.is_empty() {
            sec.parse().map_err(|_| bad())?
        } else {
            return Err(bad());
        };
        let year: i32 = if y.len() == 4 { int(&y)? as i32 } else { return Err(bad()) };
        UtcTime::new(year, int(&mo)?, int(&da)?, int(&h)?, int(&mi)?, second).map_err(|_| bad())
    }
}

/// The air the sunlight is refracted by (SPA's refraction inputs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weather {
    /// Annual mean pressure at the site, hPa.
    pub pressure_hpa: f64,
    /// Annual mean temperature at the site, degrees Celsius.
    pub temperature_c: f64,
}

impl Default for Weather {
    /// Sea level, 12 degrees Celsius (pvlib's defaults).
    fn default() -> Self {
        Weather { pressure_hpa: 1013.25, temperature_c: 12.0 }
    }
}

/// Where the sun is seen from a place at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunPosition {
    /// Degrees clockwise from north (0 north, 90 east), 0..360.
    pub azimuth_deg: f64,
    /// Apparent (refracted) elevation above the horizon, degrees.
    pub elevation_deg: f64,
    /// Geometric (unrefracted) elevation, degrees.
    pub geometric_elevation_deg: f64,
    /// TT - UT1 used, seconds.
    pub delta_t_s: f64,
}

impl SunPosition {
    /// Unit vector towards the apparent sun in the scene frame (x east,
    /// y north, z up).
    pub fn direction(&self) -> DVec3 {
        let (az, el) = (self.azimuth_deg.to_radians(), self.elevation_deg.to_radians());
        DVec3::new(el.cos() * az.sin(), el.cos() * az.cos(), el.sin()).normalize()
    }
}

/// Delta T (TT - UT1) in seconds for a date: Espenak & Meeus's polynomials
/// with the crate's newer fits after 2015.
pub fn delta_t_estimate(time: &UtcTime) -> Result<f64, SunError> {
    solar_positioning::delta_t::estimate(time.decimal_year()).map_err(|e| SunError::Spa(e.to_string()))
}

/// The sun at `time` (UTC) seen from `latitude_deg` (north positive),
/// `longitude_deg` (east positive), `height_m` above sea level, under
/// `weather`; `delta_t_s` of `None` takes [`delta_t_estimate`].
pub fn sun_position_with(
    time: &UtcTime,
    latitude_deg: f64,
    longitude_deg: f64,
    height_m: f64,
    weather: Weather,
    delta_t_s: Option<f64>,
) -> Result<SunPosition, SunError> {
    let spa = |e: solar_positioning::Error| SunError::Spa(e.to_string());
    let delta_t = match delta_t_s {
        Some(d) => d,
        None => delta_t_estimate(time)?,
    };
    let jd = JulianDate::from_utc(time.year, time.month, time.day, time.hour, time.minute, time.second, delta_t).map_err(spa)?;
    let prepared = SolarPositions::new().for_time_from_julian(jd).map_err(spa)?;
    let place = Location { latitude: latitude_deg, longitude: longitude_deg };
    let refraction = RefractionCorrection::new(weather.pressure_hpa, weather.temperature_c).map_err(spa)?;
    let apparent = prepared.at(place, height_m, Some(refraction)).map_err(spa)?;
    let geometric = prepared.at(place, height_m, None).map_err(spa)?;
    Ok(SunPosition {
        azimuth_deg: apparent.azimuth(),
        elevation_deg: apparent.elevation_angle(),
        geometric_elevation_deg: geometric.elevation_angle(),
        delta_t_s: delta_t,
    })
}

/// The sun at sea level under standard weather, with estimated delta T.
pub fn sun_position(time: &UtcTime, latitude_deg: f64, longitude_deg: f64) -> Result<SunPosition, SunError> {
    sun_position_with(time, latitude_deg, longitude_deg, 0.0, Weather::default(), None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_parse_and_print() {
        let t: UtcTime = "2025-06-21T20:30:00Z".parse().unwrap();
        assert_eq!(t, UtcTime::new(2025, 6, 21, 20, 30, 0.0).unwrap());
        assert_eq!(t.to_string(), "2025-06-21T20:30:00Z");
        assert_eq!("2025-06-21 20:30".parse::<UtcTime>().unwrap(), t);
        let f: UtcTime = "1999-12-31T23:59:59.25Z".parse().unwrap();
        assert_eq!(f.second, 59.25);
        assert_eq!(f.to_string(), "1999-12-31T23:59:59.250000Z");
        for bad in [
            "",
            "2025-06-21",
            "2025-13-01T00:00Z",
            "2025-02-29T00:00Z",
            "2025-06-21T24:00Z",
            "2025-06-21T20:30+02:00",
            "25-06-21T00:00Z",
            "2025-06-21T20:61Z",
        ] {
            assert!(bad.parse::<UtcTime>().is_err(), "{bad:?} parsed");
        }
        assert!("2024-02-29T12:00Z".parse::<UtcTime>().is_ok());
    }

    /// The worked example of the SPA paper (Reda & Andreas 2003, table A5.1):
    /// 17 October 2003, 12:30:30 local time (UTC-7), Golden, Colorado.
    #[test]
    fn the_spa_papers_example() {
        let t = UtcTime::new(2003, 10, 17, 19, 30, 30.0).unwrap();
        let w = Weather { pressure_hpa: 820.0, temperature_c: 11.0 };
        let p = sun_position_with(&t, 39.742476, -105.1786, 1830.14, w, Some(67.0)).unwrap();
        assert!((p.azimuth_deg - 194.340241).abs() < 1e-5, "{p:?}");
        assert!((90.0 - p.elevation_deg - 50.111622).abs() < 1e-5, "{p:?}");
        assert!((90.0 - p.geometric_elevation_deg - 50.127954).abs() < 1e-5, "{p:?}");
    }

    #[test]
    fn the_direction_is_east_north_up() {
        // Equinox noon on the equator at longitude 0: the sun is nearly overhead;
        // in the morning it is in the east, in the evening in the west.
        let p = sun_position(&"2024-03-20T06:30:00Z".parse().unwrap(), 0.0, 0.0).unwrap();
        let d = p.direction();
        assert!(d.x > 0.9 && d.z > 0.0 && d.z < 0.3, "{p:?} {d}");
        let p = sun_position(&"2024-03-20T17:30:00Z".parse().unwrap(), 0.0, 0.0).unwrap();
        assert!(p.direction().x < -0.9);
        // A June afternoon in Illinois: high in the south-west.
        let p = sun_position(&"2025-06-21T20:30:00Z".parse().unwrap(), 40.11, -88.23).unwrap();
        let d = p.direction();
        assert!(d.x < 0.0 && d.y < 0.0 && p.elevation_deg > 30.0, "{p:?}");
        assert!((d.length() - 1.0).abs() < 1e-12);
        assert!(p.elevation_deg > p.geometric_elevation_deg);
    }
}
