//! The gateway and worker ends of a cluster of processes sharing one Redis
//! ([`RedisQueue`]): `trompe serve --redis URL` submits its sessions' jobs
//! and reads their results; `trompe worker --redis URL` loads the scene the
//! gateways publish, renders jobs and delivers them.
//!
//! A worker needs nothing but the Redis URL: each gateway publishes its
//! [`SceneSpec`] (typed, versioned JSON), and the jobs of that scene live
//! under a namespace derived from it, so gateways serving different scenes
//! never mix their jobs.

use crate::auth::Token;
use crate::hub::ResultHub;
use crate::server::Shared;
use crate::spec::{SceneSpec, SpecError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use trompe_core::scene::Scene;
use trompe_director::Settings;
use trompe_queue::redis_queue::{self, BrokerError, RedisQueue};
use trompe_queue::JobQueue;

/// A gateway joined to a cluster: the shared state its connections use, the
/// queue (closed when this handle is closed), and the thread that routes
/// results to its sessions.
pub type Joined = (Arc<Shared>, Arc<RedisQueue>, JoinHandle<()>);

/// A gateway on the cluster queue at `url`: the shared state its
/// connections use, and the thread that routes results to them. The
/// queue closes when the returned queue handle is closed.
pub fn gateway(
    scene: Arc<Scene>,
    url: &str,
    spec: &SceneSpec,
    token: Token,
    settings: Settings,
    codec: crate::codec::Policy,
) -> Result<Joined, BrokerError> {
    let namespace = spec.namespace();
    let queue = RedisQueue::connect(url, &namespace)?;
    let id = queue.claim_gateway()?;
    let spec_json = spec.to_json();
    queue.publish_scene(&namespace, &spec_json).map_err(|source| redis_queue::broker_error(url, source))?;
    let hub = Arc::new(ResultHub::default());
    let reader = queue.serve_results(id, (namespace.clone(), spec_json), hub.clone());
    tracing::info!(gateway = id, namespace, "gateway joined the cluster at {}", queue.url());
    let mut shared =
        Shared::new(scene, queue.clone() as Arc<dyn JobQueue>, hub, token, settings).sessions_after(RedisQueue::session_base(id));
    shared.codec = codec;
    Ok((Arc::new(shared), queue, reader))
}

/// Waits (with backoff) until Redis answers and a gateway has published
/// its scene; `namespace` picks one where several are served. A Redis that
/// refuses the password (or has none given) is an error at once: waiting
/// would not change it.
pub fn wait_for_scene(url: &str, namespace: Option<&str>) -> Result<(String, SceneSpec), SpecError> {
    let mut backoff = Duration::from_millis(100);
    let shown = redis_queue::redacted(url);
    loop {
        match redis_queue::live_scenes(url) {
            Err(e) => match redis_queue::broker_error(url, e) {
                BrokerError::Redis { source, .. } => tracing::info!("waiting for Redis at {shown}: {source}"),
                refused => return Err(SpecError::Broker(Box::new(refused))),
            },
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
                    return Ok((n.clone(), SceneSpec::from_json(n, spec)?));
                }
                tracing::info!(
                    "waiting for a gateway to publish {} at {shown}",
                    namespace.map_or("a scene".into(), |n| format!("scene {n}"))
                );
            }
        }
        std::thread::sleep(backoff);
        backoff = (backoff * 2).min(Duration::from_secs(2));
    }
}
