//! The in-process [`JobQueue`] of the embedded one-process server: one
//! priority heap behind a mutex, workers waiting on a condition variable.
//!
//! Jobs are keyed by (session, object). Submitting a job whose key is
//! already queued replaces it (the newer request supersedes the older), and
//! workers always take the highest-priority job first.

use crate::{Job, JobKey, JobQueue, QueueStats};
use std::collections::{BinaryHeap, HashMap};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

#[derive(PartialEq)]
struct Entry {
    priority: f64,
    /// Submission order: among equal priorities the older runs first.
    seq: u64,
    key: JobKey,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.priority.total_cmp(&o.priority).then_with(|| o.seq.cmp(&self.seq))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

#[derive(Default)]
struct Inner {
    /// May hold stale entries; `live` says which seq is current per key.
    heap: BinaryHeap<Entry>,
    live: HashMap<JobKey, (u64, Job)>,
    next_seq: u64,
    closed: bool,
    stats: QueueStats,
}

/// A priority queue in this process's memory.
#[derive(Default)]
pub struct InProcessQueue {
    inner: Mutex<Inner>,
    ready: Condvar,
}

impl InProcessQueue {
    pub fn new() -> Self {
        Self::default()
    }
}

impl JobQueue for InProcessQueue {
    fn submit(&self, job: Job) {
        let mut g = self.inner.lock().unwrap();
        if g.closed {
            return;
        }
        let seq = g.next_seq;
        g.next_seq += 1;
        g.stats.submitted += 1;
        g.heap.push(Entry { priority: job.priority, seq, key: job.key });
        if g.live.insert(job.key, (seq, job)).is_some() {
            g.stats.superseded += 1;
        }
        // Stale entries are skipped on pop; compact when they dominate.
        if g.heap.len() > 64 && g.heap.len() > 4 * g.live.len() {
            let Inner { heap, live, .. } = &mut *g;
            heap.retain(|e| live.get(&e.key).is_some_and(|(s, _)| *s == e.seq));
        }
        drop(g);
        self.ready.notify_one();
    }

    fn cancel(&self, key: &JobKey) -> bool {
        let mut g = self.inner.lock().unwrap();
        let gone = g.live.remove(key).is_some();
        g.stats.cancelled += gone as u64;
        gone
    }

    fn reprioritize(&self, key: &JobKey, priority: f64) -> bool {
        let mut g = self.inner.lock().unwrap();
        let seq = g.next_seq;
        let Some((s, job)) = g.live.get_mut(key) else { return false };
        *s = seq;
        job.priority = priority;
        g.next_seq += 1;
        g.heap.push(Entry { priority, seq, key: *key });
        drop(g);
        true
    }

    fn cancel_session(&self, session: u64) -> usize {
        let mut g = self.inner.lock().unwrap();
        let before = g.live.len();
        g.live.retain(|k, _| k.session != session);
        let n = before - g.live.len();
        g.stats.cancelled += n as u64;
        n
    }

    fn pop(&self, timeout: Duration) -> Option<Job> {
        let deadline = std::time::Instant::now() + timeout;
        let mut g = self.inner.lock().unwrap();
        loop {
            if g.closed {
                return None;
            }
            while let Some(e) = g.heap.pop() {
                if g.live.get(&e.key).is_some_and(|(s, _)| *s == e.seq) {
                    return g.live.remove(&e.key).map(|(_, job)| job);
                }
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                return None;
            }
            g = self.ready.wait_timeout(g, deadline - now).unwrap().0;
        }
    }

    fn close(&self) {
        self.inner.lock().unwrap().closed = true;
        self.ready.notify_all();
    }

