//! The Redis queue against a real redis-server on a random port.

use super::server::RedisServer;
use super::*;
use crate::in_process::tests::plane;
use std::sync::mpsc;
use trompe_core::target::RenderTarget;

fn job(session: u64, object: u32, generation: u64, priority: f64) -> Job {
    Job {
        key: JobKey { session, object },
        generation,
        target: RenderTarget::Impostor(plane()),
        priority,
        viewpoint_seq: generation,
        strata: None,
    }
}

fn queue(server: &RedisServer) -> Arc<RedisQueue> {
    RedisQueue::connect(&server.url(), "test").unwrap()
}

/// A session id of a live gateway.
fn session(q: &RedisQueue, n: u64) -> u64 {
    RedisQueue::session_base(q.claim_gateway().unwrap()) + n
}

struct Channel(Mutex<mpsc::Sender<JobResult>>);
impl ResultSink for Channel {
    fn deliver(&self, r: JobResult) {
        let _ = self.0.lock().unwrap().send(r);
    }
}

/// A new gateway on `q` reading its results: a session id of it, its results.
fn reading(q: &Arc<RedisQueue>) -> (u64, mpsc::Receiver<JobResult>, JoinHandle<()>) {
    let g = q.claim_gateway().unwrap();
    let (tx, rx) = mpsc::channel();
    let reader = q.serve_results(g, ("test".into(), "{}".into()), Arc::new(Channel(Mutex::new(tx))));
    (RedisQueue::session_base(g) + 1, rx, reader)
}

fn result(job: &Job, width: u32, height: u32) -> JobResult {
    let rgba = (0..width * height * 4).map(|i| (i % 251) as u8).collect();
    JobResult {
        key: job.key,
        generation: job.generation,
        target: job.target,
        viewpoint_seq: job.viewpoint_seq,
        image: Ok(Image { width, height, rgba, reflectance: None }),
        render_ms: 2.5,
        reused: true,
    }
}

#[test]
fn priorities_supersession_cancel_and_reprioritize_behave_as_in_process() {
    let server = RedisServer::start().unwrap();
    let q = queue(&server);
    let s = session(&q, 1);
    for (o, p) in [(1, 5.0), (2, 50.0), (3, 0.5), (4, 20.0)] {
        q.submit(job(s, o, 1, p));
    }
    q.submit(job(s, 4, 2, 1.0));
    assert_eq!(q.stats().superseded, 1);
    assert!(q.cancel(&JobKey { session: s, object: 3 }));
    assert!(!q.cancel(&JobKey { session: s, object: 3 }));
    assert!(q.reprioritize(&JobKey { session: s, object: 1 }, 99.0));
    assert!(!q.reprioritize(&JobKey { session: s, object: 42 }, 99.0));
    assert_eq!(q.stats().queued, 3);
    let order: Vec<(u32, u64)> = (0..3).map(|_| q.pop(Duration::ZERO).map(|j| (j.key.object, j.generation)).unwrap()).collect();
    assert_eq!(order, [(1, 1), (2, 1), (4, 2)]);
    assert!(q.pop(Duration::ZERO).is_none());
    let st = q.stats();
    assert_eq!((st.queued, st.submitted, st.cancelled), (0, 5, 1));
}

#[test]
fn sessions_take_turns_so_a_flood_cannot_starve_another() {
    let server = RedisServer::start().unwrap();
    let q = queue(&server);
    let (flood, quiet, third) = (session(&q, 1), session(&q, 2), session(&q, 3));
    q.submit_all((0..200).map(|o| job(flood, o, 1, 1000.0 + o as f64)).collect());
    q.submit_all((0..3).map(|o| job(quiet, o, 1, 0.001 * o as f64)).collect());
    q.submit_all(vec![job(third, 0, 1, 5.0)]);
    let sessions: Vec<u64> = (0..8).map(|_| q.pop(Duration::ZERO).unwrap().key.session).collect();
    // Round robin in order of arrival while each has work, then the flood alone.
    assert_eq!(sessions, [flood, quiet, third, flood, quiet, flood, quiet, flood]);
    assert_eq!(q.stats().queued, 200 - 4);
    assert!(q.cancel_session(flood) == 196 && q.pop(Duration::ZERO).is_none());
}

#[test]
fn within_a_session_the_highest_priority_comes_first() {
    let server = RedisServer::start().unwrap();
    let q = queue(&server);
    let s = session(&q, 1);
    q.submit_all([(1, 5.0), (2, 50.0), (3, 0.5)].into_iter().map(|(o, p)| job(s, o, 1, p)).collect());
    let order: Vec<u32> = (0..3).map(|_| q.pop(Duration::ZERO).unwrap().key.object).collect();
    assert_eq!(order, [2, 1, 3]);
}

