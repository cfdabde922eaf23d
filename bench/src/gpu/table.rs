//! The GPU model's tables: the raw measurements as CSV, one row per
//! measured draw or upload, and `gpu_model.md`, appendix A.2's paragraph
//! per device with the fitted α and β of both models, the per-pixel costs,
//! the upload cost and the triangle sweep beside both models' predictions.

use super::fit::{self, Fit};
use super::samples::{median, Draw};
use super::{DeviceModel, Report};
use anyhow::{Context, Result};
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

#[derive(Serialize)]
struct TriangleRow<'a> {
    device: &'a str,
    side_px: u32,
    area_px: f64,
    rows: u32,
    triangles: u64,
    runs: usize,
    median_s: f64,
    min_s: f64,
    max_s: f64,
    ns_per_triangle: f64,
    mtri_per_s: f64,
    mpix_per_s: f64,
    max_model_ns: f64,
    additive_model_ns: f64,
}

#[derive(Serialize)]
struct PixelRow<'a> {
    device: &'a str,
    mode: &'a str,
    side_px: u32,
    triangles: u64,
    runs: usize,
    median_s: f64,
    ns_per_pixel: f64,
}

#[derive(Serialize)]
struct UploadRow<'a> {
    device: &'a str,
    size_px: u32,
    mipmaps: bool,
    textures: u32,
    runs: usize,
    median_s: f64,
    us_per_upload: f64,
    model_us: f64,
}

pub fn write(report: &Report, dir: &Path) -> Result<()> {
    let path = dir.join("gpu_triangles.csv");
    let mut w = csv::Writer::from_path(&path).with_context(|| format!("writing {}", path.display()))?;
    for d in &report.devices {
        for t in &d.measured.triangles {
            w.serialize(triangle_row(d, t))?;
        }
    }
    w.flush()?;

    let path = dir.join("gpu_pixels.csv");
    let mut w = csv::Writer::from_path(&path).with_context(|| format!("writing {}", path.display()))?;
    for d in &report.devices {
        for p in &d.measured.pixels {
            w.serialize(PixelRow {
                device: &d.device,
                mode: p.mode.name(),
                side_px: p.draw.side_px,
                triangles: p.draw.triangles,
                runs: p.draw.seconds.len(),
                median_s: median(&p.draw.seconds),
                ns_per_pixel: d.pixel_s.get(p.mode) * 1e9,
            })?;
        }
    }
    w.flush()?;

    let path = dir.join("gpu_uploads.csv");
    let mut w = csv::Writer::from_path(&path).with_context(|| format!("writing {}", path.display()))?;
    for d in &report.devices {
        for u in &d.measured.uploads {
            let cost = if u.mipmaps { &d.mipmapped_upload } else { &d.upload };
            let pixels = (u.size_px * u.size_px) as f64;
            w.serialize(UploadRow {
                device: &d.device,
                size_px: u.size_px,
                mipmaps: u.mipmaps,
                textures: u.textures,
                runs: u.seconds.len(),
                median_s: median(&u.seconds),
                us_per_upload: u.per_upload_s() * 1e6,
                model_us: cost.as_ref().map_or(f64::NAN, |c| (c.overhead_s + c.pixel_s * pixels) * 1e6),
            })?;
        }
    }
    w.flush()?;

    let path = dir.join("gpu_model.md");
    std::fs::write(&path, markdown(report)).with_context(|| format!("writing {}", path.display()))
}

fn triangle_row<'a>(d: &'a DeviceModel, t: &Draw) -> TriangleRow<'a> {
    let side = t.side_px as f64;
    let x = fit::pixel_work(side);
    let per = t.per_triangle_s();
    let min = t.seconds.iter().copied().fold(f64::INFINITY, f64::min);
    let max = t.seconds.iter().copied().fold(0.0, f64::max);
    TriangleRow {
        device: &d.device,
        side_px: t.side_px,
        area_px: side * side / 2.0,
        rows: t.side_px,
        triangles: t.triangles,
        runs: t.seconds.len(),
        median_s: median(&t.seconds),
        min_s: min,
        max_s: max,
        ns_per_triangle: per * 1e9,
        mtri_per_s: 1e-6 / per,
        mpix_per_s: side * side / 2.0 / per * 1e-6,
        max_model_ns: d.max_model.predict(x) * 1e9,
        additive_model_ns: d.additive_model.predict(x) * 1e9,
    }
}

