//! Coordinate systems by PROJ's database: a GeoTIFF's GeoKeys become a
//! coordinate system PROJ knows (an EPSG code it holds, or a user-defined
//! projection assembled as PROJJSON from the keys, with the datum,
//! ellipsoid, prime meridian and projection method taken from the
//! database where the keys name them by code), and PROJ transforms between
//! it and the scene's UTM zone.
//!
//! WGS84 longitude/latitude and WGS84 UTM keep their fast path
//! ([`super::projection`]); everything else goes through here.

use super::projection::Crs;
use glam::DVec2;
use proj::Proj;
use proj_sys as sys;
use serde_json::{json, Value};
use std::ffi::{CStr, CString};

/// GeoKey ids (GeoTIFF 1.0 section 6.2, and OGC GeoTIFF 1.1).
pub mod key {
    pub const GT_MODEL_TYPE: u16 = 1024;
    pub const GT_RASTER_TYPE: u16 = 1025;
    pub const GEOGRAPHIC_TYPE: u16 = 2048;
    pub const GEOG_GEODETIC_DATUM: u16 = 2050;
    pub const GEOG_PRIME_MERIDIAN: u16 = 2051;
    pub const GEOG_ANGULAR_UNITS: u16 = 2054;
    pub const GEOG_ELLIPSOID: u16 = 2056;
    pub const GEOG_SEMI_MAJOR_AXIS: u16 = 2057;
    pub const GEOG_SEMI_MINOR_AXIS: u16 = 2058;
    pub const GEOG_INV_FLATTENING: u16 = 2059;
    pub const GEOG_PRIME_MERIDIAN_LONG: u16 = 2061;
    pub const GEOG_TOWGS84: u16 = 2062;
    pub const PROJECTED_CS_TYPE: u16 = 3072;
    pub const PROJECTION: u16 = 3074;
    pub const PROJ_COORD_TRANS: u16 = 3075;
    pub const PROJ_LINEAR_UNITS: u16 = 3076;
    pub const PROJ_LINEAR_UNIT_SIZE: u16 = 3077;
    pub const PROJ_STD_PARALLEL1: u16 = 3078;
    pub const PROJ_STD_PARALLEL2: u16 = 3079;
    pub const PROJ_NAT_ORIGIN_LONG: u16 = 3080;
    pub const PROJ_NAT_ORIGIN_LAT: u16 = 3081;
    pub const PROJ_FALSE_EASTING: u16 = 3082;
    pub const PROJ_FALSE_NORTHING: u16 = 3083;
    pub const PROJ_FALSE_ORIGIN_LONG: u16 = 3084;
    pub const PROJ_FALSE_ORIGIN_LAT: u16 = 3085;
    pub const PROJ_FALSE_ORIGIN_EASTING: u16 = 3086;
    pub const PROJ_FALSE_ORIGIN_NORTHING: u16 = 3087;
    pub const PROJ_CENTER_LONG: u16 = 3088;
    pub const PROJ_CENTER_LAT: u16 = 3089;
    pub const PROJ_SCALE_AT_NAT_ORIGIN: u16 = 3092;
    pub const PROJ_STRAIGHT_VERT_POLE_LONG: u16 = 3095;

