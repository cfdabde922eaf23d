//! `trompe bench --quick|--full|--smoke`: the whole suite.

use crate::BenchArgs;
use anyhow::Result;

pub fn bench_suite(b: BenchArgs) -> Result<()> {
    use trompe_bench::suite::Profile;
    let profile = match (b.quick, b.full, b.smoke) {
        (true, _, _) => Profile::quick(),
        (_, true, _) => Profile::full(),
        (_, _, true) => Profile::smoke(),
        _ => anyhow::bail!("give --quick, --full or --smoke (or a subcommand: path, throughput)"),
    };
    anyhow::ensure!(b.workers >= 1, "--workers must be at least 1");
    let renderer = b.scene.spec()?.load()?;
    let opts = trompe_bench::suite::Options {
        profile,
        out_dir: b.out.clone(),
        paths_dir: b.paths,
        workers: b.workers,
        gpu_browser: b.gpu_browser,
        cost: b.cost,
    };
    let s = trompe_bench::suite::run(&renderer, &opts)?;
    println!(
        "walk at 1 px: mean RMS {:.3}; screen shipping needs {:.1}x the server render time and {:.1}x the bytes at equal error; tables 1 and 2 match: {}",
        s.mean_rms_walk_1px, s.render_time_ratio_vs_screen_shipping, s.bytes_ratio_vs_screen_shipping, s.tables_1_2_match
    );
    println!("wrote {}", b.out.join("summary.md").display());
    Ok(())
}
