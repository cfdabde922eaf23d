//! What a scene is made from, before it is built: an elevation grid and the
//! map features standing on it, in projected metres. The synthetic campus
//! generator and the real-data importer (`trompe import`) both produce a
//! [`SceneSource`]; the scene builder turns one into a renderable
//! [`super::Scene`] (terrain tiles, buildings with one node per wall, trees,
//! classified ground).
//!
//! Coordinates here are relative to `origin` (metres east, north, up), so
//! that float32 geometry built from them keeps millimetres even when the
//! origin sits at UTM magnitudes.

use glam::{DVec2, DVec3};

/// A regular elevation grid: height of sample (i, j) is
/// `heights[j * nx + i]`, at `min + (i, j) * spacing`, relative to the origin.
#[derive(Clone, Debug, PartialEq)]
pub struct Elevation {
    pub min: DVec2,
    pub spacing: f64,
    pub nx: usize,
    pub ny: usize,
    pub heights: Vec<f32>,
}

/// A closed polygon, counter-clockwise, without the repeated first point.
pub type Polygon = Vec<DVec2>;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RoofShape {
    Flat,
    /// Hipped (four slopes up to a ridge); footprints that are not close to
    /// rectangles fall back to flat.
    Hipped,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Building {
    pub name: String,
    pub footprint: Polygon,
    /// Wall height above the footprint's lowest ground, in metres.
    pub height: f64,
    pub roof: RoofShape,
}

/// Tree species the generator knows; an importer maps what it can and uses
/// `Broadleaf` otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Species {
    Broadleaf,
    Conifer,
    Columnar,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Tree {
    /// Base of the trunk (z is ignored: trees stand on the terrain).
    pub position: DVec2,
    pub species: Species,
    /// Overall height in metres.
    pub height: f64,
    /// Everything else about its shape follows from this seed.
    pub seed: u64,
}

/// What the ground is, for its albedo.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum GroundClass {
    Grass,
    Sidewalk,
    Road,
    Parking,
    /// Under a building.
    Footprint,
}

#[derive(Clone, Debug, PartialEq)]
pub struct GroundArea {
    pub class: GroundClass,
    pub polygon: Polygon,
}

/// A linear feature (street, path) of a given width, painted onto the
/// ground as `class`.
#[derive(Clone, Debug, PartialEq)]
pub struct Way {
    pub class: GroundClass,
    pub points: Vec<DVec2>,
    pub width: f64,
}

/// An RGB image draped over the ground (an orthophoto), display-encoded
/// sRGB, rows north to south.
#[derive(Clone, Debug, PartialEq)]
pub struct Orthophoto {
    /// North-west corner of the north-west pixel.
    pub min_x: f64,
    pub max_y: f64,
    pub pixel_size: f64,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SceneSource {
    pub name: String,
    /// Absolute position of the origin in the projected system.
    pub origin: DVec3,
    /// EPSG code of the projected system (e.g. 32616 for UTM 16N), or 0
    /// for a synthetic scene.
    pub epsg: u32,
    /// Latitude and longitude of the origin in degrees (for the sun).
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub elevation: Elevation,
    pub buildings: Vec<Building>,
    pub trees: Vec<Tree>,
    /// Areas, later entries painted over earlier ones.
    pub ground: Vec<GroundArea>,
    pub ways: Vec<Way>,
    pub orthophoto: Option<Orthophoto>,
}
