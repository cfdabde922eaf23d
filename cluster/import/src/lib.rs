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

pub mod features;
pub mod geotiff;
pub mod osm;
pub mod projection;
pub mod resample;

use glam::{DVec2, DVec3};
use projection::{Crs, Utm};
use std::path::{Path, PathBuf};
use trompe_core::scene::file::SceneFileError;
use trompe_core::scene::source::{Elevation, Orthophoto, SceneSource};

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// A GeoTIFF that cannot be read, placed or used.
    #[error("{path}: {reason}")]
    Raster { path: PathBuf, reason: String },
    #[error("{path}: not an OSM PBF file ({reason})")]
    Pbf { path: PathBuf, reason: String },
    #[error("{path}: not a readable OSM XML file ({reason})")]
    Xml { path: PathBuf, reason: String },
    #[error("{path}: way {way} references node {node}, which the file does not hold (use --lenient to skip such features)")]
    MissingNode { path: PathBuf, way: i64, node: i64 },
    #[error("{path}: relation {relation} references way {way}, which the file does not hold (use --lenient to skip such features)")]
    MissingWay { path: PathBuf, relation: i64, way: i64 },
    #[error("{path}: {element} has {key}={value:?}, which is not a number (use --lenient to ignore such tags)")]
    BadTag { path: PathBuf, element: String, key: String, value: String },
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
    /// Skip features with missing nodes and ignore unreadable tags (with a
    /// warning each) instead of failing.
    pub lenient: bool,
}

#[derive(Debug)]
pub struct Imported {
    pub source: SceneSource,
    /// The elevation model's coordinate system.
    pub elevation_crs: Crs,
    /// Whether the elevation had to be resampled (geographic, other zone,
    /// or non-square pixels).
    pub resampled: bool,
    /// Elevation samples that were nodata and were filled.
    pub filled: usize,
    /// OSM features left out because they lie off the elevation model.
    pub outside: usize,
    pub warnings: Vec<String>,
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
    // The scene's zone: the elevation's own if it is UTM (so it is used
    // sample for sample), else the zone of its centre.
    let utm = match dem.crs {
        Crs::Utm { zone, north } => Utm::new(zone, north),
        Crs::Geographic => {
            let c = dem.model((dem.width as f64 - 1.0) / 2.0, (dem.height as f64 - 1.0) / 2.0);
            Utm::for_point(c.x, c.y)
        }
    };
    let elevation_crs = dem.crs;
    let e = resample::elevation(dem_path, dem, &utm, progress)?;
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
        name: inputs.name.clone().unwrap_or_else(|| stem(inputs.osm.as_ref().unwrap_or(dem_path))),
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
    let (mut outside, mut warnings) = (0, Vec::new());

    if let Some(osm_path) = &inputs.osm {
        let data = osm::read(osm_path, progress)?;
        progress.begin("building features", None);
        let project = |lon: f64, lat: f64| utm.forward(lon, lat).map(|p| p - o2);
        let inside = |p: DVec2| {
            let a = p + o2;
            a.x >= lo.x && a.x <= hi.x && a.y >= lo.y && a.y <= hi.y
        };
        let f = features::extract(osm_path, &data, inputs.lenient, &project, &inside)?;
        progress.end();
        source.buildings = f.buildings;
        source.trees = f.trees;
        source.ground = f.ground;
        source.ways = f.ways;
        outside = f.outside;
        warnings = f.warnings;
    }

    if let Some(photo_path) = &inputs.orthophoto {
        progress.begin("reading orthophoto", None);
        let r = geotiff::read(photo_path, geotiff::Want::Rgb)?;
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
    Ok(Imported { source, elevation_crs, resampled: e.resampled, filled: e.filled, outside, warnings })
}

/// [`import`], then the scene file written whole or not at all.
pub fn import_to_file(inputs: &Inputs, out: &Path, progress: &dyn Progress) -> Result<Imported, ImportError> {
    let imported = import(inputs, progress)?;
    progress.begin("writing the scene file", None);
    imported.source.write(out)?;
    progress.end();
    Ok(imported)
}
