//! `trompe bench path`: the stored camera paths replayed against the
//! director under a simulated clock, prediction and the near field on and
//! off side by side.

use anyhow::{Context, Result};
use trompe_director::Settings;
use trompe_gateway::cli::SceneArgs;

#[allow(clippy::too_many_arguments)]
pub fn bench_path(
    which: &str,
    workers: usize,
    ms_per_mtexel: f64,
    threshold: f64,
    paths_dir: &std::path::Path,
    store: bool,
    occlusion_culling: bool,
    out_dir: &std::path::Path,
    scene: SceneArgs,
) -> Result<()> {
    use trompe_bench::path::CameraPath;
    use trompe_bench::replay::run;
    use trompe_bench::sim::Server;
    let renderer = scene.spec()?.load()?;
    let scene = renderer.scene();
    let names: Vec<&str> = trompe_bench::suite::PATHS.iter().copied().filter(|p| which == "all" || *p == which).collect();
    anyhow::ensure!(!names.is_empty(), "--path {which}: no such path (walk, drive, fly, pan, lookaround, all)");
    if store {
        std::fs::create_dir_all(paths_dir).with_context(|| format!("creating {}", paths_dir.display()))?;
        for p in CameraPath::standard(scene) {
            p.write(paths_dir)?;
        }
    }
    let paths = CameraPath::read_dir(paths_dir, &names)?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let server = Server { workers, fixed_ms: 0.2, ms_per_mtexel, per_ray: None };
    let mut csv = String::from("path,near_field,predict,threshold_px,frames,renders,patches,renders_per_frame,mpix_rendered,mean_error_px,stale_fraction,stale_tile_fraction,missing_fraction,cancelled,culled_per_frame,occluded_per_frame,mean_lifetime_s,mean_expected_lifetime_s\n");
    println!(
        "{:<6} {:>5} {:>7} {:>8} {:>7} {:>9} {:>8} {:>10} {:>7} {:>7} {:>8} {:>9} {:>10} {:>10} {:>8} {:>8}",
        "path",
        "near",
        "predict",
        "renders",
        "patches",
        "/frame",
        "Mpix",
        "error px",
        "stale",
        "tiles",
        "missing",
        "cancelled",
        "life s",
        "eq.4 s",
        "culled",
        "hidden"
    );
    for p in &paths {
        // The near field off first: the same director drawing every tile as an impostor.
        for (near_field, predict) in [(false, false), (false, true), (true, false), (true, true)] {
            let settings = Settings { threshold_px: threshold, predict, near_field, occlusion_culling, ..Settings::default() };
            let s = run(scene, p, &settings, &server, 0.03);
            println!(
                "{:<6} {:>5} {:>7} {:>8} {:>7} {:>9.2} {:>8.2} {:>10.3} {:>6.1}% {:>6.1}% {:>7.1}% {:>9} {:>10.2} {:>10.2} {:>8.1} {:>8.1}",
                s.path,
                near_field,
                predict,
                s.renders,
                s.patches,
                s.renders_per_frame,
                s.mpix_rendered,
                s.mean_error_px,
                100.0 * s.stale_fraction,
                100.0 * s.stale_tile_fraction,
                100.0 * s.missing_fraction,
                s.cancelled,
                s.mean_lifetime_s,
                s.mean_expected_lifetime_s,
                s.culled_per_frame,
                s.occluded_per_frame
            );
            csv += &format!(
                "{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{:.1},{:.1},{:.4},{:.4}\n",
                s.path,
                near_field,
                s.predict,
                s.threshold_px,
                s.frames,
                s.renders,
                s.patches,
                s.renders_per_frame,
                s.mpix_rendered,
                s.mean_error_px,
                s.stale_fraction,
                s.stale_tile_fraction,
                s.missing_fraction,
                s.cancelled,
                s.culled_per_frame,
                s.occluded_per_frame,
                s.mean_lifetime_s,
                s.mean_expected_lifetime_s
            );
        }
    }
    let out = out_dir.join("paths.csv");
    std::fs::write(&out, csv).with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}
