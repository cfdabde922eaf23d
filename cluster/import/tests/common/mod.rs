//! What the importer's fixture tests share: the fixtures, pyproj's expected
//! values, and the imported grid's height at a point.
// Each test file uses its own part of this.
#![allow(dead_code)]

use glam::DVec2;
use serde_json::Value;
use std::path::{Path, PathBuf};
use trompe_core::scene::source::SceneSource;

pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// A JSON file of pyproj's results among the fixtures.
pub fn json(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixture(name)).unwrap()).unwrap()
}

pub fn xy(v: &Value) -> DVec2 {
    DVec2::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
}

/// Bilinear height of the imported grid at absolute UTM `p`.
pub fn height_at(s: &SceneSource, p: DVec2) -> f64 {
    let e = &s.elevation;
    let q = (p - s.origin.truncate() - e.min) / e.spacing;
    assert!(q.x >= 0.0 && q.y >= 0.0 && q.x <= (e.nx - 1) as f64 && q.y <= (e.ny - 1) as f64, "{p} is off the grid");
    let (i, j) = ((q.x as usize).min(e.nx - 2), (q.y as usize).min(e.ny - 2));
    let (tx, ty) = (q.x - i as f64, q.y - j as f64);
    let h = |i: usize, j: usize| e.heights[j * e.nx + i] as f64;
    s.origin.z + (h(i, j) * (1.0 - tx) + h(i + 1, j) * tx) * (1.0 - ty) + (h(i, j + 1) * (1.0 - tx) + h(i + 1, j + 1) * tx) * ty
}
