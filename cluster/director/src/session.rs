//! One client's session: viewpoints in, render jobs out, finished
//! impostors turned into wire updates, and the counters its Stats report.
//! Synchronous and free of sockets; the server drives it.
//!
//! A split or merge reaches the client as one atomic change: an update for
//! one side while the other side still shows is sent held (the client keeps
//! it undrawn), and the director's retirement of the other side goes out as
//! an [`pb::ImpostorSwap`] that reveals the held side in the same frame.

use crate::in_flight::InFlight;
use crate::{decide, CostModel, ImpostorCache, Settings, View, LOOK_BAND_LEAD_S, LOOK_MEMORY_S, MAX_LOOK_BAND, MIN_TURN_RATE};
use std::collections::HashSet;
use std::sync::Arc;
use trompe_core::camera::{vec3, Camera, CameraError};
use trompe_core::image::Image;
use trompe_core::job::{Job, JobKey, JobResult};
use trompe_core::scene::Scene;
use trompe_core::target::RenderTarget;
use trompe_proto::v1 as pb;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SessionError {
    #[error("viewpoint {seq} rejected: {source}")]
    BadViewpoint { seq: u64, source: CameraError },
    #[error("viewpoint {seq} rejected: a {width}x{height} viewport is {} Mpixel, over the {} Mpixel a session may ask for", *width as u64 * *height as u64 / 1_000_000, MAX_VIEWPORT_PIXELS / 1_000_000)]
    Viewport { seq: u64, width: u32, height: u32 },
    #[error("viewpoint {seq} rejected: client time {value} ms is not a finite number")]
    Time { seq: u64, value: f64 },
}

/// The most pixels a session's viewport may have: two 4K screens' worth
/// (3840 x 2160 x 2). Render work grows with it.
pub const MAX_VIEWPORT_PIXELS: u64 = 3840 * 2160 * 2;

/// The fastest a viewpoint's velocity is taken to be, m/s: the speed of
/// sound, far past walking, driving or flying over a campus. A faster
/// one keeps its direction at this speed, so that prediction never plans
/// for a camera kilometres away.
pub const MAX_SPEED_M_S: f64 = 343.0;

/// What a finished job turns into for the client.
pub enum Outcome {
    /// An image to compress and send.
    Impostor(Ready),
    /// Nothing of the object shows (all of it hidden behind terrain, or too
    /// small to catch a sample): the client drops what it had (and shows
    /// what was held for it), and no empty texture crosses the network.
    Nothing(pb::ImpostorSwap),
}

/// A finished impostor ready to compress and send.
pub struct Ready {
    pub object: u32,
    pub generation: u64,
    pub corners: [glam::DVec3; 4],
    pub image: Image,
    /// The height grid a ground patch is draped over.
    pub drape: Option<pb::HeightGrid>,
    pub viewpoint_seq: u64,
    pub render_ms: f64,
    /// The priority its job was last ranked at: what an outgoing queue
    /// over its cap drops first is the lowest.
    pub priority: f64,
    /// The session is to decide again once this one is sent (a still
    /// client sends no new viewpoint to ask for what follows): a near
    /// tile's coarse patch, whose detail blocks near the eye follow, or any
    /// render that leaves fewer than [`crate::UPGRADES_IN_FLIGHT`] of the
    /// session's on their way, where upgrades may follow.
    pub refines: bool,
}

/// Compressed texels for an update, and the codec they are in.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Payload {
    pub codec: pb::Codec,
    pub bytes: Vec<u8>,
}

impl Payload {
    pub fn new(codec: pb::Codec, bytes: Vec<u8>) -> Self {
        Payload { codec, bytes }
    }
}

pub struct Session {
    pub id: u64,
    scene: Arc<Scene>,
    settings: Settings,
    cache: ImpostorCache,
    /// Sent held: the client has them but does not draw them yet.
    held: HashSet<u32>,
    /// The newest viewpoint's sequence number (none before the first: a
    /// first viewpoint of 0 is as good as any, a second 0 a repeat).
    last_seq: Option<u64>,
    last_view: Option<View>,
    visible: usize,
    valid: usize,
    culled_total: u64,
    occluded_total: u64,
    superseded: u64,
    cancelled: u64,
    empty: u64,
    requested: u64,
    predicted: u64,
    sent: u64,
    bytes: u64,
    /// Its jobs in the queue, and those waiting for a place there.
    flight: InFlight,
    undelivered: u64,
}

/// What one viewpoint asks of the job queue.
#[derive(Debug, Default)]
pub struct Work {
    pub submit: Vec<Job>,
    /// Queued jobs to re-rank.
    pub reprioritize: Vec<(JobKey, f64)>,
    /// Queued jobs no longer wanted.
    pub cancel: Vec<JobKey>,
    /// What the client should drop now, and show in its place.
    pub swap: Option<pb::ImpostorSwap>,
}

impl Session {
    pub fn new(id: u64, scene: Arc<Scene>, settings: Settings) -> Self {
        Session {
            id,
            scene,
            settings,
            cache: ImpostorCache::default(),
            held: HashSet::new(),
            last_seq: None,
            last_view: None,
            visible: 0,
            valid: 0,
            culled_total: 0,
            occluded_total: 0,
            superseded: 0,
            cancelled: 0,
            empty: 0,
            requested: 0,
            predicted: 0,
            sent: 0,
            bytes: 0,
            flight: InFlight::new(usize::MAX),
            undelivered: 0,
        }
    }

