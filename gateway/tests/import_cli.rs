//! `trompe import` as a user runs it: a summary on stdout and a scene file
//! that reads back; on a bad input, a message naming the file and the
//! reason, a non-zero exit, and no output file.

use std::path::{Path, PathBuf};
use std::process::Command;
use trompe_cluster::scene::source::SceneSource;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../cluster/tests/fixtures").join(name)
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
    assert!(text.contains("4 buildings, 2 trees, 3 ways, 7 ground areas"), "{text}");
    let s = SceneSource::read(&out).unwrap();
    assert_eq!((s.buildings.len(), s.epsg), (4, 32616));
    assert!(s.orthophoto.is_some());
    std::fs::remove_dir_all(&dir).unwrap();
}
