//! `trompe render`: one full reference frame of the scene from a camera.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use trompe_core::camera::{Camera, Pose};
use trompe_gateway::cli::SceneArgs;

#[derive(Args)]
pub struct RenderArgs {
    /// Camera as x,y,z,yaw,pitch (metres; degrees, yaw counter-clockwise from east).
    #[arg(long, allow_hyphen_values = true)]
    camera: Pose,
    /// Vertical field of view in degrees.
    #[arg(long, default_value_t = 60.0)]
    fov: f64,
    #[arg(long, default_value_t = 1024)]
    width: u32,
    #[arg(long, default_value_t = 768)]
    height: u32,
    /// Output PNG; in an existing folder, render.png there.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
}

pub fn render(a: RenderArgs) -> Result<()> {
    let cam = Camera::from_pose(&a.camera, a.fov, a.width, a.height).context("--camera")?;
    let renderer = a.scene.spec()?.load()?;
    let t0 = Instant::now();
    let img = renderer.render_frame(&cam);
    tracing::info!("rendered {}x{} in {:.2} s", a.width, a.height, t0.elapsed().as_secs_f64());
    let out = if a.out.is_dir() { a.out.join("render.png") } else { a.out };
    // Write to a temporary name first, so a failure leaves no partial file.
    let tmp = out.with_extension("png.partial");
    img.write_png(&tmp)?;
    std::fs::rename(&tmp, &out).with_context(|| format!("moving the image to {}", out.display()))?;
    println!("{}", out.display());
    Ok(())
}
