//! Coordinate systems by PROJ, and orthophoto band selection, on the
//! fixtures `make_crs_fixtures.py` makes (its `expected_crs.json` holds
//! pyproj's transformations of the fixture coordinates).

mod common;

use common::*;
use serde_json::Value;
use trompe_import::{geotiff, import, import_to_file, projection::Utm, resample::ToSource, Inputs, NoProgress};

fn expected() -> Value {
    json("expected_crs.json")
}

const CASES: [&str; 6] = ["31985", "grs80_utm", "3857", "27700", "2056", "4674"];

/// Model coordinates of each fixture's probes transformed into the scene's
/// UTM zone, and those transformed back, agree with pyproj to a millimetre (a micro-degree
/// and a half for the geographic model).
#[test]
fn proj_transforms_agree_with_pyproj_to_a_millimetre() {
    let ex = expected();
    for case in CASES {
        let e = &ex[case];
        let r = geotiff::read(&fixture(&format!("dem_{case}.tif")), geotiff::Want::Elevation).unwrap();
        let epsg = e["epsg"].as_u64().unwrap() as u32;
        let utm = Utm::new((epsg % 100) as u8, epsg < 32700);
        let map = ToSource::new(&utm, &r.crs);
        let m = map.mapper().unwrap();
        let back_tolerance = if case == "4674" { 1e-8 } else { 1e-3 };
        for p in e["probes"].as_array().unwrap() {
            let (model, scene) = (xy(&p["model"]), xy(&p["scene"]));
            let got = m.to_target(model).unwrap();
            assert!((got - scene).length() < 1e-3, "{case}: {model} -> {got}, pyproj {scene}: {} m", (got - scene).length());
            let (want, back) = (xy(&p["back"]), m.to_source(scene).unwrap());
            assert!((back - want).length() < back_tolerance, "{case}: {scene} -> {back}, pyproj {want}");
        }
    }
}

/// Each elevation model lands in the WGS84 UTM zone of its centre, its
/// heights where pyproj puts them (the height is linear in the model's
/// coordinates at 0.5 m per metre east and 0.25 north, so half a
/// millimetre of height is about a millimetre of position), and the
/// building of the extract on it where pyproj projects its corners.
#[test]
fn terrain_and_buildings_land_where_pyproj_puts_them() {
    let ex = expected();
    for case in CASES {
        let e = &ex[case];
        let inputs = Inputs {
            elevation: fixture(&format!("dem_{case}.tif")),
            osm: Some(fixture(&format!("osm_{case}.osm"))),
            strict: true,
            ..Default::default()
        };
        let im = import(&inputs, &NoProgress).unwrap_or_else(|err| panic!("{case}: {err}"));
        let s = &im.source;
        assert_eq!(s.epsg as u64, e["epsg"].as_u64().unwrap(), "{case}");
        assert!(im.resampled, "{case}");
        assert_eq!(im.elevation_crs.to_string().starts_with("EPSG:"), !case.starts_with("grs80"), "{case}: {}", im.elevation_crs);
        let mut worst: f64 = 0.0;
        for p in e["probes"].as_array().unwrap() {
            let want = p["height"].as_f64().unwrap();
            let got = height_at(s, xy(&p["scene"]));
            worst = worst.max((got - want).abs());
        }
        // The geographic model's slope is 55 500 m per degree east, so half
        // a millimetre of height is a millimetre of position there too.
        assert!(worst < 5e-4, "{case}: heights off by up to {worst} m");
        assert_eq!(s.buildings.len(), 1, "{case}");
        let o = s.origin.truncate();
        let footprint = &s.buildings[0].footprint;
        for want in e["building"].as_array().unwrap() {
            let err = footprint.iter().map(|&p| (p + o - xy(want)).length()).fold(f64::INFINITY, f64::min);
            assert!(err < 1e-3, "{case}: building corner {want} is {err} m from pyproj's");
        }
        eprintln!("{case} ({}): heights within {worst:.2e} m", im.elevation_crs);
    }
}

/// Coordinate systems that cannot be used fail by file, key and value, and
/// leave nothing behind.
#[test]
fn bad_coordinate_systems_are_refused_by_key_and_value() {
    let cases = [
        ("dem_crs_unknown.tif", "ProjectedCSType (GeoKey 3072) is 1234, which is not in the EPSG database"),
        (
            "dem_crs_not_projected.tif",
            "ProjectedCSType (GeoKey 3072) is 4674, which in the EPSG database is not a projected coordinate system",
        ),
        ("dem_crs_method.tif", "ProjCoordTrans (GeoKey 3075) is 99, a projection method not supported"),
        ("dem_crs_no_ellipsoid.tif", "a user-defined datum needs GeogEllipsoid (GeoKey 2056)"),
        ("dem_crs_garbled.tif", "ProjNatOriginLong (GeoKey 3080) points past the end of GeoDoubleParams (1 values)"),
    ];
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad.trompe");
    for (file, needle) in cases {
        let inputs = Inputs { elevation: fixture(file), ..Default::default() };
        let e = import_to_file(&inputs, &out, &NoProgress).unwrap_err().to_string();
        assert!(e.starts_with(&fixture(file).display().to_string()), "{file}: {e}");
        assert!(e.contains(needle), "{file}: {e:?} lacks {needle:?}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "{file} left a file");
    }
}

fn with_photo(photo: &str, bands: Option<[usize; 3]>) -> Inputs {
    Inputs { elevation: fixture("dem_utm.tif"), orthophoto: Some(fixture(photo)), bands, ..Default::default() }
}

/// A 6-band image (band k holds 30 k) is refused without --bands, naming
/// it; with them the chosen bands land in red, green and blue; a band
/// number past the image's is refused by number.
#[test]
fn bands_choose_the_orthophotos_channels() {
    let e = import(&with_photo("ortho_6band.tif", None), &NoProgress).unwrap_err().to_string();
    assert!(e.contains("ortho_6band.tif: 6 samples per pixel") && e.contains("--bands R,G,B"), "{e}");
    for (bands, want) in [([3, 2, 1], [90, 60, 30]), ([6, 1, 4], [180, 30, 120]), ([5, 5, 5], [150, 150, 150])] {
        let s = import(&with_photo("ortho_6band.tif", Some(bands)), &NoProgress).unwrap().source;
        let ph = s.orthophoto.unwrap();
        assert!(ph.width > 1 && ph.height > 1);
        assert!(ph.rgb.chunks_exact(3).all(|p| p == want), "--bands {bands:?}: {:?}", &ph.rgb[..3]);
    }
    for bad in [[7, 1, 1], [1, 0, 2]] {
        let dir = tempfile::tempdir().unwrap();
        let e =
            import_to_file(&with_photo("ortho_6band.tif", Some(bad)), &dir.path().join("x.trompe"), &NoProgress).unwrap_err().to_string();
        let b = bad.iter().find(|&&b| b == 0 || b > 6).unwrap();
        assert!(e.contains(&format!("ortho_6band.tif: --bands names band {b}, but the image has bands 1 to 6")), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
    // On RGB imagery, --bands 3,2,1 swaps red and blue (the fixture's
    // blue is 128 everywhere).
    let s = import(&with_photo("ortho_utm.tif", Some([3, 2, 1])), &NoProgress).unwrap().source;
    assert!(s.orthophoto.unwrap().rgb.chunks_exact(3).all(|p| p[0] == 128));
}
