//! GeoTIFF rasters for the importer: the elevation model and the
//! orthophoto. The `tiff` crate decodes the pixels; this module reads the
//! GeoTIFF keys that place them (ModelTiepoint, ModelPixelScale,
//! GeographicType / ProjectedCSType, RasterType, GDAL's nodata tag).

use super::projection::Crs;
use super::ImportError;
use glam::DVec2;
use std::path::Path;
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

/// GeoKey ids (GeoTIFF 1.0 section 6.2) this reader looks at.
const GT_MODEL_TYPE: u16 = 1024;
const GT_RASTER_TYPE: u16 = 1025;
const GEOGRAPHIC_TYPE: u16 = 2048;
const GEOG_ANGULAR_UNITS: u16 = 2054;
const PROJECTED_CS_TYPE: u16 = 3072;
const PROJ_LINEAR_UNITS: u16 = 3076;
/// GeoKey values.
const MODEL_TYPE_PROJECTED: u16 = 1;
const MODEL_TYPE_GEOGRAPHIC: u16 = 2;
const RASTER_PIXEL_IS_POINT: u16 = 2;
const ANGULAR_DEGREE: u16 = 9102;
const LINEAR_METRE: u16 = 9001;
const USER_DEFINED: u16 = 32767;

#[derive(Debug)]
pub enum Samples {
    /// One sample per pixel, row-major from the top row.
    Gray(Vec<f64>),
    /// Three 8-bit samples per pixel (an alpha channel, if any, dropped).
    Rgb8(Vec<u8>),
}

/// A decoded raster and where it lies.
#[derive(Debug)]
pub struct GeoRaster {
    pub width: usize,
    pub height: usize,
    pub samples: Samples,
    pub crs: Crs,
    /// Model coordinates of the centre of pixel (0, 0) (the top-left).
    pub first_centre: DVec2,
    /// Pixel size in model units: x to the right, y downwards (so model y
    /// decreases down the rows).
    pub scale: DVec2,
    pub nodata: Option<f64>,
}

impl GeoRaster {
    /// Model coordinates of pixel centre (col, row), fractional allowed.
    pub fn model(&self, col: f64, row: f64) -> DVec2 {
        DVec2::new(self.first_centre.x + col * self.scale.x, self.first_centre.y - row * self.scale.y)
    }

    /// Fractional (col, row) of a model point; integers are pixel centres.
    pub fn pixel(&self, p: DVec2) -> DVec2 {
        DVec2::new((p.x - self.first_centre.x) / self.scale.x, (self.first_centre.y - p.y) / self.scale.y)
    }
}

/// What a caller needs from the pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Want {
    Elevation,
    Rgb,
}

fn bad(path: &Path, reason: impl Into<String>) -> ImportError {
    ImportError::Raster { path: path.to_owned(), reason: reason.into() }
}

fn sample_format_name(r: &DecodingResult) -> &'static str {
    match r {
        DecodingResult::U8(_) => "uint8",
        DecodingResult::U16(_) => "uint16",
        DecodingResult::U32(_) => "uint32",
        DecodingResult::U64(_) => "uint64",
        DecodingResult::F16(_) => "float16",
        DecodingResult::F32(_) => "float32",
        DecodingResult::F64(_) => "float64",
        DecodingResult::I8(_) => "int8",
        DecodingResult::I16(_) => "int16",
        DecodingResult::I32(_) => "int32",
        DecodingResult::I64(_) => "int64",
    }
}

