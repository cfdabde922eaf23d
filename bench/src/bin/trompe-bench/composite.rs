//! `trompe bench composite`: a frame the browser exported, composited
//! natively as the bench does, against the browser's capture.

use anyhow::{Context, Result};
use trompe_gateway::cli::SceneArgs;

pub fn bench_composite(frame: &std::path::Path, out: &std::path::Path, against: Option<&std::path::Path>, scene: SceneArgs) -> Result<()> {
    use trompe_bench::composite::{read_png, Compositor, ExportedFrame};
    let scene = scene.spec()?.scene()?;
    let f = ExportedFrame::read(frame)?;
    let cam = f.camera().with_context(|| format!("{}: pose", frame.display()))?;
    let quads = f.quads()?;
    let mut c = Compositor::new(f.width, f.height, &scene.sky, scene.tiles)?;
    let img = c.draw(&cam, &quads)?;
    img.write_png(out)?;
    let rms = match against {
        Some(p) => {
            let b = read_png(p)?;
            anyhow::ensure!(
                (b.width, b.height) == (img.width, img.height),
                "{}: {}x{}, the frame is {}x{}",
                p.display(),
                b.width,
                b.height,
                img.width,
                img.height
            );
            Some(trompe_bench::measure::rms(&img, &b))
        }
        None => None,
    };
    println!("{}", serde_json::json!({"out": out.display().to_string(), "quads": quads.len(), "adapter": c.adapter(), "rms": rms}));
    Ok(())
}
