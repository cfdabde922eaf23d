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
