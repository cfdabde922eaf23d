//! The director: for one session's viewpoint, which objects are in view,
//! which of their impostors are still good, which must be rendered again and
//! in what order, and which queued renders are no longer wanted.
//! [`decide`] is a pure function of the scene, the [`View`] (camera,
//! velocity, time) and the session's [`ImpostorCache`]; no clock, network or
//! renderer.
//!
//! Priority (sec. 4.4.4) is screen area x error x importance / estimated
//! render time, raised by the time an impostor has waited and lowered for
//! impostors that eq. 4 says will not last half a second at the current
//! speed. Renders are
//! planned from the camera predicted halfway through the impostor's expected
//! lifetime (eq. 4: R = f H / V, f = z (z - d) Δs / (k d)), so a moving
//! camera meets a fresh image rather than leaving one behind.

pub mod cull;
pub mod in_flight;
pub mod nearfield;
pub mod session;

use glam::DVec3;
use std::collections::HashMap;
use trompe_core::camera::Camera;
use trompe_core::impostor::{screen_area, ImpostorPlane, Resolution};
use trompe_core::scene::{NodeKind, Scene, SceneObject};
use trompe_core::target::RenderTarget;

/// Error assigned to an object that has no impostor yet, for priority.
const MISSING_ERROR_PX: f64 = 1000.0;
/// Error assigned, for priority, to an impostor that no longer covers the
/// view or is magnified too far: bad, but better than nothing shown, so
/// objects with no impostor at all come first.
pub(crate) const UNCOVERED_ERROR_PX: f64 = 32.0;

/// The error that ranks a render: what the client shows now, with nothing
/// shown worst of all.
pub(crate) fn rank_error(e: Option<f64>) -> f64 {
    match e {
        None => MISSING_ERROR_PX,
        Some(e) if e.is_infinite() => UNCOVERED_ERROR_PX,
        Some(e) => e.min(MISSING_ERROR_PX),
    }
}

/// A render's priority (sec. 4.4.4): screen area times the error of what
/// the client shows now (`shown`; none: nothing shown) times importance,
/// over the estimated render time, so the most perceived quality per
/// second of rendering goes first.
pub(crate) fn priority(area_px: f64, shown: Option<f64>, importance: f64, cost_ms: f64) -> f64 {
    area_px * rank_error(shown) * importance / cost_ms
}
/// An impostor waiting this long has its priority doubled.
const AGE_DOUBLING_S: f64 = 0.5;
/// Waits are counted up to this, so that a client clock that jumps (or
/// lies) cannot make a priority infinite.
const MAX_WAIT_S: f64 = 60.0;
/// Frames of expected reuse (eq. 4 at the display's 60 Hz) below which a
/// render ranks proportionally lower: an image stale before it arrives
/// should not starve ones that will last.
const FULL_PRIORITY_REUSE_FRAMES: f64 = 30.0;

/// The reuse factor of priority: 1 for impostors that will last, down to
/// 1/20 for those eq. 4 says are stale within a frame.
fn reuse_weight(lifetime_s: f64) -> f64 {
    (lifetime_s * 60.0 / FULL_PRIORITY_REUSE_FRAMES).clamp(0.05, 1.0)
}

#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// Re-render an impostor whose key-point error passes this, in pixels.
    pub threshold_px: f64,
    pub resolution: Resolution,
    /// Plan renders from the predicted camera.
    pub predict: bool,
    /// Never predict further ahead than this.
    pub max_prediction_s: f64,
    /// Draw near-field tiles from ground patches ([`nearfield`]).
    pub near_field: bool,
    /// Cull objects the terrain or a building certainly hides ([`crate::cull`]).
    pub occlusion_culling: bool,
    /// While the camera turns, also ask (ranked below everything in view)
    /// for what the turn will bring into view within [`TURN_LEAD_S`].
    pub predict_turns: bool,
    /// Stratified samples per texel side the renderer takes for a job that
    /// asks for none (its own quality)...
    pub base_strata: u32,
    /// ...and what an impostor that will be shown long gets: once it is
    /// good enough and eq. 4 gives it at least [`UPGRADE_MIN_LIFETIME_S`],
    /// it is rendered again with this many while few of the session's
    /// renders are on their way, ranked below everything else (reuse spent
    /// on quality: sec. 4.4.4's antialiasing that impostors make
    /// affordable). None: never.
    pub upgrade_strata: Option<u32>,
}

impl Settings {
    /// How many times a job at `strata` costs one at the renderer's own.
    pub fn samples_factor(&self, strata: Option<u32>) -> f64 {
        strata.map_or(1.0, |s| (s as f64 / self.base_strata.max(1) as f64).powi(2))
    }
}

/// An impostor eq. 4 says will last this long (120 frames at 60 Hz) is
/// worth [`Settings::upgrade_strata`]: its render at 4 times the samples
/// costs at most a thirtieth of one render per frame it is shown.
pub const UPGRADE_MIN_LIFETIME_S: f64 = 2.0;
/// Upgrades are asked for only while fewer of the session's renders than
/// this are on their way: they fill workers that would be idle.
pub const UPGRADES_IN_FLIGHT: usize = 8;
/// An upgrade ranks as an impostor this many pixels off would: below any
/// past the threshold, a turn's and the look band's.
pub const UPGRADE_ERROR_PX: f64 = 0.01;

/// How far ahead a turn is predicted, seconds: at a visitor's 90 degrees
/// per second, 36 degrees, two fifths of the field of view.
pub const TURN_LEAD_S: f64 = 0.4;
/// Turns slower than this (radians per second, about 3 degrees) are not predicted.
pub const MIN_TURN_RATE: f64 = 0.05;
/// What a render for the turn ahead is worth against one in view now: its
/// priority is scaled by this, so it ranks below what is seen.
pub const TURN_PRIORITY: f64 = 1e-3;
/// A visitor who has looked around will look around again: beside each
/// side of the view a band of yaw is kept ready, as wide as the fastest
/// recent turn covers in this long ([`View::look_band`])...
pub const LOOK_BAND_LEAD_S: f64 = 1.0;
/// ...that turn forgotten by a factor of e every this many seconds...
pub const LOOK_MEMORY_S: f64 = 30.0;
/// ...and at most this wide, radians (90 degrees: with a 90 degree view,
/// half the horizon around).
pub const MAX_LOOK_BAND: f64 = std::f64::consts::FRAC_PI_2;
/// What a render for the band is worth against one for the turn ahead.
pub const LOOK_BAND_PRIORITY: f64 = 0.1 * TURN_PRIORITY;

impl Default for Settings {
    fn default() -> Self {
        Settings {
            threshold_px: 1.0,
            resolution: Resolution::default(),
            predict: true,
            max_prediction_s: 1.0,
            near_field: true,
            occlusion_culling: true,
            predict_turns: true,
            base_strata: 2,
            upgrade_strata: Some(4),
        }
    }
}

/// The camera at one instant, as the director sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub camera: Camera,
    /// Metres per second.
    pub velocity: DVec3,
    /// How fast the view turns about the vertical, radians per second
    /// (positive: yaw increasing, to the left).
    pub turn_rate: f64,
    /// Yaw beside each side of the view, radians, whose objects are kept
    /// ready for a look around ([`LOOK_BAND_LEAD_S`]); 0 for a view that
    /// has not turned lately.
    pub look_band: f64,
    /// Seconds on the client's clock.
    pub time_s: f64,
}

impl View {
    pub fn still(camera: Camera) -> Self {
        View { camera, velocity: DVec3::ZERO, turn_rate: 0.0, look_band: 0.0, time_s: 0.0 }
    }

    /// Where the view will look after turning for `lead_s` at its rate (the
    /// same eye; None where the camera cannot be turned, looking straight
    /// up or down).
    pub fn turned(&self, lead_s: f64) -> Option<Camera> {
        self.yawed(self.turn_rate * lead_s)
    }

    /// The view turned `angle` radians about the vertical (positive: to
    /// the left), from the same eye; None where it cannot be turned.
    pub fn yawed(&self, angle: f64) -> Option<Camera> {
        let c = &self.camera;
        let f = c.forward;
        let yaw = f.y.atan2(f.x).to_degrees() + angle.to_degrees();
        let pitch = f.z.clamp(-1.0, 1.0).asin().to_degrees();
        let pose = trompe_core::camera::Pose { eye: c.eye, yaw_deg: yaw, pitch_deg: pitch };
        Camera::from_pose(&pose, c.fov_y_deg, c.width, c.height).ok()
    }
}

/// Eq. 3: how far the camera may move sideways before an impostor at
/// distance `z` whose content reaches `d` in front of its plane shows `ds`
/// pixels of parallax, with `k` pixels of focal length. Unbounded for flat
/// content; zero when the content reaches the eye.
pub fn allowed_motion(z: f64, d: f64, ds: f64, k: f64) -> f64 {
    if d <= 0.0 {
        f64::INFINITY
    } else if z <= d {
        0.0
    } else {
        z * (z - d) * ds / (k * d)
    }
}