#[test]
fn a_blocked_worker_wakes_for_a_submit_from_another_process() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let s = session(&gateway, 1);
    // The timeout is far longer than any wake-up could take on a busy machine.
    let t = std::thread::spawn(move || worker.pop(Duration::from_secs(60)).map(|j| j.key.object));
    std::thread::sleep(Duration::from_millis(100));
    let t0 = Instant::now();
    gateway.submit(job(s, 9, 1, 1.0));
    assert_eq!(t.join().unwrap(), Some(9));
    assert!(t0.elapsed() < Duration::from_secs(30), "woken by the submit, not by the timeout");
}

#[test]
fn results_reach_the_gateway_that_asked_in_chunks_and_once() {
    let server = RedisServer::start().unwrap();
    let (gateway, other, worker) = (queue(&server), queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    let (_, rx2, _other_reader) = reading(&other);
    gateway.submit(job(s, 1, 1, 1.0));
    let j = worker.pop(Duration::from_secs(30)).unwrap();
    // 600x400 RGBA is 960000 bytes: four chunks.
    let sent = result(&j, 600, 400);
    let rgba = sent.image.as_ref().unwrap().rgba.clone();
    worker.deliver(sent);
    let got = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    assert_eq!((got.key, got.generation, got.render_ms, got.target, got.reused), (j.key, 1, 2.5, j.target, true));
    assert!(got.image.unwrap().rgba == rgba, "the chunks reassemble into the image");
    // A second delivery of the same lease publishes nothing.
    worker.held.lock().unwrap().insert((j.key, j.generation), format!("{s}:1:1"));
    worker.deliver(result(&j, 2, 2));
    assert!(rx.recv_timeout(Duration::from_millis(600)).is_err());
    assert!(rx2.try_recv().is_err(), "the other gateway got nothing");
    gateway.close();
    other.close();
}

#[test]
fn a_dead_workers_job_is_requeued_and_its_late_result_dropped() {
    let server = RedisServer::start().unwrap();
    let (gateway, dead, alive) = (queue(&server), queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    gateway.submit(job(s, 5, 1, 1.0));
    // The lease starts after t0, so nothing can be requeued before LEASE has passed.
    let t0 = Instant::now();
    let taken = dead.pop(Duration::from_secs(30)).unwrap();
    // No heartbeat: the lease runs out and the gateway's reaper requeues it.
    let again = alive.pop(LEASE * 30).expect("requeued");
    let waited = t0.elapsed();
    assert!(waited >= LEASE, "requeued after the lease: {waited:?}");
    assert_eq!((again.key, again.generation), (taken.key, taken.generation));
    assert_eq!(gateway.stats().requeued, 1);
    // The dead one wakes up late: its lease is gone, nothing is published.
    dead.deliver(result(&taken, 4, 4));
    alive.deliver(result(&again, 4, 4));
    assert_eq!(rx.recv_timeout(Duration::from_secs(5)).unwrap().key, again.key);
    assert!(rx.recv_timeout(Duration::from_millis(600)).is_err(), "delivered once");
    gateway.close();
}

#[test]
fn a_heartbeat_keeps_a_long_job_leased() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker, other) = (queue(&server), queue(&server), queue(&server));
    let (s, _rx, _reader) = reading(&gateway);
    let _beat = worker.heartbeat(1);
    gateway.submit(job(s, 5, 1, 1.0));
    assert!(worker.pop(Duration::from_secs(30)).is_some());
    assert!(other.pop(LEASE * 3).is_none(), "a live worker's job is not requeued");
    assert_eq!(worker.workers().unwrap().get(worker.holder()).map(|r| r.threads), Some(1));
    worker.close();
    gateway.close();
}

#[test]
fn after_a_redis_restart_the_gateway_submits_its_outstanding_jobs_again() {
    let mut server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    gateway.submit_all((0..3).map(|o| job(s, o, 1, o as f64)).collect());
    server.restart(Duration::from_millis(300)).unwrap();
    // Submitted while Redis was away or after it came back empty: all of them come back.
    gateway.submit(job(s, 3, 1, 10.0));
    let mut got = Vec::new();
    let t0 = Instant::now();
    while got.len() < 4 && t0.elapsed() < Duration::from_secs(60) {
        if let Some(j) = worker.pop(Duration::from_millis(200)) {
            worker.deliver(result(&j, 2, 2));
            got.push(rx.recv_timeout(Duration::from_secs(30)).unwrap().key.object);
        }
    }
    got.sort();
    assert_eq!(got, [0, 1, 2, 3], "each job once");
    gateway.close();
}

