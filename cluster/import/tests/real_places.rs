//! Real extracts as a new user brings them, written here as files: a
//! bounding-box OSM extract (ways whose nodes lie outside it, buildings
//! across the elevation model's edge), a corrupt uncompressed GeoTIFF,
//! empty files and an extract of somewhere else. Every import either
//! writes a scene that loads, or refuses with the file and the reason and
//! writes nothing.

use glam::DVec2;
use std::path::{Path, PathBuf};
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;
use trompe_core::scene::build::{from_source, BuildParams};
use trompe_core::scene::source::{GroundClass, SceneSource};
use trompe_import::{features::reason, import, import_to_file, projection::Utm, Inputs, NoProgress};

/// The elevation model: N x N samples of SPACING metres in UTM zone 16N,
/// its north-west corner at (WEST, NORTH).
const N: usize = 21;
const SPACING: f64 = 10.0;
const WEST: f64 = 396_000.0;
const NORTH: f64 = 4_440_000.0;

/// A float32 GeoTIFF in EPSG:32616 (PixelIsArea), uncompressed, rows
/// north to south.
fn write_dem(path: &Path, heights: &[f32]) {
    let mut tiff = TiffEncoder::new(std::fs::File::create(path).unwrap()).unwrap();
    let mut img = tiff.new_image::<colortype::Gray32Float>(N as u32, N as u32).unwrap();
    let e = img.encoder();
    e.write_tag(Tag::ModelPixelScaleTag, &[SPACING, SPACING, 0.0][..]).unwrap();
    e.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, WEST, NORTH, 0.0][..]).unwrap();
    // Version 1.1.0, three keys: projected, PixelIsArea, EPSG:32616.
    let keys: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32616];
    e.write_tag(Tag::GeoKeyDirectoryTag, &keys[..]).unwrap();
    img.write_data(heights).unwrap();
}

/// Gentle slope from 200 m.
fn slope() -> Vec<f32> {
    (0..N * N).map(|k| 200.0 + 0.1 * (k % N) as f32 + 0.05 * (k / N) as f32).collect()
}

struct Osm {
    utm: Utm,
    body: String,
}

impl Osm {
    fn new() -> Self {
        Osm { utm: Utm::new(16, true), body: String::new() }
    }

    fn node(&mut self, id: i64, x: f64, y: f64) {
        let ll = self.utm.inverse(DVec2::new(x, y)).unwrap();
        self.body += &format!("  <node id=\"{id}\" lat=\"{:.9}\" lon=\"{:.9}\"/>\n", ll.y, ll.x);
    }

    fn way(&mut self, id: i64, refs: &[i64], tags: &[(&str, &str)]) {
        self.body += &format!("  <way id=\"{id}\">\n");
        for r in refs {
            self.body += &format!("    <nd ref=\"{r}\"/>\n");
        }
        for (k, v) in tags {
            self.body += &format!("    <tag k=\"{k}\" v=\"{v}\"/>\n");
        }
        self.body += "  </way>\n";
    }

    /// A closed rectangular way of four new nodes `id * 10 + 1..=4`.
    fn rect(&mut self, id: i64, (x0, y0): (f64, f64), (x1, y1): (f64, f64), tags: &[(&str, &str)]) {
        let n = |k: i64| id * 10 + k;
        for (k, (x, y)) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].into_iter().enumerate() {
            self.node(n(k as i64 + 1), x, y);
        }
        self.way(id, &[n(1), n(2), n(3), n(4), n(1)], tags);
    }

    fn write(&self, path: &Path) {
        std::fs::write(path, format!("<?xml version=\"1.0\"?>\n<osm version=\"0.6\">\n{}</osm>\n", self.body)).unwrap();
    }
}

const BUILDING: &[(&str, &str)] = &[("building", "yes")];

