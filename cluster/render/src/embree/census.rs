//! What this thread has asked of Embree: a count of its rays, and on
//! request the rays themselves, so that a bench can replay exactly the
//! queries a render made with nothing but Embree in the loop. The rate of
//! that replay over the rays a finished pixel needs is the most a renderer
//! that only traced could finish: the bound its real rate is held against.
//!
//! Counting is a thread-local increment per query; recording costs a
//! branch on a thread-local flag until a [`record`] starts it.

use std::cell::{Cell, RefCell};
use std::collections::HashSet;
use std::time::{Duration, Instant};
use trompe_embree_sys as sys;

/// Queries made: closest hits and any-hit (occlusion) tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RayCount {
    pub closest: u64,
    pub any: u64,
}

impl RayCount {
    pub fn total(&self) -> u64 {
        self.closest + self.any
    }
}

impl std::ops::Add for RayCount {
    type Output = RayCount;
    fn add(self, o: RayCount) -> RayCount {
        RayCount { closest: self.closest + o.closest, any: self.any + o.any }
    }
}

/// One recorded query: the scene it asked, the ray as it was given, and
/// whether it asked for any hit rather than the closest.
#[derive(Clone, Copy)]
struct Query {
    scene: sys::RTCScene,
    ray: sys::RTCRay,
    any: bool,
}

/// Rays one thread asked Embree, in order, with a reference held on every
/// scene they asked, so the log can be replayed however long it is kept.
pub struct RayLog {
    queries: Vec<Query>,
    cap: usize,
    /// Runs of [`RUN`] consecutive queries are kept one in `every`, and
    /// `seen` counts the queries made since recording started.
    every: u64,
    seen: u64,
    scenes: HashSet<usize>,
}

/// Consecutive queries a log keeps together: a few texels' samples, so a
/// sparse log still replays coherent packets.
pub const RUN: u64 = 64;

// The scenes are retained for the log's life and Embree scenes are thread
// safe once committed; a replay only reads them.
unsafe impl Send for RayLog {}

impl Drop for RayLog {
    fn drop(&mut self) {
        for &s in &self.scenes {
            unsafe { sys::rtcReleaseScene(s as sys::RTCScene) };
        }
    }
}

/// Embree's own time for a log's queries.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Replay {
    pub rays: u64,
    /// One `rtcIntersect1`/`rtcOccluded1` per ray, as rendered.
    pub single_s: f64,
    /// The same as `rtcIntersect8`/`rtcOccluded8` packets, the queries of
    /// one kind on one scene among 16 consecutive ones together (a
    /// texel's samples are consecutive).
    pub packet8_s: f64,
}

impl Replay {
    /// Rays per second, one at a time.
    pub fn single_rate(&self) -> f64 {
        self.rays as f64 / self.single_s.max(1e-12)
    }

    /// Rays per second in packets of 8.
    pub fn packet8_rate(&self) -> f64 {
        self.rays as f64 / self.packet8_s.max(1e-12)
    }
}

thread_local! {
    static COUNT: Cell<RayCount> = const { Cell::new(RayCount { closest: 0, any: 0 }) };
    static RECORDING: Cell<bool> = const { Cell::new(false) };
    static LOG: RefCell<Option<RayLog>> = const { RefCell::new(None) };
}

/// The queries this thread made since the last call, and the count reset.
pub fn take() -> RayCount {
    COUNT.with(|c| c.take())
}

/// `f()` and the queries it made on this thread, kept apart from this
/// thread's count (which goes on as before): nests, so work that rayon
/// runs on this thread inside `f` counts as its own where it counts
/// itself this way.
pub fn counted<R>(f: impl FnOnce() -> R) -> (R, RayCount) {
    let before = take();
    let r = f();
    let made = take();
    COUNT.with(|c| c.set(before));
    (r, made)
}

/// Adds `n` to this thread's count: the queries a parallel render made on
/// other threads, folded back into the thread that asked for it.
pub fn add(n: RayCount) {
    COUNT.with(|c| c.set(c.get() + n));
}

