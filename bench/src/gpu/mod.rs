//! The GPU model of eq. 1 and appendix A.2, measured: the time to draw
//! untextured opaque right triangles of short side 1 to 256 px, fitted as
//! `max(α, β (s + γ r))` (the paper's) and as `α + β (s + γ r)` (additive),
//! γ = 3 px/row; the cost per pixel plain, textured, blended and both; and
//! the cost of a texture upload (per-upload overhead and per-pixel cost).
//!
//! Natively the device is wgpu's headless Vulkan adapter ([`native`]); in
//! the browser the page `web/gpu-model.html` measures the same through
//! WebGL2 and writes the same JSON ([`samples::Measurements`]), which
//! `npm run bench:gpu-web` saves and [`Options::browser`] brings in, so one
//! fitter ([`fit`]) serves both:
//!
//! ```text
//! npm run bench:gpu-web                 # writes target/bench/gpu_webgl2.json
//! trompe bench gpu --browser target/bench/gpu_webgl2.json --out target/bench
//! ```
//!
//! [`run`] writes into `out_dir` the raw measurements as CSV
//! (`gpu_triangles.csv`, `gpu_pixels.csv`, `gpu_uploads.csv`) and JSON
//! (`gpu_<key>.json`), a table like appendix A.2 (`gpu_model.md`), the
//! fitted report (`gpu_model.json`), and per device a fill-rate plot like
//! figure 2 and a triangle-rate plot (`gpu_fill_rate_<key>.svg`,
//! `gpu_triangle_rate_<key>.svg`).

pub mod fit;
mod mesh;
mod native;
mod plot;
pub mod samples;
mod table;

use anyhow::{bail, Context, Result};
use fit::{Fit, Model};
use samples::{median, Measurements, PixelMode};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Clone, Debug, Default)]
pub struct Options {
    /// The short plan (CI): fewer sizes, shorter draws, fewer runs.
    pub quick: bool,
    /// Where the CSV, Markdown, JSON and SVG files go.
    pub out_dir: PathBuf,
    /// Measurements the WebGL2 page wrote, to fit and report alongside.
    pub browser: Option<PathBuf>,
    /// Leave out the native wgpu measurement (fit only what `browser` holds).
    pub skip_native: bool,
}

/// What the native bench measures, and for how long.
pub struct Plan {
    /// Short sides of the right triangles, pixels.
    pub sides: Vec<u32>,
    /// Timed runs of every draw; the median is kept.
    pub runs: usize,
    /// Seconds of GPU work a draw is grown to, so that submission and
    /// timer costs vanish beside it.
    pub draw_s: f64,
    /// Sides of the square textures uploaded (impostor sizes).
    pub upload_sizes: Vec<u32>,
    /// Bytes uploaded per run of each size, in 16 to 4096 textures.
    pub upload_bytes: u32,
}