/// A bounding-box extract bigger than the elevation model: one building
/// on it, one across its east edge, one beyond it, a way cut by the
/// extract's box (a node it does not hold) and a multipolygon with a
/// member way it does not hold.
fn city_extract(path: &Path) {
    let mut osm = Osm::new();
    let south = NORTH - 150.0;
    osm.rect(1, (WEST + 50.0, south), (WEST + 80.0, south + 30.0), &[("building", "yes"), ("name", "Hall")]);
    osm.rect(2, (WEST + 190.0, south), (WEST + 230.0, south + 30.0), &[("building", "yes"), ("name", "Across")]);
    osm.rect(3, (WEST + 300.0, south), (WEST + 330.0, south + 30.0), BUILDING);
    osm.node(41, WEST + 100.0, south);
    osm.node(42, WEST + 120.0, south);
    osm.node(43, WEST + 120.0, south + 20.0);
    osm.way(4, &[41, 42, 43, 999, 41], BUILDING);
    osm.body += "  <relation id=\"5\">\n    <member type=\"way\" ref=\"888\" role=\"outer\"/>\n    \
                 <tag k=\"type\" v=\"multipolygon\"/>\n    <tag k=\"building\" v=\"yes\"/>\n  </relation>\n";
    osm.write(path);
}

struct Place {
    dir: tempfile::TempDir,
}

impl Place {
    fn new() -> Self {
        let p = Place { dir: tempfile::tempdir().unwrap() };
        write_dem(&p.path("dem.tif"), &slope());
        p
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn inputs(&self, osm: Option<&str>) -> Inputs {
        Inputs { elevation: self.path("dem.tif"), osm: osm.map(|o| self.path(o)), ..Default::default() }
    }

    /// Imports into `out.trompe`; on success the file must load as
    /// `trompe render` and `trompe serve` load it.
    fn import_to_file(&self, inputs: &Inputs) -> Result<trompe_import::Imported, String> {
        let out = self.path("out.trompe");
        let im = import_to_file(inputs, &out, &NoProgress).map_err(|e| e.to_string())?;
        let back = SceneSource::read(&out).unwrap();
        from_source(&back, &BuildParams::default()).unwrap_or_else(|e| panic!("the imported scene does not load: {e}"));
        Ok(im)
    }

    /// No scene file and no temporary file were left.
    fn wrote_nothing(&self) -> bool {
        std::fs::read_dir(self.dir.path()).unwrap().all(|e| e.unwrap().path().extension().is_none_or(|x| x != "trompe" && x != "partial"))
    }
}

#[test]
fn a_bounding_box_extract_imports_with_its_cut_features_counted() {
    let place = Place::new();
    city_extract(&place.path("city.osm"));
    let im = place.import_to_file(&place.inputs(Some("city.osm"))).unwrap();
    let names: Vec<&str> = im.source.buildings.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["Hall"]);
    let s = &im.skipped;
    assert_eq!(s.count(reason::MISSING_NODES), 1, "{s:?}");
    assert_eq!(s.count(reason::MISSING_WAYS), 1, "{s:?}");
    assert_eq!(s.count(reason::ACROSS_THE_EDGE), 1, "{s:?}");
    assert_eq!(s.count(reason::OFF_THE_ELEVATION), 1, "{s:?}");
    let summary = s.summary().unwrap();
    assert!(summary.starts_with("4 skipped (") && summary.contains("buildings across the elevation model's edge: 1"), "{summary}");
    assert!(s.details.iter().any(|d| d.contains("way 4") && d.contains("node 999")), "{:?}", s.details);
    assert!(s.details.iter().any(|d| d.contains("Across")), "{:?}", s.details);
}

#[test]
fn strict_mode_refuses_a_cut_extract_and_writes_nothing() {
    let place = Place::new();
    city_extract(&place.path("city.osm"));
    let e = place.import_to_file(&Inputs { strict: true, ..place.inputs(Some("city.osm")) }).unwrap_err();
    assert!(e.contains("city.osm: way 4 references node 999, which the file does not hold"), "{e}");
    assert!(place.wrote_nothing());
}