/// Counts kept across threads: each thread's share of a parallel render
/// is added here, and the sum [`add`]ed to the asking thread at the end.
#[derive(Default)]
pub struct Tally {
    closest: std::sync::atomic::AtomicU64,
    any: std::sync::atomic::AtomicU64,
}

impl Tally {
    /// `f()`, its queries on this thread added to the tally.
    pub fn count<R>(&self, f: impl FnOnce() -> R) -> R {
        use std::sync::atomic::Ordering::Relaxed;
        let (r, n) = counted(f);
        self.closest.fetch_add(n.closest, Relaxed);
        self.any.fetch_add(n.any, Relaxed);
        r
    }

    pub fn total(&self) -> RayCount {
        use std::sync::atomic::Ordering::Relaxed;
        RayCount { closest: self.closest.load(Relaxed), any: self.any.load(Relaxed) }
    }
}

/// Starts recording this thread's queries: one run of [`RUN`] consecutive
/// queries in every `every`, at most `cap` queries (the first ones kept);
/// a log already being recorded is dropped.
pub fn record(cap: usize, every: u64) {
    let log = RayLog { queries: Vec::with_capacity(cap.min(1 << 20)), cap, every: every.max(1), seen: 0, scenes: HashSet::new() };
    LOG.with(|l| *l.borrow_mut() = Some(log));
    RECORDING.with(|r| r.set(true));
}

/// Stops recording and returns what was recorded (empty if nothing was).
pub fn stop() -> RayLog {
    RECORDING.with(|r| r.set(false));
    LOG.with(|l| l.borrow_mut().take()).unwrap_or(RayLog { queries: Vec::new(), cap: 0, every: 1, seen: 0, scenes: HashSet::new() })
}

/// Counts, and records if recording, one query about to be made.
#[inline]
pub(super) fn note(scene: sys::RTCScene, ray: &sys::RTCRay, any: bool) {
    COUNT.with(|c| {
        let mut n = c.get();
        if any {
            n.any += 1;
        } else {
            n.closest += 1;
        }
        c.set(n);
    });
    if RECORDING.with(|r| r.get()) {
        LOG.with(|l| {
            if let Some(log) = l.borrow_mut().as_mut() {
                let kept = (log.seen / RUN).is_multiple_of(log.every);
                log.seen += 1;
                if kept && log.queries.len() < log.cap {
                    if log.scenes.insert(scene as usize) {
                        unsafe { sys::rtcRetainScene(scene) };
                    }
                    log.queries.push(Query { scene, ray: *ray, any });
                }
            }
        });
    }
}

impl RayLog {
    pub fn len(&self) -> usize {
        self.queries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.queries.is_empty()
    }

    /// Replays every query on this thread, one at a time and then in
    /// packets of 8, the best of `rounds` each (other work on the machine
    /// only ever adds time). The counts of the replay are not this thread's.
    pub fn replay(&self, rounds: usize) -> Replay {
        let saved = COUNT.with(|c| c.get());
        let best = |f: &dyn Fn()| {
            (0..rounds.max(1))
                .map(|_| {
                    let t0 = Instant::now();
                    f();
                    t0.elapsed()
                })
                .min()
                .unwrap_or(Duration::ZERO)
                .as_secs_f64()
        };
        let out = RefCell::new(Vec::with_capacity(self.queries.len()));
        let single_s = best(&|| self.replay_single(&mut out.borrow_mut()));
        let packet8_s = best(&|| self.replay_packets(&mut out.borrow_mut()));
        COUNT.with(|c| c.set(saved));
        Replay { rays: self.queries.len() as u64, single_s, packet8_s }
    }