/// Eq. 4: frames of guaranteed reuse at `h` frames per second for a camera
/// moving sideways at `v` metres per second. None when the impostor allows
/// no motion; unbounded for a still camera or content that allows any (so
/// neither 0 / 0 nor infinity / infinity makes a NaN).
pub fn reuse_frames(f: f64, h: f64, v: f64) -> f64 {
    if !(f > 0.0) {
        0.0
    } else if !(v > 0.0) || f == f64::INFINITY {
        f64::INFINITY
    } else {
        f * h / v
    }
}

/// Render time in milliseconds as `fixed + per_mtexel x Mtexels`, its rate
/// fitted from measured jobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostModel {
    pub fixed_ms: f64,
    pub ms_per_mtexel: f64,
}

impl Default for CostModel {
    fn default() -> Self {
        // About 1 Mtexel/s per core with 4 samples per texel.
        CostModel { fixed_ms: 0.2, ms_per_mtexel: 1000.0 }
    }
}

impl CostModel {
    pub fn estimate_ms(&self, texels: f64) -> f64 {
        self.fixed_ms + self.ms_per_mtexel * texels * 1e-6
    }

    /// Folds in one measured job (exponential moving average of the rate).
    pub fn observe(&mut self, texels: f64, ms: f64) {
        if texels >= 1000.0 && ms.is_finite() && ms > 0.0 {
            let rate = (ms - self.fixed_ms).max(0.0) / (texels * 1e-6);
            self.ms_per_mtexel = 0.9 * self.ms_per_mtexel + 0.1 * rate;
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cached {
    pub target: RenderTarget,
    pub generation: u64,
    /// When it was asked for, and how long eq. 4 said it would last.
    pub requested_s: f64,
    pub expected_lifetime_s: f64,
    /// It rendered empty (nothing of the object shows through its plane):
    /// the client draws nothing for it, and it is judged, kept and
    /// replaced like any impostor, so it is not asked for again while it
    /// holds.
    pub empty: bool,
    /// Sent, but dropped on the way for a client that read too slowly: the
    /// client shows an older image of the object, if any. Judged as wrong
    /// by any measure, so that it is asked for again.
    pub lost: bool,
    /// The strata per side it was asked with (none: the renderer's own).
    pub strata: Option<u32>,
}

impl Cached {
    /// The key-point error it shows to `cam`, in pixels; none for a ground
    /// patch, which has no parallax; unbounded for one that was lost.
    pub fn error_px(&self, bounds: &trompe_core::geometry::Aabb, cam: &Camera) -> f64 {
        if self.lost {
            return f64::INFINITY;
        }
        self.target.error_px(bounds, cam)
    }
}

/// Achieved against expected lifetimes of impostors that were replaced.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reuse {
    pub replaced: u64,
    pub achieved_s: f64,
    /// Sum of eq. 4 lifetimes, over replacements whose bound was finite.
    pub expected_s: f64,
    pub bounded: u64,
}

/// What one session's client has, and what it has been promised.
#[derive(Clone, Debug, Default)]
pub struct ImpostorCache {
    /// Impostors sent to the client.
    shown: HashMap<u32, Cached>,
    /// Requested and not yet delivered: the newest request per object.
    pending: HashMap<u32, Cached>,
    /// When each pending object first became due.
    due_since: HashMap<u32, f64>,
    next_generation: u64,
    pub cost: CostModel,
    pub reuse: Reuse,
}

impl ImpostorCache {
    /// Records a request; returns its generation.
    pub fn request(&mut self, r: &Request, now_s: f64) -> u64 {
        self.next_generation += 1;
        let generation = self.next_generation;
        if let Some(old) = self.shown.get(&r.object) {
            self.reuse.replaced += 1;
            self.reuse.achieved_s += (now_s - old.requested_s).max(0.0);
            if old.expected_lifetime_s.is_finite() {
                self.reuse.expected_s += old.expected_lifetime_s;
                self.reuse.bounded += 1;
            }
        }
        self.due_since.entry(r.object).or_insert(now_s);
        self.pending.insert(
            r.object,
            Cached {
                target: r.target,
                generation,
                requested_s: now_s,
                expected_lifetime_s: r.expected_lifetime_s,
                empty: false,
                lost: false,
                strata: r.strata,
            },
        );
        generation
    }

    /// Records a finished render. [`Delivery::Newest`] when it is the
    /// newest request for its object; [`Delivery::Interim`] when a newer one
    /// is on its way but this is still newer than what the client shows (an
    /// older image beats none, and a render superseded while in flight must
    /// not leave the object blank forever); [`Delivery::Stale`] otherwise.
    pub fn deliver(&mut self, object: u32, generation: u64, target: RenderTarget) -> Delivery {
        match self.pending.get(&object) {
            Some(p) if p.generation == generation => {
                let p = self.pending.remove(&object).unwrap();
                self.due_since.remove(&object);
                self.shown.insert(object, p);
                Delivery::Newest
            }
            _ if self.shown.get(&object).is_none_or(|s| s.generation < generation) => {
                let requested_s = self.pending.get(&object).map_or(0.0, |p| p.requested_s);
                self.shown.insert(
                    object,
                    Cached { target, generation, requested_s, expected_lifetime_s: f64::INFINITY, empty: false, lost: false, strata: None },
                );
                Delivery::Interim
            }
            _ => Delivery::Stale,
        }
    }

    /// Marks the impostor just delivered for `object` as empty (see [`Cached::empty`]).
    pub fn mark_empty(&mut self, object: u32) {
        if let Some(c) = self.shown.get_mut(&object) {
            c.empty = true;
        }
    }

    /// Marks the impostor of `generation` shown for `object` as lost on its
    /// way (see [`Cached::lost`]); false when a newer one is shown.
    pub fn lose(&mut self, object: u32, generation: u64) -> bool {
        match self.shown.get_mut(&object) {
            Some(c) if c.generation == generation => {
                c.lost = true;
                true
            }
            _ => false,
        }
    }

    /// Forgets an impostor the client has been told to drop.
    pub fn retire(&mut self, object: u32) {
        self.shown.remove(&object);
    }

    /// Forgets a request that will not be delivered (cancelled or failed).
    pub fn abandon(&mut self, object: u32) -> Option<u64> {
        self.due_since.remove(&object);
        self.pending.remove(&object).map(|p| p.generation)
    }

    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// The strata a pending request of `generation` asked for (none: the
    /// renderer's own, or no such request).
    pub fn pending_strata(&self, object: u32, generation: u64) -> Option<u32> {
        self.pending.get(&object).filter(|p| p.generation == generation).and_then(|p| p.strata)
    }

    pub fn pending_generation(&self, object: u32) -> Option<u64> {
        self.pending.get(&object).map(|p| p.generation)
    }

    pub fn shown(&self, object: u32) -> Option<&Cached> {
        self.shown.get(&object)
    }

    /// The impostor a decision should judge: the one on its way if any,
    /// else the one shown.
    pub(crate) fn current(&self, object: u32) -> Option<&Cached> {
        self.pending.get(&object).or_else(|| self.shown.get(&object))
    }

    /// Every object shown or on its way (an object may come twice).
    pub(crate) fn ids(&self) -> impl Iterator<Item = u32> + '_ {
        self.shown.keys().chain(self.pending.keys()).copied()
    }
}

/// What a finished render is to the client.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Delivery {
    Newest,
    Interim,
    Stale,
}

impl Delivery {
    /// Whether the client should get it.
    pub fn show(self) -> bool {
        self != Delivery::Stale
    }
}

/// A render the director wants.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    pub object: u32,
    /// An impostor, or a near-field tile's ground patch.
    pub target: RenderTarget,
    pub priority: f64,
    pub error_px: f64,
    /// Eq. 4 at the current speed, in seconds (infinite when still).
    pub expected_lifetime_s: f64,
    /// Planned from the predicted camera.
    pub predicted: bool,
    /// Strata per texel side (none: the renderer's own); set for upgrades
    /// ([`Settings::upgrade_strata`]).
    pub strata: Option<u32>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Decision {
    /// New renders, highest priority first.
    pub requests: Vec<Request>,
    /// Renders already queued and still wanted, with their new priority.
    pub reprioritized: Vec<(u32, f64)>,
    /// Renders queued for objects that have left the view, or that a split
    /// or merge no longer needs.
    pub cancelled: Vec<u32>,
    /// Impostors the client should drop: the other side of a split or
    /// merge, once its replacement is showing.
    pub retired: Vec<u32>,
    /// Groves and blocks shown as their parts this view.
    pub split: usize,
    pub visible: usize,
    /// Out of view or hidden: no jobs made.
    pub culled: usize,
    /// Of those culled, the ones in view but hidden by terrain or buildings.
    pub occluded: usize,
    /// Visible objects whose impostor (shown or on its way) is good enough.
    pub valid: usize,
    /// Visible objects past the threshold whose render is on its way and
    /// cannot have finished yet: not asked for again.
    pub in_flight: usize,
    /// Out of view, in the view the turn will bring ([`Settings::predict_turns`]).
    pub turn_ahead: usize,
    /// Out of view and not ahead, in the band kept ready beside it ([`View::look_band`]).
    pub look_band: usize,
    /// Good enough and long-lived, worth an upgrade ([`Settings::upgrade_strata`]);
    /// of them, at most [`UPGRADES_IN_FLIGHT`] less what is on its way are asked for.
    pub upgradable: usize,
}