/// What a gateway submits again after a restart may already be with a
/// worker (popped after Redis came back) or rendered and on its way: it
/// is neither queued again while held nor handed to the session twice.
#[test]
fn a_job_submitted_again_is_rendered_and_delivered_once() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    gateway.submit(job(s, 7, 1, 1.0));
    let held = worker.pop(Duration::from_secs(30)).unwrap();
    // As after a restart: every outstanding job goes in again.
    gateway.restarted.store(true, Ordering::Relaxed);
    gateway.resend();
    assert!(worker.pop(Duration::ZERO).is_none(), "a held job is not queued again");
    // A newer generation of the same object is.
    gateway.submit(job(s, 8, 1, 1.0));
    gateway.submit(job(s, 8, 2, 1.0));
    assert_eq!(worker.pop(Duration::ZERO).map(|j| (j.key.object, j.generation)), Some((8, 2)));
    worker.deliver(result(&held, 2, 2));
    assert_eq!(rx.recv_timeout(Duration::from_secs(30)).unwrap().key.object, 7);
    // Submitted again after it was rendered, before its result was read:
    // rendered a second time, but the session sees it once.
    gateway.submit(job(s, 7, 1, 1.0));
    let twice = worker.pop(Duration::from_secs(30)).unwrap();
    assert_eq!((twice.key, twice.generation), (held.key, held.generation));
    worker.deliver(result(&twice, 2, 2));
    // A marker behind it on the same stream: once it arrives, the second
    // render has been read and dropped.
    gateway.submit(job(s, 9, 1, 1.0));
    let marker = worker.pop(Duration::from_secs(30)).unwrap();
    worker.deliver(result(&marker, 2, 2));
    assert_eq!(rx.recv_timeout(Duration::from_secs(30)).unwrap().key.object, 9, "the second render of 7 is not delivered");
    gateway.close();
}

/// Many jobs, two workers rendering them, and Redis restarted at points a
/// seed picks, while jobs are queued, held by a worker and on their way
/// back: every job reaches its session, and exactly once.
#[test]
fn through_restarts_at_random_points_every_job_arrives_exactly_once() {
    use rand::{Rng, SeedableRng};
    const JOBS: u32 = 150;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x7e57_ba5e);
    let mut server = RedisServer::start().unwrap();
    let gateway = queue(&server);
    let (s, rx, _reader) = reading(&gateway);
    let stop = Arc::new(AtomicBool::new(false));
    let workers: Vec<_> = (0..2u64)
        .map(|k| {
            let (w, stop) = (queue(&server), stop.clone());
            std::thread::spawn(move || {
                let mut rng = rand::rngs::StdRng::seed_from_u64(k);
                let beat = w.heartbeat(1);
                while !stop.load(Ordering::Relaxed) {
                    if let Some(j) = w.pop(Duration::from_millis(100)) {
                        std::thread::sleep(Duration::from_millis(rng.gen_range(0..8)));
                        w.deliver(result(&j, 2, 2));
                    }
                }
                w.close();
                beat.join().unwrap();
            })
        })
        .collect();
    let mut restarts: Vec<u32> = (0..3).map(|_| rng.gen_range(5..JOBS)).collect();
    restarts.sort();
    restarts.dedup();
    let mut arrived: HashMap<u32, usize> = HashMap::new();
    let count = |arrived: &mut HashMap<u32, usize>, r: JobResult| *arrived.entry(r.key.object).or_default() += 1;
    for o in 0..JOBS {
        gateway.submit(job(s, o, 1, rng.gen_range(0.0..100.0)));
        if restarts.contains(&o) {
            server.restart(Duration::from_millis(rng.gen_range(50..400))).unwrap();
        }
        if o % 8 == 0 {
            std::thread::sleep(Duration::from_millis(rng.gen_range(0..40)));
        }
        rx.try_iter().for_each(|r| count(&mut arrived, r));
    }
    let t0 = Instant::now();
    while (0..JOBS).any(|o| !arrived.contains_key(&o)) && t0.elapsed() < Duration::from_secs(120) {
        if let Ok(r) = rx.recv_timeout(Duration::from_millis(200)) {
            count(&mut arrived, r);
        }
    }
    // A second delivery would come within a lease or two of the first.
    let t1 = Instant::now();
    while t1.elapsed() < 2 * LEASE {
        if let Ok(r) = rx.recv_timeout(Duration::from_millis(100)) {
            count(&mut arrived, r);
        }
    }
    stop.store(true, Ordering::Relaxed);
    workers.into_iter().for_each(|w| w.join().unwrap());
    gateway.close();
    let missing: Vec<u32> = (0..JOBS).filter(|o| !arrived.contains_key(o)).collect();
    let twice: Vec<(u32, usize)> = arrived.iter().filter(|(_, n)| **n > 1).map(|(o, n)| (*o, *n)).collect();
    assert!(missing.is_empty() && twice.is_empty(), "restarts after jobs {restarts:?}: missing {missing:?}, more than once {twice:?}");
}