    /// The name of a key id, for messages.
    pub fn name(id: u16) -> String {
        let n = match id {
            GT_MODEL_TYPE => "GTModelType",
            GT_RASTER_TYPE => "GTRasterType",
            GEOGRAPHIC_TYPE => "GeographicType",
            GEOG_GEODETIC_DATUM => "GeogGeodeticDatum",
            GEOG_PRIME_MERIDIAN => "GeogPrimeMeridian",
            GEOG_ANGULAR_UNITS => "GeogAngularUnits",
            GEOG_ELLIPSOID => "GeogEllipsoid",
            GEOG_SEMI_MAJOR_AXIS => "GeogSemiMajorAxis",
            GEOG_SEMI_MINOR_AXIS => "GeogSemiMinorAxis",
            GEOG_INV_FLATTENING => "GeogInvFlattening",
            GEOG_PRIME_MERIDIAN_LONG => "GeogPrimeMeridianLong",
            GEOG_TOWGS84 => "GeogTOWGS84",
            PROJECTED_CS_TYPE => "ProjectedCSType",
            PROJECTION => "Projection",
            PROJ_COORD_TRANS => "ProjCoordTrans",
            PROJ_LINEAR_UNITS => "ProjLinearUnits",
            PROJ_LINEAR_UNIT_SIZE => "ProjLinearUnitSize",
            PROJ_STD_PARALLEL1 => "ProjStdParallel1",
            PROJ_STD_PARALLEL2 => "ProjStdParallel2",
            PROJ_NAT_ORIGIN_LONG => "ProjNatOriginLong",
            PROJ_NAT_ORIGIN_LAT => "ProjNatOriginLat",
            PROJ_FALSE_EASTING => "ProjFalseEasting",
            PROJ_FALSE_NORTHING => "ProjFalseNorthing",
            PROJ_FALSE_ORIGIN_LONG => "ProjFalseOriginLong",
            PROJ_FALSE_ORIGIN_LAT => "ProjFalseOriginLat",
            PROJ_FALSE_ORIGIN_EASTING => "ProjFalseOriginEasting",
            PROJ_FALSE_ORIGIN_NORTHING => "ProjFalseOriginNorthing",
            PROJ_CENTER_LONG => "ProjCenterLong",
            PROJ_CENTER_LAT => "ProjCenterLat",
            PROJ_SCALE_AT_NAT_ORIGIN => "ProjScaleAtNatOrigin",
            PROJ_STRAIGHT_VERT_POLE_LONG => "ProjStraightVertPoleLong",
            _ => return format!("GeoKey {id}"),
        };
        format!("{n} (GeoKey {id})")
    }
}

const GEO_DOUBLE_PARAMS: u16 = 34736;
const GEO_ASCII_PARAMS: u16 = 34737;
const MODEL_TYPE_PROJECTED: u16 = 1;
const MODEL_TYPE_GEOGRAPHIC: u16 = 2;
const USER_DEFINED: u16 = 32767;
const ANGULAR_DEGREE: u16 = 9102;
/// "degree (supplier to define representation)", also degrees.
const ANGULAR_DEGREE_SUPPLIER: u16 = 9122;
const LINEAR_METRE: u16 = 9001;

#[derive(Clone, Debug, PartialEq)]
enum KeyValue {
    Short(u16),
    Doubles(Vec<f64>),
    Ascii(String),
}

/// A GeoKeyDirectory with the doubles and text it points into.
#[derive(Clone, Debug, Default)]
pub struct GeoKeys {
    entries: Vec<(u16, KeyValue)>,
}

impl GeoKeys {
    /// `dir` is the GeoKeyDirectory tag (a header of four shorts, then
    /// (key, location, count, value) per key); `doubles` and `ascii` the
    /// GeoDoubleParams and GeoAsciiParams tags, where present.
    pub fn parse(dir: &[u16], doubles: &[f64], ascii: &str) -> Result<GeoKeys, String> {
        let Some(header) = dir.get(..4) else {
            return Err(format!("GeoKeyDirectory holds {} values, fewer than its 4-value header", dir.len()));
        };
        let n = header[3] as usize;
        let body = &dir[4..];
        if body.len() < n * 4 {
            return Err(format!("GeoKeyDirectory announces {n} keys but holds {}", body.len() / 4));
        }
        let mut entries = Vec::with_capacity(n);
        for k in body.chunks_exact(4).take(n) {
            let (id, location, count, value) = (k[0], k[1], k[2] as usize, k[3] as usize);
            let v = match location {
                0 => KeyValue::Short(k[3]),
                GEO_DOUBLE_PARAMS => match doubles.get(value..value + count) {
                    Some(d) => KeyValue::Doubles(d.to_vec()),
                    None => return Err(format!("{} points past the end of GeoDoubleParams ({} values)", key::name(id), doubles.len())),
                },
                GEO_ASCII_PARAMS => match ascii.get(value..value + count) {
                    Some(s) => KeyValue::Ascii(s.trim_end_matches(['|', '\0']).to_owned()),
                    None => return Err(format!("{} points past the end of GeoAsciiParams ({} bytes)", key::name(id), ascii.len())),
                },
                other => return Err(format!("{} is stored in tag {other}, which GeoTIFF does not define for keys", key::name(id))),
            };
            entries.push((id, v));
        }
        Ok(GeoKeys { entries })
    }

    fn get(&self, id: u16) -> Option<&KeyValue> {
        self.entries.iter().find(|(k, _)| *k == id).map(|(_, v)| v)
    }

    /// A key stored as one short.
    pub fn short(&self, id: u16) -> Option<u16> {
        match self.get(id)? {
            KeyValue::Short(v) => Some(*v),
            _ => None,
        }
    }

