//! The importer on the fixtures in `tests/fixtures` (made by
//! `make_fixtures.py`, whose `expected.json` holds pyproj's projections of
//! the fixture coordinates), and the UTM projection against pyproj itself
//! (`tests/oracles/utm.py`) over many points.

mod common;

use common::*;
use glam::DVec2;
use serde_json::Value;
use std::path::{Path, PathBuf};
use trompe_core::scene::source::{GroundClass, RoofShape, SceneSource, Species};
use trompe_import::{features::reason, import, import_to_file, projection::Utm, Inputs, NoProgress};

fn expected() -> Value {
    json("expected.json")
}

fn inputs(dem: &str, osm: Option<&str>) -> Inputs {
    Inputs { elevation: fixture(dem), osm: osm.map(fixture), ..Default::default() }
}

#[test]
fn utm_elevation_is_taken_sample_for_sample() {
    let ex = &expected()["dem_utm"];
    let im = import(&inputs("dem_utm.tif", None), &NoProgress).unwrap();
    let s = &im.source;
    assert_eq!(s.epsg, 32616);
    assert_eq!(im.zone(), "16N");
    assert!(!im.resampled);
    assert_eq!(im.filled, 3);
    assert_eq!((s.elevation.nx, s.elevation.ny), (ex["nx"].as_u64().unwrap() as usize, ex["ny"].as_u64().unwrap() as usize));
    assert_eq!(s.elevation.spacing, ex["spacing"].as_f64().unwrap());
    assert!((s.elevation.min + s.origin.truncate() - xy(&ex["min"])).length() < 1e-9);
    let e = &s.elevation;
    assert_eq!(s.origin.z + e.heights[0] as f64, ex["sw_height"].as_f64().unwrap());
    assert_eq!(s.origin.z + e.heights[e.nx * e.ny - 1] as f64, ex["ne_height"].as_f64().unwrap());
    // The origin's latitude and longitude put it where the data is.
    assert!((s.latitude_deg - 40.102).abs() < 0.01 && (s.longitude_deg + 88.227).abs() < 0.01, "{} {}", s.latitude_deg, s.longitude_deg);
    assert!(im.source.buildings.is_empty() && im.source.orthophoto.is_none());
}

#[test]
fn geographic_elevation_is_resampled_into_utm() {
    let im = import(&inputs("dem_geo.tif", None), &NoProgress).unwrap();
    let s = &im.source;
    assert_eq!(s.epsg, 32616);
    assert!(im.resampled);
    assert_eq!(im.filled, 2, "one -9999 and one NaN");
    // About 10 m pixels (0.00012 deg of longitude, 0.00009 of latitude).
    assert!((9.0..=10.5).contains(&s.elevation.spacing), "{}", s.elevation.spacing);
    // The height is linear in longitude and latitude, so bilinear
    // resampling at pyproj's positions must give it back closely.
    for p in expected()["dem_geo"]["probes"].as_array().unwrap() {
        let want = p[2].as_f64().unwrap();
        let got = height_at(s, xy(p));
        assert!((got - want).abs() < 0.01, "at {p}: {got} vs {want}");
    }
}