/// A result in the stream that no worker could have made (an image larger
/// than any job, or more chunks than its head announces) is dropped
/// before it is buffered, and the results after it arrive.
#[test]
fn results_whose_size_does_not_add_up_are_dropped() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    let mut c = gateway.open().unwrap();
    let head = |w: u32, h: u32| {
        let h = ResultHead {
            key: JobKey { session: s, object: 1 },
            generation: 1,
            target: RenderTarget::Impostor(plane()),
            viewpoint_seq: 1,
            render_ms: 1.0,
            reused: false,
            image: Ok((w, h)),
            glass: false,
        };
        serde_json::to_vec(&h).unwrap()
    };
    let stream = gateway.stream_for(s);
    let add = |c: &mut Connection, fields: &[(&str, Vec<u8>)]| {
        let mut cmd = redis::cmd("XADD");
        cmd.arg(&stream).arg("*");
        for (k, v) in fields {
            cmd.arg(*k).arg(v.as_slice());
        }
        cmd.query::<String>(c).unwrap();
    };
    // For a job the gateway did issue (object 1, generation 1), so that
    // only the sizes are wrong: larger than any job; 2x2 in a chunk of more
    // bytes than that; 2x2 in two chunks where the size needs one; 2x2
    // with 12 bytes of 16.
    gateway.submit(job(s, 1, 1, 1.0));
    let lease = |n: u32| format!("{s}:1:{n}").into_bytes();
    add(&mut c, &[("lease", lease(1)), ("chunks", b"1".to_vec()), ("head", head(1 << 20, 1 << 20))]);
    add(&mut c, &[("lease", lease(2)), ("chunks", b"1".to_vec()), ("head", head(2, 2))]);
    add(&mut c, &[("lease", lease(2)), ("chunk", vec![7; 20])]);
    add(&mut c, &[("lease", lease(3)), ("chunks", b"2".to_vec()), ("head", head(2, 2))]);
    add(&mut c, &[("lease", lease(4)), ("chunks", b"1".to_vec()), ("head", head(2, 2))]);
    add(&mut c, &[("lease", lease(4)), ("chunk", vec![7; 12])]);
    assert_eq!(worker.pop(Duration::from_secs(30)).map(|j| j.key.object), Some(1));
    gateway.submit(job(s, 2, 1, 1.0));
    let j = worker.pop(Duration::from_secs(30)).unwrap();
    worker.deliver(result(&j, 2, 2));
    let got = rx.recv_timeout(Duration::from_secs(30)).unwrap();
    assert_eq!(got.key.object, 2, "the forged results are not delivered");
    // Read before the genuine one, on the same stream: all counted by now.
    assert_eq!(gateway.stats().dropped_results, 4);
    assert!(rx.recv_timeout(Duration::from_millis(500)).is_err());
    gateway.close();
}

