//! Render jobs between sessions and workers. [`JobQueue`] is the boundary:
//! [`InProcessQueue`] serves the embedded one-process server,
//! [`redis_queue::RedisQueue`] clusters of processes and machines through
//! one Redis server (its keys and Lua scripts live in that module alone),
//! and [`worker::WorkerPool`] threads take the best job from either, render
//! it and hand the image to a [`ResultSink`].

mod in_process;
mod job;
pub mod redis_queue;
pub mod worker;

pub use in_process::InProcessQueue;
pub use job::{Job, JobKey, JobQueue, JobResult, QueueStats, ResultSink};