/// Eq. 3's terms for `bounds` seen from `cam`: the distance `z` to its
/// centre, the unit line of sight, and the depth `d` of its content in
/// front of a plane through the centre (half the box's extent along the
/// line of sight).
fn line_of_sight(cam: &Camera, bounds: &trompe_core::geometry::Aabb) -> (f64, DVec3, f64) {
    let to = bounds.center() - cam.eye;
    let z = to.length().max(1e-6);
    let los = to / z;
    let s = bounds.size();
    (z, los, 0.5 * (s.x * los.x.abs() + s.y * los.y.abs() + s.z * los.z.abs()))
}

/// Eq. 4's lifetime in seconds of an impostor of `bounds` on a plane at
/// depth `z` when the camera moves at `velocity`: only motion across the
/// line of sight makes parallax.
fn expected_lifetime_s(cam: &Camera, bounds: &trompe_core::geometry::Aabb, velocity: DVec3, threshold_px: f64) -> f64 {
    let (z, los, d) = line_of_sight(cam, bounds);
    let across = (velocity - los * velocity.dot(los)).length();
    if across < 1e-3 {
        return f64::INFINITY;
    }
    allowed_motion(z, d, threshold_px, cam.focal_px()) / across
}

/// Prediction: the impostor planned from where the camera will be halfway
/// through its expected life, stepping back towards the present while that
/// would show more than half the threshold right now (eq. 4's thin-bar
/// model can be optimistic for wide objects; the key points decide).
///
/// While the view turns, the quad also holds what `also` sees of the object
/// (the view the turn brings, [`TURN_LEAD_S`] on; for a render asked for
/// that view, the view of now): a render planned for the frustum of the
/// moment is uncovered by the turn before it arrives, asked for again, and
/// uncovered again.
fn plan_ahead(
    bounds: &trompe_core::geometry::Aabb,
    view: &View,
    lifetime: f64,
    settings: &Settings,
    also: Option<&Camera>,
) -> Option<(ImpostorPlane, bool)> {
    let cam = &view.camera;
    let plan = |c: &Camera| {
        let t = also.map(|t| Camera { eye: c.eye, ..*t });
        ImpostorPlane::plan_turning(bounds, c, t.as_ref(), &settings.resolution)
    };
    if settings.predict && lifetime.is_finite() {
        let mut dt = (0.5 * lifetime).min(settings.max_prediction_s);
        for _ in 0..4 {
            if dt < 1e-3 {
                break;
            }
            let mut ahead = *cam;
            ahead.eye += view.velocity * dt;
            if let Some(p) = plan(&ahead) {
                if p.staleness(bounds, cam).error_px() <= 0.5 * settings.threshold_px {
                    return Some((p, true));
                }
            }
            dt *= 0.5;
        }
    }
    plan(cam).map(|p| (p, false))
}

/// A grove or block shows as its parts when eq. 3's allowed motion for it,
/// at the camera's speed (or a walker's, when slower), would last less than
/// this.
const MIN_MERGE_REUSE_S: f64 = 4.0;
/// The speed a still camera is assumed to start moving at, m/s.
pub const REFERENCE_SPEED: f64 = 1.5;
/// A grove or block that eq. 3 lets merge still shows as its parts while
/// its one impostor would take more texels than its parts' together (a
/// sparse group's rectangle is mostly empty: its rays find nothing, and
/// cost as much as those that find leaves), by this factor for a group the
/// client shows merged now, so that the cut does not flip between the two
/// as the camera moves.
const MERGE_TEXELS_KEEP: f64 = 1.25;

/// Eq. 3 for an object with `bounds` seen from `cam`, moving in any
/// direction: its content reaches half the box's extent along the line of
/// sight in front of its plane; zero when the eye is inside the box.
pub fn allowed_motion_of(cam: &Camera, bounds: &trompe_core::geometry::Aabb, threshold_px: f64) -> f64 {
    if bounds.contains(cam.eye) {
        return 0.0;
    }
    let (z, _, d) = line_of_sight(cam, bounds);
    allowed_motion(z, d, threshold_px, cam.focal_px())
}

/// Whether a grove or block shows as one impostor (sec. 4.4.1: nearby
/// geometry split so each impostor is thin, distant geometry merged into
/// few large ones). A block the eye stands over always splits, so the
/// tiles around the eye (and their near-field ground patches) stay apart.
fn merges(o: &SceneObject, view: &View, threshold_px: f64) -> bool {
    let eye = view.camera.eye;
    let over = (o.bounds.min.x..=o.bounds.max.x).contains(&eye.x) && (o.bounds.min.y..=o.bounds.max.y).contains(&eye.y);
    if o.kind == NodeKind::Block && over {
        return false;
    }
    let speed = view.velocity.length().max(REFERENCE_SPEED);
    allowed_motion_of(&view.camera, &o.bounds, threshold_px) / speed >= MIN_MERGE_REUSE_S
}

/// What a view's cut is judged against: what the client has, what can be
/// seen, and where the merge and split decisions go.
struct Descent<'a> {
    scene: &'a Scene,
    view: &'a View,
    cache: &'a ImpostorCache,
    settings: &'a Settings,
    hidden: Option<&'a crate::cull::Occlusion>,
}

impl Descent<'_> {
    fn shown(&self, n: u32) -> bool {
        self.cache.shown.contains_key(&n)
    }

    /// Whether a node of the cut needs nothing drawn: out of view, or
    /// certainly hidden.
    fn unseen(&self, n: u32) -> bool {
        let b = &self.scene.objects[n as usize].bounds;
        !self.view.camera.may_see(b, 1.0) || self.hidden.is_some_and(|h| h.hides(b))
    }

    /// Whether group `o`'s one impostor takes no more texels than its
    /// parts' impostors together ([`MERGE_TEXELS_KEEP`] times as many, if
    /// the client shows it merged); a group of which nothing is in view
    /// merges, as there is nothing to draw.
    fn merge_pays(&self, o: &SceneObject) -> bool {
        let texels = |b: &trompe_core::geometry::Aabb| {
            ImpostorPlane::plan(b, &self.view.camera, &self.settings.resolution).map_or(0.0, |p| p.width as f64 * p.height as f64)
        };
        let merged = texels(&o.bounds);
        let parts: f64 = o.children.iter().map(|c| texels(&self.scene.objects[*c as usize].bounds)).sum();
        let slack = if self.shown(o.id) { MERGE_TEXELS_KEEP } else { 1.0 };
        merged <= slack * parts || parts == 0.0
    }

    /// Adds the cut under `id` to `nodes`: a group that merges is one
    /// node, else its parts' cuts. The other side of a change stays on the
    /// client until its replacement shows (so no hole opens), then is
    /// retired; renders queued for it are cancelled.
    fn descend(&self, id: u32, nodes: &mut Vec<u32>, d: &mut Decision) {
        let o = &self.scene.objects[id as usize];
        if !matches!(o.kind, NodeKind::Grove | NodeKind::Block) {
            nodes.push(id);
            return;
        }
        if merges(o, self.view, self.settings.threshold_px) && self.merge_pays(o) {
            nodes.push(id);
            for n in self.scene.descendants(id) {
                if self.cache.pending.contains_key(&n) {
                    d.cancelled.push(n);
                }
                if self.shown(id) && self.shown(n) {
                    d.retired.push(n);
                }
            }
            return;
        }
        d.split += 1;
        let first = nodes.len();
        for c in &o.children {
            self.descend(*c, nodes, d);
        }
        if self.cache.pending.contains_key(&id) {
            d.cancelled.push(id);
        }
        if self.shown(id) && nodes[first..].iter().all(|n| self.shown(*n) || self.unseen(*n)) {
            d.retired.push(id);
        }
    }
}

/// This view's cut through the scene graph: from the top of the graph down
/// through blocks, tile contents and groves to trees, each group shown as
/// one impostor where it [`merges`]. Every leaf is covered once by what it
/// returns.
fn cut_for(
    scene: &Scene,
    view: &View,
    cache: &ImpostorCache,
    settings: &Settings,
    hidden: Option<&crate::cull::Occlusion>,
    d: &mut Decision,
) -> Vec<u32> {
    let descent = Descent { scene, view, cache, settings, hidden };
    let mut nodes = Vec::with_capacity(scene.cut.len());
    for &id in &scene.roots {
        descent.descend(id, &mut nodes, d);
    }
    nodes
}

/// This view's cut through the scene graph (which nodes get impostors),
/// whatever the client has.
pub fn view_cut(scene: &Scene, view: &View, settings: &Settings) -> Vec<u32> {
    cut_for(scene, view, &ImpostorCache::default(), settings, None, &mut Decision::default())
}

