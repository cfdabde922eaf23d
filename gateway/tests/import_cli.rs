//! `trompe import` as a user runs it: a summary on stdout and a scene file
//! that reads back; on a bad input, a message naming the file and the
//! reason, a non-zero exit, and no output file.

use std::path::{Path, PathBuf};
use std::process::Command;
use trompe_core::scene::source::SceneSource;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../cluster/import/tests/fixtures").join(name)
}

#[test]
fn imports_a_campus_and_refuses_a_corrupt_extract() {
    let dir = std::env::temp_dir().join(format!("trompe-import-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("campus.trompe");
    let run = |osm: &str| {
        Command::new(env!("CARGO_BIN_EXE_trompe"))
            .args(["import", "--elevation"])
            .arg(fixture("dem_utm.tif"))
            .arg("--osm")
            .arg(fixture(osm))
            .arg("--orthophoto")
            .arg(fixture("ortho_utm.tif"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let bad = run("garbage.osm.pbf");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(err.contains("garbage.osm.pbf: not an OSM PBF file (bad blob header"), "{err}");
    assert!(!out.exists());

    let good = run("campus.osm.pbf");
    let text = String::from_utf8_lossy(&good.stdout);
    assert!(good.status.success(), "{}", String::from_utf8_lossy(&good.stderr));
    assert!(text.contains("UTM zone 16N (EPSG:32616)"), "{text}");
    assert!(text.contains("4 buildings, 2 trees, 3 ways, 8 ground areas"), "{text}");
    let s = SceneSource::read(&out).unwrap();
    assert_eq!((s.buildings.len(), s.epsg), (4, 32616));
    assert!(s.orthophoto.is_some());

    // The scene file serves and renders: a reference frame of it shows the
    // imported buildings (brick-red pixels) on the terrain.
    let png = dir.join("frame.png");
    let render = Command::new(env!("CARGO_BIN_EXE_trompe"))
        .args(["render", "--scene"])
        .arg(&out)
        .args(["--camera=0,-150,60,90,-20", "--width", "160", "--height", "120", "--out"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(render.status.success(), "{}", String::from_utf8_lossy(&render.stderr));
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    reader.next_frame(&mut buf).unwrap();
    // Brick by hue, lit or in shade, windows and mortar averaged in at this
    // distance: red clearly above green and blue (terrain, roofs and sky
    // never are).
    let brick = buf.chunks_exact(4).filter(|p| p[0] > 40 && p[0] as i32 > p[1] as i32 + 12 && p[0] as i32 > p[2] as i32 + 15).count();
    assert!(brick > 100, "only {brick} brick pixels in the imported scene's frame");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn trompe(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_trompe")).args(args).env("RUST_BACKTRACE", "0").output().unwrap()
}

/// Mean of the red, green and blue bytes of an RGBA PNG.
fn mean_level(png: &Path) -> f64 {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    reader.next_frame(&mut buf).unwrap();
    let rgb: Vec<f64> = buf.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).map(f64::from).collect();
    rgb.iter().sum::<f64>() / rgb.len() as f64
}

/// What a new user meets first: `--out` a folder, a missing file told
/// once, a straight-down camera, the picture lit by default and a note
/// when the chosen time is night there.
#[test]
fn a_first_import_and_render_work_as_a_new_user_tries_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().as_os_str();
    let (dem, osm) = (fixture("dem_utm.tif"), fixture("campus.osm"));
    let imported =
        trompe(&["import".as_ref(), "--elevation".as_ref(), dem.as_os_str(), "--osm".as_ref(), osm.as_os_str(), "--out".as_ref(), d]);
    assert!(imported.status.success(), "{}", String::from_utf8_lossy(&imported.stderr));
    let scene = dir.path().join("campus.trompe");
    assert!(String::from_utf8_lossy(&imported.stdout).starts_with(&format!("{}: \"campus\"", scene.display())));
    SceneSource::read(&scene).unwrap();

    let nowhere = dir.path().join("no-such-folder/campus.trompe");
    let refused = trompe(&["import".as_ref(), "--elevation".as_ref(), dem.as_os_str(), "--out".as_ref(), nowhere.as_os_str()]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && err.contains("no-such-folder to write it in"), "{err}");

    let missing = dir.path().join("no-such-dem.tif");
    let failed = trompe(&["import".as_ref(), "--elevation".as_ref(), missing.as_os_str(), "--out".as_ref(), d]);
    let err = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success());
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");

    let render = |time: Option<&str>| {
        let mut args: Vec<&std::ffi::OsStr> = vec!["render".as_ref(), "--scene".as_ref(), scene.as_os_str()];
        args.extend(
            ["--camera=0,0,120,90,-90", "--width=64", "--height=48", "--strata=1", "--no-refine", "--out"].map(std::ffi::OsStr::new),
        );
        args.push(d);
        if let Some(t) = time {
            args.extend(["--time", t].map(std::ffi::OsStr::new));
        }
        let out = trompe(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (String::from_utf8_lossy(&out.stderr).into_owned(), mean_level(&dir.path().join("render.png")))
    };
    let (day_log, day) = render(None);
    assert!(!day_log.contains("below the horizon"), "{day_log}");
    // 03:00 in Illinois.
    let (night_log, night) = render(Some("2025-06-21T08:00:00Z"));
    assert_eq!(night_log.matches("below the horizon").count(), 1, "{night_log}");
    assert!(day > 60.0 && day > 4.0 * night, "the default picture is not lit: mean level {day} by day, {night} at night");
}