    /// Each query's answer, one at a time: the closest hit's distance, or
    /// negative infinity where anything occludes.
    fn replay_single(&self, out: &mut Vec<f32>) {
        out.clear();
        for q in &self.queries {
            let mut ray = q.ray;
            if q.any {
                let mut ctx = sys::RTCIntersectContext::new(sys::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
                unsafe { sys::rtcOccluded1(q.scene, &mut ctx, &mut ray) };
                out.push(ray.tfar);
            } else {
                let mut rh = sys::RTCRayHit { ray, hit: unhit() };
                let mut ctx = sys::RTCIntersectContext::new(sys::RTC_INTERSECT_CONTEXT_FLAG_COHERENT);
                unsafe { sys::rtcIntersect1(q.scene, &mut ctx, &mut rh) };
                out.push(if rh.hit.geomID == sys::RTC_INVALID_GEOMETRY_ID { f32::INFINITY } else { rh.ray.tfar });
            }
        }
    }

    /// The same answers as [`Self::replay_single`], in packets: within
    /// each window of [`WINDOW`] consecutive queries, those of one kind on
    /// one scene go together, 8 at a time, as a renderer that traced a
    /// texel's samples together and then their holdout tests would.
    fn replay_packets(&self, out: &mut Vec<f32>) {
        out.clear();
        out.resize(self.queries.len(), f32::NAN);
        for (w, window) in self.queries.chunks(WINDOW).enumerate() {
            let mut done = [false; WINDOW];
            for k in 0..window.len() {
                if done[k] {
                    continue;
                }
                let (scene, any) = (window[k].scene, window[k].any);
                let lanes: Vec<usize> =
                    (k..window.len()).filter(|&i| !done[i] && window[i].scene == scene && window[i].any == any).collect();
                for packet in lanes.chunks(8) {
                    let answers = trace8(scene, any, packet.iter().map(|&i| &window[i].ray));
                    for (lane, &i) in packet.iter().enumerate() {
                        done[i] = true;
                        out[w * WINDOW + i] = answers[lane];
                    }
                }
            }
        }
    }
}

/// Queries a packet replay may regroup.
const WINDOW: usize = 16;

/// Up to 8 rays as one packet on `scene`: each lane's closest hit
/// distance (infinity for none), or for any-hit tests its `tfar`, negative
/// infinity where occluded.
fn trace8<'a>(scene: sys::RTCScene, any: bool, rays: impl Iterator<Item = &'a sys::RTCRay>) -> [f32; 8] {
    let mut valid = sys::RTCValid8([0; 8]);
    let mut rh = sys::RTCRayHit8::default();
    for (lane, r) in rays.enumerate().take(8) {
        valid.0[lane] = -1;
        set_lane(&mut rh.ray, lane, r);
        rh.hit.geomID[lane] = sys::RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0][lane] = sys::RTC_INVALID_GEOMETRY_ID;
    }
    if any {
        let mut ctx = sys::RTCIntersectContext::new(sys::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        unsafe { sys::rtcOccluded8(&valid, scene, &mut ctx, &mut rh.ray) };
        rh.ray.tfar
    } else {
        let mut ctx = sys::RTCIntersectContext::new(sys::RTC_INTERSECT_CONTEXT_FLAG_COHERENT);
        unsafe { sys::rtcIntersect8(&valid, scene, &mut ctx, &mut rh) };
        std::array::from_fn(|l| if rh.hit.geomID[l] == sys::RTC_INVALID_GEOMETRY_ID { f32::INFINITY } else { rh.ray.tfar[l] })
    }
}

fn unhit() -> sys::RTCHit {
    sys::RTCHit { geomID: sys::RTC_INVALID_GEOMETRY_ID, instID: [sys::RTC_INVALID_GEOMETRY_ID], ..Default::default() }
}

