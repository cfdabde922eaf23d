//! How many of a session's jobs are in the queue at once: at most a cap of
//! objects have a job submitted and not yet finished; the session's other
//! requests wait here, the highest priority first, and are submitted as
//! jobs finish. A newer request for a waiting object replaces it (the
//! superseded one is never submitted); one for an object already in flight
//! goes to the queue at once, where it replaces the queued job of the same
//! key, so it takes no second place.
//!
//! The queue then never holds more than the cap of one session's jobs, so a
//! session that wants ten thousand impostors costs the queue (in-process or
//! Redis) no more than one that wants the cap, and the round robin between
//! sessions reaches the others at once.

use std::cmp::Ordering;
use std::collections::{BTreeSet, HashMap};
use trompe_core::job::Job;

/// A priority as a total order (larger first when iterated from the back).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Rank(f64);

impl Eq for Rank {}

impl Ord for Rank {
    fn cmp(&self, o: &Self) -> Ordering {
        self.0.total_cmp(&o.0)
    }
}

impl PartialOrd for Rank {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// One session's jobs in the queue, and those waiting for a place there.
#[derive(Debug)]
pub struct InFlight {
    cap: usize,
    /// Objects with a job in the queue or being rendered: the newest
    /// generation submitted for each, and its priority.
    submitted: HashMap<u32, (u64, f64)>,
    /// Requests not yet submitted, one per object...
    waiting: HashMap<u32, Job>,
    /// ...in priority order (the newest-requested object last among equals).
    order: BTreeSet<(Rank, std::cmp::Reverse<u64>, u32)>,
}

impl InFlight {
    /// At most `cap` objects' jobs in flight at once (at least one).
    pub fn new(cap: usize) -> Self {
        InFlight { cap: cap.max(1), submitted: HashMap::new(), waiting: HashMap::new(), order: BTreeSet::new() }
    }

    pub fn cap(&self) -> usize {
        self.cap
    }

    /// Objects with a job submitted and not finished.
    pub fn in_flight(&self) -> usize {
        self.submitted.len()
    }

    /// Requests waiting for a place in the queue.
    pub fn waiting(&self) -> usize {
        self.waiting.len()
    }

    fn order_key(job: &Job) -> (Rank, std::cmp::Reverse<u64>, u32) {
        (Rank(job.priority), std::cmp::Reverse(job.generation), job.key.object)
    }

    fn unwait(&mut self, object: u32) -> Option<Job> {
        let job = self.waiting.remove(&object)?;
        self.order.remove(&Self::order_key(&job));
        Some(job)
    }

    /// New requests: the jobs to submit now (those for objects already in
    /// flight, then the best waiting ones while there is room).
    pub fn admit(&mut self, jobs: Vec<Job>) -> Vec<Job> {
        let mut now = Vec::new();
        for job in jobs {
            let object = job.key.object;
            self.unwait(object);
            match self.submitted.get_mut(&object) {
                Some((generation, priority)) => {
                    if job.generation >= *generation {
                        (*generation, *priority) = (job.generation, job.priority);
                    }
                    now.push(job);
                }
                None => {
                    self.order.insert(Self::order_key(&job));
                    self.waiting.insert(object, job);
                }
            }
        }
        now.extend(self.release());
        now
    }

    /// The best waiting jobs that fit in the queue now.
    pub fn release(&mut self) -> Vec<Job> {
        let mut now = Vec::new();
        while self.submitted.len() < self.cap {
            let Some(&(_, _, object)) = self.order.last() else { break };
            let job = self.unwait(object).expect("every ordered object waits");
            self.submitted.insert(object, (job.generation, job.priority));
            now.push(job);
        }
        now
    }

    /// A job's result (or failure) came back: its object's place is free
    /// once the newest job submitted for it has. The priority of the
    /// newest job submitted for the object (0 when none is known).
    pub fn finished(&mut self, object: u32, generation: u64) -> f64 {
        match self.submitted.get(&object) {
            Some(&(newest, priority)) if generation >= newest => {
                self.submitted.remove(&object);
                priority
            }
            Some(&(_, priority)) => priority,
            None => 0.0,
        }
    }