#[test]
fn osm_features_are_counted_classified_and_projected_like_pyproj() {
    let ex = &expected()["osm"];
    for file in ["campus.osm", "campus.osm.pbf"] {
        let im = import(&inputs("dem_utm.tif", Some(file)), &NoProgress).unwrap();
        let s = &im.source;
        assert_eq!(s.buildings.len(), ex["buildings"].as_u64().unwrap() as usize, "{file}");
        assert_eq!(s.trees.len(), ex["trees"].as_u64().unwrap() as usize, "{file}");
        assert_eq!(s.ways.len(), ex["ways"].as_u64().unwrap() as usize, "{file}");
        assert_eq!(s.ground.len(), ex["ground"].as_u64().unwrap() as usize, "{file}");
        assert_eq!(im.skipped.count(reason::OFF_THE_ELEVATION), ex["outside"].as_u64().unwrap() as usize, "{file}");
        let o = s.origin.truncate();
        for (id, want) in ex["tree_positions"].as_object().unwrap() {
            let t = s.trees.iter().find(|t| t.seed.to_string() == *id).unwrap();
            let err = (t.position + o - xy(want)).length();
            assert!(err < 1e-3, "{file}: tree {id} is {err} m from pyproj");
        }
        let conifer = s.trees.iter().find(|t| t.seed == 30).unwrap();
        assert_eq!((conifer.species, conifer.height), (Species::Conifer, 20.0));
        let b = |name: &str| s.buildings.iter().find(|b| b.name == name).unwrap_or_else(|| panic!("{file}: no building {name}"));
        let altgeld = b("Altgeld Hall");
        assert_eq!((altgeld.height, altgeld.roof), (9.0, RoofShape::Hipped), "12 m to the top less a 3 m roof");
        assert!(altgeld.footprint.iter().any(|&p| (p + o - xy(&ex["altgeld_corner"])).length() < 1e-3));
        assert_eq!(b("way 2").height, 12.0, "4 levels of 3 m");
        assert_eq!(b("way 3").height, 8.0, "the default");
        let union = b("Illini Union");
        assert_eq!(union.footprint.len(), 4, "outer ring joined from two ways");
        assert_eq!(union.holes.len(), 1, "its inner ring is a courtyard");
        assert_eq!(union.holes[0].len(), 4);
        assert!(union.holes[0].iter().any(|&p| (p + o - xy(&ex["union_courtyard_corner"])).length() < 1e-3));
        let park = s.ground.iter().find(|g| g.class == GroundClass::Grass && !g.holes.is_empty()).expect("the park with a pond");
        assert!(park.holes[0].iter().any(|&p| (p + o - xy(&ex["pond_corner"])).length() < 1e-3));
        let court = s.ground.iter().find(|g| g.class == GroundClass::Footprint && !g.holes.is_empty()).expect("the union's footprint");
        assert_eq!(court.holes, union.holes, "the ground under a building leaves its courtyard open");
        for building in &s.buildings {
            let p = &building.footprint;
            let area2: f64 = (0..p.len()).map(|i| p[i].perp_dot(p[(i + 1) % p.len()])).sum();
            assert!(area2 > 0.0, "{file}: {} is not counter-clockwise", building.name);
        }
        let road = s.ways.iter().find(|w| w.class == GroundClass::Road && w.width == 7.0).expect("the residential street");
        for (p, want) in road.points.iter().zip(ex["green_street"].as_array().unwrap()) {
            assert!((*p + o - xy(want)).length() < 1e-3);
        }
        assert!(s.ways.iter().any(|w| w.class == GroundClass::Sidewalk && w.width == 2.0));
        assert!(s.ways.iter().any(|w| w.class == GroundClass::Road && w.width == 5.0), "width=5 overrides the service default");
        let classes: Vec<_> = s.ground.iter().map(|g| g.class).collect();
        use GroundClass::*;
        assert_eq!(classes, vec![Grass, Grass, Grass, Parking, Footprint, Footprint, Footprint, Footprint]);
    }
    // Both encodings of the same extract give the same scene, to well
    // under a millimetre (PBF stores degrees as integers of 100 nanodegrees,
    // XML as decimals, so the last bits of a double may differ).
    let a = import(&inputs("dem_utm.tif", Some("campus.osm")), &NoProgress).unwrap().source;
    let b = import(&inputs("dem_utm.tif", Some("campus.osm.pbf")), &NoProgress).unwrap().source;
    let close = |p: &[DVec2], q: &[DVec2]| p.len() == q.len() && p.iter().zip(q).all(|(p, q)| (*p - *q).length() < 1e-6);
    for (x, y) in a.buildings.iter().zip(&b.buildings) {
        assert!(x.name == y.name && x.height == y.height && x.roof == y.roof && close(&x.footprint, &y.footprint), "{x:?} vs {y:?}");
        assert!(x.holes.len() == y.holes.len() && x.holes.iter().zip(&y.holes).all(|(p, q)| close(p, q)));
    }
    for (x, y) in a.trees.iter().zip(&b.trees) {
        assert!(x.seed == y.seed && x.species == y.species && x.height == y.height && close(&[x.position], &[y.position]));
    }
    for (x, y) in a.ways.iter().zip(&b.ways) {
        assert!(x.class == y.class && x.width == y.width && close(&x.points, &y.points));
    }
    for (x, y) in a.ground.iter().zip(&b.ground) {
        assert!(x.class == y.class && close(&x.polygon, &y.polygon));
        assert!(x.holes.len() == y.holes.len() && x.holes.iter().zip(&y.holes).all(|(p, q)| close(p, q)));
    }
    assert_eq!(a.elevation, b.elevation);
}

