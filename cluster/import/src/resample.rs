//! Puts GeoTIFF rasters onto the scene's regular UTM grid: the elevation
//! model (nodata filled, resampled when it is geographic or in another
//! zone) and the orthophoto. A raster already in the scene's zone with
//! square pixels is taken as it is, sample for sample.

use super::crs::{ProjCrs, ProjTransform, RasterCrs};
use super::geotiff::{GeoRaster, Samples};
use super::projection::{Crs, Utm};
use super::{ImportError, Progress};
use glam::DVec2;
use rayon::prelude::*;
use std::path::Path;

/// A regular grid in absolute UTM metres; rows run south to north.
#[derive(Debug)]
pub struct UtmGrid<T> {
    /// Centre of the south-west sample.
    pub min: DVec2,
    pub spacing: f64,
    pub nx: usize,
    pub ny: usize,
    pub values: Vec<T>,
}

impl<T> UtmGrid<T> {
    pub fn max(&self) -> DVec2 {
        self.min + DVec2::new((self.nx - 1) as f64, (self.ny - 1) as f64) * self.spacing
    }
}

/// How points of the scene's zone map to a raster's model coordinates.
/// Shared between threads; each makes its [`Mapper`] to transform.
pub struct ToSource<'a> {
    target: &'a Utm,
    source: Source,
}

#[allow(clippy::large_enum_variant)] // One per raster.
enum Source {
    SameZone,
    Geographic,
    OtherZone(Utm),
    /// Any other system, by PROJ.
    Proj(ProjCrs),
}

/// One thread's transformation between the scene's zone and a raster.
pub struct Mapper<'a> {
    map: &'a ToSource<'a>,
    proj: Option<ProjTransform>,
}

impl<'a> ToSource<'a> {
    pub fn new(target: &'a Utm, crs: &RasterCrs) -> ToSource<'a> {
        let source = match crs {
            RasterCrs::Known(Crs::Geographic) => Source::Geographic,
            RasterCrs::Known(c) if *c == target.crs() => Source::SameZone,
            RasterCrs::Known(Crs::Utm { zone, north }) => Source::OtherZone(Utm::new(*zone, *north)),
            RasterCrs::Proj(p) => Source::Proj(p.clone()),
        };
        ToSource { target, source }
    }

    pub fn is_identity(&self) -> bool {
        matches!(self.source, Source::SameZone)
    }

    /// A transformation for this thread; PROJ's is made here, and fails
    /// if PROJ has none between the two systems.
    pub fn mapper(&self) -> Result<Mapper<'_>, String> {
        let proj = match &self.source {
            Source::Proj(p) => Some(ProjTransform::new(p, &format!("EPSG:{}", self.target.epsg()))?),
            _ => None,
        };
        Ok(Mapper { map: self, proj })
    }
}

impl Mapper<'_> {
    /// Scene-zone metres to the raster's model coordinates.
    pub fn to_source(&self, p: DVec2) -> Option<DVec2> {
        if let Some(t) = &self.proj {
            return t.to_source(p);
        }
        match &self.map.source {
            Source::SameZone => Some(p),
            Source::Geographic => self.map.target.inverse(p),
            Source::OtherZone(z) => {
                let ll = self.map.target.inverse(p)?;
                z.forward(ll.x, ll.y)
            }
            Source::Proj(_) => None,
        }
    }

    /// The raster's model coordinates to scene-zone metres.
    pub fn to_target(&self, q: DVec2) -> Option<DVec2> {
        if let Some(t) = &self.proj {
            return t.to_target(q);
        }
        match &self.map.source {
            Source::SameZone => Some(q),
            Source::Geographic => self.map.target.forward(q.x, q.y),
            Source::OtherZone(z) => {
                let ll = z.inverse(q)?;
                self.map.target.forward(ll.x, ll.y)
            }
            Source::Proj(_) => None,
        }
    }
}

/// This thread's [`Mapper`], or the raster's error naming why PROJ has
/// no transformation.
fn mapper<'a>(path: &Path, map: &'a ToSource<'a>) -> Result<Mapper<'a>, ImportError> {
    map.mapper().map_err(|reason| ImportError::Raster { path: path.to_owned(), reason })
}