/// Redis is not trusted to hand back only what the gateway asked for:
/// results XADDed straight into its stream for a session it never had, for
/// a generation it never issued (2^64-1), under a lease that is not the
/// job's, with no lease, or after the job was received, are dropped and
/// counted; the genuine result behind them is delivered.
#[test]
fn a_gateway_takes_results_only_for_jobs_it_issued() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    gateway.submit(job(s, 1, 1, 1.0));
    let genuine = worker.pop(Duration::from_secs(30)).unwrap();
    let mut c = gateway.open().unwrap();
    let stream = gateway.stream_for(s);
    let forge = |c: &mut Connection, lease: &str, session: u64, object: u32, generation: u64| {
        let head = ResultHead {
            key: JobKey { session, object },
            generation,
            target: genuine.target,
            viewpoint_seq: 1,
            render_ms: 1.0,
            reused: false,
            image: Ok((2, 2)),
            glass: false,
        };
        let head = serde_json::to_vec(&head).unwrap();
        redis::cmd("XADD")
            .arg(&stream)
            .arg("*")
            .arg("lease")
            .arg(lease)
            .arg("chunks")
            .arg(1)
            .arg("head")
            .arg(head)
            .query::<String>(c)
            .unwrap();
        redis::cmd("XADD").arg(&stream).arg("*").arg("lease").arg(lease).arg("chunk").arg(vec![9u8; 16]).query::<String>(c).unwrap();
    };
    // A session of this gateway it never opened; the right job at a
    // generation never issued; the right job under another job's lease and
    // under one that is no lease at all; an entry with no lease.
    forge(&mut c, &format!("{}:1:1", s + 7), s + 7, 1, 1);
    forge(&mut c, &format!("{s}:1:1"), s, 1, u64::MAX);
    forge(&mut c, &format!("{s}:2:1"), s, 1, 1);
    forge(&mut c, "forged", s, 1, 1);
    redis::cmd("XADD").arg(&stream).arg("*").arg("head").arg("{}").query::<String>(&mut c).unwrap();
    worker.deliver(result(&genuine, 2, 2));
    let got = rx.recv_timeout(Duration::from_secs(30)).unwrap();
    assert_eq!((got.key, got.generation), (genuine.key, 1), "the genuine result arrives");
    assert_eq!(got.image.unwrap().rgba, result(&genuine, 2, 2).image.unwrap().rgba, "with its own image, not a forged one");
    // The forged entries came first on the same stream, so all are counted.
    assert_eq!(gateway.stats().dropped_results, 5);
    // Once the job is received, a result for a next generation it never
    // issued is for nothing outstanding.
    forge(&mut c, &format!("{s}:1:2"), s, 1, 2);
    let t0 = Instant::now();
    while gateway.stats().dropped_results < 6 {
        assert!(t0.elapsed() < Duration::from_secs(60), "the forged result after the genuine one is dropped");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The cluster's counter in Redis has them too.
    let t0 = Instant::now();
    while redis::cmd("HGET").arg(format!("{}stats", gateway.prefix)).arg("dropped").query::<Option<u64>>(&mut c).unwrap() != Some(6) {
        assert!(t0.elapsed() < Duration::from_secs(60), "the dropped results are counted in Redis");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(rx.try_recv().is_err(), "nothing forged is delivered");
    gateway.close();
}

/// A render that panics hands its job back: it is retried (another worker,
/// or the same one later, may get past it), and after [`MAX_ATTEMPTS`] it
/// goes to the dead-letter list and its session gets the failure instead of
/// waiting for it forever. The jobs around it render.
#[test]
fn a_job_whose_render_panics_is_retried_then_dead_lettered() {
    use crate::worker::{WorkerPool, PANICKING_VIEWPOINT};
    use trompe_core::camera::Camera;
    use trompe_core::impostor::{ImpostorPlane, Resolution};
    use trompe_core::scene::synthetic;
    use trompe_render::{Quality, Renderer};
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 2, ..Default::default() }));
    let renderer = Arc::new(Renderer::new(scene.clone(), Quality::uniform(1)).unwrap());
    let cam = Camera::from_pose(&"0,-400,80,90,-20".parse().unwrap(), 60.0, 64, 48).unwrap();
    let jobs: Vec<Job> = scene
        .cut
        .iter()
        .filter_map(|id| {
            let plane = ImpostorPlane::plan(&scene.objects[*id as usize].bounds, &cam, &Resolution::default())?;
            Some(Job {
                key: JobKey { session: s, object: *id },
                generation: 1,
                target: RenderTarget::Impostor(plane),
                priority: 1.0,
                viewpoint_seq: 1,
                strata: None,
            })
        })
        .take(4)
        .collect();
    assert!(jobs.len() >= 2, "the scene has objects in view");
    let mut poison = jobs[0].clone();
    poison.viewpoint_seq = PANICKING_VIEWPOINT;
    poison.priority = 10.0;
    let _beat = worker.heartbeat(1);
    let pool = WorkerPool::start(1, worker.clone(), renderer, worker.clone());
    gateway.submit_all(std::iter::once(poison.clone()).chain(jobs[1..].iter().cloned()).collect());
    let mut good = Vec::new();
    let mut failed = None;
    let t0 = Instant::now();
    while good.len() + failed.iter().count() < jobs.len() {
        assert!(t0.elapsed() < Duration::from_secs(120), "every job is rendered or given up within 120 s: {good:?} {failed:?}");
        let Ok(r) = rx.recv_timeout(Duration::from_millis(200)) else { continue };
        match r.image {
            Ok(_) => good.push(r.key.object),
            Err(why) => {
                assert_eq!((r.key, r.generation, r.viewpoint_seq), (poison.key, 1, PANICKING_VIEWPOINT), "the poison job fails, no other");
                assert!(failed.replace(why).is_none(), "it fails once");
            }
        }
    }
    let why = failed.unwrap();
    assert!(why.contains(&format!("given up after {MAX_ATTEMPTS} attempts")) && why.contains("panics"), "{why}");
    good.sort();
    assert_eq!(good, jobs[1..].iter().map(|j| j.key.object).collect::<Vec<_>>(), "the other jobs render");
    let st = gateway.stats();
    assert_eq!(st.dead_lettered, 1);
    assert!(st.requeued >= u64::from(MAX_ATTEMPTS) - 1, "retried before it was given up: {st:?}");
    let dead = gateway.dead_letters().unwrap();
    assert_eq!(dead.len(), 1, "{dead:?}");
    let entry: serde_json::Value = serde_json::from_str(&dead[0]).unwrap();
    assert_eq!(entry["attempts"], MAX_ATTEMPTS);
    assert!(entry["lease"].as_str().unwrap().starts_with(&format!("{s}:{}:", poison.key.object)), "{entry}");
    let job: Job = serde_json::from_str(entry["job"].as_str().unwrap()).unwrap();
    assert_eq!(job, poison, "the dead letter holds the job as submitted");
    drop(pool);
    gateway.close();
}