#[test]
fn orthophoto_is_cropped_to_the_elevation() {
    let ex = &expected()["ortho_utm"];
    let mut i = inputs("dem_utm.tif", None);
    i.orthophoto = Some(fixture("ortho_utm.tif"));
    let s = import(&i, &NoProgress).unwrap().source;
    let ph = s.orthophoto.as_ref().unwrap();
    let size = ex["pixel_size"].as_f64().unwrap();
    assert_eq!(ph.pixel_size, size);
    assert_eq!(ph.rgb.len(), ph.width * ph.height * 3);
    // The fixture's pixels hold their own column and row: the first kept
    // pixel says where the crop starts, and must agree with min_x/max_y.
    let (c0, r0) = (ph.rgb[0] as f64, ph.rgb[1] as f64);
    assert_eq!(ph.rgb[2], 128);
    assert!((ph.min_x + s.origin.x - (ex["west"].as_f64().unwrap() + c0 * size)).abs() < 1e-9);
    assert!((ph.max_y + s.origin.y - (ex["north"].as_f64().unwrap() - r0 * size)).abs() < 1e-9);
    // It covers the elevation model and little more.
    let e = &s.elevation;
    assert!(ph.min_x <= e.min.x && ph.max_y >= e.min.y + (e.ny - 1) as f64 * e.spacing);
    assert!(ph.width as f64 * size <= (e.nx as f64 + 2.0) * e.spacing);
}

/// Every bad input fails with the file's name and the reason, and leaves
/// no output file behind.
#[test]
fn corrupt_inputs_fail_by_name_and_write_nothing() {
    let cases: &[(&str, Option<&str>, &[&str])] = &[
        ("dem_truncated.tif", None, &["dem_truncated.tif: truncated"]),
        ("dem_uint8.tif", None, &["dem_uint8.tif: unsupported sample format uint8"]),
        ("dem_plain.tif", None, &["dem_plain.tif: no ModelTiepoint and ModelPixelScale tags"]),
        ("no_such.tif", None, &["no_such.tif"]),
        ("dem_utm.tif", Some("garbage.osm.pbf"), &["garbage.osm.pbf: not an OSM PBF file (bad blob header"]),
        ("dem_utm.tif", Some("missing_node.osm"), &["missing_node.osm: way 7 references node 404, which the file does not hold"]),
        ("dem_utm.tif", Some("bad_height.osm"), &["bad_height.osm: way 8 has height=\"tall\", which is not a number"]),
        ("dem_utm.tif", Some("make_fixtures.py"), &["make_fixtures.py: not an OSM PBF file"]),
    ];
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("campus.trompe");
    for (dem, osm, needles) in cases {
        let strict = Inputs { strict: true, ..inputs(dem, *osm) };
        let e = import_to_file(&strict, &out, &NoProgress).unwrap_err().to_string();
        for n in *needles {
            assert!(e.contains(n), "{dem} {osm:?}: {e:?} lacks {n:?}");
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "{dem} {osm:?} left a file");
    }
    // A good import writes exactly the one file, which reads back whole.
    let im = import_to_file(&inputs("dem_utm.tif", Some("campus.osm")), &out, &NoProgress).unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    assert_eq!(SceneSource::read(&out).unwrap(), im.source);
}

