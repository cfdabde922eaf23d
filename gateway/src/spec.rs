//! Which scene a process serves, as one typed value: the synthetic campus
//! by its seed or a scene file by its path and content hash, the sky's time
//! and turbidity, and the sampling quality. `trompe serve`, `trompe render`
//! and the bench build theirs from the command line; a cluster's gateway
//! publishes its own in Redis (as JSON, with [`SPEC_VERSION`]) and a
//! `trompe worker` loads exactly that scene from it.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use trompe_core::scene::source::SceneSource;
use trompe_core::scene::{build, synthetic, NodeKind, Scene};
use trompe_core::sky::{SkyConditions, UtcTime};
use trompe_render::{Quality, Renderer};

/// The layout of [`SceneSpec`]; a worker refuses a spec of another version.
pub const SPEC_VERSION: u32 = 2;

/// Where the scene's objects come from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceSpec {
    /// The synthetic campus of this seed.
    Synthetic { seed: u64 },
    /// A scene file made by `trompe import`, by its absolute path and the
    /// SHA-1 of its content, so a process with a different file refuses it.
    File { path: PathBuf, sha1: String },
}

/// One scene, fully determined.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneSpec {
    pub version: u32,
    pub source: SourceSpec,
    /// Samples per pixel are strata x strata.
    pub strata: u32,
    /// (2 strata)^2 samples where the first ones disagree.
    pub refine: bool,
    /// UTC time of the sun and sky; none: the campus's June afternoon
    /// ([`SkyConditions`]' default), or for a scene file the afternoon of
    /// its own place ([`SkyConditions::afternoon_at`]).
    pub time: Option<UtcTime>,
    pub turbidity: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("reading scene file {path}: {error}")]
    Read { path: String, error: std::io::Error },
    #[error("scene file {path} here has content hash {here}, the gateway's has {gateway}")]
    Mismatch { path: String, here: String, gateway: String },
    #[error("scene spec of namespace {namespace} is not readable: {source}")]
    Unreadable { namespace: String, source: serde_json::Error },
    #[error("scene spec of namespace {namespace} is version {found}; this build reads version {SPEC_VERSION} (run the same trompe release everywhere)")]
    Version { namespace: String, found: u32 },
    #[error("several scenes are served through this Redis ({0}); pass --scene-key")]
    Ambiguous(String),
    #[error("--turbidity must be at least 1, not {0}")]
    Turbidity(f64),
    #[error("--strata must be 1 to 8, not {0}")]
    Strata(u32),
    #[error(transparent)]
    Broker(Box<trompe_queue::redis_queue::BrokerError>),
}

fn file_sha1(path: &Path) -> Result<String, SpecError> {
    let bytes = std::fs::read(path).map_err(|error| SpecError::Read { path: path.display().to_string(), error })?;
    Ok(sha1_smol::Sha1::from(bytes).digest().to_string())
}

impl SceneSpec {
    /// The synthetic campus of `seed` at default quality and sky.
    pub fn synthetic(seed: u64) -> Self {
        SceneSpec { version: SPEC_VERSION, source: SourceSpec::Synthetic { seed }, strata: 2, refine: true, time: None, turbidity: 2.0 }
    }

    /// A scene file, by its absolute path and content hash, at default
    /// quality and sky.
    pub fn file(path: &Path) -> Result<Self, SpecError> {
        let abs = std::fs::canonicalize(path).map_err(|error| SpecError::Read { path: path.display().to_string(), error })?;
        let sha1 = file_sha1(&abs)?;
        Ok(SceneSpec { source: SourceSpec::File { path: abs, sha1 }, ..SceneSpec::synthetic(0) })
    }

    /// Checks the numbers a command line or another process gave.
    pub fn validate(&self) -> Result<(), SpecError> {
        if !(self.turbidity >= 1.0 && self.turbidity.is_finite()) {
            return Err(SpecError::Turbidity(self.turbidity));
        }
        if !(1..=8).contains(&self.strata) {
            return Err(SpecError::Strata(self.strata));
        }
        Ok(())
    }

