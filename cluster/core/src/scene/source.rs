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
    /// Courtyards: inner rings, each inside the footprint (any winding).
    pub holes: Vec<Polygon>,
    /// Wall height above the footprint's lowest ground, in metres.
    pub height: f64,
    /// Height of the walls' foot above that ground (OSM `min_height`): 0
    /// for a building standing on the ground (its walls then reach into a
    /// foundation), more for a part floating over others or over a passage.
    pub min_height: f64,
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
    /// Open water (lakes, rivers, bays, reservoirs): level, dark, and
    /// reflecting the sky as window glass does.
    Water,
}

#[derive(Clone, Debug, PartialEq)]
pub struct GroundArea {
    pub class: GroundClass,
    pub polygon: Polygon,
    /// Inner rings the area leaves out (any winding).
    pub holes: Vec<Polygon>,
}

/// How a way's ground ends at one of its end points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum WayEnd {
    /// A half disc of the way's width: where it joins another way, so that
    /// the two cover their corner.
    #[default]
    Round,
    /// Cut square across the centreline at the end point.
    Flat,
    /// Cut square half the width past the end point.
    Square,
}

/// A linear feature (street, path) of a given width, painted onto the
/// ground as `class`: the polygon of its width along the centreline
/// (rounded at its inner corners), ended as `ends` say at its first and
/// last points.
#[derive(Clone, Debug, PartialEq)]
pub struct Way {
    pub class: GroundClass,
    pub points: Vec<DVec2>,
    pub width: f64,
    pub ends: [WayEnd; 2],
}

impl Way {
    /// A way of `width` along `points`, round at both ends.
    pub fn new(class: GroundClass, points: Vec<DVec2>, width: f64) -> Way {
        Way { class, points, width, ends: [WayEnd::Round; 2] }
    }
}

/// An RGB image draped over the ground (an orthophoto), display-encoded
/// sRGB, rows north to south.
#[derive(Clone, Debug, PartialEq)]
pub struct Orthophoto {
    /// North-west corner of the north-west pixel (relative to the origin).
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

impl Orthophoto {
    /// Bilinear sRGB colour (0..1) at (x, y), or `None` outside the photo.
    pub fn sample(&self, x: f64, y: f64) -> Option<[f32; 3]> {
        let fx = (x - self.min_x) / self.pixel_size - 0.5;
        let fy = (self.max_y - y) / self.pixel_size - 0.5;
        if !(fx >= -0.5 && fy >= -0.5 && fx <= self.width as f64 - 0.5 && fy <= self.height as f64 - 0.5)
            || self.width == 0
            || self.height == 0
        {
            return None;
        }
        let (fx, fy) = (fx.clamp(0.0, (self.width - 1) as f64), fy.clamp(0.0, (self.height - 1) as f64));
        let (i, j) = ((fx as usize).min(self.width.saturating_sub(2)), (fy as usize).min(self.height.saturating_sub(2)));
        let (tx, ty) = ((fx - i as f64) as f32, (fy - j as f64) as f32);
        let px =
            |i: usize, j: usize, c: usize| self.rgb[(j.min(self.height - 1) * self.width + i.min(self.width - 1)) * 3 + c] as f32 / 255.0;
        Some([0, 1, 2].map(|c| {
            let top = px(i, j, c) * (1.0 - tx) + px(i + 1, j, c) * tx;
            let bottom = px(i, j + 1, c) * (1.0 - tx) + px(i + 1, j + 1, c) * tx;
            top * (1.0 - ty) + bottom * ty
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_orthophoto_samples_bilinearly_inside_and_nothing_outside() {
        // 2x1 pixels of 10 m: black to the west, white to the east.
        let o = Orthophoto { min_x: 0.0, max_y: 10.0, pixel_size: 10.0, width: 2, height: 1, rgb: vec![0, 0, 0, 255, 255, 255] };
        assert_eq!(o.sample(5.0, 5.0), Some([0.0; 3]));
        assert_eq!(o.sample(15.0, 5.0), Some([1.0; 3]));
        let mid = o.sample(10.0, 5.0).unwrap();
        assert!((mid[0] - 0.5).abs() < 1e-6);
        assert_eq!(o.sample(-1.0, 5.0), None);
        assert_eq!(o.sample(5.0, 11.0), None);
    }
}