/// Which impostors `view` needs rendered, given what the session has.
pub fn decide(scene: &Scene, view: &View, cache: &ImpostorCache, settings: &Settings) -> Decision {
    let cam = &view.camera;
    let mut d = Decision::default();
    let occlusion = if settings.occlusion_culling { crate::cull::Occlusion::new(scene, cam.eye) } else { None };
    let nodes = cut_for(scene, view, cache, settings, occlusion.as_ref(), &mut d);
    let turning = settings.predict_turns && view.turn_rate.abs() >= MIN_TURN_RATE;
    let ahead = if turning { view.turned(TURN_LEAD_S) } else { None };
    let band =
        if settings.predict_turns && view.look_band > 0.0 { [1.0, -1.0].map(|s| view.yawed(s * view.look_band)) } else { [None, None] };
    let mut near = Vec::new();
    let mut upgrades = Vec::new();
    for o in nodes.into_iter().map(|id| &scene.objects[id as usize]) {
        let in_view = cam.may_see(&o.bounds, 1.0);
        let hidden = occlusion.as_ref().is_some_and(|h| h.hides(&o.bounds));
        if !in_view && !hidden {
            if let Some(ahead) = ahead.as_ref().filter(|a| a.may_see(&o.bounds, 1.0)) {
                d.turn_ahead += 1;
                out_of_view(o, view, ahead, TURN_PRIORITY, cache, settings, &mut d);
                continue;
            }
            if let Some(side) = band.iter().flatten().find(|c| c.may_see(&o.bounds, 1.0)) {
                d.look_band += 1;
                out_of_view(o, view, side, LOOK_BAND_PRIORITY, cache, settings, &mut d);
                continue;
            }
        }
        if !in_view || hidden {
            d.culled += 1;
            d.occluded += in_view as usize;
            if cache.pending.contains_key(&o.id) {
                d.cancelled.push(o.id);
            }
            continue;
        }
        let lifetime = expected_lifetime_s(cam, &o.bounds, view.velocity, settings.threshold_px);
        let age = cache.due_since.get(&o.id).map_or(0.0, |t| (view.time_s - t).clamp(0.0, MAX_WAIT_S));
        let boost = (1.0 + age / AGE_DOUBLING_S) * reuse_weight(lifetime);
        let patch_shown = cache.current(o.id).is_some_and(|c| c.target.is_ground());
        if settings.near_field && nearfield::is_near(o, view, settings, patch_shown) {
            if nearfield::decide_patch(scene, o, cam, cache, settings, 1.0 + age / AGE_DOUBLING_S, &mut d) {
                near.push(o.id);
            } else {
                d.culled += 1;
            }
            continue;
        }
        // A tile that has left the near field goes back to an impostor.
        let current = cache.current(o.id).filter(|_| !patch_shown).map(|c| c.error_px(&o.bounds, cam));
        let error_px = current.unwrap_or(f64::INFINITY);
        // Turning, the quad also holds what the turn brings; still after
        // looking around, what the band on the object's side sees.
        let side = if cam.right.dot(o.bounds.center() - cam.eye) < 0.0 { &band[0] } else { &band[1] };
        let also = ahead.as_ref().or(side.as_ref());
        if error_px <= settings.threshold_px {
            d.visible += 1;
            d.valid += 1;
            // On its way and still good: re-rank it for this view by the
            // error of what the client shows meanwhile (an upgrade stays
            // an upgrade). (A pending ground patch is judged by the near
            // field above.)
            if let Some(p) = cache.pending.get(&o.id) {
                if let Some(plane) = p.target.plane() {
                    let shown = match p.strata {
                        Some(_) => Some(UPGRADE_ERROR_PX),
                        None => cache.shown.get(&o.id).map(|c| c.error_px(&o.bounds, cam)),
                    };
                    let cost = cache.cost.estimate_ms((plane.width * plane.height) as f64 * settings.samples_factor(p.strata));
                    d.reprioritized.push((o.id, priority(screen_area(plane, cam), shown, boost, cost)));
                }
            } else if let Some(u) = upgrade(o, view, cache, settings, lifetime, boost, also) {
                d.upgradable += 1;
                upgrades.push(u);
            }
            continue;
        }
        // A render on its way that cannot have finished yet is not asked
        // for again, however stale its plane has become: a second render
        // would only race the first (a started job runs to its end), and
        // the first, once it arrives, is judged like any other.
        if let Some((p, plane)) = cache.pending.get(&o.id).and_then(|p| Some((p, p.target.plane()?))) {
            let busy_ms = cache.cost.estimate_ms((plane.width * plane.height) as f64);
            if view.time_s - p.requested_s < busy_ms * 1e-3 {
                d.visible += 1;
                d.in_flight += 1;
                let shown = cache.shown.get(&o.id).map(|c| c.error_px(&o.bounds, cam));
                d.reprioritized.push((o.id, priority(screen_area(plane, cam), shown, boost, busy_ms)));
                continue;
            }
        }
        let Some((plane, predicted)) = plan_ahead(&o.bounds, view, lifetime, settings, also) else {
            d.culled += 1;
            if cache.pending.contains_key(&o.id) {
                d.cancelled.push(o.id);
            }
            continue;
        };
        d.visible += 1;
        let cost = cache.cost.estimate_ms((plane.width * plane.height) as f64);
        let shown = cache.shown.get(&o.id).map(|c| c.error_px(&o.bounds, cam));
        let priority = priority(screen_area(&plane, cam), shown, boost, cost);
        d.requests.push(Request {
            object: o.id,
            target: RenderTarget::Impostor(plane),
            priority,
            error_px,
            expected_lifetime_s: lifetime,
            predicted,
            strata: None,
        });
    }
    nearfield::decide_detail(scene, view, cache, settings, &near, ahead.as_ref(), &mut d);
    let by_priority = |a: &Request, b: &Request| b.priority.total_cmp(&a.priority).then(a.object.cmp(&b.object));
    upgrades.sort_by(by_priority);
    upgrades.truncate(UPGRADES_IN_FLIGHT.saturating_sub(cache.pending() + d.requests.len()));
    d.requests.extend(upgrades);
    d.requests.sort_by(by_priority);
    d
}

/// The upgrade of a good-enough impostor that will be shown long
/// ([`Settings::upgrade_strata`]): a fresh plan at the upgrade's strata,
/// ranked as an impostor [`UPGRADE_ERROR_PX`] off. None when the client
/// has no plain impostor of it, it has those strata already, or eq. 4
/// gives it less than [`UPGRADE_MIN_LIFETIME_S`].
fn upgrade(
    o: &SceneObject,
    view: &View,
    cache: &ImpostorCache,
    settings: &Settings,
    lifetime: f64,
    boost: f64,
    also: Option<&Camera>,
) -> Option<Request> {
    let strata = settings.upgrade_strata.filter(|&s| s > settings.base_strata)?;
    let shown = cache.shown.get(&o.id)?;
    if shown.empty || shown.lost || shown.target.is_ground() || shown.strata.unwrap_or(settings.base_strata) >= strata {
        return None;
    }
    if !(lifetime >= UPGRADE_MIN_LIFETIME_S) {
        return None;
    }
    let (plane, predicted) = plan_ahead(&o.bounds, view, lifetime, settings, also)?;
    let cost = cache.cost.estimate_ms((plane.width * plane.height) as f64 * settings.samples_factor(Some(strata)));
    Some(Request {
        object: o.id,
        target: RenderTarget::Impostor(plane),
        priority: priority(screen_area(&plane, &view.camera), Some(UPGRADE_ERROR_PX), boost, cost),
        error_px: shown.error_px(&o.bounds, &view.camera),
        expected_lifetime_s: lifetime,
        predicted,
        strata: Some(strata),
    })
}

/// What a client settled at `view` has: every render the director asks
/// for delivered at once, and asked again, until it asks for nothing more
/// (a near tile's patch comes before its detail, a group's parts after
/// its split); each object's target, by id. Upgrades are left out: the
/// targets are those of the renderer's own samples.
pub fn settled(scene: &Scene, view: &View, settings: &Settings) -> Vec<(u32, RenderTarget)> {
    let settings = &Settings { upgrade_strata: None, ..*settings };
    let mut cache = ImpostorCache::default();
    for _ in 0..8 {
        let d = decide(scene, view, &cache, settings);
        for id in &d.retired {
            cache.retire(*id);
        }
        if d.requests.is_empty() {
            break;
        }
        for r in &d.requests {
            let generation = cache.request(r, view.time_s);
            cache.deliver(r.object, generation, r.target);
        }
    }
    let mut shown: Vec<(u32, RenderTarget)> = cache.shown.iter().map(|(id, c)| (*id, c.target)).collect();
    shown.sort_by_key(|(id, _)| *id);
    shown
}