    /// A spec published under `namespace`, as JSON.
    pub fn from_json(namespace: &str, json: &str) -> Result<Self, SpecError> {
        #[derive(serde::Deserialize)]
        struct Versioned {
            version: Option<u32>,
        }
        let unreadable = |source| SpecError::Unreadable { namespace: namespace.to_owned(), source };
        let found = serde_json::from_str::<Versioned>(json).map_err(unreadable)?.version.unwrap_or(1);
        if found != SPEC_VERSION {
            return Err(SpecError::Version { namespace: namespace.to_owned(), found });
        }
        let spec: SceneSpec = serde_json::from_str(json).map_err(unreadable)?;
        spec.validate()?;
        Ok(spec)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a spec serializes")
    }

    /// The key prefix of this scene's jobs: the first 12 hex digits of the
    /// spec's SHA-1.
    pub fn namespace(&self) -> String {
        sha1_smol::Sha1::from(self.to_json()).digest().to_string()[..12].to_owned()
    }

    /// Refuses a scene file that is not the one the spec was made from.
    pub fn check_file(&self) -> Result<(), SpecError> {
        let SourceSpec::File { path, sha1 } = &self.source else { return Ok(()) };
        let here = file_sha1(path)?;
        if &here == sha1 {
            Ok(())
        } else {
            Err(SpecError::Mismatch { path: path.display().to_string(), here, gateway: sha1.clone() })
        }
    }

    /// The sky of a scene at `latitude_deg`, `longitude_deg`; `None` for
    /// the synthetic campus's place and default time.
    pub fn sky(&self, place: Option<(f64, f64)>) -> SkyConditions {
        let base = place.map_or_else(SkyConditions::default, |(lat, lon)| SkyConditions::afternoon_at(lat, lon));
        SkyConditions { turbidity: self.turbidity, time: self.time.unwrap_or(base.time), ..base }
    }

    pub fn quality(&self) -> Quality {
        Quality { strata: self.strata, refine: self.refine, stream: 0 }
    }

    /// The scene file's scene, or the synthetic campus, with its sky.
    pub fn scene(&self) -> anyhow::Result<Scene> {
        self.validate()?;
        let t0 = Instant::now();
        let scene = match &self.source {
            SourceSpec::File { path, .. } => {
                self.check_file()?;
                let source = SceneSource::read(path)?;
                tracing::info!(
                    "{}: scene \"{}\", {} buildings, {} trees, {} ways, EPSG:{}",
                    path.display(),
                    source.name,
                    source.buildings.len(),
                    source.trees.len(),
                    source.ways.len(),
                    source.epsg
                );
                let params = build::BuildParams {
                    sky: self.sky(Some((source.latitude_deg, source.longitude_deg))),
                    ..build::BuildParams::default()
                };
                build::from_source(&source, &params).with_context(|| format!("{}: building the scene", path.display()))?
            }
            SourceSpec::Synthetic { seed } => {
                synthetic::try_generate(&synthetic::Params { seed: *seed, sky: self.sky(None), ..Default::default() })
                    .context("the synthetic campus")?
            }
        };
        tracing::info!("scene built with its sky in {:.2} s", t0.elapsed().as_secs_f64());
        if let Some(note) = night_note(&scene, self.time) {
            tracing::warn!("{note}");
        }
        Ok(scene)
    }

    /// The scene and the Embree renderer over it.
    pub fn load(&self) -> anyhow::Result<Arc<Renderer>> {
        let t0 = Instant::now();
        let scene = Arc::new(self.scene()?);
        let renderer = Renderer::new(scene.clone(), self.quality()).context("starting the Embree renderer")?;
        tracing::info!(
            "scene {} ready: {} nodes ({} buildings, {} trees, {} terrain tiles), {} triangles, in {:.2} s",
            scene.id,
            scene.objects.len(),
            scene.objects.iter().filter(|o| o.kind == NodeKind::Building).count(),
            scene.objects.iter().filter(|o| o.kind == NodeKind::Tree).count(),
            scene.objects.iter().filter(|o| o.kind == NodeKind::Tile).count(),
            scene.triangle_count(),
            t0.elapsed().as_secs_f64()
        );
        Ok(Arc::new(renderer))
    }
}

