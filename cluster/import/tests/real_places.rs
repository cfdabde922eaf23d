//! Real extracts as a new user brings them, written here as files: a
//! bounding-box OSM extract (ways whose nodes lie outside it, buildings
//! across the elevation model's edge), a corrupt uncompressed GeoTIFF,
//! empty files and an extract of somewhere else. Every import either
//! writes a scene that loads, or refuses with the file and the reason and
//! writes nothing.

use glam::DVec2;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;
use trompe_core::camera::Camera;
use trompe_core::ground_detail::{DetailKind, WATER_ALPHA};
use trompe_core::scene::build::{from_source, BuildParams};
use trompe_core::scene::source::{GroundClass, SceneSource, WayEnd};
use trompe_core::scene::{NodeKind, Scene};
use trompe_core::target::GroundPatch;
use trompe_import::{features::reason, import, import_to_file, projection::Utm, Inputs, NoProgress};
use trompe_render::{Quality, Renderer};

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

/// A lake (a multipolygon with an island), steps 64 m wide and 10 m long,
/// and a building drawn by its two parts (one on the ground, one floating
/// from 4 m to 12 m), as OSM maps them.
fn lake_steps_and_parts(path: &Path) {
    let mut osm = Osm::new();
    // The lake: x 20..100 m, y 30..90 m from the south-west corner, with a
    // 10 m island; the outer ring is split over two ways.
    let s = NORTH - 210.0;
    for (k, (x, y)) in [(20.0, 30.0), (100.0, 30.0), (100.0, 90.0), (20.0, 90.0)].into_iter().enumerate() {
        osm.node(11 + k as i64, WEST + x, s + y);
    }
    osm.way(1, &[11, 12, 13], &[]);
    osm.way(2, &[13, 14, 11], &[]);
    osm.rect(3, (WEST + 55.0, s + 55.0), (WEST + 65.0, s + 65.0), &[]);
    osm.body += "  <relation id=\"9\">\n    <member type=\"way\" ref=\"1\" role=\"outer\"/>\n    \
                 <member type=\"way\" ref=\"2\" role=\"outer\"/>\n    <member type=\"way\" ref=\"3\" role=\"inner\"/>\n    \
                 <tag k=\"type\" v=\"multipolygon\"/>\n    <tag k=\"natural\" v=\"water\"/>\n  </relation>\n";
    // Steps: 10 m long west to east at y = 60, 64 m wide.
    osm.node(41, WEST + 125.0, s + 60.0);
    osm.node(42, WEST + 135.0, s + 60.0);
    osm.way(4, &[41, 42], &[("highway", "steps"), ("width", "64")]);
    // The building's outline and its parts, side by side.
    osm.rect(5, (WEST + 150.0, s + 140.0), (WEST + 190.0, s + 170.0), &[("building", "yes"), ("name", "Outline")]);
    osm.rect(
        6,
        (WEST + 150.0, s + 140.0),
        (WEST + 170.0, s + 170.0),
        &[("building:part", "yes"), ("building:levels", "3"), ("name", "Low")],
    );
    osm.rect(
        7,
        (WEST + 170.0, s + 140.0),
        (WEST + 190.0, s + 170.0),
        &[("building:part", "yes"), ("min_height", "4"), ("height", "12"), ("name", "Floating")],
    );
    osm.write(path);
}

/// The mean display colour of the `n` x `n` pixels at the middle of a
/// frame.
fn middle(img: &trompe_core::image::Image, n: u32) -> [f64; 3] {
    let (x0, y0) = ((img.width - n) / 2, (img.height - n) / 2);
    let mut sum = [0.0; 3];
    for j in y0..y0 + n {
        for i in x0..x0 + n {
            let k = ((j * img.width + i) * 4) as usize;
            for c in 0..3 {
                sum[c] += img.rgba[k + c] as f64 / 255.0;
            }
        }
    }
    sum.map(|v| v / (n * n) as f64)
}

struct Loaded {
    source: SceneSource,
    scene: Arc<Scene>,
    renderer: Renderer,
}

impl Loaded {
    /// Scene coordinates of a point `(x, y)` metres from the elevation
    /// model's south-west corner, `up` metres over the ground there.
    fn at(&self, x: f64, y: f64, up: f64) -> glam::DVec3 {
        let utm = DVec2::new(WEST + x, NORTH - 210.0 + y);
        let z = common::height_at(&self.source, utm) - self.source.origin.z;
        (utm - self.source.origin.truncate()).extend(z + up)
    }