    fn stats(&self) -> QueueStats {
        let g = self.inner.lock().unwrap();
        QueueStats { queued: g.live.len(), ..g.stats }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use glam::DVec3;
    use std::sync::Arc;
    use trompe_core::camera::Camera;
    use trompe_core::geometry::Aabb;
    use trompe_core::impostor::{ImpostorPlane, Resolution};
    use trompe_core::target::RenderTarget;

    pub fn plane() -> ImpostorPlane {
        let cam = Camera::from_pose(&"0,0,0,0,0".parse().unwrap(), 60.0, 64, 48).unwrap();
        let b = Aabb::new(DVec3::new(10.0, -1.0, -1.0), DVec3::new(12.0, 1.0, 1.0));
        ImpostorPlane::plan(&b, &cam, &Resolution::default()).unwrap()
    }

    fn job(session: u64, object: u32, generation: u64, priority: f64) -> Job {
        Job { key: JobKey { session, object }, generation, target: RenderTarget::Impostor(plane()), priority, viewpoint_seq: 0 }
    }

    #[test]
    fn the_highest_priority_job_comes_first() {
        let q = InProcessQueue::new();
        for (o, p) in [(1, 5.0), (2, 50.0), (3, 0.5), (4, 20.0)] {
            q.submit(job(1, o, 1, p));
        }
        let order: Vec<u32> = (0..4).map(|_| q.pop(Duration::ZERO).unwrap().key.object).collect();
        assert_eq!(order, [2, 4, 1, 3]);
        assert!(q.pop(Duration::ZERO).is_none());
    }

    #[test]
    fn a_newer_request_supersedes_the_queued_one() {
        let q = InProcessQueue::new();
        q.submit(job(1, 7, 1, 100.0));
        q.submit(job(1, 8, 1, 10.0));
        q.submit(job(1, 7, 2, 1.0));
        let first = q.pop(Duration::ZERO).unwrap();
        assert_eq!((first.key.object, first.generation), (8, 1), "the superseded job's old priority is gone");
        let second = q.pop(Duration::ZERO).unwrap();
        assert_eq!((second.key.object, second.generation), (7, 2));
        assert!(q.pop(Duration::ZERO).is_none());
        assert_eq!(q.stats().superseded, 1);
    }

    #[test]
    fn cancelled_and_reprioritized_jobs_change_what_comes_next() {
        let q = InProcessQueue::new();
        q.submit(job(1, 1, 1, 10.0));
        q.submit(job(1, 2, 1, 20.0));
        q.submit(job(1, 3, 1, 30.0));
        assert!(q.cancel(&JobKey { session: 1, object: 3 }));
        assert!(!q.cancel(&JobKey { session: 1, object: 3 }));
        assert!(q.reprioritize(&JobKey { session: 1, object: 1 }, 99.0));
        assert!(!q.reprioritize(&JobKey { session: 1, object: 42 }, 99.0));
        let a = q.pop(Duration::ZERO).unwrap();
        assert_eq!((a.key.object, a.priority), (1, 99.0));
        assert_eq!(q.pop(Duration::ZERO).unwrap().key.object, 2);
        assert!(q.pop(Duration::ZERO).is_none());
        assert_eq!(q.stats().cancelled, 1);
    }

    #[test]
    fn cancelling_a_session_leaves_the_others() {
        let q = InProcessQueue::new();
        q.submit(job(1, 1, 1, 1.0));
        q.submit(job(2, 1, 1, 2.0));
        q.submit(job(1, 2, 1, 3.0));
        assert_eq!(q.cancel_session(1), 2);
        assert_eq!(q.pop(Duration::ZERO).unwrap().key.session, 2);
        assert!(q.pop(Duration::ZERO).is_none());
    }

    #[test]
    fn a_waiting_worker_wakes_for_new_work_and_for_close() {
        let q = Arc::new(InProcessQueue::new());
        let q2 = q.clone();
        let t = std::thread::spawn(move || q2.pop(Duration::from_secs(10)).map(|j| j.key.object));
        std::thread::sleep(Duration::from_millis(20));
        q.submit(job(1, 9, 1, 1.0));
        assert_eq!(t.join().unwrap(), Some(9));
        let q3 = q.clone();
        let t = std::thread::spawn(move || q3.pop(Duration::from_secs(10)));
        std::thread::sleep(Duration::from_millis(20));
        q.close();
        assert!(t.join().unwrap().is_none());
    }

    #[test]
    fn many_resubmissions_do_not_grow_the_heap_without_bound() {
        let q = InProcessQueue::new();
        for g in 0..10_000 {
            q.submit(job(1, (g % 10) as u32, g, g as f64));
        }
        assert_eq!(q.stats().queued, 10);
        assert!(q.inner.lock().unwrap().heap.len() <= 4 * 10 + 64 + 1);
    }
}
