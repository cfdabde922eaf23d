//! Map projections for the importer: the coordinate systems it handles
//! itself (WGS84 longitude/latitude and WGS84 UTM; every other one goes
//! through PROJ, in [`super::crs`]), and the UTM zone every imported scene
//! is re-projected into.
//!
//! The transverse Mercator itself is `proj4rs`'s port of PROJ's `utm`
//! (the Poder/Engsager extended series, as in PROJ), so results agree with
//! pyproj to well under a millimetre; `cluster/tests/oracles` checks it.

use glam::DVec2;
use proj4rs::proj::Proj;

/// A coordinate system the importer can read, by EPSG code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Crs {
    /// EPSG:4326, longitude and latitude in degrees.
    Geographic,
    /// EPSG:326zz (north) or 327zz (south).
    Utm { zone: u8, north: bool },
}

impl Crs {
    /// The systems the importer projects itself; anything else goes to
    /// PROJ ([`super::crs`]).
    pub fn from_epsg(code: u32) -> Option<Crs> {
        match code {
            4326 => Some(Crs::Geographic),
            32601..=32660 => Some(Crs::Utm { zone: (code - 32600) as u8, north: true }),
            32701..=32760 => Some(Crs::Utm { zone: (code - 32700) as u8, north: false }),
            _ => None,
        }
    }

    pub fn epsg(self) -> u32 {
        match self {
            Crs::Geographic => 4326,
            Crs::Utm { zone, north: true } => 32600 + zone as u32,
            Crs::Utm { zone, north: false } => 32700 + zone as u32,
        }
    }
}

/// The standard UTM zone of a point (without the Norway and Svalbard
/// exceptions, which only matter for data that straddles them).
pub fn zone_of(lon_deg: f64, lat_deg: f64) -> (u8, bool) {
    let zone = (((lon_deg + 180.0) / 6.0).floor() as i64).rem_euclid(60) as u8 + 1;
    (zone, lat_deg >= 0.0)
}

/// One UTM zone on WGS84: forward and inverse between degrees and metres.
pub struct Utm {
    pub zone: u8,
    pub north: bool,
    proj: Proj,
    lonlat: Proj,
}

impl std::fmt::Debug for Utm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "UTM {}{}", self.zone, if self.north { 'N' } else { 'S' })
    }
}

impl Utm {
    pub fn new(zone: u8, north: bool) -> Utm {
        assert!((1..=60).contains(&zone), "UTM zone {zone} is not in 1..=60");
        let south = if north { "" } else { " +south" };
        let proj = Proj::from_proj_string(&format!("+proj=utm +zone={zone}{south} +datum=WGS84 +units=m +no_defs"))
            .expect("a UTM definition proj4rs parses");
        let lonlat = Proj::from_proj_string("+proj=longlat +datum=WGS84 +no_defs").expect("the WGS84 definition proj4rs parses");
        Utm { zone, north, proj, lonlat }
    }

    /// The zone whose central meridian is nearest the point.
    pub fn for_point(lon_deg: f64, lat_deg: f64) -> Utm {
        let (zone, north) = zone_of(lon_deg, lat_deg);
        Utm::new(zone, north)
    }

    pub fn crs(&self) -> Crs {
        Crs::Utm { zone: self.zone, north: self.north }
    }

    pub fn epsg(&self) -> u32 {
        self.crs().epsg()
    }

    /// (longitude, latitude) in degrees to (easting, northing) in metres;
    /// `None` where the projection is undefined (far from the zone).
    pub fn forward(&self, lon_deg: f64, lat_deg: f64) -> Option<DVec2> {
        let mut p = (lon_deg.to_radians(), lat_deg.to_radians(), 0.0);
        proj4rs::transform::transform(&self.lonlat, &self.proj, &mut p).ok()?;
        (p.0.is_finite() && p.1.is_finite()).then(|| DVec2::new(p.0, p.1))
    }

    /// (easting, northing) in metres to (longitude, latitude) in degrees.
    pub fn inverse(&self, en: DVec2) -> Option<DVec2> {
        let mut p = (en.x, en.y, 0.0);
        proj4rs::transform::transform(&self.proj, &self.lonlat, &mut p).ok()?;
        (p.0.is_finite() && p.1.is_finite()).then(|| DVec2::new(p.0.to_degrees(), p.1.to_degrees()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zones_and_codes() {
        assert_eq!(zone_of(-87.6, 41.8), (16, true));
        assert_eq!(zone_of(-180.0, 0.0), (1, true));
        assert_eq!(zone_of(179.99, -33.0), (60, false));
        assert_eq!(zone_of(3.0, 51.0), (31, true));
        assert_eq!(Crs::from_epsg(32616), Some(Crs::Utm { zone: 16, north: true }));
        assert_eq!(Crs::from_epsg(32733).map(Crs::epsg), Some(32733));
        assert_eq!(Crs::from_epsg(3857), None);
    }

    /// Known values: the central meridian maps to easting 500 000 m, the
    /// equator to northing 0 (north) or 10 000 000 m (south), and the
    /// inverse undoes the forward to far below a millimetre.
    #[test]
    fn central_meridian_equator_and_round_trip() {
        let utm = Utm::new(16, true);
        let p = utm.forward(-87.0, 0.0).unwrap();
        assert!((p.x - 500_000.0).abs() < 1e-6 && p.y.abs() < 1e-6, "{p}");
        let s = Utm::new(16, false).forward(-87.0, -0.0).unwrap();
        assert!((s.y - 10_000_000.0).abs() < 1e-6, "{s}");
        for &(lon, lat) in &[(-87.6, 41.8), (-84.01, 70.0), (-89.99, 12.5)] {
            let en = utm.forward(lon, lat).unwrap();
            let back = utm.inverse(en).unwrap();
            let again = utm.forward(back.x, back.y).unwrap();
            assert!((again - en).length() < 1e-6, "{lon},{lat}: {en} -> {back} -> {again}");
        }
    }
}