impl Plan {
    pub fn new(quick: bool) -> Plan {
        let octave_steps = if quick { 1 } else { 4 };
        let mut sides: Vec<u32> = (0..=8 * octave_steps).map(|k| 2f64.powf(k as f64 / octave_steps as f64).round() as u32).collect();
        sides.dedup();
        Plan {
            sides,
            runs: if quick { 5 } else { 9 },
            draw_s: if quick { 0.015 } else { 0.06 },
            upload_sizes: vec![16, 32, 64, 128, 256],
            upload_bytes: if quick { 16 << 20 } else { 32 << 20 },
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub devices: Vec<DeviceModel>,
}

/// One device's fitted model: appendix A.2's paragraph for one card.
#[derive(Clone, Debug, Serialize)]
pub struct DeviceModel {
    pub device: String,
    pub api: String,
    /// Eq. 1 as the paper has it, `max(α, β (s + γ r))`.
    pub max_model: Fit,
    /// `α + β (s + γ r)`.
    pub additive_model: Fit,
    pub gamma_px_per_row: f64,
    /// Seconds per pixel (per unit of `s + γ r`) of target-filling triangles.
    pub pixel_s: PixelCosts,
    /// Upload of a texture already allocated, drawn once afterwards.
    pub upload: Option<UploadCost>,
    /// The same, building the mipmap chain too (the web client's impostors).
    pub mipmapped_upload: Option<UploadCost>,
    #[serde(skip)]
    pub measured: Measurements,
}

#[derive(Clone, Copy, Debug, Serialize)]
pub struct PixelCosts {
    pub plain: f64,
    pub textured: f64,
    pub blended: f64,
    pub textured_blended: f64,
}

impl PixelCosts {
    pub fn get(&self, mode: PixelMode) -> f64 {
        match mode {
            PixelMode::Plain => self.plain,
            PixelMode::Textured => self.textured,
            PixelMode::Blended => self.blended,
            PixelMode::TexturedBlended => self.textured_blended,
        }
    }
}

/// `t = overhead_s + pixel_s × pixels` per upload of an RGBA8 texture.
#[derive(Clone, Debug, Serialize)]
pub struct UploadCost {
    /// The texture sizes fitted: those whose upload timed above zero.
    pub sizes_px: Vec<u32>,
    pub overhead_s: f64,
    pub pixel_s: f64,
    /// `4 / pixel_s`: the bandwidth once the overhead is paid.
    pub bytes_per_s: f64,
    pub rms_relative: f64,
}

impl DeviceModel {
    /// Fits both models, the per-pixel costs and the upload line to `m`.
    pub fn fit(m: Measurements) -> Result<DeviceModel> {
        m.check()?;
        let points = triangle_points(&m);
        let what = |model| format!("fitting the {model:?} model to {}", m.device);
        let max_model = fit::fit(Model::Max, &points).with_context(|| what(Model::Max))?;
        let additive_model = fit::fit(Model::Additive, &points).with_context(|| what(Model::Additive))?;
        let cost = |mode: PixelMode| -> Result<f64> {
            let p = m.pixels.iter().find(|p| p.mode == mode);
            let p = p.with_context(|| format!("{} has no {} pixel measurement", m.device, mode.name()))?;
            Ok(median(&p.draw.seconds) / (p.draw.triangles as f64 * fit::pixel_work(p.draw.side_px as f64)))
        };
        let pixel_s = PixelCosts {
            plain: cost(PixelMode::Plain)?,
            textured: cost(PixelMode::Textured)?,
            blended: cost(PixelMode::Blended)?,
            textured_blended: cost(PixelMode::TexturedBlended)?,
        };
        let upload = upload_cost(&m, false)?;
        let mipmapped_upload = upload_cost(&m, true)?;
        Ok(DeviceModel {
            device: m.device.clone(),
            api: m.api.clone(),
            max_model,
            additive_model,
            gamma_px_per_row: fit::GAMMA,
            pixel_s,
            upload,
            mipmapped_upload,
            measured: m,
        })
    }

    /// The model the measurements favour (smaller relative residual).
    pub fn better(&self) -> &Fit {
        if self.max_model.rms_relative <= self.additive_model.rms_relative {
            &self.max_model
        } else {
            &self.additive_model
        }
    }
}

/// `(s + γ r, seconds per triangle)` for every triangle size measured.
fn triangle_points(m: &Measurements) -> Vec<(f64, f64)> {
    m.triangles.iter().map(|d| (fit::pixel_work(d.side_px as f64), d.per_triangle_s())).collect()
}

/// The upload line through the sizes (with or without mipmaps) whose
/// uploads timed above zero; none where fewer than two did, or where the
/// line does not rise with size.
fn upload_cost(m: &Measurements, mipmaps: bool) -> Result<Option<UploadCost>> {
    let fitted: Vec<_> = m.uploads.iter().filter(|u| u.mipmaps == mipmaps && u.per_upload_s() > 0.0).collect();
    let points: Vec<_> = fitted.iter().map(|u| ((u.size_px * u.size_px) as f64, u.per_upload_s())).collect();
    if points.len() < 2 {
        return Ok(None);
    }
    let f = fit::fit(Model::Additive, &points).with_context(|| format!("fitting the upload cost of {}", m.device))?;
    if f.beta_s <= 0.0 {
        // Bandwidth lost in the noise: no cost to report.
        return Ok(None);
    }
    Ok(Some(UploadCost {
        sizes_px: fitted.iter().map(|u| u.size_px).collect(),
        overhead_s: f.alpha_s,
        pixel_s: f.beta_s,
        bytes_per_s: 4.0 / f.beta_s,
        rms_relative: f.rms_relative,
    }))
}

/// Measures natively (unless skipped), brings in the browser's
/// measurements, fits each device and writes the files listed above.
pub fn run(opts: &Options) -> Result<Report> {
    std::fs::create_dir_all(&opts.out_dir).with_context(|| format!("creating {}", opts.out_dir.display()))?;
    let mut measured = Vec::new();
    if !opts.skip_native {
        let m = native::Bench::new()?.measure(&Plan::new(opts.quick))?;
        let path = opts.out_dir.join(format!("gpu_{}.json", m.key));
        std::fs::write(&path, serde_json::to_string_pretty(&m)?).with_context(|| format!("writing {}", path.display()))?;
        measured.push(m);
    }
    if let Some(path) = &opts.browser {
        measured.push(Measurements::read(path)?);
    }
    if measured.is_empty() {
        bail!("nothing to fit: the native measurement is skipped and no browser measurements were given");
    }
    let devices = measured.into_iter().map(DeviceModel::fit).collect::<Result<Vec<_>>>()?;
    let report = Report { devices };
    table::write(&report, &opts.out_dir)?;
    plot::write(&report, &opts.out_dir)?;
    let path = opts.out_dir.join("gpu_model.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?).with_context(|| format!("writing {}", path.display()))?;
    Ok(report)
}