#[test]
fn a_corrupt_uncompressed_geotiff_is_refused_by_name_or_filled_on_request() {
    let place = Place::new();
    // Overwrite three samples' bytes in the file itself: two with the
    // -2.8e38 a damaged float32 reads as, one with infinity.
    let mut heights = slope();
    let marks = [(5, 1111.25f32, -2.8e38f32), (200, 2222.5, -2.8e38), (440, 3333.75, f32::INFINITY)];
    for (k, mark, _) in marks {
        heights[k] = mark;
    }
    write_dem(&place.path("dem.tif"), &heights);
    let mut bytes = std::fs::read(place.path("dem.tif")).unwrap();
    for (_, mark, bad) in marks {
        let at = bytes.windows(4).position(|w| w == mark.to_le_bytes()).unwrap();
        bytes[at..at + 4].copy_from_slice(&bad.to_le_bytes());
    }
    std::fs::write(place.path("dem.tif"), bytes).unwrap();

    let e = place.import_to_file(&place.inputs(None)).unwrap_err();
    assert!(e.contains("dem.tif: 3 of 441 samples are not heights (the first, at column 5 row 0, is -2.800e38"), "{e}");
    assert!(e.contains("--fill-bad-heights"), "{e}");
    assert!(place.wrote_nothing());

    let im = place.import_to_file(&Inputs { fill_bad_heights: true, ..place.inputs(None) }).unwrap();
    assert_eq!((im.bad_filled, im.filled), (3, 0));
    let e = &im.source.elevation;
    assert!(e.heights.iter().all(|h| h.is_finite() && (-1.0..5.0).contains(h)), "{:?}", e.heights);
}

#[test]
fn empty_and_elsewhere_extracts_are_refused_with_names_and_extents() {
    let place = Place::new();
    for name in ["empty.osm", "empty.osm.pbf"] {
        std::fs::write(place.path(name), b"").unwrap();
        let e = place.import_to_file(&place.inputs(Some(name))).unwrap_err();
        assert!(e.ends_with(&format!("{name}: the file is empty (0 bytes)")), "{e}");
    }
    std::fs::write(place.path("bare.osm"), "<?xml version=\"1.0\"?>\n<osm version=\"0.6\"></osm>\n").unwrap();
    let e = place.import_to_file(&place.inputs(Some("bare.osm"))).unwrap_err();
    assert!(e.ends_with("bare.osm: the extract holds no nodes"), "{e}");

    // An extract 20 km east of the elevation model.
    let mut osm = Osm::new();
    osm.rect(1, (WEST + 20_000.0, NORTH - 100.0), (WEST + 20_030.0, NORTH - 70.0), BUILDING);
    osm.write(&place.path("elsewhere.osm"));
    let e = place.import_to_file(&place.inputs(Some("elsewhere.osm"))).unwrap_err();
    assert!(e.contains("elsewhere.osm (lon -87.98") && e.contains(", lat 40.") && e.contains("does not overlap"), "{e}");
    assert!(e.contains("dem.tif (lon -88.2"), "{e}");
    assert!(place.wrote_nothing());
}

/// Without any OSM extract, the import still yields a loadable scene (the
/// check runs over every import).
#[test]
fn an_elevation_alone_imports_and_loads() {
    let place = Place::new();
    let im = place.import_to_file(&place.inputs(None)).unwrap();
    assert_eq!(im.skipped.total(), 0);
    assert!(import(&place.inputs(None), &NoProgress).unwrap().skipped.summary().is_none());
}

/// Squares and pedestrian areas are paved ground, not lawn; a pedestrian
/// street that is not an area stays a way.
#[test]
fn squares_and_pedestrian_areas_are_paved() {
    let place = Place::new();
    let mut osm = Osm::new();
    let south = NORTH - 180.0;
    osm.rect(1, (WEST + 20.0, south), (WEST + 60.0, south + 40.0), &[("place", "square"), ("name", "Praça")]);
    osm.rect(2, (WEST + 80.0, south), (WEST + 120.0, south + 40.0), &[("highway", "pedestrian"), ("area", "yes")]);
    osm.rect(3, (WEST + 140.0, south), (WEST + 180.0, south + 40.0), &[("area:highway", "footway")]);
    osm.node(41, WEST + 20.0, south + 60.0);
    osm.node(42, WEST + 180.0, south + 60.0);
    osm.way(4, &[41, 42], &[("highway", "pedestrian")]);
    osm.write(&place.path("squares.osm"));
    let im = place.import_to_file(&place.inputs(Some("squares.osm"))).unwrap();
    let classes: Vec<GroundClass> = im.source.ground.iter().map(|g| g.class).collect();
    assert_eq!(classes, [GroundClass::Sidewalk; 3]);
    assert_eq!(im.source.ways.len(), 1);
    assert_eq!((im.source.ways[0].class, im.source.ways[0].width), (GroundClass::Sidewalk, 5.0));
    assert_eq!(im.skipped.total(), 0, "{:?}", im.skipped);
}
