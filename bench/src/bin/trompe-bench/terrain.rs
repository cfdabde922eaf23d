//! `trompe bench terrain`: tile impostors with simplified terrain against
//! the full grid: triangles, render time and RMS.

use anyhow::Result;
use std::sync::Arc;
use std::time::Instant;
use trompe_gateway::cli::SceneArgs;

pub fn bench_terrain(width: u32, height: u32, scene: SceneArgs) -> Result<()> {
    let mut renderer = Arc::into_inner(scene.spec()?.load()?).expect("a renderer just made has one owner");
    let t0 = Instant::now();
    anyhow::ensure!(
        renderer.scene().terrain_tree().is_some(),
        "this scene's height map is not a (2^k+1)-square grid tiled as the scene: no terrain quadtree"
    );
    println!("terrain quadtree preprocessed in {:.2} s", t0.elapsed().as_secs_f64());
    let poses = trompe_bench::default_poses(&renderer);
    let jobs = trompe_bench::jobs_from(&renderer, &poses, width, height);
    let r = trompe_bench::terrain_lod(&mut renderer, &jobs);
    println!(
        "{} tile impostors from {} poses at {width}x{height}; jobs per level (0 = full grid): {:?}",
        r.tiles,
        poses.len(),
        r.per_level
    );
    println!("{:<12} {:>10} {:>9}", "terrain", "triangles", "seconds");
    for (name, s) in [("full grid", r.full), ("simplified", r.simplified)] {
        println!("{:<12} {:>10} {:>9.3}", name, s.triangles, s.seconds);
    }
    println!(
        "ratio        {:>10.3} {:>9.3}",
        r.simplified.triangles as f64 / r.full.triangles as f64,
        r.simplified.seconds / r.full.seconds
    );
    println!("RMS (0-255, RGBA) simplified against full grid: {:.3} over all texels, {:.3} worst impostor", r.rms, r.worst_rms);
    Ok(())
}