    /// A request no longer wanted: true when its job is in the queue (the
    /// queue is to drop it); a waiting one is just forgotten.
    pub fn cancel(&mut self, object: u32) -> bool {
        self.unwait(object);
        self.submitted.remove(&object).is_some()
    }

    /// A request's new priority: true when its job is in the queue (the
    /// queue is to re-rank it); a waiting one is re-ranked here.
    pub fn reprioritize(&mut self, object: u32, priority: f64) -> bool {
        if let Some(mut job) = self.unwait(object) {
            job.priority = priority;
            self.order.insert(Self::order_key(&job));
            self.waiting.insert(object, job);
            return false;
        }
        match self.submitted.get_mut(&object) {
            Some((_, p)) => {
                *p = priority;
                true
            }
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;
    use trompe_core::camera::Camera;
    use trompe_core::geometry::Aabb;
    use trompe_core::impostor::{ImpostorPlane, Resolution};
    use trompe_core::job::JobKey;
    use trompe_core::target::RenderTarget;
    use trompe_queue::{InProcessQueue, JobQueue};

    fn job(session: u64, object: u32, generation: u64, priority: f64) -> Job {
        let cam = Camera::from_pose(&"0,0,0,0,0".parse().unwrap(), 60.0, 64, 48).unwrap();
        let b = Aabb::new(glam::DVec3::new(10.0, -1.0, -1.0), glam::DVec3::new(12.0, 1.0, 1.0));
        let target = RenderTarget::Impostor(ImpostorPlane::plan(&b, &cam, &Resolution::default()).unwrap());
        Job { key: JobKey { session, object }, generation, target, priority, viewpoint_seq: 1, strata: None }
    }

    /// Ten thousand wanted impostors through the in-process queue, its
    /// worker loop played here: the session never has more than the cap
    /// queued, every wanted one (the newest request of each, none
    /// cancelled) arrives exactly once, and another session's one job,
    /// submitted after all of them, is the next but one popped.
    #[test]
    fn ten_thousand_wanted_impostors_keep_at_most_the_cap_in_flight_and_all_arrive() {
        const WANTED: u32 = 10_000;
        const CAP: usize = 64;
        let queue = InProcessQueue::new();
        let mut flight = InFlight::new(CAP);
        let first: Vec<Job> = (0..WANTED).map(|o| job(1, o, 1, (o % 97) as f64)).collect();
        queue.submit_all(flight.admit(first));
        assert_eq!((flight.in_flight(), flight.waiting()), (CAP, WANTED as usize - CAP));
        // Newer requests for some waiting ones, and some no longer wanted.
        queue.submit_all(flight.admit((0..WANTED).step_by(10).map(|o| job(1, o, 2, 1000.0)).collect()));
        let cancelled: Vec<u32> = (5..WANTED).step_by(1000).collect();
        for &o in &cancelled {
            if flight.cancel(o) {
                queue.cancel(&JobKey { session: 1, object: o });
            }
        }
        queue.submit(job(2, 0, 1, 0.0));
        let mut got: HashMap<u32, u64> = HashMap::new();
        let mut pops = 0;
        let mut other_at = None;
        while let Some(j) = queue.pop(Duration::ZERO) {
            pops += 1;
            if j.key.session == 2 {
                other_at = Some(pops);
                continue;
            }
            assert!(got.insert(j.key.object, j.generation).is_none(), "object {} popped twice", j.key.object);
            flight.finished(j.key.object, j.generation);
            queue.submit_all(flight.release());
            assert!(flight.in_flight() <= CAP);
            let mine = queue.stats().queued - other_at.is_none() as usize;
            assert!(mine <= CAP, "pop {pops}: {mine} of the session's jobs queued");
        }
        assert!(other_at.is_some_and(|at| at <= 2), "the other session's job came at pop {other_at:?}");
        assert_eq!(got.len(), WANTED as usize - cancelled.len(), "every wanted impostor arrives");
        for (o, g) in got {
            assert!(!cancelled.contains(&o));
            assert_eq!(g, if o % 10 == 0 { 2 } else { 1 }, "object {o}: the newest request");
        }
        assert_eq!((flight.in_flight(), flight.waiting()), (0, 0));
    }

    struct Channel(std::sync::Mutex<std::sync::mpsc::Sender<trompe_core::job::JobResult>>);

    impl trompe_queue::ResultSink for Channel {
        fn deliver(&self, r: trompe_core::job::JobResult) {
            let _ = self.0.lock().unwrap().send(r);
        }
    }

    /// The same through a real Redis, a worker popping and delivering and
    /// the gateway reading the results back: the session never has more
    /// than the cap queued in Redis, every wanted job arrives once, and
    /// another session's job, submitted after them, is popped next but one.
    #[test]
    fn through_redis_the_cap_holds_and_all_arrive() {
        use trompe_queue::redis_queue::{server::RedisServer, RedisQueue};
        use trompe_queue::ResultSink;
        const WANTED: u32 = 2_000;
        const CAP: usize = 64;
        let server = RedisServer::start().expect("redis-server starts (apt-get install redis-server)");
        let gateway = RedisQueue::connect(&server.url(), "test").unwrap();
        let worker = RedisQueue::connect(&server.url(), "test").unwrap();
        let g = gateway.claim_gateway().unwrap();
        gateway.publish_scene("test", "{}").unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let _reader = gateway.serve_results(g, ("test".into(), "{}".into()), std::sync::Arc::new(Channel(std::sync::Mutex::new(tx))));
        let _beat = worker.heartbeat(1);
        let (mine, other) = (RedisQueue::session_base(g) + 1, RedisQueue::session_base(g) + 2);
        let mut flight = InFlight::new(CAP);
        gateway.submit_all(flight.admit((0..WANTED).map(|o| job(mine, o, 1, (o % 97) as f64)).collect()));
        gateway.submit(job(other, 0, 1, 0.0));
        let mut got = std::collections::HashSet::new();
        let (mut pops, mut other_at) = (0, None);
        while got.len() < WANTED as usize {
            let j = worker.pop(Duration::from_secs(30)).expect("a job within 30 s");
            pops += 1;
            let image = Err("not rendered: the queue is under test".to_string());
            let r = trompe_core::job::JobResult {
                key: j.key,
                generation: j.generation,
                target: j.target,
                viewpoint_seq: 1,
                image,
                render_ms: 0.0,
                reused: false,
            };
            worker.deliver(r);
            let back = rx.recv_timeout(Duration::from_secs(30)).expect("the gateway reads the result back");
            if back.key.session == other {
                other_at = Some(pops);
                continue;
            }
            assert!(got.insert(back.key.object), "object {} delivered twice", back.key.object);
            flight.finished(back.key.object, back.generation);
            gateway.submit_all(flight.release());
            let queued = gateway.stats().queued - other_at.is_none() as usize;
            assert!(queued <= CAP, "pop {pops}: {queued} of the session's jobs queued in Redis");
        }
        assert!(other_at.is_some_and(|at| at <= 2), "the other session's job came at pop {other_at:?}");
        assert_eq!((flight.in_flight(), flight.waiting()), (0, 0));
        worker.close();
        gateway.close();
    }

    #[test]
    fn the_best_waiting_job_goes_first_and_reprioritizing_reorders_them() {
        let mut flight = InFlight::new(1);
        let now = flight.admit(vec![job(1, 1, 1, 1.0), job(1, 2, 1, 5.0), job(1, 3, 1, 3.0)]);
        assert_eq!(now.iter().map(|j| j.key.object).collect::<Vec<_>>(), [2]);
        assert!(!flight.reprioritize(1, 10.0), "waiting: re-ranked here");
        assert!(flight.reprioritize(2, 0.5), "in the queue: the queue re-ranks it");
        flight.finished(2, 1);
        assert_eq!(flight.release().iter().map(|j| (j.key.object, j.priority)).collect::<Vec<_>>(), [(1, 10.0)]);
        // An older generation's result does not free the place of a newer one.
        assert_eq!(flight.admit(vec![job(1, 1, 2, 10.0)]).len(), 1, "in flight: goes to the queue at once");
        flight.finished(1, 1);
        assert!(flight.release().is_empty());
        flight.finished(1, 2);
        assert_eq!(flight.release().iter().map(|j| j.key.object).collect::<Vec<_>>(), [3]);
    }
}