    /// This session with at most `cap` jobs in the queue at once (at least
    /// one); its other requests wait, the best first, and go out from
    /// [`Session::release`] as jobs finish. Without it, none wait.
    pub fn with_max_jobs_in_flight(mut self, cap: usize) -> Self {
        self.flight = InFlight::new(cap);
        self
    }

    /// The jobs that have a place in the queue now that others finished:
    /// to submit after [`Session::finished`].
    pub fn release(&mut self) -> Vec<Job> {
        self.flight.release()
    }

    /// Jobs submitted and not finished, and requests waiting to be.
    pub fn jobs_in_flight(&self) -> (usize, usize) {
        (self.flight.in_flight(), self.flight.waiting())
    }

    /// This session with the render cost model `cost` to start from
    /// (the bench's simulated server).
    pub fn with_cost_model(mut self, cost: CostModel) -> Self {
        self.cache.cost = cost;
        self
    }

    /// What the session knows its client has, and has been promised.
    pub fn cache(&self) -> &ImpostorCache {
        &self.cache
    }

    /// Starts the achieved and expected impostor lifetimes over.
    pub fn reset_reuse(&mut self) {
        self.cache.reuse = Default::default();
    }

    /// The work a new viewpoint needs. Viewpoints older than one already
    /// seen are ignored (they arrived out of order).
    pub fn viewpoint(&mut self, vp: &pb::Viewpoint) -> Result<Work, SessionError> {
        if self.last_seq.is_some_and(|last| vp.seq <= last) {
            return Ok(Work::default());
        }
        let camera = Camera::from_viewpoint(vp).map_err(|source| SessionError::BadViewpoint { seq: vp.seq, source })?;
        if camera.width as u64 * camera.height as u64 > MAX_VIEWPORT_PIXELS {
            return Err(SessionError::Viewport { seq: vp.seq, width: camera.width, height: camera.height });
        }
        if !vp.client_time_ms.is_finite() {
            return Err(SessionError::Time { seq: vp.seq, value: vp.client_time_ms });
        }
        let velocity = vp.velocity.as_ref().map_or(glam::DVec3::ZERO, |v| glam::DVec3::new(v.x, v.y, v.z));
        let velocity = bounded_velocity(velocity);
        let time_s = vp.client_time_ms * 1e-3;
        let turn_rate = self.last_view.map_or(0.0, |last| turn_rate(&last, &camera, time_s));
        let look_band = look_band(self.last_view.as_ref(), turn_rate, time_s);
        let view = View { camera, velocity, turn_rate, look_band, time_s };
        self.last_seq = Some(vp.seq);
        self.last_view = Some(view);
        Ok(self.work_for(&view))
    }

    /// The last viewpoint decided again, for when a held update has gone
    /// out: the swap that shows it need not wait for the camera to move.
    pub fn redecide(&mut self) -> Work {
        match self.last_view {
            Some(view) => self.work_for(&view),
            None => Work::default(),
        }
    }

    fn work_for(&mut self, view: &View) -> Work {
        let d = decide(&self.scene, view, &self.cache, &self.settings);
        self.visible = d.visible;
        self.valid = d.valid;
        self.culled_total += d.culled as u64;
        self.occluded_total += d.occluded as u64;
        let (session, vp_seq) = (self.id, self.last_seq.unwrap_or(0));
        let key = |object| JobKey { session, object };
        let mut work = Work::default();
        for object in d.cancelled {
            if self.cache.abandon(object).is_some() {
                self.cancelled += 1;
                if self.flight.cancel(object) {
                    work.cancel.push(key(object));
                }
            }
        }
        work.swap = self.retire(&d.retired);
        let flight = &mut self.flight;
        work.reprioritize = d.reprioritized.into_iter().filter(|(o, p)| flight.reprioritize(*o, *p)).map(|(o, p)| (key(o), p)).collect();
        self.requested += d.requests.len() as u64;
        self.predicted += d.requests.iter().filter(|r| r.predicted).count() as u64;
        let mut wanted = Vec::with_capacity(d.requests.len());
        for r in d.requests {
            wanted.push(Job {
                key: key(r.object),
                generation: self.cache.request(&r, view.time_s),
                target: r.target,
                priority: r.priority,
                viewpoint_seq: vp_seq,
                strata: r.strata,
            });
        }
        work.submit = self.flight.admit(wanted);
        work
    }