    /// A key stored as one double.
    pub fn double(&self, id: u16) -> Option<f64> {
        match self.get(id)? {
            KeyValue::Doubles(v) => v.first().copied(),
            _ => None,
        }
    }

    fn is_set(&self, id: u16) -> bool {
        self.get(id).is_some()
    }
}

/// A raster's coordinate system: one of the fast paths, or one PROJ
/// handles.
#[derive(Clone, Debug, PartialEq)]
pub enum RasterCrs {
    Known(Crs),
    Proj(ProjCrs),
}

impl std::fmt::Display for RasterCrs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RasterCrs::Known(c) => write!(f, "EPSG:{}", c.epsg()),
            RasterCrs::Proj(p) => f.write_str(&p.name),
        }
    }
}

/// A coordinate system PROJ knows: its name for messages ("EPSG:31985",
/// or "user-defined: ..."), and its definition for `proj_create` (an
/// authority code or PROJJSON).
#[derive(Clone, Debug, PartialEq)]
pub struct ProjCrs {
    pub name: String,
    pub definition: String,
}

/// A PROJ context for database look-ups, with PROJ's own logging off
/// (failures are reported here, naming the key).
struct Db {
    ctx: *mut sys::PJ_CONTEXT,
}

impl Db {
    fn new() -> Db {
        // SAFETY: proj_context_create has no preconditions; a null return
        // (out of memory) is checked before use in `object`.
        let ctx = unsafe { sys::proj_context_create() };
        if !ctx.is_null() {
            // SAFETY: ctx is a live context.
            unsafe { sys::proj_log_level(ctx, sys::PJ_LOG_LEVEL_PJ_LOG_NONE) };
        }
        Db { ctx }
    }

    /// The EPSG object `code` of `category` as PROJJSON, with its PROJ
    /// type; `None` if the database does not hold it.
    fn object(&self, category: sys::PJ_CATEGORY, code: u16) -> Option<(Value, sys::PJ_TYPE)> {
        if self.ctx.is_null() {
            return None;
        }
        let (auth, code) = (CString::new("EPSG").ok()?, CString::new(code.to_string()).ok()?);
        // SAFETY: ctx is live; the strings outlive the call; a null options
        // list is allowed; the object is destroyed below and its JSON text
        // (owned by the object) copied before that.
        unsafe {
            let pj = sys::proj_create_from_database(self.ctx, auth.as_ptr(), code.as_ptr(), category, 0, std::ptr::null());
            if pj.is_null() {
                return None;
            }
            let kind = sys::proj_get_type(pj);
            let text = sys::proj_as_projjson(self.ctx, pj, std::ptr::null());
            let value = (!text.is_null()).then(|| CStr::from_ptr(text).to_string_lossy().into_owned());
            sys::proj_destroy(pj);
            let mut v: Value = serde_json::from_str(&value?).ok()?;
            if let Some(o) = v.as_object_mut() {
                o.remove("$schema");
            }
            Some((v, kind))
        }
    }

    /// Whether PROJ accepts `definition` as a coordinate system.
    fn is_crs(&self, definition: &str) -> bool {
        let Ok(d) = CString::new(definition) else { return false };
        if self.ctx.is_null() {
            return false;
        }
        // SAFETY: ctx is live, d outlives the call, the object is destroyed.
        unsafe {
            let pj = sys::proj_create(self.ctx, d.as_ptr());
            if pj.is_null() {
                return false;
            }
            let ok = sys::proj_is_crs(pj) != 0;
            sys::proj_destroy(pj);
            ok
        }
    }
}

impl Drop for Db {
    fn drop(&mut self) {
        if !self.ctx.is_null() {
            // SAFETY: every object made with ctx was destroyed already.
            unsafe { sys::proj_context_destroy(self.ctx) };
        }
    }
}

fn is_geographic_2d(t: sys::PJ_TYPE) -> bool {
    t == sys::PJ_TYPE_PJ_TYPE_GEOGRAPHIC_2D_CRS
}

/// The coordinate system the keys describe, or why not, naming the key
/// and its value.
pub fn from_keys(keys: &GeoKeys) -> Result<RasterCrs, String> {
    match keys.short(key::GT_MODEL_TYPE) {
        Some(MODEL_TYPE_GEOGRAPHIC) => geographic(keys),
        Some(MODEL_TYPE_PROJECTED) => projected(keys),
        Some(t) => Err(format!("unsupported GTModelType {t} (1, projected, and 2, geographic, are supported)")),
        None => Err("no GTModelType key: the coordinate system is unknown".into()),
    }
}