pub fn read(path: &Path, want: Want) -> Result<GeoRaster, ImportError> {
    let file = std::fs::File::open(path).map_err(|error| ImportError::Io { path: path.to_owned(), error })?;
    let tiff_err = |e: tiff::TiffError| bad(path, format!("not a readable TIFF ({e})"));
    let mut dec = Decoder::new(std::io::BufReader::new(file)).map_err(tiff_err)?;
    // A DEM of a whole county is several hundred megabytes as float32;
    // the default limits would refuse it.
    let mut limits = Limits::default();
    limits.decoding_buffer_size = 4 << 30;
    limits.intermediate_buffer_size = 4 << 30;
    dec = dec.with_limits(limits);
    let (w, h) = dec.dimensions().map_err(tiff_err)?;
    let (width, height) = (w as usize, h as usize);

    let scale = dec.find_tag(Tag::ModelPixelScaleTag).map_err(tiff_err)?;
    let tie = dec.find_tag(Tag::ModelTiepointTag).map_err(tiff_err)?;
    let (Some(scale), Some(tie)) = (scale, tie) else {
        return Err(bad(
            path,
            "no ModelTiepoint and ModelPixelScale tags: not a GeoTIFF, or one placed by a ModelTransformation, which is not supported",
        ));
    };
    let scale = scale.into_f64_vec().map_err(tiff_err)?;
    let tie = tie.into_f64_vec().map_err(tiff_err)?;
    if scale.len() < 2 || tie.len() < 6 {
        return Err(bad(path, format!("ModelPixelScale has {} values and ModelTiepoint {}; need 3 and 6", scale.len(), tie.len())));
    }
    if !(scale[0] > 0.0 && scale[1] > 0.0 && scale[0].is_finite() && scale[1].is_finite()) {
        return Err(bad(path, format!("ModelPixelScale is {} x {}; need positive sizes", scale[0], scale[1])));
    }

    let keys = dec
        .find_tag(Tag::GeoKeyDirectoryTag)
        .map_err(tiff_err)?
        .ok_or_else(|| bad(path, "no GeoKeyDirectory tag: the coordinate system is unknown"))?
        .into_u16_vec()
        .map_err(tiff_err)?;
    let key = |id: u16| -> Option<u16> {
        // Header of four shorts, then (key, location, count, value) entries;
        // location 0 means the value is inline, which is the case for every
        // key read here.
        keys.get(4..)?.chunks_exact(4).find(|k| k[0] == id && k[1] == 0).map(|k| k[3])
    };
    let crs = match key(GT_MODEL_TYPE) {
        Some(MODEL_TYPE_GEOGRAPHIC) => {
            let code = key(GEOGRAPHIC_TYPE).unwrap_or(4326);
            if key(GEOG_ANGULAR_UNITS).is_some_and(|u| u != ANGULAR_DEGREE) {
                return Err(bad(path, "GeogAngularUnits is not degrees"));
            }
            match Crs::from_epsg(code as u32) {
                Some(Crs::Geographic) => Crs::Geographic,
                _ => return Err(bad(path, format!("unsupported GeographicType EPSG:{code} (supported: 4326, WGS84)"))),
            }
        }
        Some(MODEL_TYPE_PROJECTED) => {
            let code = key(PROJECTED_CS_TYPE).ok_or_else(|| bad(path, "projected model without a ProjectedCSType key"))?;
            if code == USER_DEFINED {
                return Err(bad(path, "user-defined ProjectedCSType is not supported (supported: EPSG:326zz and 327zz, WGS84 UTM)"));
            }
            if key(PROJ_LINEAR_UNITS).is_some_and(|u| u != LINEAR_METRE) {
                return Err(bad(path, "ProjLinearUnits is not metres"));
            }
            match Crs::from_epsg(code as u32) {
                Some(c @ Crs::Utm { .. }) => c,
                _ => {
                    return Err(bad(path, format!("unsupported ProjectedCSType EPSG:{code} (supported: EPSG:326zz and 327zz, WGS84 UTM)")))
                }
            }
        }
        Some(t) => return Err(bad(path, format!("unsupported GTModelType {t}"))),
        None => return Err(bad(path, "no GTModelType key: the coordinate system is unknown")),
    };
    // Raster space puts pixel (0, 0)'s corner at (0, 0) for PixelIsArea
    // (the default), its centre at (0, 0) for PixelIsPoint.
    let centre_offset = if key(GT_RASTER_TYPE) == Some(RASTER_PIXEL_IS_POINT) { 0.0 } else { 0.5 };
    let first_centre = DVec2::new(tie[3] + (centre_offset - tie[0]) * scale[0], tie[4] - (centre_offset - tie[1]) * scale[1]);

    let nodata = match dec.find_tag(Tag::GdalNodata).map_err(tiff_err)? {
        None => None,
        Some(v) => {
            let s = v.into_string().map_err(tiff_err)?;
            let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
            Some(s.parse::<f64>().map_err(|_| bad(path, format!("GDAL_NODATA is \"{s}\", not a number")))?)
        }
    };

    let spp = dec.find_tag_unsigned::<u16>(Tag::SamplesPerPixel).map_err(tiff_err)?.unwrap_or(1) as usize;
    let img = dec.read_image().map_err(|e| match e {
        tiff::TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => bad(path, "truncated: the pixel data ends early"),
        e => bad(path, format!("cannot decode the pixels ({e})")),
    })?;
    let samples = match want {
        Want::Elevation => {
            if spp != 1 {
                return Err(bad(path, format!("{spp} samples per pixel; elevation needs 1")));
            }
            let v: Vec<f64> = match img {
                DecodingResult::I16(v) => v.into_iter().map(f64::from).collect(),
                DecodingResult::U16(v) => v.into_iter().map(f64::from).collect(),
                DecodingResult::I32(v) => v.into_iter().map(f64::from).collect(),
                DecodingResult::F32(v) => v.into_iter().map(f64::from).collect(),
                DecodingResult::F64(v) => v,
                other => {
                    return Err(bad(
                        path,
                        format!(
                            "unsupported sample format {} (elevation needs int16, uint16, int32, float32 or float64)",
                            sample_format_name(&other)
                        ),
                    ))
                }
            };
            Samples::Gray(v)
        }
        Want::Rgb => {
            let DecodingResult::U8(v) = img else {
                return Err(bad(path, format!("unsupported sample format {} (an orthophoto needs uint8)", sample_format_name(&img))));
            };
            match spp {
                3 => Samples::Rgb8(v),
                4 => Samples::Rgb8(v.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect()),
                n => return Err(bad(path, format!("{n} samples per pixel; an orthophoto needs RGB (3) or RGBA (4)"))),
            }
        }
    };
    let expect = width * height * if want == Want::Rgb { 3 } else { 1 };
    let got = match &samples {
        Samples::Gray(v) => v.len(),
        Samples::Rgb8(v) => v.len(),
    };
    if got != expect {
        return Err(bad(path, format!("decoded {got} samples for a {width}x{height} image")));
    }
    Ok(GeoRaster { width, height, samples, crs, first_centre, scale: DVec2::new(scale[0], scale[1]), nodata })
}