fn set_lane(p: &mut sys::RTCRay8, lane: usize, r: &sys::RTCRay) {
    p.org_x[lane] = r.org_x;
    p.org_y[lane] = r.org_y;
    p.org_z[lane] = r.org_z;
    p.tnear[lane] = r.tnear;
    p.dir_x[lane] = r.dir_x;
    p.dir_y[lane] = r.dir_y;
    p.dir_z[lane] = r.dir_z;
    p.time[lane] = r.time;
    p.tfar[lane] = r.tfar;
    p.mask[lane] = r.mask;
    p.id[lane] = r.id;
    p.flags[lane] = r.flags;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embree::{BuildQuality, Device};
    use glam::{DVec3, Vec3};
    use trompe_core::geometry::{Aabb, Material, Mesh};

    #[test]
    fn queries_are_counted_recorded_and_replayed_alike_one_by_one_and_in_packets() {
        let dev = Device::new().unwrap();
        let mut m = Mesh::default();
        m.push_box(Aabb::new(DVec3::splat(-1.0), DVec3::splat(1.0)), Material::Brick, Material::Roof);
        let bvh = dev.build([&m], BuildQuality::High).unwrap();
        take();
        record(1000, 1);
        for k in 0..21 {
            let y = -1.5 + 0.15 * k as f32;
            bvh.trace(Vec3::new(-5.0, y, 0.2), Vec3::X, 0.0, f32::INFINITY);
            if k % 3 == 0 {
                bvh.occluded(Vec3::new(-5.0, y, 0.0), Vec3::X, 0.0, 4.5);
            }
        }
        let log = stop();
        assert_eq!(take(), RayCount { closest: 21, any: 7 });
        drop(bvh);
        // The log keeps its scene alive past the BVH's drop.
        assert_eq!(log.len(), 28);
        let (mut one, mut eight) = (Vec::new(), Vec::new());
        log.replay_single(&mut one);
        log.replay_packets(&mut eight);
        assert_eq!(one, eight);
        // y in (-1, 1): k = 4..=16 hit the box at t = 4, and k = 6, 9, 12, 15 of the occlusion tests.
        assert_eq!(one.iter().filter(|t| (**t - 4.0).abs() < 1e-5).count(), 13, "{one:?}");
        assert_eq!(one.iter().filter(|t| **t == f32::NEG_INFINITY).count(), 4, "{one:?}");
        let r = log.replay(2);
        assert_eq!(r.rays, 28);
        assert!(r.single_s > 0.0 && r.packet8_s > 0.0);
        assert_eq!(take(), RayCount::default(), "a replay is not counted as this thread's rays");
    }

    #[test]
    fn counted_work_is_kept_apart_from_the_threads_count_and_nests() {
        let dev = Device::new().unwrap();
        let mut m = Mesh::default();
        m.push_box(Aabb::new(DVec3::splat(-1.0), DVec3::splat(1.0)), Material::Brick, Material::Roof);
        let bvh = dev.build([&m], BuildQuality::High).unwrap();
        take();
        let ray = || bvh.trace(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 0.0, f32::INFINITY);
        ray();
        let ((_, inner), outer) = counted(|| {
            ray();
            let r = counted(|| {
                ray();
                ray();
            });
            bvh.occluded(Vec3::new(-5.0, 0.0, 0.0), Vec3::X, 0.0, 4.5);
            r
        });
        assert_eq!(inner, RayCount { closest: 2, any: 0 });
        assert_eq!(outer, RayCount { closest: 1, any: 1 }, "the nested work is its own");
        let tally = Tally::default();
        std::thread::scope(|s| {
            for _ in 0..3 {
                s.spawn(|| tally.count(ray));
            }
        });
        assert_eq!(tally.total(), RayCount { closest: 3, any: 0 });
        add(tally.total());
        assert_eq!(take(), RayCount { closest: 4, any: 0 }, "the thread's own ray and the tally's");
    }

    #[test]
    fn a_sparse_log_keeps_whole_runs_spread_over_the_queries() {
        let dev = Device::new().unwrap();
        let mut m = Mesh::default();
        m.push_box(Aabb::new(DVec3::splat(-1.0), DVec3::splat(1.0)), Material::Brick, Material::Roof);
        let bvh = dev.build([&m], BuildQuality::High).unwrap();
        record(usize::MAX, 4);
        for k in 0..(10 * RUN) {
            bvh.trace(Vec3::new(-5.0, k as f32 * 1e-3, 0.0), Vec3::X, 0.0, f32::INFINITY);
        }
        let log = stop();
        take();
        // Runs 0, 4 and 8 of ten.
        assert_eq!(log.len() as u64, 3 * RUN);
        let ys: Vec<f32> = log.queries.iter().map(|q| q.ray.org_y).collect();
        assert_eq!(ys[0], 0.0);
        assert_eq!(ys[RUN as usize], (4 * RUN) as f32 * 1e-3);
        assert_eq!(ys[2 * RUN as usize - 1], (5 * RUN - 1) as f32 * 1e-3);
    }
}
