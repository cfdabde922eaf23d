//! Least-squares fits of eq. 1, the time to draw one triangle of area `s`
//! pixels spanning `r` rows of pixels: the paper's max model
//! `t = max(α, β (s + γ r))`, and the additive model `t = α + β (s + γ r)`
//! that describes CPU rasterizers better, with γ = 3 px/row as in the paper.
//! The same straight-line fit gives the texture upload cost,
//! `t = overhead + cost per pixel × pixels`.
//!
//! Residuals are relative, `(model − t) / t`: the times run over three
//! orders of magnitude from 1 px to 256 px triangles, and an absolute fit
//! would hand α to the noise of the largest triangles.

use anyhow::{bail, Result};
use serde::Serialize;

/// γ of eq. 1: the per-row pixel pipeline start-up, in pixels per row.
pub const GAMMA: f64 = 3.0;

/// Eq. 1's `s + γ r` for a right triangle with both short sides `side`
/// pixels: `s = side² / 2`, `r = side`.
pub fn pixel_work(side: f64) -> f64 {
    side * side / 2.0 + GAMMA * side
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// `max(α, β x)`: triangle setup and pixel work overlap in a pipeline.
    Max,
    /// `α + β x`: one processor does the setup, then the pixels.
    Additive,
}

/// Fitted `α` (seconds) and `β` (seconds per unit of x) of one model.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Fit {
    pub model: Model,
    pub alpha_s: f64,
    pub beta_s: f64,
    /// Root mean square of the relative residuals.
    pub rms_relative: f64,
}

impl Fit {
    pub fn predict(&self, x: f64) -> f64 {
        match self.model {
            Model::Max => self.alpha_s.max(self.beta_s * x),
            Model::Additive => self.alpha_s + self.beta_s * x,
        }
    }

    /// Each point's relative residual, `(model − t) / t`.
    pub fn residuals<'a>(&'a self, points: &'a [(f64, f64)]) -> impl Iterator<Item = f64> + 'a {
        points.iter().map(|&(x, t)| (self.predict(x) - t) / t)
    }
}

/// Fits `model` to points `(x, t)`, `t` in seconds; every `t` must be
/// positive and there must be two distinct `x`.
pub fn fit(model: Model, points: &[(f64, f64)]) -> Result<Fit> {
    if let Some(&(x, t)) = points.iter().find(|(x, t)| !(x.is_finite() && t.is_finite() && *t > 0.0)) {
        bail!("cannot fit a time of {t} s at x = {x}: times must be positive");
    }
    let (alpha_s, beta_s) = match model {
        Model::Max => fit_max(points)?,
        Model::Additive => fit_line(points)?,
    };
    let mut f = Fit { model, alpha_s, beta_s, rms_relative: 0.0 };
    let n = points.len() as f64;
    f.rms_relative = (f.residuals(points).map(|r| r * r).sum::<f64>() / n).sqrt();
    Ok(f)
}

/// Weighted least squares for `α + β x` with weights `1 / t²`.
fn fit_line(points: &[(f64, f64)]) -> Result<(f64, f64)> {
    let (mut sw, mut swx, mut swxx, mut swt, mut swxt) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, t) in points {
        let w = 1.0 / (t * t);
        sw += w;
        swx += w * x;
        swxx += w * x * x;
        swt += w * t;
        swxt += w * x * t;
    }
    let det = sw * swxx - swx * swx;
    if !(det.abs() > 1e-12 * sw * swxx) {
        bail!("a straight-line fit needs at least two distinct sizes (got {} points)", points.len());
    }
    Ok(((swxx * swt - swx * swxt) / det, (sw * swxt - swx * swt) / det))
}

