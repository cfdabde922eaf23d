//! `trompe bench numerics`: the numerics suite ([`trompe_bench::numerics`]),
//! its table written as Markdown and JSON, and the calibration of the
//! key-point error.

use anyhow::Result;
use std::path::Path;

pub fn bench_numerics(out: &Path) -> Result<()> {
    let (cases, cal) = trompe_bench::numerics::run_all()?;
    trompe_bench::numerics::write(out, &cases, &cal)?;
    println!("{}", trompe_bench::numerics::markdown(&cases));
    println!("{}", cal.markdown());
    let failed = cases.iter().filter(|c| !c.pass).count();
    println!("wrote {} and {}", out.join("numerics.md").display(), out.join("numerics.json").display());
    anyhow::ensure!(failed == 0, "{failed} of {} numerics cases failed", cases.len());
    Ok(())
}
