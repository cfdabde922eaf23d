//! SVG charts of a suite's results (plotters' SVG back end: text stays
//! text, so no system font is needed).

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;

/// One named line or set of points.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Join the points with a line.
    pub line: bool,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// A chart of `series`, x on a log scale when `log_x`.
pub fn chart(file: &Path, title: &str, x_label: &str, y_label: &str, log_x: bool, series: &[Series]) -> Result<()> {
    let pts = || series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite() && (!log_x || p.0 > 0.0));
    let (mut x0, mut x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let y1 = pts().fold(0.0f64, |a, p| a.max(p.1)) * 1.1 + 1e-9;
    if !x0.is_finite() {
        (x0, x1) = (1.0, 10.0);
    }
    if x1 <= x0 {
        x1 = x0 * 2.0 + 1.0;
    }
    let root = SVGBackend::new(file, (800, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let mut b = ChartBuilder::on(&root);
    b.caption(title, ("sans-serif", 20)).margin(16).x_label_area_size(44).y_label_area_size(60);
    let err = |e: DrawingAreaErrorKind<std::io::Error>| anyhow!("{}: {e}", file.display());
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(err)?;
            for (k, s) in series.iter().enumerate() {
                let c = COLORS[k % COLORS.len()];
                let p: Vec<(f64, f64)> =
                    s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite() && (!log_x || p.0 > 0.0)).collect();
                if s.line {
                    chart
                        .draw_series(LineSeries::new(p.clone(), c.stroke_width(2)))
                        .map_err(err)?
                        .label(s.name.clone())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
                    chart.draw_series(p.iter().map(|q| Circle::new(*q, 3, c.filled()))).map_err(err)?;
                } else {
                    chart
                        .draw_series(p.iter().map(|q| Circle::new(*q, 4, c.filled())))
                        .map_err(err)?
                        .label(s.name.clone())
                        .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }};
    }
    if log_x {
        draw!(b.build_cartesian_2d((x0 * 0.8..x1 * 1.25).log_scale(), 0.0..y1).map_err(err)?);
    } else {
        draw!(b.build_cartesian_2d(x0..x1, 0.0..y1).map_err(err)?);
    }
    root.present().map_err(err)?;
    Ok(())
}
