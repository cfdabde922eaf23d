//! GeoTIFF rasters for the importer: the elevation model and the
//! orthophoto. The `tiff` crate decodes the pixels; this module reads the
//! GeoTIFF keys that place them (ModelTiepoint, ModelPixelScale,
//! GeographicType / ProjectedCSType, RasterType, GDAL's nodata tag).

use super::crs::{self, GeoKeys, RasterCrs};
use super::ImportError;
use glam::DVec2;
use std::path::Path;
use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

const RASTER_PIXEL_IS_POINT: u16 = 2;
/// GeoDoubleParams and GeoAsciiParams, which user-defined keys point into.
const GEO_DOUBLE_PARAMS: u16 = 34736;
const GEO_ASCII_PARAMS: u16 = 34737;

#[derive(Debug)]
pub enum Samples {
    /// One sample per pixel, row-major from the top row.
    Gray(Vec<f64>),
    /// Three 8-bit samples per pixel (an alpha channel, if any, dropped;
    /// or the three bands [`Want::Rgb`] chose).
    Rgb8(Vec<u8>),
}

/// A decoded raster and where it lies.
#[derive(Debug)]
pub struct GeoRaster {
    pub width: usize,
    pub height: usize,
    pub samples: Samples,
    pub crs: RasterCrs,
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
    /// RGB imagery: RGB or RGBA, or with `bands` (1-based indices of the
    /// red, green and blue bands) any number of bands.
    Rgb {
        bands: Option<[usize; 3]>,
    },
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

    let dir = dec
        .find_tag(Tag::GeoKeyDirectoryTag)
        .map_err(tiff_err)?
        .ok_or_else(|| bad(path, "no GeoKeyDirectory tag: the coordinate system is unknown"))?
        .into_u16_vec()
        .map_err(tiff_err)?;
    let doubles = match dec.find_tag(Tag::Unknown(GEO_DOUBLE_PARAMS)).map_err(tiff_err)? {
        Some(v) => v.into_f64_vec().map_err(tiff_err)?,
        None => Vec::new(),
    };
    let ascii = match dec.find_tag(Tag::Unknown(GEO_ASCII_PARAMS)).map_err(tiff_err)? {
        Some(v) => v.into_string().map_err(tiff_err)?,
        None => String::new(),
    };
    let keys = GeoKeys::parse(&dir, &doubles, &ascii).map_err(|r| bad(path, r))?;
    let crs = crs::from_keys(&keys).map_err(|r| bad(path, r))?;
    // Raster space puts pixel (0, 0)'s corner at (0, 0) for PixelIsArea
    // (the default), its centre at (0, 0) for PixelIsPoint.
    let centre_offset = if keys.short(crs::key::GT_RASTER_TYPE) == Some(RASTER_PIXEL_IS_POINT) { 0.0 } else { 0.5 };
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
        Want::Rgb { bands } => {
            let DecodingResult::U8(v) = img else {
                return Err(bad(path, format!("unsupported sample format {} (an orthophoto needs uint8)", sample_format_name(&img))));
            };
            Samples::Rgb8(pick_bands(path, v, spp, bands)?)
        }
    };
    let expect = width * height * if matches!(want, Want::Rgb { .. }) { 3 } else { 1 };
    let got = match &samples {
        Samples::Gray(v) => v.len(),
        Samples::Rgb8(v) => v.len(),
    };
    if got != expect {
        return Err(bad(path, format!("decoded {got} samples for a {width}x{height} image")));
    }
    Ok(GeoRaster { width, height, samples, crs, first_centre, scale: DVec2::new(scale[0], scale[1]), nodata })
}

/// The red, green and blue samples of interleaved `spp`-band pixels: the
/// 1-based `bands` if given, else the first three of RGB or RGBA.
fn pick_bands(path: &Path, v: Vec<u8>, spp: usize, bands: Option<[usize; 3]>) -> Result<Vec<u8>, ImportError> {
    let Some(bands) = bands else {
        return match spp {
            3 => Ok(v),
            4 => Ok(v.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect()),
            n => Err(bad(
                path,
                format!(
                    "{n} samples per pixel; an orthophoto needs RGB (3) or RGBA (4), or --bands R,G,B to say which of its {n} bands \
                     (numbered from 1) are red, green and blue"
                ),
            )),
        };
    };
    if let Some(&b) = bands.iter().find(|&&b| b == 0 || b > spp) {
        return Err(bad(path, format!("--bands names band {b}, but the image has bands 1 to {spp}")));
    }
    let [r, g, b] = bands.map(|b| b - 1);
    Ok(v.chunks_exact(spp).flat_map(|p| [p[r], p[g], p[b]]).collect())
}