/// A job whose worker dies on it every time (here: takes it and never
/// heartbeats) is given up after [`MAX_ATTEMPTS`] leases, and its session
/// told.
#[test]
fn a_job_that_its_workers_die_on_is_dead_lettered() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    gateway.submit(job(s, 4, 1, 1.0));
    for attempt in 1..=MAX_ATTEMPTS {
        let j = worker.pop(LEASE * 60).unwrap_or_else(|| panic!("attempt {attempt} gets the job"));
        assert_eq!(j.key.object, 4);
    }
    let r = rx.recv_timeout(Duration::from_secs(60)).expect("the session is told");
    let why = r.image.unwrap_err();
    assert!(why.contains(&format!("given up after {MAX_ATTEMPTS} attempts: its worker stopped")), "{why}");
    assert!(worker.pop(Duration::ZERO).is_none(), "not queued again");
    assert_eq!(gateway.stats().dead_lettered, 1);
    gateway.close();
}

/// A job in Redis that no worker can read is a real invalid input: it is
/// dead-lettered at once, not retried, and its session gets the failure.
#[test]
fn an_unreadable_job_is_dead_lettered_and_its_session_told() {
    let server = RedisServer::start().unwrap();
    let (gateway, worker) = (queue(&server), queue(&server));
    let (s, rx, _reader) = reading(&gateway);
    gateway.submit(job(s, 6, 1, 1.0));
    let mut c = gateway.open().unwrap();
    redis::cmd("HSET").arg(format!("{}job", gateway.prefix)).arg(format!("{s}:6")).arg("{not a job").query::<i64>(&mut c).unwrap();
    assert!(worker.pop(Duration::from_secs(5)).is_none(), "nothing to render");
    let r = rx.recv_timeout(Duration::from_secs(60)).expect("the session is told");
    let why = r.image.unwrap_err();
    assert!(why.contains("given up after 1 attempt:") && why.contains("not readable"), "{why}");
    assert_eq!((gateway.stats().dead_lettered, gateway.stats().requeued), (1, 0));
    assert_eq!(gateway.dead_letters().unwrap().len(), 1);
    gateway.close();
}

/// A Redis started with `--requirepass` refuses a client that gives no
/// password, or a wrong one, saying which and where the password goes
/// (without showing it); with the password in the URL, or in the
/// environment, the client works.
#[test]
fn a_redis_with_a_password_refuses_a_client_without_it() {
    let server = RedisServer::start_with(&["--requirepass", "s3cret-pw"]).unwrap();
    let err = RedisQueue::connect(&server.url(), "test").err().expect("refused without the password");
    let msg = err.to_string();
    assert!(matches!(err, BrokerError::NoPassword { .. }), "{msg}");
    assert!(msg.contains("asks for a password and none was given") && msg.contains(PASSWORD_ENV), "{msg}");
    let err = RedisQueue::connect(&format!("redis://:not-it@127.0.0.1:{}", server.port), "test").err().expect("refused a wrong password");
    let msg = err.to_string();
    assert!(matches!(err, BrokerError::WrongPassword { .. }), "{msg}");
    assert!(msg.contains("refused the user name or password") && !msg.contains("not-it"), "the password is not shown: {msg}");
    let url = format!("redis://:s3cret-pw@127.0.0.1:{}", server.port);
    let (gateway, worker) = (RedisQueue::connect(&url, "test").unwrap(), RedisQueue::connect(&url, "test").unwrap());
    assert!(!gateway.url().contains("s3cret") && gateway.url().contains("127.0.0.1"), "{}", gateway.url());
    let s = session(&gateway, 1);
    gateway.submit(job(s, 1, 1, 1.0));
    assert_eq!(worker.pop(Duration::from_secs(30)).map(|j| j.key.object), Some(1), "works with the password");
    // The password from the environment, where the URL has none.
    let info = with_password(&server.url(), Some("s3cret-pw".into())).unwrap();
    let mut c = redis::Client::open(info).unwrap().get_connection_with_timeout(Duration::from_secs(5)).unwrap();
    assert_eq!(redis::cmd("PING").query::<String>(&mut c).unwrap(), "PONG");
    let info = with_password(&format!("redis://:s3cret-pw@127.0.0.1:{}", server.port), Some("other".into())).unwrap();
    assert_eq!(info.redis_settings().password(), Some("s3cret-pw"), "the URL's password wins");
}