fn check_degrees(keys: &GeoKeys) -> Result<(), String> {
    match keys.short(key::GEOG_ANGULAR_UNITS) {
        None | Some(ANGULAR_DEGREE | ANGULAR_DEGREE_SUPPLIER) => Ok(()),
        Some(u) => {
            Err(format!("GeogAngularUnits is not degrees ({} is {u}; only 9102, degree, is supported)", key::name(key::GEOG_ANGULAR_UNITS)))
        }
    }
}

fn geographic(keys: &GeoKeys) -> Result<RasterCrs, String> {
    check_degrees(keys)?;
    let code = keys.short(key::GEOGRAPHIC_TYPE).unwrap_or(4326);
    if code == 4326 {
        return Ok(RasterCrs::Known(Crs::Geographic));
    }
    let db = Db::new();
    let base = geographic_base(&db, keys)?;
    let name = match code {
        USER_DEFINED => "user-defined geographic coordinate system".to_owned(),
        c => format!("EPSG:{c}"),
    };
    let definition = if code == USER_DEFINED { base.to_string() } else { format!("EPSG:{code}") };
    Ok(RasterCrs::Proj(ProjCrs { name, definition }))
}

/// The geographic coordinate system a projection is based on, as PROJJSON:
/// GeographicType's EPSG code, else one built of the datum, ellipsoid and
/// prime meridian keys.
fn geographic_base(db: &Db, keys: &GeoKeys) -> Result<Value, String> {
    let gname = key::name(key::GEOGRAPHIC_TYPE);
    match keys.short(key::GEOGRAPHIC_TYPE) {
        Some(USER_DEFINED) | None => {}
        Some(code) => {
            return match db.object(sys::PJ_CATEGORY_PJ_CATEGORY_CRS, code) {
                Some((v, t)) if is_geographic_2d(t) => Ok(v),
                Some(_) => Err(format!("{gname} is {code}, which in the EPSG database is not a 2D geographic coordinate system")),
                None => Err(format!("{gname} is {code}, which is not in the EPSG database (PROJ's proj.db)")),
            }
        }
    }
    if keys.is_set(key::GEOG_TOWGS84) {
        return Err(format!("{} is not supported (a user-defined datum shifted to WGS84 by 7 parameters)", key::name(key::GEOG_TOWGS84)));
    }
    let dname = key::name(key::GEOG_GEODETIC_DATUM);
    let (datum_key, datum) = match keys.short(key::GEOG_GEODETIC_DATUM) {
        Some(code) if code != USER_DEFINED => match db.object(sys::PJ_CATEGORY_PJ_CATEGORY_DATUM, code) {
            Some((v, sys::PJ_TYPE_PJ_TYPE_DATUM_ENSEMBLE)) => ("datum_ensemble", v),
            Some((v, sys::PJ_TYPE_PJ_TYPE_GEODETIC_REFERENCE_FRAME)) => ("datum", v),
            Some(_) => return Err(format!("{dname} is {code}, which in the EPSG database is not a geodetic datum")),
            None => return Err(format!("{dname} is {code}, which is not in the EPSG database (PROJ's proj.db)")),
        },
        _ => (
            "datum",
            json!({"type": "GeodeticReferenceFrame", "name": "user-defined", "ellipsoid": ellipsoid(db, keys)?, "prime_meridian": prime_meridian(db, keys)?}),
        ),
    };
    Ok(json!({
        "type": "GeographicCRS",
        "name": "user-defined",
        datum_key: datum,
        "coordinate_system": {
            "subtype": "ellipsoidal",
            "axis": [
                {"name": "Geodetic latitude", "abbreviation": "Lat", "direction": "north", "unit": "degree"},
                {"name": "Geodetic longitude", "abbreviation": "Lon", "direction": "east", "unit": "degree"}
            ]
        }
    }))
}

