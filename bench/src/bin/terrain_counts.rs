//! Triangle counts of the terrain quadtree (`trompe_core::terrain`) at
//! fixed vertical errors, as JSON on stdout, with the height grids they came
//! from; `bench/terrain/martini-compare.mjs` reads it and sets @mapbox/martini
//! beside it on the same grids.
//!
//!   cargo run --release -p trompe-bench --bin terrain_counts > counts.json

use serde_json::{json, Value};
use std::time::Instant;
use trompe_core::camera::Camera;
use trompe_core::scene::{synthetic, HeightField};
use trompe_core::terrain::{cone_in_plane, Diagonals, Refinement, TerrainTree};

/// Maximum vertical errors compared, metres.
const ERRORS_M: [f64; 5] = [0.1, 0.5, 1.0, 2.0, 5.0];
/// Screen-space thresholds of fig. 6, pixels.
const THRESHOLDS_PX: [f64; 4] = [16.0, 4.0, 1.0, 0.0];

/// All tiles' triangles, as grid vertex indices.
fn triangles(t: &TerrainTree, r: Refinement, cull: bool) -> Vec<[u32; 3]> {
    let n = t.tiles_per_side();
    let mut out = Vec::new();
    for tile in 0..n * n {
        t.traverse(tile, r, cull, &mut |tri| out.push(tri)).expect("tile exists");
    }
    out
}

fn grid_counts(name: &str, map: &HeightField, tile_cells: usize) -> Value {
    let cells = map.nx - 1;
    let trees = [
        ("ours", TerrainTree::new(map, cells, Diagonals::BestFit).expect("valid grid")),
        ("ours_bintree_diagonals", TerrainTree::new(map, cells, Diagonals::Bintree).expect("valid grid")),
        ("ours_tiled", TerrainTree::new(map, tile_cells, Diagonals::BestFit).expect("valid grid")),
    ];
    let rows: Vec<Value> = ERRORS_M
        .iter()
        .map(|&e| {
            let mut row = json!({ "max_error_m": e });
            for (key, t) in &trees {
                let tris = triangles(t, Refinement::Vertical { max_error_m: e }, false);
                row[*key] = json!({ "triangles": tris.len(), "measured_error_m": t.max_vertical_error(&tris) });
            }
            row
        })
        .collect();
    json!({
        "name": name,
        "samples": map.nx,
        "spacing_m": map.spacing,
        "tile_cells": tile_cells,
        "rows": rows,
        "heights": map.heights,
    })
}

fn main() {
    let scene = synthetic::generate(&synthetic::Params::default());
    let tile_cells = (scene.tiles.tile_size / scene.terrain.spacing) as usize;
    let cone = cone_in_plane(scene.terrain.nx, scene.terrain.spacing, 300.0, 900.0);
    let grids = vec![
        grid_counts("synthetic campus terrain", &scene.terrain, tile_cells),
        grid_counts("cone in a plane (fig. 7)", &cone, tile_cells),
    ];

    // Fig. 6: the campus from its start pose, all tiles, at 16, 4, 1, 0 px,
    // and the time to make every tile's mesh (`tile_mesh`, culled to view).
    let t0 = Instant::now();
    let tree = TerrainTree::for_tiles(&scene.terrain, &scene.tiles).expect("the campus tiles fit the grid");
    let preprocess_s = t0.elapsed().as_secs_f64();
    let cam = Camera::from_pose(&scene.start, 60.0, 1024, 768).expect("start pose");
    let tiles = tree.tiles_per_side() * tree.tiles_per_side();
    let screen: Vec<Value> = THRESHOLDS_PX
        .iter()
        .map(|&px| {
            let r = Refinement::Screen { camera: &cam, threshold_px: px };
            let t0 = Instant::now();
            let meshes: usize = (0..tiles).map(|tile| tree.tile_mesh(tile, &cam, px).expect("tile exists").triangles.len()).sum();
            let mesh_s = t0.elapsed().as_secs_f64();
            json!({ "threshold_px": px, "triangles": triangles(&tree, r, false).len(), "triangles_in_view": meshes, "tile_meshes_s": mesh_s })
        })
        .collect();
    let out = json!({
        "grids": grids,
        "screen": { "camera": scene.start.to_string(), "width": 1024, "height": 768, "fov_y_deg": 60.0, "preprocess_s": preprocess_s, "rows": screen },
    });
    println!("{out}");
}