/// The users docker-compose.yml gives Redis: the default user is off, and
/// a gateway and a worker, each under its own user with [`GATEWAY_ACL`] or
/// [`WORKER_ACL`], do all their work (submit, re-rank, cancel, pop, hand a
/// job back, heartbeat, deliver, read results, counters) but nothing else.
#[test]
fn gateway_and_worker_do_their_work_under_their_own_acl_users_and_no_more() {
    // The gateway's password given as docker-compose.yml gives it, by its
    // SHA-256 (of "gw-pw"), so that no command line shows it.
    let gw_hash = "#f66ca60fb685aab7b98dde844df846d39dd635f7df14f5dc508e22f3bb8a47fd";
    let mut config = vec!["--user", "default", "off", "resetpass", "-@all", "--user", "gateway", "on", gw_hash];
    config.extend(GATEWAY_ACL.split_whitespace());
    config.extend(["--user", "worker", "on", ">wk-pw"]);
    config.extend(WORKER_ACL.split_whitespace());
    // The test's own user, to read what Redis refused.
    config.extend(["--user", "admin", "on", ">ad-pw", "~*", "&*", "+@all"]);
    let server = RedisServer::start_with(&config).unwrap();
    let url = |user: &str, pw: &str| format!("redis://{user}:{pw}@127.0.0.1:{}", server.port);
    let err = RedisQueue::connect(&server.url(), "test").err().expect("no user, no entry");
    assert!(matches!(err, BrokerError::NoPassword { .. }), "{err}");
    let err = RedisQueue::connect(&url("worker", "gw-pw"), "test").err().expect("another user's password");
    assert!(matches!(err, BrokerError::WrongPassword { .. }), "{err}");
    let mut admin = redis::Client::open(url("admin", "ad-pw")).unwrap().get_connection_with_timeout(Duration::from_secs(5)).unwrap();
    redis::cmd("ACL").arg("LOG").arg("RESET").query::<()>(&mut admin).unwrap();
    let gateway = RedisQueue::connect(&url("gateway", "gw-pw"), "test").unwrap();
    let worker = RedisQueue::connect(&url("worker", "wk-pw"), "test").unwrap();
    let g = gateway.claim_gateway().unwrap();
    gateway.publish_scene("test", "{}").unwrap();
    let (tx, rx) = mpsc::channel();
    let _reader = gateway.serve_results(g, ("test".into(), "{}".into()), Arc::new(Channel(Mutex::new(tx))));
    assert!(live_scenes(&url("worker", "wk-pw")).unwrap().contains_key("test"), "a worker finds the scene");
    let _beat = worker.heartbeat(1);
    let s = RedisQueue::session_base(g) + 1;
    gateway.submit_all(vec![job(s, 1, 1, 1.0), job(s, 2, 1, 2.0), job(s, 3, 1, 3.0)]);
    assert!(gateway.reprioritize(&JobKey { session: s, object: 1 }, 9.0));
    assert!(gateway.cancel(&JobKey { session: s, object: 3 }));
    let first = worker.pop(Duration::from_secs(30)).unwrap();
    assert_eq!(first.key.object, 1);
    worker.deliver(result(&first, 2, 2));
    assert_eq!(rx.recv_timeout(Duration::from_secs(30)).unwrap().key.object, 1);
    let second = worker.pop(Duration::from_secs(30)).unwrap();
    assert!(worker.retry(&second, "a render that panicked"));
    let again = worker.pop(Duration::from_secs(30)).expect("handed back and retried");
    assert_eq!(again.key, second.key);
    worker.deliver(result(&again, 2, 2));
    assert_eq!(rx.recv_timeout(Duration::from_secs(30)).unwrap().key.object, 2);
    let t0 = Instant::now();
    while !gateway.workers().unwrap().contains_key(worker.holder()) {
        assert!(t0.elapsed() < Duration::from_secs(60), "the worker's heartbeat reaches the gateway");
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = gateway.stats();
    assert_eq!((st.submitted, st.cancelled, st.requeued, st.dead_lettered), (3, 1, 1, 0), "{st:?}");
    assert!(gateway.dead_letters().unwrap().is_empty());
    assert_eq!(gateway.cancel_session(s), 0);
    let denied: Vec<Value> = redis::cmd("ACL").arg("LOG").query(&mut admin).unwrap();
    assert!(denied.is_empty(), "nothing either role does is refused: {denied:?}");
    // And no more: administration, keys outside the queue's, and the other role's commands.
    let refused = |user: &str, pw: &str, args: &[&str]| {
        let mut c = redis::Client::open(url(user, pw)).unwrap().get_connection_with_timeout(Duration::from_secs(5)).unwrap();
        let mut cmd = redis::cmd(args[0]);
        for a in &args[1..] {
            cmd.arg(*a);
        }
        let e = cmd.query::<Value>(&mut c).expect_err(&format!("{user} may not {args:?}"));
        assert_eq!(e.code(), Some("NOPERM"), "{user} {args:?}: {e}");
        let msg = broker_error(&url(user, pw), e).to_string();
        assert!(msg.contains("does not let this user run") && !msg.contains(pw), "{msg}");
    };
    for (user, pw) in [("gateway", "gw-pw"), ("worker", "wk-pw")] {
        refused(user, pw, &["FLUSHALL"]);
        refused(user, pw, &["CONFIG", "GET", "*"]);
        refused(user, pw, &["KEYS", "*"]);
        refused(user, pw, &["HSET", "elsewhere", "k", "v"]);
    }
    refused("worker", "wk-pw", &["XREAD", "STREAMS", &format!("{}results:{g}", gateway.prefix), "0-0"]);
    refused("worker", "wk-pw", &["SET", &format!("{}gateway:{g}", gateway.prefix), "1"]);
    refused("gateway", "gw-pw", &["BLPOP", &format!("{}wake", gateway.prefix), "1"]);
    worker.close();
    gateway.close();
}

/// The lines of service `name` of a compose file, up to the next service.
fn compose_service<'a>(compose: &'a str, name: &str) -> &'a str {
    let start = compose.find(&format!("\n  {name}:\n")).unwrap_or_else(|| panic!("a {name} service")) + 1;
    let body = &compose[start..];
    let next = body.lines().skip(1).position(|l| l.starts_with("  ") && !l.starts_with("   "));
    let end = next.map_or(body.len(), |k| body.lines().take(k + 1).map(|l| l.len() + 1).sum());
    &body[..end]
}

