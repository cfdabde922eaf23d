//! Raw GPU measurements, as both the native wgpu bench ([`super::native`])
//! and the WebGL2 page (`web/gpu-model.html`) write them: the JSON that the
//! one fitter ([`super::fit`]) reads. Times are seconds of GPU work per
//! repeated draw, each already less the time of the same submission with
//! nothing drawn (or, for uploads, with nothing uploaded).

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Measurements {
    /// Short name for file names: `wgpu`, `webgl2`.
    pub key: String,
    /// The device as the report names it: the wgpu adapter's name, or
    /// `webgl2 (browser)`.
    pub device: String,
    /// The API and driver underneath (backend and driver, or the WebGL
    /// renderer string).
    pub api: String,
    /// Side of the square render target, pixels.
    pub target_px: u32,
    /// Untextured opaque single-colour right triangles (appendix A.2).
    pub triangles: Vec<Draw>,
    /// Target-filling right triangles in each pixel mode: the per-pixel costs.
    pub pixels: Vec<PixelDraw>,
    /// Texture uploads, each followed by a draw that samples the texture.
    pub uploads: Vec<Upload>,
}

/// One repeated draw of `triangles` right triangles, both legs `side_px`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Draw {
    pub side_px: u32,
    pub triangles: u64,
    /// One entry per run.
    pub seconds: Vec<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PixelMode {
    Plain,
    Textured,
    Blended,
    TexturedBlended,
}

impl PixelMode {
    pub const ALL: [PixelMode; 4] = [PixelMode::Plain, PixelMode::Textured, PixelMode::Blended, PixelMode::TexturedBlended];

    pub fn textured(self) -> bool {
        matches!(self, PixelMode::Textured | PixelMode::TexturedBlended)
    }

    pub fn blended(self) -> bool {
        matches!(self, PixelMode::Blended | PixelMode::TexturedBlended)
    }

    pub fn name(self) -> &'static str {
        match self {
            PixelMode::Plain => "plain",
            PixelMode::Textured => "textured",
            PixelMode::Blended => "blended",
            PixelMode::TexturedBlended => "textured_blended",
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PixelDraw {
    pub mode: PixelMode,
    #[serde(flatten)]
    pub draw: Draw,
}

/// `textures` distinct RGBA8 textures of `size_px` squared uploaded in one run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Upload {
    pub size_px: u32,
    /// Whether the upload also built the mipmap chain (as the web client's
    /// impostor textures do).
    pub mipmaps: bool,
    pub textures: u32,
    pub seconds: Vec<f64>,
}

/// The median of a set of runs (the mean of the middle two for an even count).
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

impl Draw {
    /// Median seconds per triangle.
    pub fn per_triangle_s(&self) -> f64 {
        median(&self.seconds) / self.triangles as f64
    }
}

impl Upload {
    /// Median seconds per texture upload.
    pub fn per_upload_s(&self) -> f64 {
        median(&self.seconds) / self.textures as f64
    }
}

impl Measurements {
    /// Reads measurements written by the WebGL2 page (or by an earlier native run).
    pub fn read(path: &Path) -> Result<Measurements> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading GPU measurements {}", path.display()))?;
        let m: Measurements = serde_json::from_str(&text).with_context(|| format!("parsing GPU measurements {}", path.display()))?;
        m.check().with_context(|| format!("GPU measurements {}", path.display()))?;
        Ok(m)
    }

    /// Every draw has a positive size and count and a finite positive
    /// median time, every upload a finite one; the sweep has the two sizes
    /// a fit needs at least.
    pub fn check(&self) -> Result<()> {
        let draws = self.triangles.iter().map(|d| ("triangles", d)).chain(self.pixels.iter().map(|p| (p.mode.name(), &p.draw)));
        for (what, d) in draws {
            let t = median(&d.seconds);
            if d.side_px == 0 || d.triangles == 0 || !(t.is_finite() && t > 0.0) {
                bail!("{what} sample with side {} px, {} triangles: median time {t} s is not a positive number", d.side_px, d.triangles);
            }
        }
        for u in &self.uploads {
            // An upload can time below zero: it is the difference of two
            // runs, and a small one is within their noise.
            if u.size_px == 0 || u.textures == 0 || !median(&u.seconds).is_finite() {
                bail!("upload of {} textures of {} px: sizes must be positive and times finite", u.textures, u.size_px);
            }
        }
        let mut sides: Vec<u32> = self.triangles.iter().map(|d| d.side_px).collect();
        sides.sort_unstable();
        sides.dedup();
        if sides.len() < 2 {
            bail!("the triangle sweep has {} sizes; the fit needs at least 2", sides.len());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurements(json: &str) -> Result<Measurements> {
        let m: Measurements = serde_json::from_str(json)?;
        m.check()?;
        Ok(m)
    }

    const PAGE: &str = r#"{"key":"webgl2","device":"webgl2 (browser)","api":"WebGL2","target_px":1024,
        "triangles":[{"side_px":1,"triangles":65536,"seconds":[0.02,0.021,0.019]},
                     {"side_px":2,"triangles":65536,"seconds":[0.03,0.03,0.031]}],
        "pixels":[{"mode":"textured_blended","side_px":1024,"triangles":2,"seconds":[0.004]}],
        "uploads":[{"size_px":16,"mipmaps":true,"textures":4096,"seconds":[-0.001,0.002,0.001]}]}"#;

    #[test]
    fn reads_what_the_page_writes() {
        let m = measurements(PAGE).unwrap();
        assert_eq!(m.pixels[0].mode, PixelMode::TexturedBlended);
        assert!((m.triangles[0].per_triangle_s() - 0.02 / 65536.0).abs() < 1e-15);
        assert!((m.uploads[0].per_upload_s() - 0.001 / 4096.0).abs() < 1e-15);
    }

    #[test]
    fn a_draw_that_timed_nothing_is_named() {
        let bad = PAGE.replace("[0.03,0.03,0.031]", "[0.0,0.0,0.031]");
        let e = measurements(&bad).unwrap_err().to_string();
        assert!(e.contains("side 2 px, 65536 triangles"), "{e}");
    }
}