/// The largest axis-aligned box in scene-zone metres that lies inside the
/// raster's sample centres, and the raster's pixel size there in metres.
/// The edges are walked pixel by pixel (a geographic raster's footprint is
/// not a rectangle in UTM).
fn inner_box(path: &Path, r: &GeoRaster, map: &Mapper) -> Result<(DVec2, DVec2, f64), ImportError> {
    let (w, h) = ((r.width - 1) as f64, (r.height - 1) as f64);
    let fail = || ImportError::Raster { path: path.to_owned(), reason: "its corners cannot be projected to UTM".into() };
    let at = |c: f64, row: f64| map.to_target(r.model(c, row)).ok_or_else(fail);
    let step = |n: usize| (n / 256).max(1);
    let (mut west, mut east, mut south, mut north) = (f64::MIN, f64::MAX, f64::MIN, f64::MAX);
    for row in (0..r.height).step_by(step(r.height)).chain([r.height - 1]) {
        west = west.max(at(0.0, row as f64)?.x);
        east = east.min(at(w, row as f64)?.x);
    }
    for col in (0..r.width).step_by(step(r.width)).chain([r.width - 1]) {
        north = north.min(at(col as f64, 0.0)?.y);
        south = south.max(at(col as f64, h)?.y);
    }
    let c = (w / 2.0, h / 2.0);
    let o = at(c.0, c.1)?;
    let spacing = (at(c.0 + 1.0, c.1)? - o).length().min((at(c.0, c.1 + 1.0)? - o).length());
    if !(east > west && north > south) {
        return Err(ImportError::Raster { path: path.to_owned(), reason: "its footprint is empty once projected to UTM".into() });
    }
    Ok((DVec2::new(west, south), DVec2::new(east, north), spacing))
}

/// Spacing rounded to a tidy value (centimetres below 1 m, decimetres
/// above), so grids from geographic data have readable sizes.
fn tidy(s: f64) -> f64 {
    let q = if s >= 1.0 { 10.0 } else { 100.0 };
    ((s * q).round() / q).max(1.0 / q)
}

/// A grid of `spacing` aligned to multiples of it, inside [lo, hi].
fn grid_within(lo: DVec2, hi: DVec2, spacing: f64) -> (DVec2, usize, usize) {
    let min = (lo / spacing).ceil() * spacing;
    let max = (hi / spacing).floor() * spacing;
    let n = ((max - min) / spacing).round();
    (min, n.x.max(0.0) as usize + 1, n.y.max(0.0) as usize + 1)
}

/// Heights an elevation model may hold, in metres: the deepest ocean
/// trench to above the highest summit. A sample outside them (such as the
/// -3.4e38 of a corrupt or undeclared float32 nodata) is not a height.
pub const PLAUSIBLE_HEIGHTS_M: std::ops::RangeInclusive<f64> = -12_000.0..=9_000.0;

/// What a sample is: a height, declared nodata (or NaN, the usual float
/// nodata), or a value no terrain has.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Sample {
    Height,
    Nodata,
    Implausible,
}

fn classify(x: f64, nodata: Option<f64>) -> Sample {
    if x.is_nan() || Some(x) == nodata {
        Sample::Nodata
    } else if PLAUSIBLE_HEIGHTS_M.contains(&x) {
        Sample::Height
    } else {
        Sample::Implausible
    }
}

/// Refuses a raster with samples that are not plausible heights, naming
/// the first, unless `fill_bad` (then they count as holes to fill).
/// Returns how many there are.
fn check_heights(path: &Path, v: &[f64], w: usize, nodata: Option<f64>, fill_bad: bool) -> Result<usize, ImportError> {
    let bad = v.iter().filter(|&&x| classify(x, nodata) == Sample::Implausible).count();
    if bad == 0 || fill_bad {
        return Ok(bad);
    }
    let k = v.iter().position(|&x| classify(x, nodata) == Sample::Implausible).expect("one was counted");
    let (lo, hi) = (PLAUSIBLE_HEIGHTS_M.start(), PLAUSIBLE_HEIGHTS_M.end());
    Err(ImportError::Raster {
        path: path.to_owned(),
        reason: format!(
            "{bad} of {} samples are not heights (the first, at column {} row {}, is {:.3e}; heights lie within {lo} to {hi} m): \
             the file is corrupt or its nodata value is not declared (--fill-bad-heights fills them from their neighbours)",
            v.len(),
            k % w,
            k / w,
            v[k]
        ),
    })
}

/// Fills nodata (and implausible) samples from their valid 4-neighbours,
/// ring by ring, so holes take the heights around them.
fn fill_nodata(path: &Path, v: &mut [f64], w: usize, h: usize, nodata: Option<f64>) -> Result<usize, ImportError> {
    let mut valid: Vec<bool> = v.iter().map(|&x| classify(x, nodata) == Sample::Height).collect();
    let missing = valid.iter().filter(|&&b| !b).count();
    if missing == v.len() {
        return Err(ImportError::Raster { path: path.to_owned(), reason: "every sample is nodata or not a height".into() });
    }
    let mut left = missing;
    while left > 0 {
        let mut updates = Vec::new();
        for j in 0..h {
            for i in 0..w {
                let k = j * w + i;
                if valid[k] {
                    continue;
                }
                let (mut sum, mut n) = (0.0, 0);
                for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0 && b >= 0 && (a as usize) < w && (b as usize) < h && valid[b as usize * w + a as usize] {
                        sum += v[b as usize * w + a as usize];
                        n += 1;
                    }
                }
                if n > 0 {
                    updates.push((k, sum / n as f64));
                }
            }
        }
        for &(k, x) in &updates {
            v[k] = x;
            valid[k] = true;
        }
        left -= updates.len();
    }
    Ok(missing)
}

