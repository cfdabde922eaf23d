//! Render workers: threads that take the best job from a [`JobQueue`],
//! render it with the Embree [`Renderer`], and hand the image to a
//! [`ResultSink`] (the gateway routes it to the session that asked).

use crate::{JobQueue, JobResult, ResultSink};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use trompe_render::Renderer;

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
                            let (image, reused) = match renderer.render_target_reusing(object, &job.target) {
                                Ok((image, reused)) => (Ok(image), reused),
                                Err(e) => (Err(e), false),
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
}
