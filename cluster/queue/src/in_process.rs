//! The in-process [`JobQueue`] of the embedded one-process server: a
//! priority heap per session behind one mutex, workers waiting on a
//! condition variable.
//!
//! Jobs are keyed by (session, object). Submitting a job whose key is
//! already queued replaces it (the newer request supersedes the older).
//! Workers take the sessions' jobs in turn, round robin, and within a
//! session the highest priority first, so that one session's thousand jobs
//! do not hold back another's one (the Redis queue serves sessions the same
//! way).

use crate::{Job, JobKey, JobQueue, QueueStats};
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::ops::Bound;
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

/// One session's queued jobs.
#[derive(Default)]
struct SessionJobs {
    /// May hold stale entries; `live` says which seq is current per key.
    heap: BinaryHeap<Entry>,
    live: HashMap<JobKey, (u64, Job)>,
}

impl SessionJobs {
    fn push(&mut self, e: Entry) {
        self.heap.push(e);
        // Stale entries are skipped on pop; compact when they dominate, so
        // that resubmitting and reprioritizing keep the heap bounded.
        if self.heap.len() > 64 && self.heap.len() > 4 * self.live.len() {
            let SessionJobs { heap, live } = self;
            heap.retain(|e| live.get(&e.key).is_some_and(|(s, _)| *s == e.seq));
        }
    }

    fn pop(&mut self) -> Option<Job> {
        while let Some(e) = self.heap.pop() {
            if self.live.get(&e.key).is_some_and(|(s, _)| *s == e.seq) {
                return self.live.remove(&e.key).map(|(_, job)| job);
            }
        }
        None
    }
}

#[derive(Default)]
struct Inner {
    sessions: BTreeMap<u64, SessionJobs>,
    /// The session a worker took a job from last: the next one after it
    /// goes first.
    last_served: Option<u64>,
    next_seq: u64,
    closed: bool,
    stats: QueueStats,
}

impl Inner {
    fn queued(&self) -> usize {
        self.sessions.values().map(|s| s.live.len()).sum()
    }

    /// The best job of the first session after the last one served that
    /// has any; sessions left with nothing are dropped.
    fn pop(&mut self) -> Option<Job> {
        let after = self.last_served.map_or(Bound::Unbounded, Bound::Excluded);
        let order: Vec<u64> = self.sessions.range((after, Bound::Unbounded)).chain(self.sessions.range(..)).map(|(id, _)| *id).collect();
        for id in order {
            let Some(jobs) = self.sessions.get_mut(&id) else { continue };
            let job = jobs.pop();
            if jobs.live.is_empty() {
                self.sessions.remove(&id);
            }
            if job.is_some() {
                self.last_served = Some(id);
                return job;
            }
        }
        None
    }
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
        let key = job.key;
        let jobs = g.sessions.entry(key.session).or_default();
        let superseded = jobs.live.insert(key, (seq, job)).is_some();
        jobs.push(Entry { priority: jobs.live[&key].1.priority, seq, key });
        g.stats.superseded += superseded as u64;
        drop(g);
        self.ready.notify_one();
    }

    fn cancel(&self, key: &JobKey) -> bool {
        let mut g = self.inner.lock().unwrap();
        let gone = g.sessions.get_mut(&key.session).is_some_and(|s| s.live.remove(key).is_some());
        g.stats.cancelled += gone as u64;
        gone
    }

    fn reprioritize(&self, key: &JobKey, priority: f64) -> bool {
        let mut g = self.inner.lock().unwrap();
        let seq = g.next_seq;
        let Some(jobs) = g.sessions.get_mut(&key.session) else { return false };
        let Some((s, job)) = jobs.live.get_mut(key) else { return false };
        *s = seq;
        job.priority = priority;
        jobs.push(Entry { priority, seq, key: *key });
        g.next_seq += 1;
        true
    }

    fn cancel_session(&self, session: u64) -> usize {
        let mut g = self.inner.lock().unwrap();
        let n = g.sessions.remove(&session).map_or(0, |s| s.live.len());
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
            if let Some(job) = g.pop() {
                return Some(job);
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
        QueueStats { queued: g.queued(), ..g.stats }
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
        Job {
            key: JobKey { session, object },
            generation,
            target: RenderTarget::Impostor(plane()),
            priority,
            viewpoint_seq: 0,
            strata: None,
        }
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
        assert!(q.inner.lock().unwrap().sessions[&1].heap.len() <= 4 * 10 + 64 + 1);
    }

    #[test]
    fn many_reprioritizations_do_not_grow_the_heap_without_bound() {
        let q = InProcessQueue::new();
        for o in 0..10 {
            q.submit(job(1, o, 1, 1.0));
        }
        for i in 0..100_000 {
            assert!(q.reprioritize(&JobKey { session: 1, object: (i % 10) as u32 }, i as f64));
        }
        assert_eq!(q.stats().queued, 10);
        assert!(q.inner.lock().unwrap().sessions[&1].heap.len() <= 4 * 10 + 64 + 1);
        // The last priorities still order the jobs.
        let order: Vec<u32> = (0..10).map(|_| q.pop(Duration::ZERO).unwrap().key.object).collect();
        assert_eq!(order, [9, 8, 7, 6, 5, 4, 3, 2, 1, 0]);
    }

    #[test]
    fn sessions_are_served_in_turn_whatever_their_priorities() {
        let q = InProcessQueue::new();
        for o in 0..1000 {
            q.submit(job(1, o, 1, 1e6 + o as f64));
        }
        q.submit(job(2, 0, 1, 1e-3));
        q.submit(job(3, 0, 1, 1e-3));
        q.submit(job(3, 1, 1, 2e-3));
        let sessions: Vec<u64> = (0..6).map(|_| q.pop(Duration::ZERO).unwrap().key.session).collect();
        assert_eq!(sessions, [1, 2, 3, 1, 3, 1], "one job of each session with work, in turn");
        assert_eq!(q.stats().queued, 1000 - 3);
        // Within a session, still the highest priority first.
        assert_eq!(q.pop(Duration::ZERO).unwrap().key.object, 996);
        assert_eq!(q.cancel_session(1), 996);
        assert!(q.pop(Duration::ZERO).is_none());
        assert!(q.inner.lock().unwrap().sessions.is_empty(), "no session is kept once its jobs are gone");
    }
}