/// Bilinear sample at fractional pixel (c, r) of a w x h, `ch`-channel
/// raster, clamped to its edge (targets lie inside by construction; the
/// clamp only absorbs rounding).
fn bilinear(v: &[f64], w: usize, h: usize, ch: usize, p: DVec2, out: &mut [f64]) {
    let c = p.x.clamp(0.0, (w - 1) as f64);
    let r = p.y.clamp(0.0, (h - 1) as f64);
    let (i, j) = ((c as usize).min(w.saturating_sub(2)), (r as usize).min(h.saturating_sub(2)));
    let (tx, ty) = (c - i as f64, r - j as f64);
    let (i1, j1) = ((i + 1).min(w - 1), (j + 1).min(h - 1));
    for k in 0..ch {
        let s = |a: usize, b: usize| v[(b * w + a) * ch + k];
        out[k] = (s(i, j) * (1.0 - tx) + s(i1, j) * tx) * (1.0 - ty) + (s(i, j1) * (1.0 - tx) + s(i1, j1) * tx) * ty;
    }
}

pub struct ElevationOut {
    pub grid: UtmGrid<f64>,
    /// Nodata samples filled.
    pub filled: usize,
    /// Implausible samples filled (with `fill_bad`).
    pub bad_filled: usize,
    pub resampled: bool,
}

/// The elevation model on the scene's UTM grid. Samples that are not
/// plausible heights refuse the file, or with `fill_bad` are filled like
/// nodata.
pub fn elevation(
    path: &Path,
    mut r: GeoRaster,
    target: &Utm,
    fill_bad: bool,
    progress: &dyn Progress,
) -> Result<ElevationOut, ImportError> {
    let Samples::Gray(mut v) = std::mem::replace(&mut r.samples, Samples::Gray(Vec::new())) else {
        unreachable!("geotiff::read(Want::Elevation) gives gray samples")
    };
    if r.width < 2 || r.height < 2 {
        return Err(ImportError::Raster { path: path.to_owned(), reason: format!("{}x{} samples; need at least 2x2", r.width, r.height) });
    }
    let bad_filled = check_heights(path, &v, r.width, r.nodata, fill_bad)?;
    let filled = fill_nodata(path, &mut v, r.width, r.height, r.nodata)? - bad_filled;
    let map = ToSource::new(target, &r.crs);
    if map.is_identity() && (r.scale.x - r.scale.y).abs() <= 1e-9 * r.scale.x {
        // Same zone, square pixels: flip the rows (TIFF rows run north to
        // south, the grid's south to north) and keep every sample.
        let (w, h) = (r.width, r.height);
        let mut values = Vec::with_capacity(w * h);
        for j in (0..h).rev() {
            values.extend_from_slice(&v[j * w..(j + 1) * w]);
        }
        let min = r.model(0.0, (h - 1) as f64);
        return Ok(ElevationOut { grid: UtmGrid { min, spacing: r.scale.x, nx: w, ny: h, values }, filled, bad_filled, resampled: false });
    }
    let (lo, hi, native) = inner_box(path, &r, &mapper(path, &map)?)?;
    let spacing = tidy(native);
    let (min, nx, ny) = grid_within(lo, hi, spacing);
    if nx < 2 || ny < 2 {
        return Err(ImportError::Raster { path: path.to_owned(), reason: "under 2x2 samples once projected to UTM".into() });
    }
    progress.begin("re-projecting elevation", Some(ny as u64));
    let mut values = vec![0.0; nx * ny];
    values.par_chunks_mut(nx).enumerate().try_for_each_init(
        || map.mapper(),
        |m, (j, row)| {
            let m = m.as_ref().map_err(|reason| ImportError::Raster { path: path.to_owned(), reason: reason.clone() })?;
            let mut out = [0.0];
            for (i, cell) in row.iter_mut().enumerate() {
                let p = min + DVec2::new(i as f64, j as f64) * spacing;
                // Inside the footprint by construction, so the projection is
                // defined; fall back to the nearest edge if rounding says no.
                let q = m.to_source(p).map(|q| r.pixel(q)).unwrap_or(DVec2::ZERO);
                bilinear(&v, r.width, r.height, 1, q, &mut out);
                *cell = out[0];
            }
            progress.advance(1);
            Ok::<(), ImportError>(())
        },
    )?;
    progress.end();
    Ok(ElevationOut { grid: UtmGrid { min, spacing, nx, ny, values }, filled, bad_filled, resampled: true })
}