    /// A finished job: ready to send if it is the newest request for its
    /// object; superseded ones and failures give `None`.
    pub fn finished(&mut self, r: JobResult) -> Option<Outcome> {
        let object = r.key.object;
        let priority = self.flight.finished(object, r.generation);
        if let (Ok(img), false) = (&r.image, r.reused) {
            // Measured in texels at the renderer's own samples: an upgrade's
            // count as many more as it takes samples.
            let strata = self.cache.pending_strata(object, r.generation);
            self.cache.cost.observe((img.width * img.height) as f64 * self.settings.samples_factor(strata), r.render_ms);
        }
        match r.image {
            Ok(image) if self.cache.deliver(object, r.generation, r.target).show() => {
                if image.covered() == 0 {
                    // The client drops what it had; the session keeps the
                    // empty impostor, so the director judges it as any
                    // other instead of asking for it again at once.
                    self.empty += 1;
                    self.cache.mark_empty(object);
                    return Some(Outcome::Nothing(self.swap_out(&[object]).unwrap_or_default()));
                }
                Some(Outcome::Impostor(Ready {
                    object,
                    generation: r.generation,
                    corners: r.target.corners(&self.scene),
                    drape: match &r.target {
                        RenderTarget::Ground(patch) => Some(patch.drape(&self.scene)),
                        RenderTarget::Impostor(_) => None,
                    },
                    image,
                    viewpoint_seq: r.viewpoint_seq,
                    render_ms: r.render_ms,
                    priority,
                    refines: matches!(r.target, RenderTarget::Ground(p) if p.level > 0)
                        || (self.settings.upgrade_strata.is_some() && self.cache.pending() < crate::UPGRADES_IN_FLIGHT),
                }))
            }
            Ok(_) => {
                self.superseded += 1;
                None
            }
            Err(e) => {
                tracing::error!(session = self.id, object, "render failed: {e}");
                if self.cache.pending_generation(object) == Some(r.generation) {
                    self.cache.abandon(object);
                }
                None
            }
        }
    }

    /// An update sent for `object` was dropped before it reached the client
    /// (its outgoing queue was over its cap): the session asks for the
    /// object again when it next decides, as if its image were wrong. The
    /// client keeps what it showed; a newer image since is not touched.
    pub fn undelivered(&mut self, object: u32, generation: u64) {
        if self.cache.lose(object, generation) {
            self.undelivered += 1;
        }
    }

    /// Updates dropped before they reached the client.
    pub fn undelivered_count(&self) -> u64 {
        self.undelivered
    }

    /// Drops `objects` from what the client has: the swap that retires
    /// them and reveals what was held back for them (the other side of
    /// their split or merge); `None` when there is nothing to send.
    fn retire(&mut self, objects: &[u32]) -> Option<pb::ImpostorSwap> {
        for &object in objects {
            self.cache.retire(object);
        }
        self.swap_out(objects)
    }

    /// The swap that takes `objects` off the client and reveals what was
    /// held back for them; what the session knows of them is the caller's.
    fn swap_out(&mut self, objects: &[u32]) -> Option<pb::ImpostorSwap> {
        if objects.is_empty() {
            return None;
        }
        for &object in objects {
            self.held.remove(&object);
        }
        // What was held for them shows once nothing of its other side does.
        let mut reveal: Vec<u32> =
            objects.iter().flat_map(|o| self.other_side(*o)).filter(|o| self.held.contains(o) && !self.must_hold(*o)).collect();
        reveal.sort_unstable();
        reveal.dedup();
        for o in &reveal {
            self.held.remove(o);
        }
        Some(pb::ImpostorSwap { reveal, retire: objects.to_vec() })
    }

    /// The other side of every split or merge `object` takes part in:
    /// the groups above it (its grove, its blocks) and the parts below it.
    fn other_side(&self, object: u32) -> Vec<u32> {
        if self.scene.object(object).is_none() {
            return Vec::new();
        }
        self.scene.ancestors(object).chain(self.scene.descendants(object)).collect()
    }

    /// Whether an update for `object` must wait for a swap: the other side
    /// of its split or merge is on the client (an empty impostor draws nothing).
    fn must_hold(&self, object: u32) -> bool {
        self.other_side(object).iter().any(|o| self.cache.shown(*o).is_some_and(|c| !c.empty))
    }

    /// The wire update for a ready impostor, with its compressed payload
    /// and glass reflectance (empty where it shows no glass).
    pub fn update(&mut self, ready: &Ready, payload: Payload, reflectance: Payload) -> pb::ImpostorUpdate {
        self.sent += 1;
        self.bytes += (payload.bytes.len() + reflectance.bytes.len()) as u64;
        let held = self.must_hold(ready.object);
        if held {
            self.held.insert(ready.object);
        } else {
            self.held.remove(&ready.object);
        }
        pb::ImpostorUpdate {
            object_id: ready.object,
            generation: ready.generation,
            corners: ready.corners.iter().map(|c| vec3(*c)).collect(),
            width: ready.image.width,
            height: ready.image.height,
            codec: payload.codec as i32,
            payload: payload.bytes,
            order: trompe_core::target::draw_order(&self.scene, ready.object),
            viewpoint_seq: ready.viewpoint_seq,
            render_ms: ready.render_ms,
            reflectance_codec: if reflectance.bytes.is_empty() { pb::Codec::Unspecified } else { reflectance.codec } as i32,
            reflectance: reflectance.bytes,
            drape: ready.drape.clone(),
            held,
        }
    }

    pub fn stats(&self) -> pb::Stats {
        let reuse = self.cache.reuse;
        pb::Stats {
            viewpoint_seq: self.last_seq.unwrap_or(0),
            jobs_pending: self.cache.pending() as u32,
            objects_visible: self.visible as u32,
            impostors_valid: self.valid as u32,
            impostors_sent: self.sent,
            bytes_sent: self.bytes,
            jobs_superseded: self.superseded,
            objects_culled: self.culled_total,
            objects_occluded: self.occluded_total,
            updates_undelivered: self.undelivered,
            jobs_cancelled: self.cancelled,
            jobs_requested: self.requested,
            mean_lifetime_s: if reuse.replaced > 0 { reuse.achieved_s / reuse.replaced as f64 } else { 0.0 },
            mean_expected_lifetime_s: if reuse.bounded > 0 { reuse.expected_s / reuse.bounded as f64 } else { 0.0 },
            jobs_predicted: self.predicted,
            impostors_empty: self.empty,
        }
    }
}

