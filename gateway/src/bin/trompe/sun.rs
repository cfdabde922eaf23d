//! `trompe sun`: where the sun is at a UTC time and place (NREL SPA).

use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use trompe_core::sky::sun::{sun_position_with, Weather};
use trompe_core::sky::UtcTime;

#[derive(Args)]
pub struct SunArgs {
    /// UTC time, e.g. 2025-06-21T20:30:00Z.
    #[arg(long)]
    time: Option<UtcTime>,
    /// Latitude in degrees, north positive.
    #[arg(long, allow_hyphen_values = true)]
    lat: Option<f64>,
    /// Longitude in degrees, east positive.
    #[arg(long, allow_hyphen_values = true)]
    lon: Option<f64>,
    /// Height above sea level in metres.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    height: f64,
    /// Pressure (hPa) and temperature (degrees Celsius) for refraction.
    #[arg(long, default_value_t = 1013.25)]
    pressure: f64,
    #[arg(long, default_value_t = 12.0, allow_hyphen_values = true)]
    temperature: f64,
    /// TT - UT1 in seconds (default: an estimate for the date).
    #[arg(long, allow_hyphen_values = true)]
    delta_t: Option<f64>,
    /// Print JSON (one object per line).
    #[arg(long)]
    json: bool,
    /// Read "TIME LAT LON [DELTA_T]" lines from standard input, one answer each.
    #[arg(long, conflicts_with_all = ["time", "lat", "lon", "delta_t"])]
    batch: bool,
}

pub fn sun(a: SunArgs) -> Result<()> {
    let weather = Weather { pressure_hpa: a.pressure, temperature_c: a.temperature };
    let answer = |time: &UtcTime, lat: f64, lon: f64, delta_t: Option<f64>| -> Result<String> {
        let p = sun_position_with(time, lat, lon, a.height, weather, delta_t)?;
        let d = p.direction();
        Ok(if a.json {
            serde_json::json!({
                "time": time.to_string(),
                "latitude_deg": lat,
                "longitude_deg": lon,
                "azimuth_deg": p.azimuth_deg,
                "elevation_deg": p.elevation_deg,
                "geometric_elevation_deg": p.geometric_elevation_deg,
                "delta_t_s": p.delta_t_s,
                "direction": [d.x, d.y, d.z],
            })
            .to_string()
        } else {
            format!(
                "{time} at {lat}, {lon}: azimuth {:.4} (clockwise from north), elevation {:.4} apparent, {:.4} geometric (delta T {:.1} s); towards the sun (east, north, up) {:.6} {:.6} {:.6}",
                p.azimuth_deg, p.elevation_deg, p.geometric_elevation_deg, p.delta_t_s, d.x, d.y, d.z
            )
        })
    };
    let mut out = std::io::stdout().lock();
    if a.batch {
        for (n, line) in std::io::stdin().lines().enumerate() {
            let line = line?;
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.is_empty() {
                continue;
            }
            anyhow::ensure!(f.len() == 3 || f.len() == 4, "line {}: expected TIME LAT LON [DELTA_T], got {line:?}", n + 1);
            let time: UtcTime = f[0].parse()?;
            let num = |s: &str| s.parse::<f64>().with_context(|| format!("line {}: {s:?} is not a number", n + 1));
            let delta_t = f.get(3).map(|s| num(s)).transpose()?;
            writeln!(out, "{}", answer(&time, num(f[1])?, num(f[2])?, delta_t)?)?;
        }
    } else {
        let (Some(time), Some(lat), Some(lon)) = (a.time, a.lat, a.lon) else {
            anyhow::bail!("give --time, --lat and --lon (or --batch)");
        };
        writeln!(out, "{}", answer(&time, lat, lon, a.delta_t)?)?;
    }
    Ok(())
}