fn ns(s: f64) -> String {
    format!("{:.3}", s * 1e9)
}

/// The upload line of `d` with or without mipmaps, or why there is none.
fn upload(d: &DeviceModel, mipmaps: bool) -> String {
    let cost = if mipmaps { &d.mipmapped_upload } else { &d.upload };
    let Some(c) = cost else {
        let measured = d.measured.uploads.iter().any(|u| u.mipmaps == mipmaps);
        return if measured { "not resolved (below the timing noise)" } else { "not measured" }.into();
    };
    let sizes: Vec<_> = c.sizes_px.iter().map(u32::to_string).collect();
    format!("{:.3} us + {:.3} ns/pixel ({:.0} MB/s; {} px)", c.overhead_s * 1e6, c.pixel_s * 1e9, c.bytes_per_s / 1e6, sizes.join(", "))
}

fn model(f: &Fit) -> String {
    format!("α = {:.1} ns, β = {:.3} ns/pixel (RMS relative residual {:.1}%)", f.alpha_s * 1e9, f.beta_s * 1e9, f.rms_relative * 100.0)
}

fn markdown(report: &Report) -> String {
    let mut md = String::from(
        "# GPU model (eq. 1, appendix A.2)\n\n\
         Time to draw one untextured opaque right triangle of area `s` pixels over `r` rows, \
         fitted by least squares on relative residuals: the max model `t = max(α, β (s + γ r))` \
         (the paper's eq. 1) and the additive model `t = α + β (s + γ r)`, γ = 3 px/row. \
         Per-pixel costs are for triangles filling the target, per unit of `s + γ r`; \
         uploads are RGBA8 textures of 16 to 256 px into textures already allocated, each drawn once, \
         fitted over the sizes listed (those that timed above the noise).\n\n\
         | device | max α (ns) | max β (ns/px) | max RMS | additive α (ns) | additive β (ns/px) | additive RMS \
         | plain (ns/px) | textured | blended | textured + blended | upload | mipmapped upload |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for d in &report.devices {
        let (m, a, p) = (&d.max_model, &d.additive_model, &d.pixel_s);
        let _ = writeln!(
            md,
            "| {} | {:.1} | {:.3} | {:.1}% | {:.1} | {:.3} | {:.1}% | {} | {} | {} | {} | {} | {} |",
            d.device,
            m.alpha_s * 1e9,
            m.beta_s * 1e9,
            m.rms_relative * 100.0,
            a.alpha_s * 1e9,
            a.beta_s * 1e9,
            a.rms_relative * 100.0,
            ns(p.plain),
            ns(p.textured),
            ns(p.blended),
            ns(p.textured_blended),
            upload(d, false),
            upload(d, true),
        );
    }
    for d in &report.devices {
        let better = if d.better().model == fit::Model::Max { "max" } else { "additive" };
        let p = &d.pixel_s;
        let _ = write!(
            md,
            "\n## {}\n\n{}, {} px target. We compare actual performance to the max model {}, \
             and to the additive model {}; the {better} model fits better.\n\n\
             Drawing a plain colour pixel takes {} ns. Adding texturing changes the cost to {} ns. \
             Alpha blending costs {} ns, alpha blending and texturing {} ns. \
             Texture upload costs {}; mipmapped texture upload costs {}.\n\n\
             | side (px) | triangles per draw | ns/triangle | Mtri/s | Mpix/s | max model (ns) | additive model (ns) |\n\
             |---|---|---|---|---|---|---|\n",
            d.device,
            d.api,
            d.measured.target_px,
            model(&d.max_model),
            model(&d.additive_model),
            ns(p.plain),
            ns(p.textured),
            ns(p.blended),
            ns(p.textured_blended),
            upload(d, false),
            upload(d, true),
        );
        for t in &d.measured.triangles {
            let r = triangle_row(d, t);
            let _ = writeln!(
                md,
                "| {} | {} | {:.1} | {:.3} | {:.1} | {:.1} | {:.1} |",
                r.side_px, r.triangles, r.ns_per_triangle, r.mtri_per_s, r.mpix_per_s, r.max_model_ns, r.additive_model_ns
            );
        }
    }
    md
}
