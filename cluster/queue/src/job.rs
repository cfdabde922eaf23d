//! The queue interface both back ends implement, and where workers hand
//! finished jobs.

use std::time::Duration;
pub use trompe_core::job::{Job, JobKey, JobResult};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct QueueStats {
    pub queued: usize,
    pub submitted: u64,
    pub superseded: u64,
    pub cancelled: u64,
    /// Jobs put back after their worker died (a cluster queue's leases).
    pub requeued: u64,
    /// Results a gateway read and dropped: not for a job it issued and
    /// waits for (forged, or not adding up). This process's count; the
    /// cluster's is the `dropped` field of the queue's Redis stats.
    pub dropped_results: u64,
    /// Jobs given up after [`MAX_ATTEMPTS`](crate::redis_queue::MAX_ATTEMPTS)
    /// failed attempts (renders that panicked, workers that died on them)
    /// and put on the dead-letter list.
    pub dead_lettered: u64,
}

pub trait JobQueue: Send + Sync {
    /// Queues a job, replacing any queued job with the same key.
    fn submit(&self, job: Job);
    /// Queues the jobs of one viewpoint (one session); a queue across the
    /// network sends them in one round trip.
    fn submit_all(&self, jobs: Vec<Job>) {
        jobs.into_iter().for_each(|j| self.submit(j));
    }
    /// Drops a queued job; false if it was not queued (taken or never there).
    fn cancel(&self, key: &JobKey) -> bool;
    /// Changes a queued job's priority; false if it is not queued.
    fn reprioritize(&self, key: &JobKey, priority: f64) -> bool;
    /// Drops every queued job of a session; returns how many.
    fn cancel_session(&self, session: u64) -> usize;
    /// The highest-priority job, waiting up to `timeout` for one. `None` on
    /// timeout or once the queue is closed.
    fn pop(&self, timeout: Duration) -> Option<Job>;
    /// A job whose render panicked, handed back by the worker that popped
    /// it: the queue retries it, or after too many attempts gives it up
    /// and tells whoever asked that it failed. False where the queue does
    /// not retry: the worker then delivers the failure itself.
    fn retry(&self, _job: &Job, _why: &str) -> bool {
        false
    }
    /// Wakes every waiting worker and refuses further work.
    fn close(&self);
    fn stats(&self) -> QueueStats;
}

pub trait ResultSink: Send + Sync {
    fn deliver(&self, result: JobResult);
}
