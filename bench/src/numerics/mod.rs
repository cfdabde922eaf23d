//! The numerics suite (`trompe bench numerics`, `cargo test --test
//! numerics`): every degenerate case and every magnitude a real scene
//! reaches, measured against a stated tolerance. Each case runs the real
//! functions of the camera, the director's equations, the impostor plane,
//! the sky, the penumbra limit map and the renderer, and reports its worst
//! measured value; the same cases back the integration test and the
//! report, so the table is what CI checks.
//!
//! Groups: [`equations`] (eq. 3 and 4, the penumbra's L(z), the sky at its
//! edges), [`views`] (degenerate cameras and eyes on boundaries),
//! [`magnitudes`] (UTM offsets, heights, scene extents), [`shadows`]
//! (acne at grazing sun), [`determinism`] (thread counts, seeds) and
//! [`calibration`] (the key-point error against the true displacement of
//! the object's surface).

pub mod calibration;
pub mod determinism;
pub mod equations;
pub mod frames;
pub mod magnitudes;
pub mod scenes;
pub mod shadows;
pub mod views;

use std::fmt::Write as _;
use std::path::Path;

/// Which way a case's measured value must lie from its tolerance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Bound {
    /// The measured value (a worst error) must not exceed the tolerance.
    #[serde(rename = "<=")]
    AtMost,
    /// The measured value (a fraction that agrees) must reach it.
    #[serde(rename = ">=")]
    AtLeast,
}

/// One measured case of the suite.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Case {
    pub name: String,
    /// What `measured` is, with its unit.
    pub measures: String,
    pub measured: f64,
    pub tolerance: f64,
    pub bound: Bound,
    pub pass: bool,
}

impl Case {
    /// A worst error that must not exceed `tolerance` (NaN fails).
    pub fn at_most(name: &str, measures: &str, measured: f64, tolerance: f64) -> Case {
        Case::new(name, measures, measured, tolerance, Bound::AtMost, measured <= tolerance)
    }

    /// A value (a fraction in agreement) that must reach `tolerance` (NaN fails).
    pub fn at_least(name: &str, measures: &str, measured: f64, tolerance: f64) -> Case {
        Case::new(name, measures, measured, tolerance, Bound::AtLeast, measured >= tolerance)
    }

    /// A count of failures (NaN, panics, wrong refusals) that must be zero.
    pub fn none(name: &str, measures: &str, failures: usize) -> Case {
        Case::at_most(name, measures, failures as f64, 0.0)
    }

    fn new(name: &str, measures: &str, measured: f64, tolerance: f64, bound: Bound, pass: bool) -> Case {
        Case { name: name.into(), measures: measures.into(), measured, tolerance, bound, pass }
    }
}

/// The worst of some errors, NaN if any is NaN (so a NaN fails its case).
pub fn worst(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(0.0, |w: f64, v| if v.is_nan() || w.is_nan() { f64::NAN } else { w.max(v) })
}

/// Every group's cases, in the table's order, and the calibration's figures.
pub fn run_all() -> anyhow::Result<(Vec<Case>, calibration::Calibration)> {
    let mut cases = equations::cases()?;
    cases.extend(views::cases()?);
    cases.extend(magnitudes::cases()?);
    cases.extend(shadows::cases()?);
    cases.extend(determinism::cases()?);
    let cal = calibration::calibrate(&calibration::Options::default())?;
    cases.extend(cal.cases());
    Ok((cases, cal))
}

/// The table as Markdown.
pub fn markdown(cases: &[Case]) -> String {
    let mut s = String::from("| case | measured | worst measured | tolerance | pass |\n|---|---|---|---|---|\n");
    for c in cases {
        let bound = match c.bound {
            Bound::AtMost => "<=",
            Bound::AtLeast => ">=",
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {bound} {} | {} |",
            c.name,
            c.measures,
            number(c.measured),
            number(c.tolerance),
            if c.pass { "pass" } else { "FAIL" }
        );
    }
    s
}

fn number(v: f64) -> String {
    if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        format!("{}", (v * 1e4).round() / 1e4)
    } else {
        format!("{v:.3e}")
    }
}

/// Writes `numerics.md` and `numerics.json` (the list of cases) into `dir`.
pub fn write(dir: &Path, cases: &[Case], cal: &calibration::Calibration) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let failed = cases.iter().filter(|c| !c.pass).count();
    let mut md = format!("# Numerical stability\n\n{} cases, {} failed.\n\n", cases.len(), failed);
    md.push_str(&markdown(cases));
    md.push_str("\n## Calibration of the key-point error\n\n");
    md.push_str(&cal.markdown());
    std::fs::write(dir.join("numerics.md"), md)?;
    std::fs::write(dir.join("numerics.json"), serde_json::to_string_pretty(cases)?)?;
    std::fs::write(dir.join("calibration.json"), serde_json::to_string_pretty(cal)?)?;
    Ok(())
}