    fn frame(&self, eye: glam::DVec3, forward: glam::DVec3) -> trompe_core::image::Image {
        let cam = Camera::look(eye, forward, glam::DVec3::Z, 20.0, 64, 48).unwrap();
        self.renderer.render_frame(&cam)
    }
}

mod common;

fn import_lake_steps_and_parts() -> Loaded {
    let place = Place::new();
    lake_steps_and_parts(&place.path("town.osm"));
    let im = place.import_to_file(&place.inputs(Some("town.osm"))).unwrap();
    assert_eq!(im.skipped.total(), 0, "{:?}", im.skipped);
    // What `trompe render --scene` loads: the file read back.
    let source = SceneSource::read(&place.path("out.trompe")).unwrap();
    assert_eq!(source, im.source, "the scene file holds what was imported");
    let scene = Arc::new(from_source(&source, &BuildParams::default()).unwrap());
    let renderer = Renderer::new(scene.clone(), Quality::uniform(2)).unwrap();
    Loaded { source, scene, renderer }
}

#[test]
fn a_lake_is_water_level_dark_and_mirrors_the_sky_more_at_grazing_angles() {
    let l = import_lake_steps_and_parts();
    let lake = l.source.ground.iter().find(|g| g.class == GroundClass::Water).expect("a water area");
    assert_eq!(lake.holes.len(), 1, "the island");
    let class = |x, y| {
        let p = l.at(x, y, 0.0);
        l.scene.ground.class_at(p.x, p.y)
    };
    assert_eq!(class(40.0, 40.0), GroundClass::Water);
    assert_eq!(class(60.0, 60.0), GroundClass::Grass, "the island is dry");
    assert_eq!(DetailKind::of(GroundClass::Water), None, "water has no grain");
    // Its ground patch's texels are marked as water for the client (no
    // detail kind), the island's as grass.
    let tile = l.scene.objects.iter().find(|o| o.kind == NodeKind::Tile && o.bounds.contains(l.at(40.0, 40.0, 0.0))).unwrap();
    let patch = GroundPatch::at_level(&l.scene, tile.id, 3).unwrap();
    let img = l.renderer.render_ground(&patch);
    let alpha_at = |x: f64, y: f64| {
        let p = l.at(x, y, 0.0);
        let (i, j) = (((p.x - patch.min_x) / patch.texel_x) as u32, ((patch.max_y - p.y) / patch.texel_y) as u32);
        img.rgba[((j * patch.width + i) * 4 + 3) as usize]
    };
    assert_eq!((alpha_at(40.3, 40.3), alpha_at(60.3, 60.3)), (WATER_ALPHA, DetailKind::Grass.alpha()));

    // Looking down at the lake from 30 m, and across it from 1.5 m at 3
    // degrees down (the middle rays meet it 22 m to 40 m on, 7 m to 25 m
    // past its shore).
    let steep = l.frame(l.at(40.0, 35.0, 30.0), glam::DVec3::new(0.0, 0.17, -1.0));
    let grazing = l.frame(l.at(40.0, 15.0, 1.5), glam::DVec3::new(0.0, 1.0, -0.0524));
    let (s, g) = (middle(&steep, 4), middle(&grazing, 4));
    for (what, c) in [("from above", s), ("at a grazing angle", g)] {
        assert!(c[2] > c[0] && c[1] > c[0], "water {what} is blue-green: {c:?}");
    }
    let level = |c: [f64; 3]| c.iter().sum::<f64>();
    assert!(level(s) < 0.9, "water from above is dark: {s:?}");
    assert!(level(g) > 1.5 * level(s), "water at a grazing angle mirrors more of the sky: {g:?} vs {s:?} from above");
    // What it mirrors there is the sky just over the horizon, which is
    // brighter than the water seen from above.
    let sky = middle(&l.frame(l.at(40.0, 15.0, 1.5), glam::DVec3::new(0.0, 1.0, 0.0524)), 4);
    assert!(level(sky) > 1.5 * level(s), "the sky over the horizon {sky:?} vs the water from above {s:?}");
}

