//! The director: for one session's viewpoint, which objects are in view,
//! which of their impostors are still good, and which must be rendered
//! again, in what order. [`decide`] is a pure function of the scene, the
//! camera and the session's [`ImpostorCache`]; no clock, network or renderer.

use crate::camera::Camera;
use crate::impostor::{screen_area, ImpostorPlane, Resolution};
use crate::scene::Scene;
use std::collections::HashMap;

/// Error assigned to an object that has no impostor yet, for priority.
const MISSING_ERROR_PX: f64 = 1000.0;

#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// Re-render an impostor whose key-point error passes this, in pixels.
    pub threshold_px: f64,
    pub resolution: Resolution,
}

impl Default for Settings {
    fn default() -> Self {
        Settings { threshold_px: 1.0, resolution: Resolution::default() }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cached {
    pub plane: ImpostorPlane,
    pub generation: u64,
}

/// What one session's client has, and what it has been promised.
#[derive(Clone, Debug, Default)]
pub struct ImpostorCache {
    /// Impostors sent to the client.
    shown: HashMap<u32, Cached>,
    /// Requested and not yet delivered: the newest request per object.
    pending: HashMap<u32, Cached>,
    next_generation: u64,
}

impl ImpostorCache {
    /// Records a request; returns its generation.
    pub fn request(&mut self, object: u32, plane: ImpostorPlane) -> u64 {
        self.next_generation += 1;
        let generation = self.next_generation;
        self.pending.insert(object, Cached { plane, generation });
        generation
    }

    /// Records a finished render. True when it is the newest request for
    /// its object (so it goes to the client); false when superseded.
    pub fn deliver(&mut self, object: u32, generation: u64) -> bool {
        match self.pending.get(&object) {
            Some(p) if p.generation == generation => {
                let p = self.pending.remove(&object).unwrap();
                self.shown.insert(object, p);
                true
            }
            _ => false,
        }
    }

    /// Forgets a request that will not be delivered (a failed render).
    pub fn abandon(&mut self, object: u32, generation: u64) {
        if self.pending.get(&object).is_some_and(|p| p.generation == generation) {
            self.pending.remove(&object);
        }
    }

    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    pub fn shown(&self, object: u32) -> Option<&Cached> {
        self.shown.get(&object)
    }

    /// The impostor a decision should judge: the one on its way if any,
    /// else the one shown.
    fn current(&self, object: u32) -> Option<&Cached> {
        self.pending.get(&object).or_else(|| self.shown.get(&object))
    }
}

/// A render the director wants.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    pub object: u32,
    pub plane: ImpostorPlane,
    /// Screen area times error (sec. 4.4.4, first form).
    pub priority: f64,
    pub error_px: f64,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Decision {
    /// Highest priority first.
    pub requests: Vec<Request>,
    pub visible: usize,
    pub culled: usize,
    /// Visible objects whose impostor (shown or on its way) is good enough.
    pub valid: usize,
}

/// Which impostors `cam` needs rendered, given what the session has.
pub fn decide(scene: &Scene, cam: &Camera, cache: &ImpostorCache, settings: &Settings) -> Decision {
    let mut d = Decision::default();
    for o in scene.cut.iter().map(|id| &scene.objects[*id as usize]) {
        if !cam.may_see(&o.bounds, 1.0) {
            d.culled += 1;
            continue;
        }
        let error_px = cache.current(o.id).map_or(f64::INFINITY, |c| c.plane.staleness(&o.bounds, cam).error_px());
        if error_px <= settings.threshold_px {
            d.visible += 1;
            d.valid += 1;
            continue;
        }
        let Some(plane) = ImpostorPlane::plan(&o.bounds, cam, &settings.resolution) else {
            d.culled += 1;
            continue;
        };
        d.visible += 1;
        let priority = screen_area(&plane, cam) * error_px.min(MISSING_ERROR_PX);
        d.requests.push(Request { object: o.id, plane, priority, error_px });
    }
    d.requests.sort_by(|a, b| b.priority.total_cmp(&a.priority).then(a.object.cmp(&b.object)));
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Pose;
    use crate::scene::synthetic;

    fn scene() -> Scene {
        synthetic::generate(&synthetic::Params::default())
    }

    fn cam(s: &Scene, x: f64, y: f64, yaw: f64) -> Camera {
        let z = s.terrain.sample(x, y) + 1.7;
        Camera::from_pose(&Pose { eye: glam::DVec3::new(x, y, z), yaw_deg: yaw, pitch_deg: 0.0 }, 60.0, 1024, 768).unwrap()
    }

    fn apply(cache: &mut ImpostorCache, d: &Decision) {
        for r in &d.requests {
            let g = cache.request(r.object, r.plane);
            assert!(cache.deliver(r.object, g));
        }
    }

    #[test]
    fn a_new_session_requests_every_visible_object_once() {
        let s = scene();
        let c = cam(&s, 0.0, -300.0, 90.0);
        let d = decide(&s, &c, &ImpostorCache::default(), &Settings::default());
        assert_eq!(d.visible + d.culled, s.cut.len());
        assert_eq!(d.requests.len(), d.visible);
        assert!(d.culled > s.cut.len() / 3, "looking one way culls what is behind: {} culled", d.culled);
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
        let d = decide(&s, &c, &cache, &Settings::default());
        apply(&mut cache, &d);
        let again = decide(&s, &c, &cache, &Settings::default());
        assert!(again.requests.is_empty(), "{:?}", again.requests.iter().map(|r| (r.object, r.error_px)).collect::<Vec<_>>());
        assert_eq!(again.valid, again.visible);
    }

    #[test]
    fn a_small_step_renews_only_what_moved_past_the_threshold() {
        let s = scene();
        let mut cache = ImpostorCache::default();
        let c0 = cam(&s, 0.0, -300.0, 90.0);
        let first = decide(&s, &c0, &cache, &Settings::default());
        apply(&mut cache, &first);
        let c1 = cam(&s, 0.5, -299.0, 90.0);
        let d = decide(&s, &c1, &cache, &Settings::default());
        assert!(!d.requests.is_empty(), "nearby impostors go stale");
        assert!(d.requests.len() * 3 < first.requests.len(), "{} of {} re-rendered", d.requests.len(), first.requests.len());
        // What is renewed is over the threshold; what is kept is under it.
        for r in &d.requests {
            assert!(r.error_px > 1.0);
        }
        for o in s.cut.iter().map(|id| &s.objects[*id as usize]) {
            if c1.may_see(&o.bounds, 1.0) && !d.requests.iter().any(|r| r.object == o.id) {
                let e = cache.shown(o.id).unwrap().plane.staleness(&o.bounds, &c1).error_px();
                assert!(e <= 1.0, "object {} kept with error {e}", o.id);
            }
        }
        // A looser threshold renews fewer.
        let loose = decide(&s, &c1, &cache, &Settings { threshold_px: 8.0, ..Settings::default() });
        assert!(loose.requests.len() < d.requests.len());
    }

    #[test]
    fn a_pending_request_is_not_asked_for_twice_and_only_the_newest_is_delivered() {
        let s = scene();
        let mut cache = ImpostorCache::default();
        let c0 = cam(&s, 0.0, -300.0, 90.0);
        let d0 = decide(&s, &c0, &cache, &Settings::default());
        let r = &d0.requests[0];
        let g1 = cache.request(r.object, r.plane);
        // Same camera again: the pending request is good enough.
        assert!(!decide(&s, &c0, &cache, &Settings::default()).requests.iter().any(|q| q.object == r.object));
        // A big move asks again; the first render is then superseded.
        let c1 = cam(&s, 3.0, -295.0, 90.0);
        let d1 = decide(&s, &c1, &cache, &Settings::default());
        let r1 = d1.requests.iter().find(|q| q.object == r.object).expect("the most important object is asked for again");
        let g2 = cache.request(r1.object, r1.plane);
        assert!(g2 > g1);
        assert!(!cache.deliver(r.object, g1));
        assert!(cache.deliver(r.object, g2));
        assert_eq!(cache.pending(), 0);
    }
}
