//! `trompe import`: real data into a scene file. A GeoTIFF elevation model,
//! an optional OpenStreetMap extract and an optional orthophoto are read,
//! re-projected into one WGS84 UTM zone, and become a [`SceneSource`] that
//! `SceneSource::write` stores for `trompe serve --scene` to load.
//!
//! ```no_run
//! use trompe_import::{import, Inputs, NoProgress};
//! let inputs = Inputs { elevation: "dem.tif".into(), osm: Some("campus.osm.pbf".into()), ..Default::default() };
//! let imported = import(&inputs, &NoProgress).unwrap();
//! imported.source.write("campus.trompe".as_ref()).unwrap();
//! ```

pub mod crs;
pub mod features;
pub mod geotiff;
pub mod osm;
pub mod projection;
pub mod resample;

use crs::RasterCrs;
use glam::{DVec2, DVec3};
use projection::{Crs, Utm};
use std::path::{Path, PathBuf};
use trompe_core::scene::file::SceneFileError;
use trompe_core::scene::source::{Elevation, Orthophoto, SceneSource};

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    /// The I/O error's message is part of this one's, so it is not
    /// chained as a source (which would print it twice).
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
    /// A GeoTIFF that cannot be read, placed or used.
    #[error("{path}: {reason}")]
    Raster { path: PathBuf, reason: String },
    #[error("{path}: not an OSM PBF file ({reason})")]
    Pbf { path: PathBuf, reason: String },
    #[error("{path}: not a readable OSM XML file ({reason})")]
    Xml { path: PathBuf, reason: String },
    #[error("{path}: way {way} references node {node}, which the file does not hold (--strict refuses such extracts; without it such features are skipped)")]
    MissingNode { path: PathBuf, way: i64, node: i64 },
    #[error("{path}: relation {relation} references way {way}, which the file does not hold (--strict refuses such extracts; without it such features are skipped)")]
    MissingWay { path: PathBuf, relation: i64, way: i64 },
    #[error("{path}: {element} has {key}={value:?}, which is not a number (--strict refuses such tags; without it they are ignored)")]
    BadTag { path: PathBuf, element: String, key: String, value: String },
    #[error("{path}: the file is empty (0 bytes)")]
    Empty { path: PathBuf },
    #[error("{path}: the extract holds no nodes")]
    NoNodes { path: PathBuf },
    #[error("{osm} ({osm_extent}) does not overlap {elevation} ({elevation_extent}): no node of the extract lies on the elevation model")]
    NoOverlap { osm: PathBuf, osm_extent: String, elevation: PathBuf, elevation_extent: String },
    /// The scene written would not load; nothing was written.
    #[error("{path}: the imported scene would not load ({reason}); nothing was written")]
    Unloadable { path: PathBuf, reason: String },
    #[error(transparent)]
    Write(#[from] SceneFileError),
}

/// Progress of the long steps, for a progress bar. Called from worker
/// threads too, hence `Sync`.
pub trait Progress: Sync {
    /// A step starts; `total` units if known.
    fn begin(&self, step: &str, total: Option<u64>);
    fn advance(&self, units: u64);
    fn end(&self);
}

pub struct NoProgress;

impl Progress for NoProgress {
    fn begin(&self, _: &str, _: Option<u64>) {}
    fn advance(&self, _: u64) {}
    fn end(&self) {}
}

#[derive(Clone, Debug, Default)]
pub struct Inputs {
    pub elevation: PathBuf,
    pub osm: Option<PathBuf>,
    pub orthophoto: Option<PathBuf>,
    /// Scene name; defaults to the OSM (else elevation) file's stem.
    pub name: Option<String>,
    /// Refuse extracts with features whose nodes or member ways the file
    /// does not hold, and tags that are not numbers, instead of skipping
    /// them (counted in [`Imported::skipped`]).
    pub strict: bool,
    /// Fill elevation samples that are not plausible heights (outside
    /// [`resample::PLAUSIBLE_HEIGHTS_M`], or infinite) from their
    /// neighbours instead of refusing the file.
    pub fill_bad_heights: bool,
    /// The orthophoto's red, green and blue bands (numbered from 1), for
    /// imagery that is not RGB or RGBA (such as 6-band multispectral).
    pub bands: Option<[usize; 3]>,
}

impl Inputs {
    /// The scene's name: [`Inputs::name`], else the OSM (else elevation)
    /// file's name up to its first dot.
    pub fn scene_name(&self) -> String {
        self.name.clone().unwrap_or_else(|| stem(self.osm.as_ref().unwrap_or(&self.elevation)))
    }
}