/// What to tell a user whose `--time` has the sun below the scene's
/// horizon: the sun's elevation and that only the sky lights the scene.
pub fn night_note(scene: &Scene, time: Option<UtcTime>) -> Option<String> {
    let elevation_deg = scene.sun.z.clamp(-1.0, 1.0).asin().to_degrees();
    if elevation_deg > 0.0 {
        return None;
    }
    let when = time.map_or_else(|| "the default time".to_owned(), |t| t.to_string());
    Some(format!(
        "the sun is {:.1} degrees below the horizon of \"{}\" at {when}: the scene is lit by the sky alone and will look dark \
         (leave --time out for the afternoon of the scene's own place)",
        -elevation_deg, scene.name
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_names_its_namespace_and_checks_the_scene_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.trompe");
        std::fs::write(&file, b"scene bytes").unwrap();
        let spec = SceneSpec::file(&file).unwrap();
        let SourceSpec::File { sha1, path } = &spec.source else { panic!("{spec:?}") };
        assert_eq!(sha1, &sha1_smol::Sha1::from(b"scene bytes").digest().to_string());
        assert!(path.is_absolute());
        assert_eq!(spec.namespace().len(), 12);
        assert_ne!(spec.namespace(), SceneSpec::synthetic(2).namespace());
        assert_ne!(SceneSpec::synthetic(1).namespace(), SceneSpec::synthetic(2).namespace());
        spec.check_file().unwrap();
        std::fs::write(&file, b"other bytes").unwrap();
        let e = spec.check_file().unwrap_err();
        assert!(matches!(e, SpecError::Mismatch { .. }) && e.to_string().contains("a.trompe"), "{e}");
    }

    /// A flat scene file at `latitude_deg`, `longitude_deg`.
    fn scene_file_at(dir: &Path, latitude_deg: f64, longitude_deg: f64) -> PathBuf {
        use trompe_core::scene::source::Elevation;
        let source = SceneSource {
            name: "Harbour".into(),
            origin: glam::DVec3::new(334_000.0, 6_252_000.0, 5.0),
            epsg: 32756,
            latitude_deg,
            longitude_deg,
            elevation: Elevation { min: glam::DVec2::splat(-50.0), spacing: 10.0, nx: 11, ny: 11, heights: vec![0.0; 121] },
            buildings: vec![],
            trees: vec![],
            ground: vec![],
            ways: vec![],
            orthophoto: None,
        };
        let path = dir.join("harbour.trompe");
        source.write(&path).unwrap();
        path
    }

    /// A scene file is lit by its own place's afternoon unless a time is
    /// given; a time at night there is told. The campus keeps its June
    /// afternoon.
    #[test]
    fn a_scene_file_defaults_to_its_own_afternoon_and_a_night_time_is_told() {
        let dir = tempfile::tempdir().unwrap();
        let spec = SceneSpec::file(&scene_file_at(dir.path(), -33.86, 151.21)).unwrap();
        let day = spec.scene().unwrap();
        let elevation = day.sun.z.asin().to_degrees();
        assert!(elevation > 30.0, "the sun at {elevation} degrees");
        assert_eq!(night_note(&day, None), None);
        // 01:00 in Sydney.
        let night: UtcTime = "2025-12-21T14:00:00Z".parse().unwrap();
        let dark = SceneSpec { time: Some(night), ..spec }.scene().unwrap();
        let note = night_note(&dark, Some(night)).expect("a note at night");
        assert!(
            note.contains("below the horizon of \"Harbour\" at 2025-12-21T14:00:00Z") && note.contains("lit by the sky alone"),
            "{note}"
        );
        assert_eq!(SceneSpec::synthetic(1).sky(None).time, SkyConditions::default().time);
    }

    #[test]
    fn a_spec_round_trips_as_json_and_other_versions_are_refused_by_name() {
        let mut spec = SceneSpec::synthetic(7);
        spec.time = Some("2025-03-01T10:15:00Z".parse().unwrap());
        spec.turbidity = 3.5;
        spec.strata = 3;
        spec.refine = false;
        assert_eq!(SceneSpec::from_json("ns", &spec.to_json()).unwrap(), spec);
        let old = r#"{"args":["--seed","1"],"file_sha1":null}"#;
        let e = SceneSpec::from_json("abc", old).unwrap_err();
        assert!(matches!(e, SpecError::Version { found: 1, .. }) && e.to_string().contains("abc"), "{e}");
        let bad = spec.to_json().replace("3.5", "0.5");
        assert!(matches!(SceneSpec::from_json("ns", &bad), Err(SpecError::Turbidity(t)) if t == 0.5));
        assert!(matches!(SceneSpec::from_json("ns", "{"), Err(SpecError::Unreadable { .. })));
    }
}