/// An object out of view that a turn will bring into it (seen from
/// `ahead`, the view turned): kept if it is on its way, or if the client
/// has it and it covers what `ahead` sees (a turn about the eye adds no
/// parallax), else
/// asked for from `ahead` at its priority there times `weight`.
fn out_of_view(o: &SceneObject, view: &View, ahead: &Camera, weight: f64, cache: &ImpostorCache, settings: &Settings, d: &mut Decision) {
    // (What the client has is kept while it covers the turned view; a
    // render on its way is judged once it arrives.)
    let covers = |c: &Cached| c.target.plane().is_none_or(|p| p.staleness(&o.bounds, ahead).covered);
    if cache.pending.contains_key(&o.id) || cache.shown.get(&o.id).is_some_and(covers) {
        return;
    }
    // A near tile comes as its patch once in view; its impostor would be wasted.
    if settings.near_field && nearfield::is_near(o, view, settings, false) {
        return;
    }
    let turned = View { camera: *ahead, ..*view };
    let lifetime = expected_lifetime_s(ahead, &o.bounds, view.velocity, settings.threshold_px);
    let Some((plane, _)) = plan_ahead(&o.bounds, &turned, lifetime, settings, Some(&view.camera)) else {
        return;
    };
    let cost = cache.cost.estimate_ms((plane.width * plane.height) as f64);
    let p = priority(screen_area(&plane, ahead), None, reuse_weight(lifetime), cost) * weight;
    d.requests.push(Request {
        object: o.id,
        target: RenderTarget::Impostor(plane),
        priority: p,
        error_px: f64::INFINITY,
        expected_lifetime_s: lifetime,
        predicted: true,
        strata: None,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::camera::Pose;
    use trompe_core::scene::synthetic;

    fn scene() -> Scene {
        synthetic::generate(&synthetic::Params::default())
    }

    fn cam(s: &Scene, x: f64, y: f64, yaw: f64) -> Camera {
        let z = s.terrain.sample(x, y) + 1.7;
        Camera::from_pose(&Pose { eye: glam::DVec3::new(x, y, z), yaw_deg: yaw, pitch_deg: 0.0 }, 60.0, 1024, 768).unwrap()
    }

    fn apply(cache: &mut ImpostorCache, d: &Decision) {
        for r in &d.requests {
            let g = cache.request(r, 0.0);
            assert_eq!(cache.deliver(r.object, g, r.target), Delivery::Newest);
        }
    }

    /// The first decision for `v`, delivered, and what follows from it
    /// delivered in turn (a near tile's detail after its patch),
    /// until `v` needs nothing more.
    fn settle(s: &Scene, v: &View, cache: &mut ImpostorCache, settings: &Settings) -> Decision {
        let first = decide(s, v, cache, settings);
        apply(cache, &first);
        for _ in 0..4 {
            let next = decide(s, v, cache, settings);
            if next.requests.is_empty() {
                break;
            }
            apply(cache, &next);
        }
        first
    }

    fn still(c: &Camera) -> View {
        View::still(*c)
    }

    /// What the client must show well from `c`: objects in view and not
    /// hidden.
    fn seen(s: &Scene, c: &Camera) -> impl Fn(&trompe_core::scene::SceneObject) -> bool {
        let (c, hidden) = (*c, crate::cull::Occlusion::new(s, c.eye));
        move |o| c.may_see(&o.bounds, 1.0) && !hidden.as_ref().is_some_and(|h| h.hides(&o.bounds))
    }

    /// A view turning to the left also asks for what lies to its left, out
    /// of view now, every such request ranked below all in view; a still
    /// view, a turn to the right, and the setting off ask for none of it.
    #[test]
    fn a_turning_view_asks_for_what_the_turn_brings_ranked_below_what_is_seen() {
        let s = scene();
        let c = cam(&s, 0.0, -140.0, 90.0);
        let left = View { turn_rate: std::f64::consts::FRAC_PI_2, ..still(&c) };
        let d = decide(&s, &left, &ImpostorCache::default(), &Settings::default());
        let ahead = left.turned(TURN_LEAD_S).unwrap();
        let (seen, beyond): (Vec<&Request>, Vec<&Request>) =
            d.requests.iter().partition(|r| c.may_see(&s.objects[r.object as usize].bounds, 1.0));
        assert!(d.turn_ahead > 0 && !beyond.is_empty(), "{} ahead, {} requests beyond the view", d.turn_ahead, beyond.len());
        for r in &beyond {
            let b = &s.objects[r.object as usize].bounds;
            assert!(ahead.may_see(b, 1.0), "object {} is neither in view nor ahead", r.object);
            assert!(b.center().x < c.eye.x + 1.0, "looking north and turning left, object {} lies to the east", r.object);
        }
        let lowest_seen = seen.iter().map(|r| r.priority).fold(f64::INFINITY, f64::min);
        let highest_beyond = beyond.iter().map(|r| r.priority).fold(0.0, f64::max);
        assert!(highest_beyond < lowest_seen, "a turn-ahead request at {highest_beyond} outranks one in view at {lowest_seen}");
        let count = |v: View, settings: Settings| decide(&s, &v, &ImpostorCache::default(), &settings).requests.len();
        let in_view = seen.len();
        assert_eq!(count(still(&c), Settings::default()), in_view);
        assert_eq!(count(left, Settings { predict_turns: false, ..Settings::default() }), in_view);
        assert!(count(View { turn_rate: -left.turn_rate, ..left }, Settings::default()) > in_view, "a turn right asks for the right");
    }

    /// A view that has turned lately keeps a band beside each side ready:
    /// it asks for what lies in it on both sides, ranked below all in
    /// view, keeps what the client has there, and does not cancel renders
    /// on their way there; a view that has not turned, or the setting off,
    /// asks for none of it and cancels them.
    #[test]
    fn a_view_that_looked_around_keeps_a_band_beside_it_ready() {
        let s = scene();
        let c = cam(&s, 0.0, -140.0, 90.0);
        let band = View { look_band: 0.5, ..still(&c) };
        let d = decide(&s, &band, &ImpostorCache::default(), &Settings::default());
        let (seen, beyond): (Vec<&Request>, Vec<&Request>) =
            d.requests.iter().partition(|r| c.may_see(&s.objects[r.object as usize].bounds, 1.0));
        let sides = [band.yawed(0.5).unwrap(), band.yawed(-0.5).unwrap()];
        let (mut west, mut east) = (0, 0);
        for r in &beyond {
            let b = &s.objects[r.object as usize].bounds;
            assert!(sides.iter().any(|side| side.may_see(b, 1.0)), "object {} is neither in view nor in the band", r.object);
            if b.center().x < c.eye.x {
                west += 1;
            } else {
                east += 1;
            }
        }
        assert!(west > 0 && east > 0 && d.look_band >= beyond.len(), "{west} west, {east} east of {} in the band", d.look_band);
        let lowest_seen = seen.iter().map(|r| r.priority).fold(f64::INFINITY, f64::min);
        let highest_beyond = beyond.iter().map(|r| r.priority).fold(0.0, f64::max);
        assert!(highest_beyond < lowest_seen, "a band request at {highest_beyond} outranks one in view at {lowest_seen}");
        assert_eq!(d.requests.len(), decide(&s, &still(&c), &ImpostorCache::default(), &Settings::default()).requests.len() + beyond.len());
        // Renders on their way to the band stay wanted; without the band
        // they are cancelled as out of view.
        let mut cache = ImpostorCache::default();
        for r in &beyond {
            cache.request(r, 0.0);
        }
        let again = decide(&s, &band, &cache, &Settings::default());
        assert!(again.cancelled.is_empty() && again.requests.iter().all(|r| c.may_see(&s.objects[r.object as usize].bounds, 1.0)));
        let off = Settings { predict_turns: false, ..Settings::default() };
        for (view, settings) in [(still(&c), Settings::default()), (band, off)] {
            let d = decide(&s, &view, &cache, &settings);
            assert_eq!(d.look_band, 0);
            assert_eq!(d.cancelled.len(), beyond.len());
        }
    }

    #[test]
    fn a_new_session_requests_every_visible_object_once() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let d = decide(&s, &still(&c), &ImpostorCache::default(), &Settings::default());
        let cut = view_cut(&s, &still(&c), &Settings::default());
        assert_eq!(d.visible + d.culled, cut.len());
        assert_eq!(d.requests.len(), d.visible);
        assert!(d.split > 0, "groves near the eye show as trees");
        assert!(d.culled > cut.len() / 3, "looking one way culls what is behind: {} culled", d.culled);
        let mut ids: Vec<u32> = d.requests.iter().map(|r| r.object).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), d.requests.len());
        for w in d.requests.windows(2) {
            assert!(w[0].priority >= w[1].priority);
        }
    }

    #[test]
    fn an_unmoved_camera_needs_nothing_more() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let mut cache = ImpostorCache::default();
        let plain = Settings { upgrade_strata: None, ..Settings::default() };
        settle(&s, &still(&c), &mut cache, &plain);
        let again = decide(&s, &still(&c), &cache, &plain);
        assert!(again.requests.is_empty(), "{:?}", again.requests.iter().map(|r| (r.object, r.error_px)).collect::<Vec<_>>());
        assert_eq!(again.valid, again.visible);
        // With upgrades, only they are asked for, a few at a time and each
        // once, ranked as an impostor a hundredth of a pixel off would be.
        let settings = Settings::default();
        let mut upgraded = std::collections::HashSet::new();
        let mut d = decide(&s, &still(&c), &cache, &settings);
        while !d.requests.is_empty() {
            assert!(d.requests.len() <= UPGRADES_IN_FLIGHT);
            for r in &d.requests {
                assert_eq!(r.strata, settings.upgrade_strata);
                assert!(r.error_px <= settings.threshold_px, "an upgrade of a good impostor");
                assert!(upgraded.insert(r.object), "object {} upgraded twice", r.object);
            }
            apply(&mut cache, &d);
            d = decide(&s, &still(&c), &cache, &settings);
        }
        assert!(upgraded.len() > UPGRADES_IN_FLIGHT);
        assert_eq!(d.valid, d.visible);
    }

    /// A walker's impostors that eq. 4 gives less than
    /// [`UPGRADE_MIN_LIFETIME_S`] are not upgraded; those far enough are.
    #[test]
    fn only_impostors_that_will_last_are_upgraded() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let plain = Settings { upgrade_strata: None, ..Settings::default() };
        let mut cache = ImpostorCache::default();
        settle(&s, &still(&c), &mut cache, &plain);
        let walking = View { velocity: DVec3::new(1.4, 0.0, 0.0), ..still(&c) };
        let d = decide(&s, &walking, &cache, &Settings::default());
        let upgrades: Vec<&Request> = d.requests.iter().filter(|r| r.strata.is_some()).collect();
        assert!(!upgrades.is_empty() && d.upgradable > upgrades.len(), "{} of {} upgradable", upgrades.len(), d.upgradable);
        for r in upgrades {
            assert!(r.expected_lifetime_s >= UPGRADE_MIN_LIFETIME_S, "object {} lasts {} s", r.object, r.expected_lifetime_s);
        }
        let lasting = |o: &SceneObject| expected_lifetime_s(&c, &o.bounds, walking.velocity, 1.0) >= UPGRADE_MIN_LIFETIME_S;
        let cut = view_cut(&s, &still(&c), &plain);
        assert!(cut.iter().any(|id| !lasting(&s.objects[*id as usize])), "some impostors are too near to last");
    }

    #[test]
    fn a_small_step_renews_only_what_moved_past_the_threshold() {
        let s = scene();
        let mut cache = ImpostorCache::default();
        let c0 = cam(&s, 0.0, -300.0, 90.0);
        let plain = Settings { upgrade_strata: None, ..Settings::default() };
        let first = settle(&s, &still(&c0), &mut cache, &plain);
        let c1 = cam(&s, 0.5, -299.0, 90.0);
        let d = decide(&s, &still(&c1), &cache, &plain);
        assert!(!d.requests.is_empty(), "nearby impostors go stale");
        assert!(d.requests.len() * 3 < first.requests.len(), "{} of {} re-rendered", d.requests.len(), first.requests.len());
        // What is renewed is over the threshold; what is kept is under it.
        for r in &d.requests {
            assert!(r.error_px > 1.0);
        }
        let seen = seen(&s, &c1);
        for o in view_cut(&s, &still(&c1), &Settings::default()).iter().map(|id| &s.objects[*id as usize]) {
            if seen(o) && !d.requests.iter().any(|r| r.object == o.id) {
                let e = cache.shown(o.id).unwrap().error_px(&o.bounds, &c1);
                assert!(e <= 1.0, "object {} kept with error {e}", o.id);
            }
        }
        // A looser threshold renews fewer of what the client has (it also
        // merges more groves, which are new requests).
        let loose = decide(&s, &still(&c1), &cache, &Settings { threshold_px: 8.0, ..Settings::default() });
        let renewed = loose.requests.iter().filter(|r| cache.shown(r.object).is_some()).count();
        assert!(renewed < d.requests.len(), "{renewed} vs {}", d.requests.len());
    }

    #[test]
    fn a_pending_request_is_not_asked_for_twice_and_only_the_newest_is_delivered() {
        let s = scene();
        let mut cache = ImpostorCache::default();
        let c0 = cam(&s, 0.0, -300.0, 90.0);
        let d0 = decide(&s, &still(&c0), &cache, &Settings::default());
        // The nearest impostor (the ground under the eye is a patch, which
        // no step makes stale).
        let dist = |r: &&Request| s.objects[r.object as usize].bounds.center().distance(c0.eye);
        let r = d0.requests.iter().filter(|r| !r.target.is_ground()).min_by(|a, b| dist(a).total_cmp(&dist(b))).unwrap();
        let g1 = cache.request(r, 0.0);
        // Same camera again: the pending request is good enough.
        assert!(!decide(&s, &still(&c0), &cache, &Settings::default()).requests.iter().any(|q| q.object == r.object));
        // A big move while the render cannot have finished yet does not
        // ask again: a second render would only race the first.
        let c1 = cam(&s, 3.0, -295.0, 90.0);
        let busy_s = cache.cost.estimate_ms(r.target.texels() as f64) * 1e-3;
        let early = decide(&s, &View { time_s: 0.5 * busy_s, ..still(&c1) }, &cache, &Settings::default());
        assert!(!early.requests.iter().any(|q| q.object == r.object));
        assert!(early.in_flight >= 1 && early.reprioritized.iter().any(|(o, _)| *o == r.object));
        // Once it could have: the first render is then superseded.
        let d1 = decide(&s, &View { time_s: 1.5 * busy_s, ..still(&c1) }, &cache, &Settings::default());
        let r1 = d1.requests.iter().find(|q| q.object == r.object).expect("the nearest object is asked for again");
        let g2 = cache.request(r1, 0.1);
        assert!(g2 > g1);
        // The superseded render still shows until the newest arrives.
        assert_eq!(cache.deliver(r.object, g1, r.target), Delivery::Interim);
        assert_eq!(cache.deliver(r.object, g2, r1.target), Delivery::Newest);
        assert_eq!(cache.deliver(r.object, g1, r.target), Delivery::Stale, "late and older than what is shown");
        assert_eq!(cache.pending(), 0);
    }

    /// Tables 1 and 2 of the paper, digit for digit: 1024x768 at a 90
    /// degree horizontal field of view (k = 512), 1 px, V = 20 km/h, 60 Hz.
    #[test]
    fn equations_3_and_4_reproduce_tables_1_and_2() {
        let (k, ds, v, h) = (512.0, 1.0, 20.0 / 3.6, 60.0);
        let zs = [1.0, 5.0, 25.0, 100.0];
        let ds_ = [0.05, 0.25, 1.0, 5.0];
        let table1 = [
            ["0.04", "0.01", "-", "-"],
            ["0.97", "0.19", "0.04", "-"],
            ["24.37", "4.83", "1.17", "0.2"],
            ["390.4", "77.93", "19.34", "3.71"],
        ];
        let table2 = [[1, 1, 1, 1], [10, 2, 1, 1], [263, 52, 12, 2], [4216, 841, 208, 40]];
        for (i, z) in zs.iter().enumerate() {
            for (j, d) in ds_.iter().enumerate() {
                let f = allowed_motion(*z, *d, ds, k);
                let printed = if z <= d {
                    "-".to_string()
                } else {
                    // The paper prints two decimals, dropping trailing zeros
                    // and, for 390.4, the last digit.
                    let t = format!("{f:.2}");
                    let t = if f >= 100.0 { format!("{f:.1}") } else { t };
                    t.trim_end_matches('0').trim_end_matches('.').to_string()
                };
                assert_eq!(printed, table1[i][j], "Table 1, z = {z}, d = {d}: f = {f}");
                // Table 2 rounds R up to whole frames, and at least one.
                let r = if z <= d { 1.0 } else { reuse_frames(f, h, v).floor().max(1.0) };
                assert_eq!(r as i64, table2[i][j], "Table 2, z = {z}, d = {d}");
            }
        }
    }

    #[test]
    fn renders_for_objects_that_leave_the_view_are_cancelled() {
        let s = scene();
        let mut cache = ImpostorCache::default();
        let north = cam(&s, 0.0, -300.0, 90.0);
        let d = decide(&s, &still(&north), &cache, &Settings::default());
        for r in &d.requests {
            cache.request(r, 0.0);
        }
        let south = cam(&s, 0.0, -300.0, 270.0);
        let d2 = decide(&s, &still(&south), &cache, &Settings::default());
        assert!(!d2.cancelled.is_empty());
        for id in &d2.cancelled {
            assert!(!south.may_see(&s.objects[*id as usize].bounds, 1.0));
            assert!(d.requests.iter().any(|r| r.object == *id), "only queued renders are cancelled");
        }
        // Still-wanted queued renders are re-ranked, not asked for again.
        let again = decide(&s, &still(&north), &cache, &Settings::default());
        assert!(again.requests.is_empty());
        assert_eq!(again.reprioritized.len(), d.requests.len());
    }

    /// A render that has waited a second (two doubling times) ranks three
    /// times as high as the same render asked for afresh.
    #[test]
    fn waiting_raises_priority_by_one_for_each_doubling_time() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let all = Settings { occlusion_culling: false, ..Settings::default() };
        let d = decide(&s, &still(&c), &ImpostorCache::default(), &all);
        let small = d.requests.last().unwrap();
        let mut cache = ImpostorCache::default();
        cache.request(small, 0.0);
        cache.abandon(small.object);
        cache.due_since.insert(small.object, 0.0);
        for (t, factor) in [(0.25, 1.5), (1.0, 3.0)] {
            let later = View { time_s: t, ..still(&c) };
            let d2 = decide(&s, &later, &cache, &all);
            let r2 = d2.requests.iter().find(|q| q.object == small.object).unwrap();
            assert!((r2.priority / small.priority - factor).abs() < 1e-9, "after {t} s: {} vs {}", r2.priority, small.priority);
        }
    }

    /// What ranks a render: the error of what the client shows, capped at
    /// nothing shown at all; an impostor that no longer covers the view
    /// ranks below one missing altogether and below a finite stale one.
    #[test]
    fn nothing_shown_ranks_first_and_an_uncovered_impostor_below_it() {
        assert_eq!(rank_error(None), MISSING_ERROR_PX);
        assert_eq!(rank_error(Some(f64::INFINITY)), UNCOVERED_ERROR_PX);
        const { assert!(UNCOVERED_ERROR_PX < MISSING_ERROR_PX) };
        for e in [0.0, 1.5, 40.0, 999.0] {
            assert_eq!(rank_error(Some(e)), e);
        }
        assert_eq!(rank_error(Some(5000.0)), MISSING_ERROR_PX);
    }

    /// Priority's factors apart from area and error (sec. 4.4.4: area x
    /// error x importance / render time): what a request's priority is
    /// divided by to leave area x error.
    fn area_times_error(s: &Scene, r: &Request, cam: &Camera, cache: &ImpostorCache, time_s: f64) -> f64 {
        let cost = cache.cost.estimate_ms(r.target.texels() as f64);
        let age = cache.due_since.get(&r.object).map_or(0.0, |t| (time_s - t).max(0.0));
        let importance = (1.0 + age / AGE_DOUBLING_S) * reuse_weight(r.expected_lifetime_s);
        r.priority * cost / importance / footprint(s, r, cam)
    }

    /// A request's screen area: its impostor plane's, or for a ground patch
    /// the tile's impostor plane's, as the near field ranks it.
    fn footprint(s: &Scene, r: &Request, cam: &Camera) -> f64 {
        match &r.target {
            RenderTarget::Impostor(p) => screen_area(p, cam),
            RenderTarget::Ground(_) => {
                screen_area(&ImpostorPlane::plan(&s.objects[r.object as usize].bounds, cam, &Resolution::default()).unwrap(), cam)
            }
        }
    }

    /// With nothing shown yet every error is the same: priority, less
    /// cost and importance, is then the screen area alone, over objects
    /// whose areas span orders of magnitude.
    #[test]
    fn priority_scales_with_screen_area_alone() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let all = Settings { occlusion_culling: false, ..Settings::default() };
        let cache = ImpostorCache::default();
        let d = decide(&s, &still(&c), &cache, &all);
        let areas: Vec<f64> = d.requests.iter().map(|r| footprint(&s, r, &c)).collect();
        let (lo, hi) = areas.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), a| (lo.min(*a), hi.max(*a)));
        assert!(hi > 100.0 * lo, "areas from {lo} to {hi} px");
        for r in &d.requests {
            let k = area_times_error(&s, r, &c, &cache, 0.0);
            assert!((k / MISSING_ERROR_PX - 1.0).abs() < 1e-9, "object {}: priority / area = {k}", r.object);
        }
    }

    /// With every impostor shown and the camera moved, priority, less
    /// area, cost and importance, is the error of what the client shows:
    /// the stale ones rank by how stale.
    #[test]
    fn priority_scales_with_the_shown_error_alone() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let all = Settings { occlusion_culling: false, predict: false, ..Settings::default() };
        let mut cache = ImpostorCache::default();
        settle(&s, &still(&c), &mut cache, &all);
        let moved = cam(&s, 3.0, -296.0, 97.0);
        let d = decide(&s, &still(&moved), &cache, &all);
        let mut errors = Vec::new();
        // (Near-field detail ranks by the blur it removes: nearfield's tests.)
        for r in d.requests.iter().filter(|r| s.object(r.object).is_some()) {
            let shown = cache.shown(r.object).map(|c| c.error_px(&s.objects[r.object as usize].bounds, &moved));
            let want = rank_error(shown);
            let k = area_times_error(&s, r, &moved, &cache, 0.0);
            assert!((k / want - 1.0).abs() < 1e-9, "object {}: priority / area = {k} for error {want}", r.object);
            if want > all.threshold_px && want < UNCOVERED_ERROR_PX {
                errors.push(want);
            }
        }
        assert!(errors.len() > 10, "{} renewals of stale impostors", errors.len());
        let (lo, hi) = errors.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), e| (lo.min(*e), hi.max(*e)));
        assert!(hi > 3.0 * lo, "errors from {lo} to {hi} px");
    }

    #[test]
    fn the_cost_model_learns_the_measured_rate() {
        let mut m = CostModel::default();
        for _ in 0..100 {
            m.observe(100_000.0, 0.2 + 50.0);
        }
        assert!((m.ms_per_mtexel - 500.0).abs() < 1.0, "{}", m.ms_per_mtexel);
        assert!((m.estimate_ms(1e6) - 500.2).abs() < 1.0);
    }

    /// Walk sideways past the buildings at 1.5 m/s with viewpoints at 20 Hz,
    /// every render arriving at once: prediction renders fewer impostors and
    /// every displayed one stays within the threshold at each step.
    #[test]
    fn prediction_renders_less_on_a_steady_walk() {
        let s = scene();
        let run = |predict: bool| {
            let settings = Settings { predict, ..Settings::default() };
            let mut cache = ImpostorCache::default();
            let velocity = DVec3::new(1.5, 0.0, 0.0);
            let mut renders = 0;
            for step in 0..100 {
                let t = step as f64 * 0.05;
                let c = cam(&s, -40.0 + velocity.x * t, -300.0, 90.0);
                let view = View { camera: c, velocity, turn_rate: 0.0, look_band: 0.0, time_s: t };
                let d = decide(&s, &view, &cache, &settings);
                renders += d.requests.len();
                for r in &d.requests {
                    let g = cache.request(r, t);
                    cache.deliver(r.object, g, r.target);
                }
                let seen = seen(&s, &c);
                for id in &s.cut {
                    let o = &s.objects[*id as usize];
                    if let (true, Some(shown)) = (seen(o), cache.shown(o.id)) {
                        let e = shown.error_px(&o.bounds, &c);
                        assert!(e <= settings.threshold_px, "step {step}: object {} shows {e} px", o.id);
                    }
                }
            }
            (renders, cache.reuse)
        };
        let (with, reuse_with) = run(true);
        let (without, _) = run(false);
        assert!(with < without, "prediction {with} renders, without {without}");
        assert!(reuse_with.replaced > 0 && reuse_with.achieved_s > 0.0);
    }

    /// Split and merge follow the scene graph and cover every leaf once, from
    /// anywhere: near groves split, far ones merge.
    #[test]
    fn every_cut_covers_every_leaf_exactly_once() {
        let s = scene();
        let leaves: usize = s.cut.iter().map(|c| s.leaves(*c).len()).sum();
        for (x, y, z, yaw) in [(0.0, -140.0, 1.7, 90.0), (-900.0, 900.0, 40.0, -45.0), (0.0, 0.0, 400.0, 10.0), (600.0, -100.0, 2.0, 180.0)]
        {
            let ground = s.terrain.sample(x, y);
            let c = Camera::from_pose(&Pose { eye: glam::DVec3::new(x, y, ground + z), yaw_deg: yaw, pitch_deg: -5.0 }, 60.0, 1024, 768)
                .unwrap();
            let cut = view_cut(&s, &still(&c), &Settings::default());
            let mut covered: Vec<u32> = cut.iter().flat_map(|n| s.leaves(*n)).collect();
            covered.sort();
            let n = covered.len();
            covered.dedup();
            assert_eq!(covered.len(), n, "a leaf is covered twice from {x},{y}");
            assert_eq!(n, leaves, "a leaf is not covered from {x},{y}");
            let groves = cut.iter().filter(|n| s.objects[**n as usize].kind == trompe_core::scene::NodeKind::Grove).count();
            let trees = cut.iter().filter(|n| s.objects[**n as usize].kind == trompe_core::scene::NodeKind::Tree).count();
            assert!(groves > 0, "far groves stay merged");
            if z < 10.0 {
                assert!(trees > 0, "groves around a walker split into trees");
            }
        }
    }

    /// Whether `group` is `n` or lies above it in the scene graph.
    fn above(s: &Scene, group: u32, n: u32) -> bool {
        std::iter::successors(Some(n), |m| s.objects[*m as usize].parent).any(|m| m == group)
    }

    fn far() -> Camera {
        Camera::from_pose(&Pose { eye: glam::DVec3::new(0.0, -1100.0, 300.0), yaw_deg: 90.0, pitch_deg: -15.0 }, 60.0, 1024, 768).unwrap()
    }

    /// Far, and just over the trees.
    fn far_low() -> Camera {
        Camera::from_pose(&Pose { eye: glam::DVec3::new(0.0, -1100.0, 60.0), yaw_deg: 90.0, pitch_deg: -3.0 }, 60.0, 1024, 768).unwrap()
    }

    /// The other side of a merge is dropped only once its replacement
    /// shows: trees once their grove does, tiles and what stands on them
    /// once their block does.
    #[test]
    fn a_merge_retires_the_parts_only_after_the_whole_arrives() {
        let s = scene();
        let near = cam(&s, 0.0, -140.0, 90.0);
        let mut cache = ImpostorCache::default();
        settle(&s, &still(&near), &mut cache, &Settings::default());
        // Go far away, low: groves (whose trees overlap, seen from the
        // side) and blocks merge.
        let far = far_low();
        let d1 = decide(&s, &still(&far), &cache, &Settings::default());
        let detail = trompe_core::target::DetailBlocks::of(&s);
        assert!(d1.retired.iter().all(|n| detail.tile_of(*n).is_some()), "only far ground detail retires before the groups are rendered");
        let groups: Vec<&Request> =
            d1.requests.iter().filter(|r| matches!(s.objects[r.object as usize].kind, NodeKind::Grove | NodeKind::Block)).collect();
        assert!(groups.iter().any(|r| s.objects[r.object as usize].kind == NodeKind::Block), "far blocks merge");
        assert!(groups.iter().any(|r| s.objects[r.object as usize].kind == NodeKind::Grove), "far groves off the merged blocks merge");
        for r in &groups {
            let g = cache.request(r, 1.0);
            cache.deliver(r.object, g, r.target);
        }
        let mut d2 = decide(&s, &still(&far), &cache, &Settings::default());
        d2.retired.retain(|n| detail.tile_of(*n).is_none());
        assert!(d2.retired.iter().any(|n| s.objects[*n as usize].kind == NodeKind::Tree));
        assert!(d2.retired.iter().any(|n| s.objects[*n as usize].kind == NodeKind::Tile));
        for n in &d2.retired {
            assert!(groups.iter().any(|g| g.object != *n && above(&s, g.object, *n)), "node {n} retires only when a group over it shows");
        }
    }

    /// The block the eye stands over always splits, down to its tiles;
    /// blocks far off merge, so most tiles of a far view are in blocks.
    #[test]
    fn far_blocks_merge_and_the_block_under_the_eye_splits() {
        let s = scene();
        for c in [cam(&s, 0.0, -140.0, 90.0), cam(&s, 700.0, 500.0, 200.0), far()] {
            let cut = view_cut(&s, &still(&c), &Settings::default());
            let under = s.tiles.tile_at(c.eye.x, c.eye.y).unwrap();
            for n in &cut {
                let o = &s.objects[*n as usize];
                assert!(o.kind != NodeKind::Block || !o.tiles.contains(&under), "{} merged under the eye", o.name);
            }
        }
        let c = far();
        let cut = view_cut(&s, &still(&c), &Settings::default());
        let blocks: Vec<&SceneObject> = cut.iter().map(|n| &s.objects[*n as usize]).filter(|o| o.kind == NodeKind::Block).collect();
        assert!(blocks.iter().any(|b| b.tiles.len() >= 16), "a 4x4 block far off merges");
        let tiles = cut.iter().filter(|n| s.objects[**n as usize].kind == NodeKind::Tile).count();
        assert!(tiles * 3 < (s.tiles.nx * s.tiles.ny) as usize, "{tiles} tiles stay apart");
        // Nearer than far: the blocks merged are smaller.
        let nearest = |b: &&SceneObject| b.bounds.center().distance(c.eye);
        let (n, f) = (
            blocks.iter().min_by(|a, b| nearest(a).total_cmp(&nearest(b))).unwrap(),
            blocks.iter().max_by(|a, b| nearest(a).total_cmp(&nearest(b))).unwrap(),
        );
        assert!(n.tiles.len() < f.tiles.len(), "{} nearest, {} farthest", n.name, f.name);
    }

    /// A group shows merged only where its one impostor takes no more
    /// texels than its parts': from above, where trees stand apart, groves
    /// show as their trees; from the side, far off, where they overlap,
    /// they merge.
    #[test]
    fn a_group_merges_only_where_its_impostor_costs_no_more_than_its_parts() {
        let s = scene();
        let settings = Settings::default();
        let texels = |b: &trompe_core::geometry::Aabb, c: &Camera| {
            ImpostorPlane::plan(b, c, &settings.resolution).map_or(0.0, |p| p.width as f64 * p.height as f64)
        };
        let mut merged_groves = 0;
        for c in [far(), far_low(), cam(&s, 700.0, 500.0, 200.0)] {
            for n in view_cut(&s, &still(&c), &settings) {
                let o = &s.objects[n as usize];
                if !matches!(o.kind, NodeKind::Grove | NodeKind::Block) {
                    continue;
                }
                merged_groves += (o.kind == NodeKind::Grove) as usize;
                let parts: f64 = o.children.iter().map(|k| texels(&s.objects[*k as usize].bounds, &c)).sum();
                assert!(
                    texels(&o.bounds, &c) <= parts || parts == 0.0,
                    "{} merged at {} texels over its parts' {parts}",
                    o.name,
                    texels(&o.bounds, &c)
                );
            }
        }
        assert!(merged_groves > 0, "far groves seen from the side merge");
    }

    /// Renders queued for the parts of a group that merges are cancelled,
    /// and so is a queued render of a group that splits.
    #[test]
    fn a_merge_cancels_the_queued_renders_of_its_parts() {
        let s = scene();
        let near = cam(&s, 0.0, -140.0, 90.0);
        let mut cache = ImpostorCache::default();
        let d = decide(&s, &still(&near), &cache, &Settings::default());
        for r in &d.requests {
            cache.request(r, 0.0);
        }
        let d1 = decide(&s, &still(&far()), &cache, &Settings::default());
        let cut = view_cut(&s, &still(&far()), &Settings::default());
        let merged: Vec<u32> = cut.iter().copied().filter(|n| s.objects[*n as usize].kind == NodeKind::Block).collect();
        let by_merge: Vec<u32> = d1.cancelled.iter().copied().filter(|n| merged.iter().any(|b| b != n && above(&s, *b, *n))).collect();
        assert!(!by_merge.is_empty(), "queued renders under a merged block are cancelled");
        for n in &d1.cancelled {
            assert!(d.requests.iter().any(|r| r.object == *n), "only queued renders are cancelled");
            assert!(!d1.requests.iter().any(|r| r.object == *n), "{n} cancelled and asked for");
        }
        for r in &d.requests {
            if merged.iter().any(|b| above(&s, *b, r.object) && *b != r.object) {
                assert!(d1.cancelled.contains(&r.object), "a queued render under a merged block stays queued: {}", r.object);
            }
        }
        // Back down: the queued block renders are cancelled by the split.
        for r in d1.requests.iter().filter(|r| merged.contains(&r.object)) {
            cache.request(r, 1.0);
        }
        let d2 = decide(&s, &still(&near), &cache, &Settings::default());
        let near_cut = view_cut(&s, &still(&near), &Settings::default());
        let split: Vec<&u32> = merged.iter().filter(|b| !near_cut.contains(b)).collect();
        assert!(!split.is_empty());
        for b in split {
            assert!(d2.cancelled.contains(b), "block {b} split with its render queued");
        }
    }

    /// The scene graph's blocks: the BSP rectangles over the tile grid, each
    /// node in the smallest one holding the tile it stands on.
    #[test]
    fn blocks_hold_each_node_in_the_smallest_rectangle_around_its_tile() {
        let s = scene();
        assert_eq!(s.roots.len(), 1);
        let root = &s.objects[s.roots[0] as usize];
        assert_eq!(root.tiles.len() as u32, s.tiles.nx * s.tiles.ny);
        let mut leaves: Vec<u32> = s.leaves(root.id);
        leaves.sort();
        let mut want: Vec<u32> = s.cut.iter().flat_map(|c| s.leaves(*c)).collect();
        want.sort();
        assert_eq!(leaves, want, "the root block covers every leaf once");
        for b in s.objects.iter().filter(|o| o.kind == NodeKind::Block) {
            let sub: Vec<&SceneObject> = b.children.iter().map(|c| &s.objects[*c as usize]).filter(|c| c.kind == NodeKind::Block).collect();
            for c in b.children.iter().map(|c| &s.objects[*c as usize]) {
                assert!(b.tiles.contains(&c.tile), "{} holds {}", b.name, c.name);
                if c.kind != NodeKind::Block {
                    assert!(!sub.iter().any(|q| q.tiles.contains(&c.tile)), "{} belongs in a smaller block than {}", c.name, b.name);
                }
            }
        }
    }
}
