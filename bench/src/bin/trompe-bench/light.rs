//! `trompe bench light`: build times of a penumbra limit map over the
//! campus centre (sec. 6.4.1) and of one tile's sky-light grid.

use anyhow::{Context, Result};
use std::time::Instant;
use trompe_core::scene::NodeKind;
use trompe_gateway::cli::SceneArgs;

pub fn bench_light(size: usize, texel: f64, runs: usize, scene: SceneArgs) -> Result<()> {
    use trompe_render::penumbra::{LightFrame, Window};
    anyhow::ensure!(size > 0 && texel > 0.0 && texel.is_finite(), "--size and --texel must be positive, not {size} and {texel}");
    let renderer = scene.spec()?.load()?;
    let scene = renderer.scene();
    anyhow::ensure!(scene.sun.z > 0.0, "the sun is down at that --time: no shadows to build");
    let frame = LightFrame::new(scene.sun, trompe_render::SUN_DIAMETER_DEG, &scene.bounds);
    let centre = frame.project(glam::DVec3::new(0.0, 0.0, scene.terrain.sample(0.0, 0.0)));
    let half = 0.5 * size as f64 * texel;
    let window = Window { u0: centre.x - half, v0: centre.y - half, texel, nu: size, nv: size };
    // The tallest thing on the campus, seen along the light.
    let top = scene.objects.iter().filter(|o| o.kind != NodeKind::Tile).map(|o| o.bounds.max.z).fold(0.0, f64::max);
    let reach = top / scene.sun.z.max(0.05);
    println!(
        "penumbra limit map {size} x {size}, {texel} m texels, sun at {:.1} degrees elevation, {:.2} degrees across",
        scene.sun.z.asin().to_degrees(),
        trompe_render::SUN_DIAMETER_DEG
    );
    for run in 1..=runs.max(1) {
        let t0 = Instant::now();
        renderer.penumbra_map(window, reach).context("the sun is down")?;
        let s = t0.elapsed().as_secs_f64();
        println!("  run {run}: {:.3} s ({:.2} Mtexel/s)", s, (size * size) as f64 / s / 1e6);
    }
    let tile = scene.tiles.tile_at(0.0, 0.0).context("the campus centre lies on no tile")? as usize;
    for run in 1..=runs.max(1) {
        let t0 = Instant::now();
        let grid = renderer.sky_light_grid(tile);
        let s = t0.elapsed().as_secs_f64();
        println!(
            "  sky-light grid of tile {tile} (2 m voxels), run {run}: {:.3} s, {} planes kept",
            s,
            grid.map_or(0, |g| g.stored_planes())
        );
    }
    Ok(())
}
