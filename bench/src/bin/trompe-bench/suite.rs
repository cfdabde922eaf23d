//! `trompe bench --standard|--quick|--full|--smoke`: the whole suite.

use crate::BenchArgs;
use anyhow::{Context, Result};
use std::path::Path;
use trompe_bench::suite::BrowserMeasure;

pub fn bench_suite(b: BenchArgs) -> Result<()> {
    use trompe_bench::suite::Profile;
    let profile = match (b.standard, b.quick, b.full, b.smoke) {
        (true, ..) => Profile::standard(),
        (_, true, ..) => Profile::quick(),
        (_, _, true, _) => Profile::full(),
        (.., true) => Profile::smoke(),
        _ => anyhow::bail!("give --standard, --quick, --full or --smoke (or a subcommand: path, throughput)"),
    };
    anyhow::ensure!(b.workers >= 1, "--workers must be at least 1");
    let renderer = b.scene.spec()?.load()?;
    // The browser first, while nothing else runs on the machine.
    let browser = browser(&b.browser, profile.name);
    if let Err(why) = &browser {
        eprintln!("browser measurements skipped: {why}");
    }
    let opts = trompe_bench::suite::Options {
        profile,
        out_dir: b.out.clone(),
        paths_dir: b.paths,
        workers: b.workers,
        gpu_browser: b.gpu_browser,
        cost: b.cost,
        browser,
    };
    let s = trompe_bench::suite::run(&renderer, &opts)?;
    println!(
        "walk at 1 px: mean RMS {:.3}; screen shipping needs {:.1}x the server render time and {:.1}x the bytes at equal error; \
         look-around RMS {:.3} with {:.2}% holes; start-up {:.1} s ({}); tables 1 and 2 match: {}",
        s.mean_rms_walk_1px,
        s.render_time_ratio_vs_screen_shipping,
        s.bytes_ratio_vs_screen_shipping,
        s.mean_rms_lookaround_1px,
        100.0 * s.missing_area_lookaround,
        s.startup_s,
        s.startup.source,
        s.tables_1_2_match
    );
    println!("wrote {}", b.out.join("summary.md").display());
    Ok(())
}

/// The browser's measurements as `--browser` asks for them, or why there are none.
fn browser(how: &str, profile: &str) -> std::result::Result<BrowserMeasure, String> {
    let parse =
        |text: &str, from: &str| serde_json::from_str::<BrowserMeasure>(text).map_err(|e| format!("{from}: not a latency.mjs result: {e}"));
    match how {
        "off" => Err("--browser off".into()),
        "auto" if profile == "smoke" => Err("not run for --smoke (the e2e suite tests the browser)".into()),
        "auto" => run_latency_script().map_err(|e| format!("{e:#}")).and_then(|text| parse(&text, "bench/web/latency.mjs")),
        file => std::fs::read_to_string(file).map_err(|e| format!("--browser {file}: {e}")).and_then(|text| parse(&text, file)),
    }
}

/// Runs `node bench/web/latency.mjs --json` against the `trompe` beside this binary.
fn run_latency_script() -> Result<String> {
    let script = Path::new("bench/web/latency.mjs");
    anyhow::ensure!(script.exists(), "{} not found (run from the repository root)", script.display());
    anyhow::ensure!(Path::new("web/dist/index.html").exists(), "web/dist is not built (npm run build:web)");
    anyhow::ensure!(Path::new("/usr/bin/chromium").exists(), "no /usr/bin/chromium");
    let trompe = std::env::current_exe().context("finding this binary")?.with_file_name("trompe");
    anyhow::ensure!(trompe.exists(), "no {} beside trompe-bench", trompe.display());
    eprintln!("browser: node {} --json (start-up, viewpoint to screen, fps with 200 ms latency)...", script.display());
    let out = std::process::Command::new("node")
        .arg(script)
        .arg("--json")
        .env("TROMPE_BIN", &trompe)
        .stderr(std::process::Stdio::inherit())
        .output()
        .context("running node (is it installed?)")?;
    anyhow::ensure!(out.status.success(), "{} failed: {}", script.display(), out.status);
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}
