//! Render workers: threads that take the best job from a [`JobQueue`],
//! render it with the Embree [`Renderer`], and hand the image to a
//! [`ResultSink`] (the gateway routes it to the session that asked).

use crate::{JobQueue, JobResult, ResultSink};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use trompe_core::target::RenderTarget;
use trompe_render::{Image, Renderer};

/// Why a job has no image.
enum Failure {
    /// The renderer refused it (an object the scene lacks, a size beyond
    /// any job): rendering it again fails again.
    Refused(String),
    /// The render panicked: the queue may retry it, elsewhere or later.
    Panicked(String),
}

/// Test-only: a job of this viewpoint sequence panics in its render, as a
/// bug in the renderer would.
#[cfg(test)]
pub(crate) const PANICKING_VIEWPOINT: u64 = u64::MAX - 1;

/// Renders one job; a render that panics fails this job only (the queue
/// retries it or gives it up, see [`JobQueue::retry`]), and the thread
/// goes on to the next job.
fn render(
    renderer: &Renderer,
    object: u32,
    target: &RenderTarget,
    strata: Option<u32>,
    _viewpoint_seq: u64,
) -> Result<(Image, bool), Failure> {
    let run = || {
        #[cfg(test)]
        assert!(_viewpoint_seq != PANICKING_VIEWPOINT, "a render that panics (test)");
        renderer.render_target_reusing(object, target, strata)
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)) {
        Ok(r) => r.map_err(Failure::Refused),
        Err(panic) => {
            let why =
                panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned()).unwrap_or_default();
            tracing::error!(object, "rendering object {object} panicked: {why}");
            Err(Failure::Panicked(format!("rendering object {object} failed: {why}")))
        }
    }
}

pub struct WorkerPool {
    queue: Arc<dyn JobQueue>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl WorkerPool {
    pub fn start(n: usize, queue: Arc<dyn JobQueue>, renderer: Arc<Renderer>, sink: Arc<dyn ResultSink>) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n.max(1))
            .map(|k| {
                let (queue, renderer, sink, stop) = (queue.clone(), renderer.clone(), sink.clone(), stop.clone());
                std::thread::Builder::new()
                    .name(format!("render-{k}"))
                    .spawn(move || {
                        while !stop.load(Ordering::Relaxed) {
                            let Some(job) = queue.pop(Duration::from_millis(200)) else { continue };
                            let t0 = Instant::now();
                            let object = job.key.object;
                            let (image, reused) = match render(&renderer, object, &job.target, job.strata, job.viewpoint_seq) {
                                Ok((image, reused)) => (Ok(image), reused),
                                Err(Failure::Panicked(why)) if queue.retry(&job, &why) => continue,
                                Err(Failure::Refused(why) | Failure::Panicked(why)) => (Err(why), false),
                            };
                            sink.deliver(JobResult {
                                key: job.key,
                                generation: job.generation,
                                target: job.target,
                                viewpoint_seq: job.viewpoint_seq,
                                image,
                                render_ms: t0.elapsed().as_secs_f64() * 1e3,
                                reused,
                            });
                        }
                    })
                    .expect("spawn a render thread")
            })
            .collect();
        WorkerPool { queue, stop, threads }
    }

    pub fn workers(&self) -> usize {
        self.threads.len()
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.queue.close();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{InProcessQueue, Job, JobKey};
    use std::sync::mpsc;
    use std::sync::Mutex;
    use trompe_core::camera::Camera;
    use trompe_core::impostor::Resolution;
    use trompe_core::scene::synthetic;
    use trompe_core::target::RenderTarget;
    use trompe_render::Quality;

    struct Channel(Mutex<mpsc::Sender<JobResult>>);
    impl ResultSink for Channel {
        fn deliver(&self, r: JobResult) {
            let _ = self.0.lock().unwrap().send(r);
        }
    }

    #[test]
    fn workers_render_every_queued_job() {
        let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 2, ..Default::default() }));
        let renderer = Arc::new(Renderer::new(scene.clone(), Quality::uniform(1)).unwrap());
        let queue = Arc::new(InProcessQueue::new());
        let (tx, rx) = mpsc::channel();
        let pool = WorkerPool::start(2, queue.clone(), renderer, Arc::new(Channel(Mutex::new(tx))));
        let cam = Camera::from_pose(&"0,-400,80,90,-20".parse().unwrap(), 60.0, 64, 48).unwrap();
        let mut expected = Vec::new();
        for o in scene.cut.iter().map(|id| &scene.objects[*id as usize]) {
            if let Some(plane) = trompe_core::impostor::ImpostorPlane::plan(&o.bounds, &cam, &Resolution::default()) {
                queue.submit(Job {
                    key: JobKey { session: 1, object: o.id },
                    generation: 1,
                    target: RenderTarget::Impostor(plane),
                    priority: 1.0,
                    viewpoint_seq: 3,
                    strata: None,
                });
                expected.push(o.id);
            }
        }
        assert!(!expected.is_empty());
        let mut got: Vec<u32> = (0..expected.len())
            .map(|_| {
                let r = rx.recv_timeout(Duration::from_secs(30)).expect("a result");
                assert!(r.image.is_ok() && r.viewpoint_seq == 3);
                r.key.object
            })
            .collect();
        got.sort();
        assert_eq!(got, expected);
        drop(pool);
    }

    #[test]
    fn a_job_that_cannot_render_fails_alone_and_the_worker_goes_on() {
        let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 2, ..Default::default() }));
        let renderer = Arc::new(Renderer::new(scene.clone(), Quality::uniform(1)).unwrap());
        let queue = Arc::new(InProcessQueue::new());
        let (tx, rx) = mpsc::channel();
        let pool = WorkerPool::start(1, queue.clone(), renderer, Arc::new(Channel(Mutex::new(tx))));
        let cam = Camera::from_pose(&"0,-400,80,90,-20".parse().unwrap(), 60.0, 64, 48).unwrap();
        let o = &scene.objects[scene.cut[0] as usize];
        let plane = trompe_core::impostor::ImpostorPlane::plan(&o.bounds, &cam, &Resolution::default()).unwrap();
        let mut huge = plane;
        (huge.width, huge.height) = (1 << 20, 1 << 20);
        let bad = [(u32::MAX, plane), (o.id, huge)];
        for (k, (object, plane)) in bad.into_iter().chain([(o.id, plane)]).enumerate() {
            let target = RenderTarget::Impostor(plane);
            // One session each: a newer job for the same key would replace the older.
            let key = JobKey { session: k as u64, object };
            queue.submit(Job { key, generation: 1, target, priority: 3.0 - k as f64, viewpoint_seq: 1, strata: None });
        }
        let results: Vec<JobResult> = (0..3).map(|_| rx.recv_timeout(Duration::from_secs(30)).expect("a result")).collect();
        let err = |k: usize| results[k].image.as_ref().err().cloned().unwrap_or_default();
        assert!(err(0).contains("no object 4294967295"), "{}", err(0));
        assert!(err(1).contains("1048576x1048576"), "{}", err(1));
        assert!(results[2].image.is_ok(), "the good job after them renders");
        drop(pool);
    }
}