fn ellipsoid(db: &Db, keys: &GeoKeys) -> Result<Value, String> {
    let ename = key::name(key::GEOG_ELLIPSOID);
    if let Some(code) = keys.short(key::GEOG_ELLIPSOID).filter(|&c| c != USER_DEFINED) {
        return match db.object(sys::PJ_CATEGORY_PJ_CATEGORY_ELLIPSOID, code) {
            Some((v, _)) => Ok(v),
            None => Err(format!("{ename} is {code}, which is not an ellipsoid in the EPSG database (PROJ's proj.db)")),
        };
    }
    let a = keys.double(key::GEOG_SEMI_MAJOR_AXIS).filter(|a| a.is_finite() && *a > 0.0);
    let Some(a) = a else {
        return Err(format!(
            "a user-defined datum needs {ename} (an EPSG ellipsoid code) or {} with {} or {}",
            key::name(key::GEOG_SEMI_MAJOR_AXIS),
            key::name(key::GEOG_INV_FLATTENING),
            key::name(key::GEOG_SEMI_MINOR_AXIS)
        ));
    };
    if let Some(rf) = keys.double(key::GEOG_INV_FLATTENING) {
        return Ok(json!({"name": "user-defined", "semi_major_axis": a, "inverse_flattening": rf}));
    }
    match keys.double(key::GEOG_SEMI_MINOR_AXIS) {
        Some(b) if b > 0.0 && b <= a => Ok(json!({"name": "user-defined", "semi_major_axis": a, "semi_minor_axis": b})),
        Some(b) => Err(format!("{} is {b}, not in 0 to the semi-major axis {a}", key::name(key::GEOG_SEMI_MINOR_AXIS))),
        None => Err(format!(
            "{} without {} or {}",
            key::name(key::GEOG_SEMI_MAJOR_AXIS),
            key::name(key::GEOG_INV_FLATTENING),
            key::name(key::GEOG_SEMI_MINOR_AXIS)
        )),
    }
}

fn prime_meridian(db: &Db, keys: &GeoKeys) -> Result<Value, String> {
    match keys.short(key::GEOG_PRIME_MERIDIAN) {
        None | Some(8901) => Ok(json!({"name": "Greenwich", "longitude": 0})),
        Some(USER_DEFINED) => match keys.double(key::GEOG_PRIME_MERIDIAN_LONG) {
            Some(lon) => Ok(json!({"name": "user-defined", "longitude": lon})),
            None => {
                Err(format!("a user-defined {} needs {}", key::name(key::GEOG_PRIME_MERIDIAN), key::name(key::GEOG_PRIME_MERIDIAN_LONG)))
            }
        },
        Some(code) => match db.object(sys::PJ_CATEGORY_PJ_CATEGORY_PRIME_MERIDIAN, code) {
            Some((v, _)) => Ok(v),
            None => Err(format!("{} is {code}, which is not a prime meridian in the EPSG database", key::name(key::GEOG_PRIME_MERIDIAN))),
        },
    }
}

fn projected(keys: &GeoKeys) -> Result<RasterCrs, String> {
    let pname = key::name(key::PROJECTED_CS_TYPE);
    let code = keys.short(key::PROJECTED_CS_TYPE).ok_or_else(|| format!("projected model without a {pname} key"))?;
    if let Some(c @ Crs::Utm { .. }) = Crs::from_epsg(code as u32) {
        if keys.short(key::PROJ_LINEAR_UNITS).is_some_and(|u| u != LINEAR_METRE) {
            return Err("ProjLinearUnits is not metres".into());
        }
        return Ok(RasterCrs::Known(c));
    }
    let db = Db::new();
    if code != USER_DEFINED {
        return match db.object(sys::PJ_CATEGORY_PJ_CATEGORY_CRS, code) {
            Some((_, sys::PJ_TYPE_PJ_TYPE_PROJECTED_CRS)) => {
                Ok(RasterCrs::Proj(ProjCrs { name: format!("EPSG:{code}"), definition: format!("EPSG:{code}") }))
            }
            Some(_) => Err(format!("{pname} is {code}, which in the EPSG database is not a projected coordinate system")),
            None => Err(format!("{pname} is {code}, which is not in the EPSG database (PROJ's proj.db)")),
        };
    }
    check_degrees(keys)?;
    let base = geographic_base(&db, keys)?;
    let (conversion, what) = conversion(&db, keys)?;
    let unit = linear_unit(keys)?;
    let crs = json!({
        "$schema": "https://proj.org/schemas/v0.5/projjson.schema.json",
        "type": "ProjectedCRS",
        "name": "user-defined",
        "base_crs": base,
        "conversion": conversion,
        "coordinate_system": {
            "subtype": "Cartesian",
            "axis": [
                {"name": "Easting", "abbreviation": "E", "direction": "east", "unit": unit},
                {"name": "Northing", "abbreviation": "N", "direction": "north", "unit": unit}
            ]
        }
    });
    let definition = crs.to_string();
    if !db.is_crs(&definition) {
        return Err(format!("PROJ cannot make a coordinate system of the user-defined keys ({what})"));
    }
    Ok(RasterCrs::Proj(ProjCrs { name: format!("user-defined {what}"), definition }))
}

