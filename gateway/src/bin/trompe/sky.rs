//! `trompe sky`: the scene's sky map as a PNG (zenith at the top).

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use trompe_gateway::cli::SceneArgs;

#[derive(Args)]
pub struct SkyArgs {
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
}

pub fn sky(a: SkyArgs) -> Result<()> {
    let scene = a.scene.spec()?.scene()?;
    let tmp = a.out.with_extension("png.partial");
    scene.sky.image().write_png(&tmp)?;
    std::fs::rename(&tmp, &a.out).with_context(|| format!("moving the image to {}", a.out.display()))?;
    println!("{}", a.out.display());
    Ok(())
}
