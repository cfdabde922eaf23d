//! What a client may spend before and around admission: connections (all
//! of them, and per address), time (to send its headers, to say Hello, to
//! stay silent) and failed logins per address. Each limit refuses with a
//! reason that names it; the rest of the server goes on serving.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The connection limits of a server; [`Limits::default`] is what `trompe
/// serve` uses without flags.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// TCP connections open at once, WebSockets included.
    pub max_connections: usize,
    /// TCP connections open at once from one address.
    pub max_per_address: usize,
    /// Time to send a request's headers (also a kept-alive connection's
    /// next request).
    pub header_timeout: Duration,
    /// Time from the upgrade to the Hello; a challenge expires with it.
    pub hello_timeout: Duration,
    /// A session that sends nothing (not even a pong) this long is closed.
    pub idle_timeout: Duration,
    /// A session is pinged this often.
    pub ping_interval: Duration,
    /// Failed logins one address may make in a burst...
    pub failed_login_burst: u32,
    /// ...and per second after it.
    pub failed_logins_per_s: f64,
    /// A session's viewpoints are decided at most this often; between
    /// decisions only the newest waits (the page sends at most 20 a second).
    pub viewpoint_interval: Duration,
    /// Messages read from one session's socket per second at most, after a
    /// burst of [`READ_BURST`]: past it the server stops reading until the
    /// rate allows, so a client that floods waits on its own TCP window
    /// and costs the server no parsing (the page sends at most 20 a second).
    pub max_messages_per_s: f64,
    /// Jobs of one session submitted and not finished at once; its other
    /// requests wait in the session, the best first.
    pub max_jobs_per_session: usize,
    /// Bytes queued for one session's client at most, past which its
    /// lowest-priority impostors are dropped ([`crate::outbox`]).
    pub max_output_per_session: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_connections: 1024,
            max_per_address: 32,
            header_timeout: Duration::from_secs(10),
            hello_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
            ping_interval: Duration::from_secs(20),
            failed_login_burst: 8,
            failed_logins_per_s: 2.0,
            viewpoint_interval: Duration::from_millis(20),
            max_messages_per_s: 300.0,
            max_jobs_per_session: 64,
            max_output_per_session: crate::outbox::DEFAULT_CAP,
        }
    }
}

/// Messages a session may send at once before [`Limits::max_messages_per_s`] holds it back.
pub const READ_BURST: f64 = 64.0;

/// The earliest a session's socket is read again: a generic cell rate
/// (token bucket) of `rate` messages a second with a burst of
/// [`READ_BURST`], kept as the theoretical arrival time of the next one.
#[derive(Clone, Copy, Debug)]
pub struct ReadPace {
    interval: Duration,
    tat: tokio::time::Instant,
}

impl ReadPace {
    pub fn new(rate: f64) -> Self {
        ReadPace { interval: Duration::from_secs_f64(1.0 / rate), tat: tokio::time::Instant::now() }
    }

    /// Counts one message read at `now`.
    pub fn read(&mut self, now: tokio::time::Instant) {
        self.tat = self.tat.max(now) + self.interval;
    }

    /// When the next message may be read.
    pub fn next(&self) -> tokio::time::Instant {
        self.tat.checked_sub(self.interval.mul_f64(READ_BURST)).unwrap_or(self.tat)
    }
}

/// Open connections, in all and per address.
#[derive(Debug, Default)]
pub struct Connections {
    open: Mutex<Open>,
}

#[derive(Debug, Default)]
struct Open {
    total: usize,
    by_address: HashMap<IpAddr, usize>,
}

/// A connection counted in [`Connections`] until it is dropped.
#[derive(Debug)]
pub struct Slot {
    connections: Arc<Connections>,
    address: IpAddr,
}

impl Connections {
    /// A slot for a new connection from `address`, or why there is none.
    pub fn admit(self: &Arc<Self>, address: IpAddr, limits: &Limits) -> Result<Slot, String> {
        let mut open = self.open.lock().expect("the connection count is never left poisoned");
        if open.total >= limits.max_connections {
            return Err(format!("the server is full ({} connections); try again later", limits.max_connections));
        }
        let mine = open.by_address.entry(address).or_default();
        if *mine >= limits.max_per_address {
            return Err(format!("too many connections from {address} (limit {}); close some tabs", limits.max_per_address));
        }
        *mine += 1;
        open.total += 1;
        Ok(Slot { connections: self.clone(), address })
    }

    /// Connections open now.
    pub fn total(&self) -> usize {
        self.open.lock().expect("the connection count is never left poisoned").total
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut open = self.connections.open.lock().expect("the connection count is never left poisoned");
        open.total -= 1;
        if let Some(n) = open.by_address.get_mut(&self.address) {
            *n -= 1;
            if *n == 0 {
                open.by_address.remove(&self.address);
            }
        }
    }
}

