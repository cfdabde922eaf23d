//! Routes finished jobs from render workers to the session that asked.

use std::collections::HashMap;
use std::sync::Mutex;
use tokio::sync::mpsc::UnboundedSender;
use trompe_queue::{JobResult, ResultSink};

#[derive(Default)]
pub struct ResultHub {
    sessions: Mutex<HashMap<u64, UnboundedSender<JobResult>>>,
}

impl ResultHub {
    pub fn register(&self, session: u64, tx: UnboundedSender<JobResult>) {
        self.sessions.lock().unwrap().insert(session, tx);
    }

    pub fn remove(&self, session: u64) {
        self.sessions.lock().unwrap().remove(&session);
    }

    pub fn sessions(&self) -> usize {
        self.sessions.lock().unwrap().len()
    }
}

impl ResultSink for ResultHub {
    /// Results for a session that has gone are dropped.
    fn deliver(&self, result: JobResult) {
        if let Some(tx) = self.sessions.lock().unwrap().get(&result.key.session) {
            let _ = tx.send(result);
        }
    }
}
