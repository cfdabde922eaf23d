//! Figure 2 and its triangle-rate companions (figures 18–33): achieved fill
//! rate and triangle rate against the triangles' short side, measured
//! points beside both fitted models, one pair of SVG plots per device.

use super::fit::{self, Fit};
use super::{DeviceModel, Report};
use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;

/// Short sides the model curves are drawn at: 1 to 256 px, log-spaced.
fn curve_sides() -> impl Iterator<Item = f64> {
    (0..=160).map(|k| 2f64.powf(k as f64 / 20.0))
}

/// What a plot shows of a triangle of `side` px drawn in `seconds`.
struct Rate {
    file: &'static str,
    title: &'static str,
    y_desc: &'static str,
    /// Where the legend keeps clear of the points.
    legend: SeriesLabelPosition,
    of: fn(side: f64, seconds: f64) -> f64,
}

const RATES: [Rate; 2] = [
    Rate {
        file: "fill_rate",
        title: "Achieved fill rate",
        y_desc: "fill rate (Mpixels/s)",
        legend: SeriesLabelPosition::LowerRight,
        of: |side, seconds| side * side / 2.0 / seconds * 1e-6,
    },
    Rate {
        file: "triangle_rate",
        title: "Triangle rate",
        y_desc: "triangle rate (Mtriangles/s)",
        legend: SeriesLabelPosition::UpperRight,
        of: |_, seconds| 1e-6 / seconds,
    },
];

pub fn write(report: &Report, dir: &Path) -> Result<()> {
    for d in &report.devices {
        for rate in &RATES {
            let path = dir.join(format!("gpu_{}_{}.svg", rate.file, d.measured.key));
            plot(d, rate, &path).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        }
    }
    Ok(())
}

fn plot(d: &DeviceModel, rate: &Rate, path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let measured: Vec<(f64, f64)> =
        d.measured.triangles.iter().map(|t| (t.side_px as f64, (rate.of)(t.side_px as f64, t.per_triangle_s()))).collect();
    let curve = |f: &Fit| curve_sides().map(|s| (s, (rate.of)(s, f.predict(fit::pixel_work(s))))).collect::<Vec<_>>();
    let (max_curve, add_curve) = (curve(&d.max_model), curve(&d.additive_model));
    let ys = measured.iter().chain(&max_curve).chain(&add_curve).map(|p| p.1);
    let (lo, hi) = ys.fold((f64::INFINITY, 0.0f64), |(lo, hi), y| (lo.min(y), hi.max(y)));

    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{} for {}", rate.title, d.device), ("sans-serif", 18))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d((0.8f64..320f64).log_scale(), (lo / 1.5..hi * 1.5).log_scale())?;
    chart.configure_mesh().x_desc("triangle short side (pixels)").y_desc(rate.y_desc).draw()?;
    let label = |f: &Fit, name: &str| format!("{name}: α = {:.1} ns, β = {:.3} ns/px", f.alpha_s * 1e9, f.beta_s * 1e9);
    chart
        .draw_series(LineSeries::new(max_curve, BLUE.stroke_width(2)))?
        .label(label(&d.max_model, "max model"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(add_curve, RED.stroke_width(2)))?
        .label(label(&d.additive_model, "additive model"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .draw_series(measured.iter().map(|&p| Circle::new(p, 4, BLACK.filled())))?
        .label("measured")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
    chart.configure_series_labels().background_style(WHITE.mix(0.9)).border_style(BLACK).position(rate.legend.clone()).draw()?;
    root.present()?;
    Ok(())
}