/// How fast the view turned about the vertical since `last`, radians per
/// second (0 over a gap of more than half a second, or none, or a clock
/// that went back).
/// A client's velocity as the session takes it: zero when not finite, at
/// most [`MAX_SPEED_M_S`] in its own direction (scaled first, so that
/// components near f64's limit do not overflow its length).
fn bounded_velocity(v: glam::DVec3) -> glam::DVec3 {
    let largest = v.abs().max_element();
    if !v.is_finite() || largest == 0.0 {
        return glam::DVec3::ZERO;
    }
    let direction = (v / largest).normalize();
    if largest * (v / largest).length() > MAX_SPEED_M_S {
        direction * MAX_SPEED_M_S
    } else {
        v
    }
}

fn turn_rate(last: &View, camera: &Camera, time_s: f64) -> f64 {
    let dt = time_s - last.time_s;
    if !(dt > 1e-3 && dt <= 0.5) {
        return 0.0;
    }
    let (a, b) = (last.camera.forward, camera.forward);
    let turned = (a.x * b.y - a.y * b.x).atan2(a.x * b.x + a.y * b.y);
    if turned.is_finite() {
        turned / dt
    } else {
        0.0
    }
}

/// The band kept ready beside the view (`View::look_band`): what the
/// fastest recent turn covers in [`LOOK_BAND_LEAD_S`], that turn
/// forgotten over [`LOOK_MEMORY_S`].
fn look_band(last: Option<&View>, turn_rate: f64, time_s: f64) -> f64 {
    let now = if turn_rate.abs() >= MIN_TURN_RATE { turn_rate.abs() * LOOK_BAND_LEAD_S } else { 0.0 };
    let kept = last.map_or(0.0, |l| {
        let dt = time_s - l.time_s;
        l.look_band * if dt > 0.0 { (-dt / LOOK_MEMORY_S).exp() } else { 1.0 }
    });
    now.max(kept).min(MAX_LOOK_BAND)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::scene::synthetic;
    use trompe_core::scene::NodeKind;

    fn session_with(settings: Settings) -> Session {
        let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 4, ..Default::default() }));
        Session::new(7, scene, settings)
    }

    /// A session that never asks for upgrades: once settled, it asks for
    /// nothing more.
    fn session() -> Session {
        session_with(Settings { upgrade_strata: None, ..Settings::default() })
    }

    /// Once a still view has settled, the session asks for upgrades of
    /// what it shows: each impostor once, at the upgrade's strata, a few at
    /// a time (never more than [`UPGRADES_IN_FLIGHT`] renders on their
    /// way), until all are upgraded and it asks for nothing more. Ground
    /// patches are never upgraded.
    #[test]
    fn a_settled_still_view_upgrades_each_impostor_once_a_few_at_a_time() {
        let settings = Settings::default();
        let mut s = session_with(settings);
        let mut jobs = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        let mut upgraded = HashSet::new();
        for _ in 0..200 {
            if jobs.is_empty() {
                break;
            }
            let upgrades: Vec<&Job> = jobs.iter().filter(|j| j.strata.is_some()).collect();
            if !upgrades.is_empty() {
                assert!(s.stats().jobs_pending as usize <= crate::UPGRADES_IN_FLIGHT, "{} on their way", s.stats().jobs_pending);
            }
            for j in upgrades {
                assert_eq!(j.strata, settings.upgrade_strata);
                assert!(!j.target.is_ground(), "a ground patch upgraded");
                assert!(upgraded.insert(j.key.object), "object {} upgraded twice", j.key.object);
            }
            deliver_all(&mut s, &jobs);
            jobs = s.redecide().submit;
        }
        assert!(jobs.is_empty(), "still asking after 200 rounds: {jobs:?}");
        assert!(upgraded.len() > crate::UPGRADES_IN_FLIGHT, "{} upgrades", upgraded.len());
    }

    #[test]
    fn velocities_are_bounded_in_their_own_direction() {
        use glam::DVec3;
        assert_eq!(bounded_velocity(DVec3::new(1.4, 0.0, 0.0)), DVec3::new(1.4, 0.0, 0.0));
        for v in [DVec3::new(1e308, -1e308, 0.0), DVec3::new(3e3, 4e3, 0.0), DVec3::new(0.0, 0.0, -f64::MAX)] {
            let b = bounded_velocity(v);
            assert!((b.length() - MAX_SPEED_M_S).abs() < 1e-9, "{v} gives {b}");
            assert!(b.normalize().dot(v / v.abs().max_element()) > 0.0, "{v} gives {b}");
        }
        assert_eq!(bounded_velocity(DVec3::new(f64::NAN, 1.0, 0.0)), DVec3::ZERO);
        assert_eq!(bounded_velocity(DVec3::new(f64::INFINITY, 1.0, 0.0)), DVec3::ZERO);
        assert_eq!(bounded_velocity(DVec3::ZERO), DVec3::ZERO);
    }

    #[test]
    fn a_huge_viewport_or_a_time_that_is_no_number_is_refused_and_the_session_keeps_its_view() {
        let mut s = session();
        let good = vp(1, 0.0);
        assert!(!s.viewpoint(&good).unwrap().submit.is_empty());
        let mut huge = vp(2, 10.0);
        huge.width = 8192;
        huge.height = 8192;
        let e = s.viewpoint(&huge).unwrap_err();
        assert_eq!(e, SessionError::Viewport { seq: 2, width: 8192, height: 8192 });
        assert!(e.to_string().contains("8192x8192") && e.to_string().contains("Mpixel"), "{e}");
        let mut timeless = vp(3, 10.0);
        timeless.client_time_ms = f64::NAN;
        assert!(matches!(s.viewpoint(&timeless), Err(SessionError::Time { seq: 3, .. })));
        assert_eq!(s.stats().viewpoint_seq, 1, "the last good viewpoint is still the session's");
        let mut fast = vp(4, 10.0);
        fast.velocity = Some(vec3(glam::DVec3::new(1e308, 0.0, 0.0)));
        assert!(s.viewpoint(&fast).is_ok(), "a too-fast velocity is bounded, not refused");
    }

    /// Sequence numbers at their ends: a first viewpoint of 0 is served and
    /// a second 0 is a repeat; one of u64::MAX is served, and everything
    /// after it is older (a client that sends it has used up its numbers,
    /// and must log in again), never wrapped to the start.
    #[test]
    fn sequence_numbers_at_zero_and_at_u64_max_neither_wrap_nor_repeat() {
        let mut s = session();
        assert!(!s.viewpoint(&vp(0, 0.0)).unwrap().submit.is_empty(), "a first viewpoint of 0 is served");
        assert!(s.viewpoint(&vp(0, 50.0)).unwrap().submit.is_empty(), "a second 0 is a repeat");
        assert_eq!(s.stats().viewpoint_seq, 0);
        let work = s.viewpoint(&vp(u64::MAX, 100.0)).unwrap();
        assert!(!work.submit.is_empty() && work.submit.iter().all(|j| j.viewpoint_seq == u64::MAX), "u64::MAX is served");
        for seq in [u64::MAX, 0, 1, u64::MAX - 1] {
            assert!(s.viewpoint(&vp(seq, 150.0)).unwrap().submit.is_empty(), "{seq} is older than u64::MAX");
        }
        assert_eq!(s.stats().viewpoint_seq, u64::MAX);
    }

    fn vp(seq: u64, x: f64) -> pb::Viewpoint {
        let cam = Camera::from_pose(&format!("{x},-200,40,90,-10").parse().unwrap(), 60.0, 320, 240).unwrap();
        cam.to_viewpoint(seq)
    }

    fn result(job: &Job) -> JobResult {
        let texels = match &job.target {
            RenderTarget::Impostor(p) => (p.width, p.height),
            RenderTarget::Ground(g) => (g.width, g.height),
        };
        JobResult {
            key: job.key,
            generation: job.generation,
            target: job.target,
            viewpoint_seq: job.viewpoint_seq,
            image: Ok(Image { width: texels.0, height: texels.1, rgba: vec![255; (texels.0 * texels.1 * 4) as usize], reflectance: None }),
            render_ms: 1.0,
            reused: false,
        }
    }

    #[test]
    fn jobs_carry_the_session_and_settle_when_all_arrive() {
        let mut s = session();
        let jobs = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        assert!(!jobs.is_empty());
        assert!(jobs.iter().all(|j| j.key.session == 7 && j.viewpoint_seq == 1));
        assert_eq!(s.stats().jobs_pending as usize, jobs.len());
        for j in &jobs {
            let Some(Outcome::Impostor(ready)) = s.finished(result(j)) else { panic!("newest request is sent") };
            // Bytes sent count the reflectance too.
            let raw = |b: Vec<u8>| Payload::new(pb::Codec::RawRgba, b);
            let u = s.update(&ready, raw(vec![1, 2, 3]), raw(vec![4, 5]));
            assert_eq!(u.corners.len(), 4);
            assert!(u.order.is_some());
            assert_eq!(u.reflectance, vec![4, 5]);
            assert_eq!(u.reflectance_codec, pb::Codec::RawRgba as i32);
        }
        let st = s.stats();
        assert_eq!((st.viewpoint_seq, st.jobs_pending), (1, 0));
        assert_eq!(st.impostors_sent as usize, jobs.len());
        assert_eq!(st.bytes_sent as usize, 5 * jobs.len());
    }

    /// With a cap, a viewpoint's requests beyond it wait in the session;
    /// each finished job lets the best waiting one out, until every
    /// request has been rendered and sent, never more than the cap at once.
    #[test]
    fn jobs_beyond_the_cap_wait_and_go_out_as_others_finish() {
        let mut s = session().with_max_jobs_in_flight(3);
        let mut queued = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        let wanted = s.stats().jobs_pending as usize;
        assert!(wanted > 3, "the first view wants more than the cap: {wanted}");
        assert_eq!((queued.len(), s.jobs_in_flight()), (3, (3, wanted - 3)));
        let mut sent = HashSet::new();
        while let Some(j) = queued.pop() {
            assert!(s.jobs_in_flight().0 <= 3);
            if let Some(Outcome::Impostor(ready)) = s.finished(result(&j)) {
                assert!(sent.insert(ready.object), "{} sent twice", ready.object);
            }
            let next = s.release();
            assert!(next.len() <= 1, "one finished, one released: {next:?}");
            queued.extend(next);
        }
        assert_eq!(sent.len(), wanted, "every request is rendered in the end");
        assert_eq!((s.stats().jobs_pending, s.jobs_in_flight()), (0, (0, 0)));
    }

    /// An update dropped on its way is asked for again at the same view;
    /// one superseded since (a newer generation shown) is not.
    #[test]
    fn an_undelivered_update_is_asked_for_again() {
        let mut s = session();
        let jobs = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        let sent = deliver_all(&mut s, &jobs);
        let lost = sent.iter().find(|u| u.drape.is_none() && !u.held).expect("an impostor was sent");
        assert!(s.viewpoint(&vp(2, 0.0)).unwrap().submit.iter().all(|j| j.key.object != lost.object_id), "settled");
        s.undelivered(lost.object_id, lost.generation - 1);
        assert_eq!(s.undelivered_count(), 0, "an older generation than the one shown changes nothing");
        s.undelivered(lost.object_id, lost.generation);
        assert_eq!(s.undelivered_count(), 1);
        assert_eq!(s.stats().updates_undelivered, 1, "the client's Stats say so");
        let again = s.viewpoint(&vp(3, 0.0)).unwrap().submit;
        assert!(again.iter().any(|j| j.key.object == lost.object_id), "the lost update is asked for again: {again:?}");
    }

    #[test]
    fn a_superseded_result_shows_only_until_something_newer_has() {
        let mut s = session();
        let first = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        // Ten seconds on, when the first renders could have finished (until
        // then the director does not ask again).
        let later = pb::Viewpoint { client_time_ms: 10_000.0, ..vp(2, 60.0) };
        let second = s.viewpoint(&later).unwrap().submit;
        let again: Vec<u32> = second.iter().map(|j| j.key.object).collect();
        let stale = first.iter().find(|j| again.contains(&j.key.object)).expect("a big move renews something");
        let newest = second.iter().find(|j| j.key.object == stale.key.object).unwrap();
        // The client has nothing for it yet: the older image is better than none.
        assert!(matches!(s.finished(result(stale)), Some(Outcome::Impostor(_))));
        assert!(matches!(s.finished(result(newest)), Some(Outcome::Impostor(_))));
        // Arriving after the newest, it is dropped.
        assert!(s.finished(result(stale)).is_none());
        assert_eq!(s.stats().jobs_superseded, 1);
    }

    #[test]
    fn old_and_bad_viewpoints_are_handled_without_losing_state() {
        let mut s = session();
        let jobs = s.viewpoint(&vp(5, 0.0)).unwrap().submit;
        assert!(s.viewpoint(&vp(4, 50.0)).unwrap().submit.is_empty(), "an older viewpoint is ignored");
        let mut bad = vp(6, 0.0);
        bad.fov_y_deg = f64::NAN;
        let e = s.viewpoint(&bad).unwrap_err();
        assert!(e.to_string().contains("viewpoint 6"), "{e}");
        assert_eq!(s.stats().viewpoint_seq, 5);
        assert_eq!(s.stats().jobs_pending as usize, jobs.len(), "pending work survives a bad message");
    }

    fn deliver_all(s: &mut Session, jobs: &[Job]) -> Vec<pb::ImpostorUpdate> {
        let mut sent = Vec::new();
        for j in jobs {
            if let Some(Outcome::Impostor(ready)) = s.finished(result(j)) {
                sent.push(s.update(&ready, Payload::default(), Payload::default()));
            }
        }
        sent
    }

    /// A still walker's near tile gets its coarse patch first; sending it
    /// is what asks for the detail at the walker's feet (the client sends
    /// no new viewpoint), drawn in the tile's place in the order; once
    /// that is sent nothing more is needed.
    #[test]
    fn a_coarse_patch_sent_asks_for_its_detail() {
        let mut s = session();
        let (x, y) = (0.0, -140.0);
        let z = s.scene.terrain.sample(x, y) + 1.7;
        let cam = Camera::from_pose(&format!("{x},{y},{z},90,0").parse().unwrap(), 60.0, 320, 240).unwrap();
        let work = s.viewpoint(&cam.to_viewpoint(1)).unwrap();
        let level = |j: &Job| match j.target {
            RenderTarget::Ground(p) => Some(p.level),
            RenderTarget::Impostor(_) => None,
        };
        assert!(work.submit.iter().any(|j| level(j) == Some(trompe_core::target::FIRST_PATCH_LEVEL)), "a coarse patch first");
        assert!(!work.submit.iter().any(|j| level(j) == Some(0)));
        let mut refines = 0;
        for j in &work.submit {
            if let Some(Outcome::Impostor(ready)) = s.finished(result(j)) {
                refines += ready.refines as usize;
                assert_eq!(ready.refines, level(j).is_some_and(|l| l > 0), "object {}", j.key.object);
            }
        }
        assert!(refines > 0);
        let again = s.redecide();
        let blocks = trompe_core::target::DetailBlocks::of(&s.scene);
        assert!(!again.submit.is_empty() && again.submit.iter().all(|j| level(j) == Some(0)), "{:?}", again.submit);
        for j in &again.submit {
            let tile = blocks.tile_of(j.key.object).expect("a detail block");
            let Some(Outcome::Impostor(ready)) = s.finished(result(j)) else { panic!("the detail is sent") };
            assert!(!ready.refines && ready.drape.is_some());
            let update = s.update(&ready, Payload::default(), Payload::default());
            assert_eq!(update.order, Some(s.scene.objects[tile as usize].draw_order()), "drawn in its tile's place");
        }
        assert!(s.redecide().submit.is_empty(), "settled");
    }

    /// The group among `groups` that `object` lies under, if any.
    fn group_of(s: &Session, groups: &[u32], object: u32) -> Option<u32> {
        std::iter::successors(s.scene.objects[object as usize].parent, |p| s.scene.objects[*p as usize].parent).find(|p| groups.contains(p))
    }

    /// A split reaches the client as one change: the parts (tiles, groves,
    /// trees) arrive held while their block or grove shows, and one swap
    /// reveals them and retires it; nothing else is ever held.
    #[test]
    fn a_split_is_one_swap_of_held_parts_for_their_group() {
        let mut s = session();
        let far = Camera::from_pose(&"0,-900,400,90,-25".parse().unwrap(), 60.0, 320, 240).unwrap();
        let first = s.viewpoint(&far.to_viewpoint(1)).unwrap();
        let sent = deliver_all(&mut s, &first.submit);
        assert!(sent.iter().all(|u| !u.held), "nothing is held while nothing is replaced");
        let groups: Vec<u32> = sent
            .iter()
            .map(|u| u.object_id)
            .filter(|o| matches!(s.scene.objects[*o as usize].kind, NodeKind::Grove | NodeKind::Block))
            .collect();
        assert!(groups.iter().any(|g| s.scene.objects[*g as usize].kind == NodeKind::Block), "far blocks merge");
        // Down among the trees: blocks and groves split.
        let z = s.scene.terrain.sample(0.0, -200.0) + 1.7;
        let near = Camera::from_pose(&format!("0,-200,{z},90,0").parse().unwrap(), 60.0, 320, 240).unwrap();
        let work = s.viewpoint(&near.to_viewpoint(2)).unwrap();
        // Groups whose parts are all out of view may go at once; nothing is
        // held yet, so nothing is revealed.
        let early = work.swap.unwrap_or_default();
        assert!(early.reveal.is_empty());
        let parts = deliver_all(&mut s, &work.submit);
        let split: Vec<&pb::ImpostorUpdate> =
            parts.iter().filter(|u| group_of(&s, &groups, u.object_id).is_some_and(|g| !early.retire.contains(&g))).collect();
        assert!(!split.is_empty(), "parts of a shown group were rendered");
        assert!(split.iter().all(|u| u.held), "parts of a group still shown arrive held");
        assert!(parts.iter().filter(|u| u.held).all(|u| split.iter().any(|t| t.object_id == u.object_id)));
        let swap = s.redecide().swap.expect("the parts are all there: the group goes");
        for g in &swap.retire {
            assert!(groups.contains(g), "{g} retired is no group that showed");
            // Every held part of a retired group is revealed in the same swap.
            for t in split.iter().filter(|t| group_of(&s, &groups, t.object_id) == Some(*g)) {
                assert!(swap.reveal.contains(&t.object_id), "part {} of group {g} not revealed", t.object_id);
            }
        }
        assert!(swap.reveal.iter().all(|t| group_of(&s, &swap.retire, *t).is_some()));
        // Revealed parts are no longer held: a newer image of one is sent as is.
        assert!(!s.held.iter().any(|t| swap.reveal.contains(t)));
    }

    /// Flying in over the blocks and out again, everything delivered at
    /// each step: the client never draws a leaf twice (no double image),
    /// and once a step's renders are in, every leaf in view is drawn.
    #[test]
    fn merges_and_splits_never_draw_a_leaf_twice_or_leave_a_hole() {
        let mut s = session();
        let mut drawn: HashSet<u32> = HashSet::new();
        let mut held: HashSet<u32> = HashSet::new();
        let mut revealed = 0;
        let mut apply = |s: &Session, swap: Option<pb::ImpostorSwap>, drawn: &mut HashSet<u32>, held: &mut HashSet<u32>| {
            let Some(w) = swap else { return };
            revealed += w.reveal.len();
            for r in &w.retire {
                drawn.remove(r);
                held.remove(r);
            }
            for r in &w.reveal {
                assert!(held.remove(r), "{r} revealed but not held");
                drawn.insert(*r);
            }
            let mut leaves: Vec<u32> = drawn.iter().flat_map(|d| s.scene.leaves(*d)).collect();
            let n = leaves.len();
            leaves.sort();
            leaves.dedup();
            assert_eq!(leaves.len(), n, "a leaf is drawn twice");
        };
        let heights = [600.0, 300.0, 120.0, 40.0, 8.0, 40.0, 300.0, 600.0];
        let mut kinds = Vec::new();
        for (k, h) in heights.iter().enumerate() {
            let y = -900.0 + 100.0 * k as f64;
            let ground = s.scene.terrain.sample(0.0, y);
            let cam = Camera::from_pose(&format!("0,{y},{},90,-20", ground + h).parse().unwrap(), 60.0, 320, 240).unwrap();
            let mut work = s.viewpoint(&cam.to_viewpoint(k as u64 + 1)).unwrap();
            loop {
                apply(&s, work.swap.take(), &mut drawn, &mut held);
                if work.submit.is_empty() {
                    break;
                }
                for u in deliver_all(&mut s, &work.submit) {
                    if u.held {
                        held.insert(u.object_id);
                    } else {
                        drawn.insert(u.object_id);
                    }
                    let mut leaves: Vec<u32> = drawn.iter().flat_map(|d| s.scene.leaves(*d)).collect();
                    let n = leaves.len();
                    leaves.sort();
                    leaves.dedup();
                    assert_eq!(leaves.len(), n, "step {k}: {} drawn over what it replaces", u.object_id);
                }
                work = s.redecide();
            }
            kinds.extend(drawn.iter().map(|d| s.scene.objects[*d as usize].kind));
            let cut = crate::view_cut(&s.scene, &View::still(cam), &s.settings);
            let hidden = crate::cull::Occlusion::new(&s.scene, cam.eye);
            for n in cut {
                let o = &s.scene.objects[n as usize];
                if cam.may_see(&o.bounds, 1.0) && !hidden.as_ref().is_some_and(|h| h.hides(&o.bounds)) {
                    assert!(
                        drawn.contains(&n)
                            || held.is_empty() && s.scene.leaves(n).iter().all(|l| drawn.iter().any(|d| s.scene.leaves(*d).contains(l))),
                        "step {k}: {} in view and not drawn",
                        o.name
                    );
                }
            }
        }
        assert!(kinds.contains(&NodeKind::Block) && kinds.contains(&NodeKind::Tree), "the flight shows blocks and trees: {kinds:?}");
        assert!(revealed > 0, "some parts waited held for their swap");
    }

    /// The session measures the turn between viewpoints: yaw increasing
    /// turns left (positive), a long gap or a still view gives none.
    #[test]
    fn the_turn_rate_comes_from_successive_viewpoints() {
        let view = |yaw: f64, t: f64| {
            let cam = Camera::from_pose(&format!("0,-200,40,{yaw},-10").parse().unwrap(), 60.0, 320, 240).unwrap();
            View { time_s: t, ..View::still(cam) }
        };
        let rate = |a: &View, b: &View| turn_rate(a, &b.camera, b.time_s);
        assert!((rate(&view(90.0, 0.0), &view(99.0, 0.1)) - 90f64.to_radians()).abs() < 1e-9);
        assert!((rate(&view(179.0, 0.0), &view(-179.0, 0.05)) - 40f64.to_radians()).abs() < 1e-9, "across the wrap");
        assert!(rate(&view(90.0, 0.0), &view(80.0, 0.1)) < 0.0);
        assert_eq!(rate(&view(90.0, 0.0), &view(120.0, 2.0)), 0.0, "after a gap");
        assert_eq!(rate(&view(90.0, 0.0), &view(90.0, 0.1)), 0.0);
    }

    /// A turn widens the band kept ready beside the view to what it covers
    /// in a second (at most 90 degrees); still viewpoints after it narrow
    /// the band by e every 30 s, and a view that never turned has none.
    #[test]
    fn the_look_band_remembers_the_fastest_recent_turn() {
        let still = |t: f64, band: f64| View {
            time_s: t,
            look_band: band,
            ..View::still(Camera::look(glam::DVec3::ZERO, glam::DVec3::Y, glam::DVec3::Z, 60.0, 320, 240).unwrap())
        };
        assert_eq!(look_band(None, 0.0, 0.0), 0.0);
        assert_eq!(look_band(Some(&still(0.0, 0.0)), 0.01, 0.1), 0.0, "slower than a turn");
        let slow = look_band(Some(&still(0.0, 0.0)), 0.5, 0.1);
        assert!((slow - 0.5 * LOOK_BAND_LEAD_S).abs() < 1e-12);
        assert_eq!(look_band(Some(&still(0.0, slow)), 4.0, 0.1), MAX_LOOK_BAND, "a fast turn, clamped");
        let later = look_band(Some(&still(0.0, slow)), 0.0, LOOK_MEMORY_S);
        assert!((later - slow / std::f64::consts::E).abs() < 1e-12, "{later}");
        assert_eq!(look_band(Some(&still(5.0, slow)), 0.0, 4.0), slow, "a clock that went back forgets nothing");
        assert_eq!(look_band(Some(&still(0.0, slow)), 0.0, f64::NAN), slow);
    }

    #[test]
    fn an_empty_image_retires_instead_of_crossing_the_network() {
        let mut s = session();
        let jobs = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        let mut r = result(&jobs[0]);
        r.image = Ok(Image { width: 2, height: 2, rgba: vec![0; 16], reflectance: None });
        assert!(matches!(s.finished(r), Some(Outcome::Nothing(w)) if w.retire == [jobs[0].key.object]));
        assert_eq!(s.stats().impostors_empty, 1);
        assert_eq!(s.stats().jobs_pending as usize, jobs.len() - 1);
        // The empty impostor is kept: the same view does not ask for it again.
        let object = jobs[0].key.object;
        assert!(s.cache().shown(object).is_some_and(|c| c.empty));
        let again = s.viewpoint(&vp(2, 0.0)).unwrap();
        assert!(again.submit.iter().all(|j| j.key.object != object), "an empty render is asked for again: {:?}", again.submit);
    }
}