/// What an import left out or ignored, counted by reason, with a line
/// naming each.
#[derive(Debug, Default)]
pub struct Skipped {
    pub counts: std::collections::BTreeMap<&'static str, usize>,
    pub details: Vec<String>,
}

impl Skipped {
    pub fn add(&mut self, reason: &'static str, detail: String) {
        *self.counts.entry(reason).or_default() += 1;
        self.details.push(detail);
    }

    pub fn count(&self, reason: &str) -> usize {
        self.counts.get(reason).copied().unwrap_or(0)
    }

    pub fn total(&self) -> usize {
        self.counts.values().sum()
    }

    /// One line: "3 skipped (reason: 2, other reason: 1)", or `None` if
    /// nothing was.
    pub fn summary(&self) -> Option<String> {
        let parts: Vec<String> = self.counts.iter().map(|(reason, n)| format!("{reason}: {n}")).collect();
        (!parts.is_empty()).then(|| format!("{} skipped ({})", self.total(), parts.join(", ")))
    }
}

#[derive(Debug)]
pub struct Imported {
    pub source: SceneSource,
    /// The elevation model's coordinate system.
    pub elevation_crs: RasterCrs,
    /// Whether the elevation had to be resampled (geographic, other zone,
    /// or non-square pixels).
    pub resampled: bool,
    /// Elevation samples that were nodata (or NaN) and were filled.
    pub filled: usize,
    /// Elevation samples that were not plausible heights and were filled
    /// ([`Inputs::fill_bad_heights`]).
    pub bad_filled: usize,
    /// OSM features and tags left out, by reason ([`features::reason`]).
    pub skipped: Skipped,
}

impl Imported {
    /// The UTM zone as "16N".
    pub fn zone(&self) -> String {
        match Crs::from_epsg(self.source.epsg) {
            Some(Crs::Utm { zone, north }) => format!("{zone}{}", if north { 'N' } else { 'S' }),
            _ => "?".into(),
        }
    }
}

fn stem(p: &Path) -> String {
    let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    name.split('.').next().unwrap_or("scene").to_owned()
}

/// Reads and re-projects everything; nothing is written.
pub fn import(inputs: &Inputs, progress: &dyn Progress) -> Result<Imported, ImportError> {
    let dem_path = &inputs.elevation;
    progress.begin("reading elevation", None);
    let dem = geotiff::read(dem_path, geotiff::Want::Elevation)?;
    progress.end();
    // The scene's zone: the elevation's own if it is WGS84 UTM (so it is
    // used sample for sample), else the zone of its centre.
    let c = dem.model((dem.width as f64 - 1.0) / 2.0, (dem.height as f64 - 1.0) / 2.0);
    let utm = match &dem.crs {
        RasterCrs::Known(Crs::Utm { zone, north }) => Utm::new(*zone, *north),
        RasterCrs::Known(Crs::Geographic) => Utm::for_point(c.x, c.y),
        RasterCrs::Proj(p) => {
            let to_ll = crs::ProjTransform::new(p, "EPSG:4326").map_err(|reason| ImportError::Raster { path: dem_path.clone(), reason })?;
            let ll = to_ll.to_target(c).ok_or_else(|| ImportError::Raster {
                path: dem_path.clone(),
                reason: format!("its centre {c} cannot be transformed from {} to latitude and longitude", p.name),
            })?;
            Utm::for_point(ll.x, ll.y)
        }
    };
    let elevation_crs = dem.crs.clone();
    let e = resample::elevation(dem_path, dem, &utm, inputs.fill_bad_heights, progress)?;
    let g = &e.grid;
    let centre = (g.min + g.max()) / 2.0;
    let low = g.values.iter().copied().fold(f64::INFINITY, f64::min);
    let origin = DVec3::new(centre.x.round(), centre.y.round(), low.floor());
    let o2 = origin.truncate();
    let ll = utm.inverse(o2).ok_or_else(|| ImportError::Raster {
        path: dem_path.clone(),
        reason: "its centre cannot be projected back to latitude and longitude".into(),
    })?;
    let elevation = Elevation {
        min: g.min - o2,
        spacing: g.spacing,
        nx: g.nx,
        ny: g.ny,
        heights: g.values.iter().map(|&h| (h - origin.z) as f32).collect(),
    };
    let (lo, hi) = (g.min, g.max());

    let mut source = SceneSource {
        name: inputs.scene_name(),
        origin,
        epsg: utm.epsg(),
        latitude_deg: ll.y,
        longitude_deg: ll.x,
        elevation,
        buildings: Vec::new(),
        trees: Vec::new(),
        ground: Vec::new(),
        ways: Vec::new(),
        orthophoto: None,
    };
    let mut skipped = Skipped::default();
    if let Some(osm_path) = &inputs.osm {
        let data = osm::read(osm_path, progress)?;
        let project = |lon: f64, lat: f64| utm.forward(lon, lat).map(|p| p - o2);
        let (lo, hi) = (lo - o2, hi - o2);
        let inside = |p: DVec2| p.cmpge(lo).all() && p.cmple(hi).all();
        if !data.nodes.values().any(|&(lon, lat)| project(lon, lat).is_some_and(inside)) {
            return Err(no_overlap(inputs, &data, &utm, (lo + o2, hi + o2)));
        }
        progress.begin("building features", None);
        let f = features::extract(osm_path, &data, inputs.strict, &project, (lo, hi))?;
        progress.end();
        source.buildings = f.buildings;
        source.trees = f.trees;
        source.ground = f.ground;
        source.ways = f.ways;
        skipped = f.skipped;
    }

    if let Some(photo_path) = &inputs.orthophoto {
        progress.begin("reading orthophoto", None);
        let r = geotiff::read(photo_path, geotiff::Want::Rgb { bands: inputs.bands })?;
        progress.end();
        let (grid, _) = resample::orthophoto(photo_path, r, &utm, (lo, hi), progress)?;
        let half = grid.spacing / 2.0;
        source.orthophoto = Some(Orthophoto {
            min_x: grid.min.x - half - o2.x,
            max_y: grid.min.y + half - o2.y,
            pixel_size: grid.spacing,
            width: grid.nx,
            height: grid.ny,
            rgb: grid.values.iter().flatten().copied().collect(),
        });
    }
    Ok(Imported { source, elevation_crs, resampled: e.resampled, filled: e.filled, bad_filled: e.bad_filled, skipped })
}