fn linear_unit(keys: &GeoKeys) -> Result<Value, String> {
    match keys.short(key::PROJ_LINEAR_UNITS) {
        None | Some(LINEAR_METRE) => Ok(json!("metre")),
        Some(9002) => Ok(json!({"type": "LinearUnit", "name": "foot", "conversion_factor": 0.3048})),
        Some(9003) => Ok(json!({"type": "LinearUnit", "name": "US survey foot", "conversion_factor": 0.304_800_609_601_219_2})),
        Some(USER_DEFINED) => match keys.double(key::PROJ_LINEAR_UNIT_SIZE) {
            Some(s) if s > 0.0 && s.is_finite() => Ok(json!({"type": "LinearUnit", "name": "user-defined", "conversion_factor": s})),
            _ => Err(format!(
                "a user-defined {} needs a positive {}",
                key::name(key::PROJ_LINEAR_UNITS),
                key::name(key::PROJ_LINEAR_UNIT_SIZE)
            )),
        },
        Some(u) => Err(format!(
            "{} is {u} (supported: 9001 metre, 9002 foot, 9003 US survey foot, 32767 with ProjLinearUnitSize)",
            key::name(key::PROJ_LINEAR_UNITS)
        )),
    }
}

/// A parameter of a conversion: its EPSG code and name, the keys that may
/// hold it (the first present is used), its unit, and a default.
struct Param(u16, &'static str, &'static [u16], &'static str, Option<f64>);

/// The projection of a user-defined projected system: Projection's EPSG
/// conversion from the database, else one of ProjCoordTrans's methods
/// with its parameters from the keys. Also a short description.
fn conversion(db: &Db, keys: &GeoKeys) -> Result<(Value, String), String> {
    use key::*;
    if let Some(code) = keys.short(PROJECTION).filter(|&c| c != USER_DEFINED) {
        return match db.object(sys::PJ_CATEGORY_PJ_CATEGORY_COORDINATE_OPERATION, code) {
            Some((v, sys::PJ_TYPE_PJ_TYPE_CONVERSION)) => {
                let name = v["name"].as_str().unwrap_or("?").to_owned();
                Ok((v, format!("projection EPSG:{code} ({name})")))
            }
            _ => Err(format!("{} is {code}, which is not a map projection (conversion) in the EPSG database", name(PROJECTION))),
        };
    }
    let ct = keys.short(PROJ_COORD_TRANS).ok_or_else(|| {
        format!("a user-defined ProjectedCSType needs {} or {} to say which projection", name(PROJECTION), name(PROJ_COORD_TRANS))
    })?;
    const LAT0: &[u16] = &[PROJ_NAT_ORIGIN_LAT, PROJ_FALSE_ORIGIN_LAT, PROJ_CENTER_LAT];
    const LON0: &[u16] = &[PROJ_NAT_ORIGIN_LONG, PROJ_FALSE_ORIGIN_LONG, PROJ_CENTER_LONG];
    const FE: &[u16] = &[PROJ_FALSE_EASTING, PROJ_FALSE_ORIGIN_EASTING];
    const FN: &[u16] = &[PROJ_FALSE_NORTHING, PROJ_FALSE_ORIGIN_NORTHING];
    const K0: &[u16] = &[PROJ_SCALE_AT_NAT_ORIGIN];
    let nat = |k: Option<f64>| {
        vec![
            Param(8801, "Latitude of natural origin", LAT0, "degree", Some(0.0)),
            Param(8802, "Longitude of natural origin", LON0, "degree", Some(0.0)),
            Param(8805, "Scale factor at natural origin", K0, "unity", k),
            Param(8806, "False easting", FE, "metre", Some(0.0)),
            Param(8807, "False northing", FN, "metre", Some(0.0)),
        ]
    };
    let false_origin = || {
        vec![
            Param(8821, "Latitude of false origin", &[PROJ_FALSE_ORIGIN_LAT, PROJ_NAT_ORIGIN_LAT], "degree", Some(0.0)),
            Param(8822, "Longitude of false origin", &[PROJ_FALSE_ORIGIN_LONG, PROJ_NAT_ORIGIN_LONG], "degree", Some(0.0)),
            Param(8823, "Latitude of 1st standard parallel", &[PROJ_STD_PARALLEL1], "degree", None),
            Param(8824, "Latitude of 2nd standard parallel", &[PROJ_STD_PARALLEL2], "degree", None),
            Param(8826, "Easting at false origin", &[PROJ_FALSE_ORIGIN_EASTING, PROJ_FALSE_EASTING], "metre", Some(0.0)),
            Param(8827, "Northing at false origin", &[PROJ_FALSE_ORIGIN_NORTHING, PROJ_FALSE_NORTHING], "metre", Some(0.0)),
        ]
    };
    let lat_origin = keys.double(PROJ_NAT_ORIGIN_LAT).unwrap_or(0.0);
    let (method, method_name, params) = match ct {
        1 => (9807, "Transverse Mercator", nat(Some(1.0))),
        7 if keys.is_set(PROJ_STD_PARALLEL1) => (
            9805,
            "Mercator (variant B)",
            vec![
                Param(8823, "Latitude of 1st standard parallel", &[PROJ_STD_PARALLEL1], "degree", None),
                Param(8802, "Longitude of natural origin", LON0, "degree", Some(0.0)),
                Param(8806, "False easting", FE, "metre", Some(0.0)),
                Param(8807, "False northing", FN, "metre", Some(0.0)),
            ],
        ),
        7 => (9804, "Mercator (variant A)", nat(Some(1.0))),
        8 => (9802, "Lambert Conic Conformal (2SP)", false_origin()),
        9 => (9801, "Lambert Conic Conformal (1SP)", nat(Some(1.0))),
        10 => (9820, "Lambert Azimuthal Equal Area", nat(None).into_iter().filter(|p| p.0 != 8805).collect()),
        11 => (9822, "Albers Equal Area", false_origin()),
        15 if lat_origin.abs() == 90.0 => (9810, "Polar Stereographic (variant A)", {
            let mut p = nat(Some(1.0));
            p[1] = Param(8802, "Longitude of natural origin", &[PROJ_STRAIGHT_VERT_POLE_LONG, PROJ_NAT_ORIGIN_LONG], "degree", Some(0.0));
            p
        }),
        15 => (
            9829,
            "Polar Stereographic (variant B)",
            vec![
                Param(8832, "Latitude of standard parallel", &[PROJ_NAT_ORIGIN_LAT], "degree", None),
                Param(8833, "Longitude of origin", &[PROJ_STRAIGHT_VERT_POLE_LONG, PROJ_NAT_ORIGIN_LONG], "degree", Some(0.0)),
                Param(8806, "False easting", FE, "metre", Some(0.0)),
                Param(8807, "False northing", FN, "metre", Some(0.0)),
            ],
        ),
        16 => (9809, "Oblique Stereographic", nat(Some(1.0))),
        17 => (
            1028,
            "Equidistant Cylindrical",
            vec![
                Param(8823, "Latitude of 1st standard parallel", &[PROJ_STD_PARALLEL1, PROJ_NAT_ORIGIN_LAT], "degree", Some(0.0)),
                Param(8802, "Longitude of natural origin", LON0, "degree", Some(0.0)),
                Param(8806, "False easting", FE, "metre", Some(0.0)),
                Param(8807, "False northing", FN, "metre", Some(0.0)),
            ],
        ),
        18 => (9806, "Cassini-Soldner", nat(None).into_iter().filter(|p| p.0 != 8805).collect()),
        other => {
            return Err(format!(
                "{} is {other}, a projection method not supported (supported: 1 Transverse Mercator, 7 Mercator, 8 and 9 Lambert \
                 Conformal Conic, 10 Lambert Azimuthal Equal Area, 11 Albers, 15 Polar and 16 Oblique Stereographic, 17 Equirectangular, \
                 18 Cassini-Soldner; or an EPSG code in {})",
                name(PROJ_COORD_TRANS),
                name(PROJECTION)
            ))
        }
    };
    let mut values = Vec::new();
    for Param(code, pname, from, unit, default) in params {
        let value = from.iter().find_map(|&k| keys.double(k)).or(default).ok_or_else(|| {
            format!(
                "{} {ct} ({method_name}) needs {}",
                name(PROJ_COORD_TRANS),
                from.iter().map(|&k| name(k)).collect::<Vec<_>>().join(" or ")
            )
        })?;
        if !value.is_finite() {
            return Err(format!("{} is {value}", name(from[0])));
        }
        values.push(json!({"name": pname, "value": value, "unit": unit, "id": {"authority": "EPSG", "code": code}}));
    }
    let conv = json!({
        "name": format!("user-defined {method_name}"),
        "method": {"name": method_name, "id": {"authority": "EPSG", "code": method}},
        "parameters": values
    });
    Ok((conv, format!("{method_name} (ProjCoordTrans {ct})")))
}

/// A transformation by PROJ between a raster's system and a WGS84 UTM
/// zone, both ways, in (easting, northing) or (longitude, latitude)
/// order whatever the systems' own axis order. Not shared between
/// threads (a PROJ object is not): each worker makes its own.
pub struct ProjTransform {
    to_target: Proj,
    to_source: Proj,
}

impl ProjTransform {
    /// From `source` to `target` (a definition such as "EPSG:32616").
    pub fn new(source: &ProjCrs, target: &str) -> Result<ProjTransform, String> {
        let make = |from: &str, to: &str| {
            Proj::new_known_crs(from, to, None).map_err(|e| format!("PROJ finds no transformation from {} to {target} ({e})", source.name))
        };
        Ok(ProjTransform { to_target: make(&source.definition, target)?, to_source: make(target, &source.definition)? })
    }

    fn run(p: &Proj, q: DVec2) -> Option<DVec2> {
        let (x, y) = p.convert((q.x, q.y)).ok()?;
        (x.is_finite() && y.is_finite()).then(|| DVec2::new(x, y))
    }

    pub fn to_target(&self, q: DVec2) -> Option<DVec2> {
        Self::run(&self.to_target, q)
    }

    pub fn to_source(&self, p: DVec2) -> Option<DVec2> {
        Self::run(&self.to_source, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(shorts: &[(u16, u16)], doubles: &[(u16, f64)]) -> GeoKeys {
        let mut dir = vec![1, 1, 0, (shorts.len() + doubles.len()) as u16];
        let mut d = Vec::new();
        for &(k, v) in shorts {
            dir.extend([k, 0, 1, v]);
        }
        for &(k, v) in doubles {
            dir.extend([k, GEO_DOUBLE_PARAMS, 1, d.len() as u16]);
            d.push(v);
        }
        GeoKeys::parse(&dir, &d, "").unwrap()
    }

    #[test]
    fn epsg_codes_go_to_the_fast_path_or_to_proj() {
        assert_eq!(from_keys(&keys(&[(1024, 1), (3072, 32616)], &[])), Ok(RasterCrs::Known(Crs::Utm { zone: 16, north: true })));
        assert_eq!(from_keys(&keys(&[(1024, 2), (2048, 4326)], &[])), Ok(RasterCrs::Known(Crs::Geographic)));
        let RasterCrs::Proj(p) = from_keys(&keys(&[(1024, 1), (3072, 31985)], &[])).unwrap() else { panic!() };
        assert_eq!(p.definition, "EPSG:31985");
        let e = from_keys(&keys(&[(1024, 1), (3072, 4674)], &[])).unwrap_err();
        assert!(e.contains("ProjectedCSType (GeoKey 3072) is 4674") && e.contains("not a projected"), "{e}");
        let e = from_keys(&keys(&[(1024, 1), (3072, 1234)], &[])).unwrap_err();
        assert!(e.contains("ProjectedCSType (GeoKey 3072) is 1234, which is not in the EPSG database"), "{e}");
    }

    #[test]
    fn a_user_defined_projection_needs_its_parameters() {
        let e = from_keys(&keys(&[(1024, 1), (3072, 32767), (2048, 4674), (3075, 8)], &[(3078, 10.0)])).unwrap_err();
        assert!(e.contains("ProjStdParallel2 (GeoKey 3079)"), "{e}");
        let e = from_keys(&keys(&[(1024, 1), (3072, 32767), (2048, 4674), (3075, 99)], &[])).unwrap_err();
        assert!(e.contains("ProjCoordTrans (GeoKey 3075) is 99"), "{e}");
        let e = from_keys(&keys(&[(1024, 1), (3072, 32767), (2048, 32767), (3075, 1)], &[])).unwrap_err();
        assert!(e.contains("GeogEllipsoid (GeoKey 2056)"), "{e}");
    }
}
