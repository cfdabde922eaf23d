//! What the `trompe` and `trompe-bench` commands share: the scene
//! arguments every subcommand that loads a scene takes, and logging.

use crate::spec::SceneSpec;
use clap::Args;
use std::path::PathBuf;
use trompe_core::sky::UtcTime;

#[derive(Args, Clone, Debug)]
pub struct SceneArgs {
    /// Seed of the synthetic campus.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A scene file made by `trompe import`, instead of the synthetic campus.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Samples per pixel are strata x strata (stratified, jittered).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=8))]
    pub strata: u32,
    /// Exactly strata x strata samples in every pixel, not (2 strata)^2
    /// more where they disagree (edges, foliage).
    #[arg(long)]
    pub no_refine: bool,
    /// UTC time of the sun and sky (default: mid-afternoon of the scene's
    /// own place, three hours after its solar noon on the summer solstice
    /// of its hemisphere; the campus's is 2025-06-21T21:30:00Z).
    #[arg(long)]
    pub time: Option<UtcTime>,
    /// Turbidity of the air: 2 very clear, 3 clear, 6 hazy.
    #[arg(long, default_value_t = 2.0)]
    pub turbidity: f64,
}

impl SceneArgs {
    /// The scene these arguments name; a scene file by its absolute path
    /// and content hash.
    pub fn spec(&self) -> anyhow::Result<SceneSpec> {
        let base = match &self.scene {
            Some(path) => SceneSpec::file(path).map_err(|e| anyhow::anyhow!("--scene {}: {e}", path.display()))?,
            None => SceneSpec::synthetic(self.seed),
        };
        let spec = SceneSpec { strata: self.strata, refine: !self.no_refine, time: self.time, turbidity: self.turbidity, ..base };
        spec.validate()?;
        Ok(spec)
    }
}

/// Log lines on stderr, filtered by RUST_LOG (default: info).
pub fn init_logging() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
}

/// SIGTERM or SIGINT. Handled, they also stop the process where it is a
/// container's PID 1, which has no default action for them.
pub async fn terminated() {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).expect("a SIGTERM handler");
    tokio::select! {
        _ = term.recv() => {}
        _ = tokio::signal::ctrl_c() => {}
    }
}
