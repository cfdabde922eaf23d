//! `trompe bench gpu`: the GPU model of eq. 1 and appendix A, fitted.

use anyhow::Result;

pub fn bench_gpu(opts: &trompe_bench::gpu::Options) -> Result<()> {
    let report = trompe_bench::gpu::run(opts)?;
    println!(
        "{:<40} {:>8} {:>12} {:>8} {:>8} {:>12} {:>8}",
        "device", "max α ns", "max β ns/px", "max RMS", "add α ns", "add β ns/px", "add RMS"
    );
    for d in &report.devices {
        let (m, a) = (&d.max_model, &d.additive_model);
        println!(
            "{:<40} {:>8.1} {:>12.3} {:>7.1}% {:>8.1} {:>12.3} {:>7.1}%",
            d.device,
            m.alpha_s * 1e9,
            m.beta_s * 1e9,
            100.0 * m.rms_relative,
            a.alpha_s * 1e9,
            a.beta_s * 1e9,
            100.0 * a.rms_relative
        );
    }
    println!("wrote {}", opts.out_dir.join("gpu_model.md").display());
    Ok(())
}