#[test]
fn the_default_skips_what_strict_mode_refuses() {
    for (file, warning) in [("missing_node.osm", "node 404"), ("bad_height.osm", "height=\"tall\"")] {
        let im = import(&inputs("dem_utm.tif", Some(file)), &NoProgress).unwrap();
        assert!(im.skipped.details.iter().any(|w| w.contains(warning)), "{file}: {:?}", im.skipped);
        assert_eq!(im.skipped.total(), 1, "{file}: {:?}", im.skipped);
        if file == "bad_height.osm" {
            assert_eq!(im.source.buildings[0].height, 8.0, "the default replaces the bad tag");
        } else {
            assert!(im.source.buildings.is_empty());
        }
    }
}

/// The Python with pyproj: `TROMPE_PYTHON`, else the `.venv` that
/// `scripts/setup.sh --test` makes, else `python3`.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("TROMPE_PYTHON") {
        return p.into();
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    if venv.exists() {
        venv
    } else {
        "python3".into()
    }
}

/// Thousands of points over several zones, both hemispheres, out to the
/// zone edges and beyond (3 degrees past the central meridian is the
/// edge; UTM is still used a little past it): proj4rs and pyproj agree to
/// a millimetre, and the inverse returns to the point.
#[test]
fn utm_agrees_with_pyproj_to_a_millimetre() {
    use std::io::Write;
    let mut rng_state = 0x9e3779b97f4a7c15u64;
    let mut next = || {
        rng_state ^= rng_state << 13;
        rng_state ^= rng_state >> 7;
        rng_state ^= rng_state << 17;
        (rng_state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut points = Vec::new();
    for zone in [1u8, 16, 17, 31, 33, 54, 60] {
        for north in [true, false] {
            let cm = -183.0 + 6.0 * zone as f64;
            for _ in 0..300 {
                let lon = cm + (next() * 2.0 - 1.0) * 3.5;
                let lat = if north { next() * 84.0 } else { -next() * 80.0 };
                points.push((zone, north, lon, lat));
            }
        }
    }
    let mut child = std::process::Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/oracles/utm.py"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 for the pyproj oracle (run scripts/setup.sh --test)");
    let mut stdin = child.stdin.take().unwrap();
    let input: String = points.iter().map(|(z, n, lon, lat)| format!("{z} {} {lon:?} {lat:?}\n", *n as u8)).collect();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert!(out.status.success(), "pyproj oracle failed (run scripts/setup.sh --test): {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut worst: f64 = 0.0;
    let mut zones = std::collections::HashMap::new();
    for ((zone, north, lon, lat), line) in points.iter().zip(text.lines()) {
        let mut it = line.split_whitespace().map(|v| v.parse::<f64>().unwrap());
        let want = DVec2::new(it.next().unwrap(), it.next().unwrap());
        let utm = zones.entry((*zone, *north)).or_insert_with(|| Utm::new(*zone, *north));
        let got = utm.forward(*lon, *lat).unwrap();
        let err = (got - want).length();
        worst = worst.max(err);
        assert!(err < 1e-3, "zone {zone} {north} ({lon}, {lat}): {got} vs pyproj {want}, {err} m");
        let back = utm.inverse(got).unwrap();
        let dlon = (back.x - lon + 540.0).rem_euclid(360.0) - 180.0;
        assert!(dlon.abs() < 1e-9 && (back.y - lat).abs() < 1e-9, "inverse of ({lon}, {lat}) is {back}");
    }
    assert_eq!(text.lines().count(), points.len());
    eprintln!("{} points, worst disagreement with pyproj {worst:.3e} m", points.len());
}