/// docker-compose.yml runs Redis with these very users, the default one
/// off, their passwords given by hash only (no command line shows a
/// password), no `--protected-mode no` and no published port; the gateway
/// and the workers log in as theirs with the password in the environment.
#[test]
fn the_compose_file_gives_redis_these_users() {
    let compose = include_str!("../../../../docker-compose.yml");
    let redis = compose_service(compose, "redis");
    let command = &redis[redis.find("command: [").expect("redis's command, a list")..];
    let command = &command[..command.find(']').unwrap()];
    // Every argument is quoted.
    let args: Vec<&str> = command.split('"').skip(1).step_by(2).collect();
    let user = |name: &str| -> Vec<&str> {
        let at = args.windows(2).position(|w| w == ["--user", name]).unwrap_or_else(|| panic!("a user {name}: {args:?}"));
        args[at + 1..].iter().take_while(|a| **a != "--user").copied().collect()
    };
    assert_eq!(user("default"), ["default", "off", "resetpass", "-@all"], "the default user is off");
    for (name, acl) in [("gateway", GATEWAY_ACL), ("worker", WORKER_ACL)] {
        let rules = user(name);
        assert_eq!(rules[1], "on");
        let hash = format!("#${{TROMPE_REDIS_{}_PASSWORD_SHA256:?", name.to_uppercase());
        assert!(rules[2].starts_with(&hash), "{name}'s password's hash comes from the environment: {}", rules[2]);
        assert_eq!(rules[3..], acl.split_whitespace().collect::<Vec<_>>(), "{name}'s rules are the ones tested here");
    }
    assert!(!compose.contains("protected-mode"), "protected mode stays on");
    assert!(!redis.contains("ports:"), "Redis is on the compose network only:\n{redis}");
    for name in ["gateway", "worker"] {
        let service = compose_service(compose, name);
        assert!(service.contains(&format!("redis://{name}@redis:6379")), "{name} logs in as {name}:\n{service}");
        let password = format!("{PASSWORD_ENV}: \"${{TROMPE_REDIS_{}_PASSWORD:?", name.to_uppercase());
        assert!(service.contains(&password), "{name} has its password in {PASSWORD_ENV}:\n{service}");
    }
}

/// A result head's image size is checked in 64 bits: sizes whose texels
/// or bytes overflow u32 (65536 x 65536 texels is 2^32, four bytes each
/// 2^34) are refused by name, never wrapped to a small buffer.
#[test]
fn a_result_size_past_u32_is_refused_not_wrapped() {
    let head = |width: u32, height: u32, glass: bool| ResultHead {
        key: JobKey { session: 1, object: 2 },
        generation: 3,
        target: RenderTarget::Impostor(plane()),
        viewpoint_seq: 4,
        render_ms: 1.0,
        reused: false,
        image: Ok((width, height)),
        glass,
    };
    for (w, h) in [(65536, 65536), (u32::MAX, 2), (u32::MAX, u32::MAX), (1 << 20, 1 << 12)] {
        let e = result_bytes(&head(w, h, true)).unwrap_err();
        assert!(e.contains(&format!("{w}x{h}")), "{e}");
    }
    assert_eq!(result_bytes(&head(640, 480, false)).unwrap(), 640 * 480 * 4);
    assert_eq!(result_bytes(&head(640, 480, true)).unwrap(), 2 * 640 * 480 * 4);
    let mut none = head(0, 0, true);
    none.image = Err("nothing".into());
    assert_eq!(result_bytes(&none).unwrap(), 0, "an error carries no image");
}