/// Failed logins per address, as token buckets: `failed_login_burst`
/// at first, refilled at `failed_logins_per_s`. An address with an empty
/// bucket is refused before it can try again.
#[derive(Default)]
pub struct FailedLogins {
    buckets: Mutex<HashMap<IpAddr, Bucket>>,
}

#[derive(Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// Past this many addresses, full buckets are forgotten.
const PRUNE_ABOVE: usize = 4096;

impl Bucket {
    fn refilled(self, now: Instant, limits: &Limits) -> Bucket {
        let gained = now.saturating_duration_since(self.at).as_secs_f64() * limits.failed_logins_per_s;
        Bucket { tokens: (self.tokens + gained).min(f64::from(limits.failed_login_burst)), at: now }
    }
}

impl FailedLogins {
    /// Ok when `address` may try to log in; else how many seconds until it may.
    pub fn check(&self, address: IpAddr, limits: &Limits) -> Result<(), f64> {
        let buckets = self.buckets.lock().expect("the buckets are never left poisoned");
        let Some(bucket) = buckets.get(&address).map(|b| b.refilled(Instant::now(), limits)) else { return Ok(()) };
        if bucket.tokens >= 1.0 {
            Ok(())
        } else {
            Err((1.0 - bucket.tokens) / limits.failed_logins_per_s)
        }
    }

    /// Counts a failed login from `address`.
    pub fn failed(&self, address: IpAddr, limits: &Limits) {
        let now = Instant::now();
        let mut buckets = self.buckets.lock().expect("the buckets are never left poisoned");
        if buckets.len() > PRUNE_ABOVE {
            let full = f64::from(limits.failed_login_burst);
            buckets.retain(|_, b| b.refilled(now, limits).tokens < full);
        }
        let fresh = Bucket { tokens: f64::from(limits.failed_login_burst), at: now };
        let bucket = buckets.get(&address).map_or(fresh, |b| b.refilled(now, limits));
        buckets.insert(address, Bucket { tokens: (bucket.tokens - 1.0).max(0.0), ..bucket });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_are_paced_to_the_rate_after_a_burst() {
        let mut pace = ReadPace::new(100.0);
        let start = tokio::time::Instant::now();
        // A client that always has another message waiting, for 2 s: each
        // is read as soon as the pace allows.
        let (mut now, mut read) = (start, 0);
        while now < start + Duration::from_secs(2) {
            now = now.max(pace.next());
            pace.read(now);
            read += 1;
        }
        // The burst at once, then 100 a second.
        assert!((READ_BURST as usize + 199..=READ_BURST as usize + 202).contains(&read), "{read} read in 2 s");
        // An idle client earns its burst back, and no more.
        let later = now + Duration::from_secs(10);
        let mut at_once = 0;
        while pace.next() <= later {
            pace.read(later);
            at_once += 1;
        }
        assert_eq!(at_once, READ_BURST as usize + 1);
    }

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    #[test]
    fn connections_are_capped_in_all_and_per_address_and_freed_on_drop() {
        let limits = Limits { max_connections: 3, max_per_address: 2, ..Limits::default() };
        let c = Arc::new(Connections::default());
        let a1 = c.admit(ip("10.0.0.1"), &limits).unwrap();
        let _a2 = c.admit(ip("10.0.0.1"), &limits).unwrap();
        assert!(c.admit(ip("10.0.0.1"), &limits).unwrap_err().contains("from 10.0.0.1 (limit 2)"));
        let _b = c.admit(ip("10.0.0.2"), &limits).unwrap();
        assert!(c.admit(ip("10.0.0.3"), &limits).unwrap_err().contains("full (3 connections)"));
        drop(a1);
        assert_eq!(c.total(), 2);
        let _a3 = c.admit(ip("10.0.0.1"), &limits).unwrap();
    }

    #[test]
    fn failed_logins_empty_a_bucket_that_refills() {
        let limits = Limits { failed_login_burst: 3, failed_logins_per_s: 20.0, ..Limits::default() };
        let f = FailedLogins::default();
        let a = ip("10.0.0.1");
        for _ in 0..3 {
            assert_eq!(f.check(a, &limits), Ok(()));
            f.failed(a, &limits);
        }
        let wait = f.check(a, &limits).unwrap_err();
        assert!(wait > 0.0 && wait <= 0.05, "{wait}");
        assert_eq!(f.check(ip("10.0.0.2"), &limits), Ok(()), "other addresses are not affected");
        std::thread::sleep(Duration::from_millis(60));
        assert_eq!(f.check(a, &limits), Ok(()));
    }
}
