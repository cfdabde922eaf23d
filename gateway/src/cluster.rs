//! The gateway and worker ends of a cluster of processes sharing one Redis
//! ([`RedisQueue`]): `trompe serve --redis URL` submits its sessions' jobs
//! and reads their results; `trompe worker --redis URL` loads the scene the
//! gateways publish, renders jobs and delivers them.
//!
//! A worker needs nothing but the Redis URL: each gateway publishes a
//! [`SceneSpec`] (the scene's command-line arguments, and a scene file's
//! content hash), and the jobs of that scene live under a namespace derived
//! from it, so gateways serving different scenes never mix their jobs.

use crate::auth::Token;
use crate::hub::ResultHub;
use crate::server::Shared;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use trompe_cluster::director::Settings;
use trompe_cluster::queue::JobQueue;
use trompe_cluster::redis_queue::{BrokerError, RedisQueue, SCENES_KEY};
use trompe_cluster::scene::Scene;
use trompe_proto::v1 as pb;

/// How a worker rebuilds the gateway's scene: the same arguments, and for a
/// scene file its SHA-1, so a worker with a different file refuses it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneSpec {
    pub args: Vec<String>,
    pub file_sha1: Option<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("reading scene file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("scene file {path} here has content hash {here}, the gateway's has {gateway}")]
    Mismatch { path: String, here: String, gateway: String },
    #[error("the gateway named a scene file but this worker was given none")]
    NoFile,
    #[error("scene spec of namespace {namespace} is not readable: {source}")]
    Unreadable { namespace: String, source: serde_json::Error },
    #[error("several scenes are served through this Redis ({0}); pass --scene-key")]
    Ambiguous(String),
}

fn file_sha1(path: &Path) -> Result<String, SpecError> {
    let bytes = std::fs::read(path).map_err(|source| SpecError::Read { path: path.display().to_string(), source })?;
    Ok(sha1_smol::Sha1::from(bytes).digest().to_string())
}

impl SceneSpec {
    pub fn new(args: Vec<String>, file: Option<&Path>) -> Result<Self, SpecError> {
        Ok(SceneSpec { args, file_sha1: file.map(file_sha1).transpose()? })
    }

    /// The key prefix of this scene's jobs: the first 12 hex digits of the
    /// spec's SHA-1.
    pub fn namespace(&self) -> String {
        let json = serde_json::to_string(self).expect("a spec serializes");
        sha1_smol::Sha1::from(json).digest().to_string()[..12].to_owned()
    }

    /// Refuses a scene file that is not the one the gateway loaded.
    pub fn check_file(&self, file: Option<&Path>) -> Result<(), SpecError> {
        match (&self.file_sha1, file) {
            (None, _) => Ok(()),
            (Some(_), None) => Err(SpecError::NoFile),
            (Some(gateway), Some(path)) => {
                let here = file_sha1(path)?;
                if &here == gateway {
                    Ok(())
                } else {
                    Err(SpecError::Mismatch { path: path.display().to_string(), here, gateway: gateway.clone() })
                }
            }
        }
    }
}

/// A gateway on the cluster queue at `url`: the shared state its
/// connections use, and the thread that routes results to them. The
/// queue closes when the returned queue handle is closed.
pub fn gateway(
    scene: Arc<Scene>,
    url: &str,
    spec: &SceneSpec,
    token: Token,
    settings: Settings,
    codec: pb::Codec,
) -> Result<(Arc<Shared>, Arc<RedisQueue>, JoinHandle<()>), BrokerError> {
    let namespace = spec.namespace();
    let queue = RedisQueue::connect(url, &namespace)?;
    let id = queue.claim_gateway()?;
    let spec_json = serde_json::to_string(spec).expect("a spec serializes");
    queue.publish_scene(&namespace, &spec_json).map_err(|source| BrokerError::Redis { url: url.to_owned(), source })?;
    let hub = Arc::new(ResultHub::default());
    let reader = queue.serve_results(id, (namespace.clone(), spec_json), hub.clone());
    tracing::info!(gateway = id, namespace, "gateway joined the cluster at {url}");
    let mut shared =
        Shared::new(scene, queue.clone() as Arc<dyn JobQueue>, hub, token, settings).sessions_after(RedisQueue::session_base(id));
    shared.codec = codec;
    Ok((Arc::new(shared), queue, reader))
}

/// The scenes with a live gateway, by namespace.
fn live_scenes(url: &str) -> redis::RedisResult<HashMap<String, String>> {
    let mut c = redis::Client::open(url)?.get_connection_with_timeout(Duration::from_secs(1))?;
    let all: HashMap<String, String> = redis::cmd("HGETALL").arg(SCENES_KEY).query(&mut c)?;
    let mut live = HashMap::new();
    for (namespace, spec) in all {
        let mut cursor = 0u64;
        loop {
            let (next, gateways): (u64, Vec<String>) = redis::cmd("SCAN")
                .arg(cursor)
                .arg("MATCH")
                .arg(format!("trompe:{namespace}:gateway:*"))
                .arg("COUNT")
                .arg(1000)
                .query(&mut c)?;
            if !gateways.is_empty() {
                live.insert(namespace, spec);
                break;
            }
            if next == 0 {
                break;
            }
            cursor = next;
        }
    }
    Ok(live)
}

/// Waits (with backoff) until Redis answers and a gateway has published
/// its scene; `namespace` picks one where several are served.
pub fn wait_for_scene(url: &str, namespace: Option<&str>) -> Result<(String, SceneSpec), SpecError> {
    let mut backoff = Duration::from_millis(100);
    loop {
        match live_scenes(url) {
            Err(e) => tracing::info!("waiting for Redis at {url}: {e}"),
            Ok(scenes) => {
                let pick = match namespace {
                    Some(n) => scenes.get_key_value(n),
                    None if scenes.len() > 1 => {
                        let mut names: Vec<&str> = scenes.keys().map(String::as_str).collect();
                        names.sort();
                        return Err(SpecError::Ambiguous(names.join(", ")));
                    }
                    None => scenes.iter().next(),
                };
                if let Some((n, spec)) = pick {
                    let spec = serde_json::from_str(spec).map_err(|source| SpecError::Unreadable { namespace: n.clone(), source })?;
                    return Ok((n.clone(), spec));
                }
                tracing::info!(
                    "waiting for a gateway to publish {} at {url}",
                    namespace.map_or("a scene".into(), |n| format!("scene {n}"))
                );
            }
        }
        std::thread::sleep(backoff);
        backoff = (backoff * 2).min(Duration::from_secs(2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_names_its_namespace_and_checks_the_scene_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.trompe");
        std::fs::write(&file, b"scene bytes").unwrap();
        let args = vec!["--scene".to_owned(), file.display().to_string()];
        let spec = SceneSpec::new(args.clone(), Some(&file)).unwrap();
        assert_eq!(spec.file_sha1.as_deref(), Some(sha1_smol::Sha1::from(b"scene bytes").digest().to_string().as_str()));
        assert_eq!(spec.namespace().len(), 12);
        assert_ne!(spec.namespace(), SceneSpec::new(vec!["--seed".into(), "2".into()], None).unwrap().namespace());
        spec.check_file(Some(&file)).unwrap();
        std::fs::write(&file, b"other bytes").unwrap();
        let e = spec.check_file(Some(&file)).unwrap_err();
        assert!(matches!(e, SpecError::Mismatch { .. }) && e.to_string().contains("a.trompe"), "{e}");
        assert!(matches!(spec.check_file(None), Err(SpecError::NoFile)));
    }
}