#[test]
fn wide_steps_are_a_strip_of_their_width_with_flat_ends() {
    let l = import_lake_steps_and_parts();
    let steps = &l.source.ways[0];
    assert_eq!((steps.class, steps.width, steps.ends), (GroundClass::Sidewalk, 64.0, [WayEnd::Flat; 2]));
    // The tile's ground patch at 1 m texels, as the client gets it.
    let tile = l.scene.objects.iter().find(|o| o.kind == NodeKind::Tile && o.bounds.contains(l.at(130.0, 60.0, 0.0))).unwrap();
    let patch = GroundPatch::at_level(&l.scene, tile.id, 3).unwrap();
    let img = l.renderer.render_ground(&patch);
    let texel = patch.texel_x.max(patch.texel_y);
    let (mut inside, mut outside) = (0, 0);
    for j in 0..patch.height {
        for i in 0..patch.width {
            let (x, y) = patch.sample(i, j, 0.5, 0.5);
            let c = l.at(130.0, 60.0, 0.0);
            // Distances past the strip's long and short edges.
            let (dx, dy) = ((x - c.x).abs() - 5.0, (y - c.y).abs() - 32.0);
            let k = ((j * patch.width + i) * 4) as usize;
            let (rgb, kind) = (&img.rgba[k..k + 3], DetailKind::from_alpha(img.rgba[k + 3]));
            let paved = kind == Some(DetailKind::Paving) && rgb[0] as i32 >= rgb[1] as i32 - 4;
            if dx < -texel && dy < -texel {
                inside += 1;
                assert!(paved, "texel at ({x:.1}, {y:.1}), inside the steps, is {rgb:?} {kind:?}");
            } else if dx.max(dy) > texel && dx.max(dy) < 20.0 && l.scene.ground.class_at(x, y) != GroundClass::Water {
                outside += 1;
                assert!(!paved && kind == Some(DetailKind::Grass), "texel at ({x:.1}, {y:.1}), off the steps, is {rgb:?} {kind:?}");
            }
        }
    }
    // (10 - 2) x (64 - 2) texels at least a texel inside the strip.
    assert!(inside >= 496 && outside > 1000, "{inside} texels inside, {outside} around");
}

#[test]
fn a_building_with_parts_is_drawn_by_its_parts_each_from_min_height_to_height() {
    let l = import_lake_steps_and_parts();
    let mut b: Vec<(&str, f64, f64)> = l.source.buildings.iter().map(|b| (b.name.as_str(), b.min_height, b.height)).collect();
    b.sort_by(|a, b| a.0.cmp(b.0));
    assert_eq!(b, [("Floating", 4.0, 12.0), ("Low", 0.0, 9.0)], "the outline gives way to its parts");
    assert!(l.source.ground.iter().any(|g| g.class == GroundClass::Footprint && g.polygon.len() == 4), "its footprint stays");
    // The floating part's walls in the loaded scene: from 4 m over the
    // lowest ground under it to 12 m.
    let part = l.scene.objects.iter().find(|o| o.kind == NodeKind::Building && o.name == "Floating").unwrap();
    let ground = [l.at(170.0, 140.0, 0.0), l.at(190.0, 140.0, 0.0), l.at(170.0, 170.0, 0.0), l.at(190.0, 170.0, 0.0)]
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    for w in part.children.iter().map(|c| &l.scene.objects[*c as usize]).filter(|o| o.kind == NodeKind::Wall) {
        assert!((w.bounds.min.z - (ground + 4.0)).abs() < 0.05, "{}: foot at {} over ground {ground}", w.name, w.bounds.min.z);
        assert!((w.bounds.max.z - (ground + 12.0)).abs() < 0.05, "{}: top at {} over ground {ground}", w.name, w.bounds.max.z);
    }
    // A ray 2 m over the ground passes under it; one at 8 m meets it.
    let under = l.frame(l.at(180.0, 120.0, 2.0), glam::DVec3::Y);
    let into = l.frame(l.at(180.0, 120.0, 8.0), glam::DVec3::Y);
    let (u, i) = (middle(&under, 4), middle(&into, 4));
    assert!(u[2] > u[0], "under the part: the sky beyond, {u:?}");
    assert!(i[0] > i[2], "at 8 m: its brick wall, {i:?}");
}