/// The orthophoto on the scene's UTM grid, cropped to `keep` (the
/// elevation's extent); rows north to south, as `Orthophoto` wants.
pub fn orthophoto(
    path: &Path,
    mut r: GeoRaster,
    target: &Utm,
    keep: (DVec2, DVec2),
    progress: &dyn Progress,
) -> Result<(UtmGrid<[u8; 3]>, bool), ImportError> {
    let Samples::Rgb8(v) = std::mem::replace(&mut r.samples, Samples::Rgb8(Vec::new())) else {
        unreachable!("geotiff::read(Want::Rgb) gives RGB samples")
    };
    let no_overlap = || ImportError::Raster { path: path.to_owned(), reason: "it does not overlap the elevation model".into() };
    let map = ToSource::new(target, &r.crs);
    if map.is_identity() && (r.scale.x - r.scale.y).abs() <= 1e-9 * r.scale.x {
        // Pixel window over the kept box, rows north to south.
        let a = r.pixel(DVec2::new(keep.0.x, keep.1.y));
        let b = r.pixel(DVec2::new(keep.1.x, keep.0.y));
        let c0 = a.x.floor().max(0.0) as usize;
        let r0 = a.y.floor().max(0.0) as usize;
        let c1 = (b.x.ceil() as i64).min(r.width as i64 - 1);
        let r1 = (b.y.ceil() as i64).min(r.height as i64 - 1);
        if c1 < c0 as i64 || r1 < r0 as i64 {
            return Err(no_overlap());
        }
        let (c1, r1) = (c1 as usize, r1 as usize);
        let mut values = Vec::with_capacity((c1 - c0 + 1) * (r1 - r0 + 1));
        for row in r0..=r1 {
            values.extend(v[(row * r.width + c0) * 3..(row * r.width + c1 + 1) * 3].chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        }
        // `min` is the centre of the north-west pixel here.
        let min = r.model(c0 as f64, r0 as f64);
        return Ok((UtmGrid { min, spacing: r.scale.x, nx: c1 - c0 + 1, ny: r1 - r0 + 1, values }, false));
    }
    let (lo, hi, native) = inner_box(path, &r, &mapper(path, &map)?)?;
    let (lo, hi) = (lo.max(keep.0), hi.min(keep.1));
    if !(hi.x > lo.x && hi.y > lo.y) {
        return Err(no_overlap());
    }
    let spacing = tidy(native);
    let (min, nx, ny) = grid_within(lo, hi, spacing);
    let north = min.y + (ny - 1) as f64 * spacing;
    let src: Vec<f64> = v.iter().map(|&b| b as f64).collect();
    progress.begin("re-projecting orthophoto", Some(ny as u64));
    let mut values = vec![[0u8; 3]; nx * ny];
    values.par_chunks_mut(nx).enumerate().try_for_each_init(
        || map.mapper(),
        |m, (j, row)| {
            let m = m.as_ref().map_err(|reason| ImportError::Raster { path: path.to_owned(), reason: reason.clone() })?;
            let mut out = [0.0; 3];
            for (i, cell) in row.iter_mut().enumerate() {
                let p = DVec2::new(min.x + i as f64 * spacing, north - j as f64 * spacing);
                let q = m.to_source(p).map(|q| r.pixel(q)).unwrap_or(DVec2::ZERO);
                bilinear(&src, r.width, r.height, 3, q, &mut out);
                *cell = out.map(|x| x.round().clamp(0.0, 255.0) as u8);
            }
            progress.advance(1);
            Ok::<(), ImportError>(())
        },
    )?;
    progress.end();
    Ok((UtmGrid { min: DVec2::new(min.x, north), spacing, nx, ny, values }, true))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holes_take_the_heights_around_them() {
        let n = -9999.0;
        let mut v = vec![1.0, 1.0, 1.0, 1.0, n, 3.0, 1.0, 3.0, f64::NAN];
        assert_eq!(fill_nodata(Path::new("t.tif"), &mut v, 3, 3, Some(n)).unwrap(), 2);
        assert_eq!(v[4], 2.0); // its four neighbours: 1, 3, 1, 3
        assert_eq!(v[8], 3.0);
        let mut all = vec![n; 4];
        let e = fill_nodata(Path::new("t.tif"), &mut all, 2, 2, Some(n)).unwrap_err().to_string();
        assert_eq!(e, "t.tif: every sample is nodata or not a height");
    }

    #[test]
    fn grids_are_aligned_to_their_spacing() {
        let (min, nx, ny) = grid_within(DVec2::new(10.2, -3.9), DVec2::new(20.0, 4.1), 2.0);
        assert_eq!(min, DVec2::new(12.0, -2.0));
        assert_eq!((nx, ny), (5, 4));
        assert_eq!(tidy(30.87), 30.9);
        assert_eq!(tidy(0.4449), 0.44);
    }
}