/// Least squares for `max(α, β x)`. The points where α wins are those with
/// `x ≤ α / β`, so the optimum splits the points sorted by x in two; for
/// each split, α and β have closed forms (the relative-error means of each
/// side), re-split where the fitted max says, until the split holds. The
/// best of all splits wins.
fn fit_max(points: &[(f64, f64)]) -> Result<(f64, f64)> {
    let mut pts = points.to_vec();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    if pts.len() < 2 || pts[0].0 == pts[pts.len() - 1].0 {
        bail!("a max-model fit needs at least two distinct sizes (got {} points)", points.len());
    }
    // Minimising Σ (c y / t − 1)² over c gives c = Σ (y/t) / Σ (y/t)².
    let scale = |ys: &mut dyn Iterator<Item = (f64, f64)>| {
        let (num, den) = ys.fold((0.0, 0.0), |(n, d), (y, t)| (n + y / t, d + (y / t) * (y / t)));
        if den > 0.0 {
            num / den
        } else {
            0.0
        }
    };
    let cost = |a: f64, b: f64| pts.iter().map(|&(x, t)| ((a.max(b * x) - t) / t).powi(2)).sum::<f64>();
    let mut best = (f64::INFINITY, 0.0, 0.0);
    for first in 0..=pts.len() {
        let mut split = first;
        for _ in 0..pts.len() {
            let a = scale(&mut pts[..split].iter().map(|&(_, t)| (1.0, t)));
            let b = scale(&mut pts[split..].iter().map(|&(x, t)| (x, t)));
            let next = pts.iter().take_while(|&&(x, _)| a >= b * x).count();
            if next == split {
                break;
            }
            split = next;
        }
        let a = scale(&mut pts[..split].iter().map(|&(_, t)| (1.0, t)));
        let b = scale(&mut pts[split..].iter().map(|&(x, t)| (x, t)));
        let c = cost(a, b);
        if c < best.0 {
            best = (c, a, b);
        }
    }
    Ok((best.1, best.2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Sides 1..256 px in quarter octaves, as the full bench measures.
    fn sides() -> Vec<f64> {
        (0..=32).map(|k| 2f64.powf(k as f64 / 4.0).round()).collect()
    }

    /// Points from `truth` with multiplicative noise of up to ±`noise`.
    fn synthetic(truth: &Fit, noise: f64, seed: u64) -> Vec<(f64, f64)> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        sides()
            .into_iter()
            .map(|s| {
                let x = pixel_work(s);
                (x, truth.predict(x) * (1.0 + rng.gen_range(-noise..noise)))
            })
            .collect()
    }

    fn model(model: Model, alpha_ns: f64, beta_ns: f64) -> Fit {
        Fit { model, alpha_s: alpha_ns * 1e-9, beta_s: beta_ns * 1e-9, rms_relative: 0.0 }
    }

    fn assert_close(what: &str, got: f64, want: f64, rel: f64) {
        assert!(((got - want) / want).abs() < rel, "{what}: fitted {got:e}, generated from {want:e}");
    }

    #[test]
    fn recovers_max_model_alpha_and_beta_from_noisy_samples() {
        // A GeForce3 of appendix A.2.2 and a made-up slow card.
        for (k, (a, b)) in [(131.6, 1.27), (600.0, 9.0)].into_iter().enumerate() {
            let truth = model(Model::Max, a, b);
            let pts = synthetic(&truth, 0.05, k as u64);
            let f = fit(Model::Max, &pts).unwrap();
            assert_close("alpha", f.alpha_s, truth.alpha_s, 0.03);
            assert_close("beta", f.beta_s, truth.beta_s, 0.03);
            assert!(f.rms_relative < 0.05, "rms {}", f.rms_relative);
        }
    }

    #[test]
    fn recovers_additive_model_alpha_and_beta_from_noisy_samples() {
        let truth = model(Model::Additive, 270.0, 1.1);
        let pts = synthetic(&truth, 0.05, 7);
        let f = fit(Model::Additive, &pts).unwrap();
        assert_close("alpha", f.alpha_s, truth.alpha_s, 0.04);
        assert_close("beta", f.beta_s, truth.beta_s, 0.04);
    }

    #[test]
    fn the_generating_model_fits_its_own_data_better() {
        for (m, other) in [(Model::Max, Model::Additive), (Model::Additive, Model::Max)] {
            let pts = synthetic(&model(m, 200.0, 2.0), 0.02, 3);
            let own = fit(m, &pts).unwrap();
            let theirs = fit(other, &pts).unwrap();
            assert!(own.rms_relative < 0.5 * theirs.rms_relative, "{m:?}: {} vs {other:?}: {}", own.rms_relative, theirs.rms_relative);
        }
    }

    #[test]
    fn exact_samples_fit_exactly() {
        let truth = model(Model::Max, 100.0, 2.0);
        let f = fit(Model::Max, &synthetic(&truth, 1e-12, 0)).unwrap();
        assert!(f.rms_relative < 1e-9);
    }

    #[test]
    fn rejects_non_positive_times_and_a_single_size() {
        assert!(fit(Model::Additive, &[(1.0, 1e-9), (2.0, 0.0)]).is_err());
        assert!(fit(Model::Max, &[(4.0, 1e-9), (4.0, 2e-9)]).is_err());
        assert!(fit(Model::Additive, &[(4.0, 1e-9), (4.0, 2e-9)]).is_err());
    }
}