/// "lon a to b, lat c to d" of (longitude, latitude) points.
fn extent(points: impl Iterator<Item = (f64, f64)>) -> String {
    let (mut lo, mut hi) = (DVec2::INFINITY, DVec2::NEG_INFINITY);
    for (lon, lat) in points {
        lo = lo.min(DVec2::new(lon, lat));
        hi = hi.max(DVec2::new(lon, lat));
    }
    format!("lon {:.5} to {:.5}, lat {:.5} to {:.5}", lo.x, hi.x, lo.y, hi.y)
}

/// The refusal of an extract none of whose nodes lies on the elevation
/// model [`lo`, `hi`] (UTM metres), with both extents in degrees.
fn no_overlap(inputs: &Inputs, data: &osm::OsmData, utm: &Utm, (lo, hi): (DVec2, DVec2)) -> ImportError {
    let corners = [lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)];
    let dem = corners.iter().filter_map(|&c| utm.inverse(c)).map(|p| (p.x, p.y));
    ImportError::NoOverlap {
        osm: inputs.osm.clone().unwrap_or_default(),
        osm_extent: extent(data.nodes.values().copied()),
        elevation: inputs.elevation.clone(),
        elevation_extent: extent(dem),
    }
}

/// [`import`], then the scene file written whole or not at all.
pub fn import_to_file(inputs: &Inputs, out: &Path, progress: &dyn Progress) -> Result<Imported, ImportError> {
    let imported = import(inputs, progress)?;
    progress.begin("writing and checking the scene file", None);
    imported.source.write_checked(out, |written| check_loads(written, out))?;
    progress.end();
    Ok(imported)
}

/// Reads the scene file at `written` back and builds it as `trompe render`
/// and `trompe serve` do (with a small sky map, the one part of the build
/// that cannot fail on the file), so an import never leaves a scene that
/// they refuse. `out` is where it is going, for the message.
fn check_loads(written: &Path, out: &Path) -> Result<(), ImportError> {
    use trompe_core::scene::build::{from_source, BuildParams};
    use trompe_core::sky::{MapSettings, SkyConditions};
    let back = SceneSource::read(written)?;
    let sky = SkyConditions { map: MapSettings { width: 16, height: 8, ..MapSettings::default() }, ..SkyConditions::default() };
    from_source(&back, &BuildParams { sky, ..BuildParams::default() })
        .map(drop)
        .map_err(|e| ImportError::Unloadable { path: out.to_owned(), reason: e.to_string() })
}
