//! One client's session: viewpoints in, render jobs out, finished
//! impostors turned into wire updates, and the counters its Stats report.
//! Synchronous and free of sockets; the server drives it.

use std::sync::Arc;
use trompe_cluster::camera::{vec3, Camera, CameraError};
use trompe_cluster::director::{decide, ImpostorCache, Settings, View};
use trompe_cluster::queue::{Job, JobKey};
use trompe_cluster::render::Image;
use trompe_cluster::scene::Scene;
use trompe_cluster::worker::JobResult;
use trompe_proto::v1 as pb;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SessionError {
    #[error("viewpoint {seq} rejected: {source}")]
    BadViewpoint { seq: u64, source: CameraError },
}

/// What a finished job turns into for the client.
pub enum Outcome {
    /// An image to compress and send.
    Impostor(Ready),
    /// Nothing of the object shows (all of it hidden behind terrain, or too
    /// small to catch a sample): the client drops what it had, and no
    /// empty texture crosses the network.
    Nothing(u32),
}

/// A finished impostor ready to compress and send.
pub struct Ready {
    pub object: u32,
    pub generation: u64,
    pub corners: [glam::DVec3; 4],
    pub image: Image,
    pub viewpoint_seq: u64,
    pub render_ms: f64,
}

pub struct Session {
    pub id: u64,
    scene: Arc<Scene>,
    settings: Settings,
    cache: ImpostorCache,
    last_seq: u64,
    visible: usize,
    valid: usize,
    culled_total: u64,
    superseded: u64,
    cancelled: u64,
    empty: u64,
    requested: u64,
    predicted: u64,
    sent: u64,
    bytes: u64,
}

/// What one viewpoint asks of the job queue.
#[derive(Debug, Default)]
pub struct Work {
    pub submit: Vec<Job>,
    /// Queued jobs to re-rank.
    pub reprioritize: Vec<(JobKey, f64)>,
    /// Queued jobs no longer wanted.
    pub cancel: Vec<JobKey>,
    /// Impostors the client should drop now.
    pub retire: Vec<u32>,
}

impl Session {
    pub fn new(id: u64, scene: Arc<Scene>, settings: Settings) -> Self {
        Session {
            id,
            scene,
            settings,
            cache: ImpostorCache::default(),
            last_seq: 0,
            visible: 0,
            valid: 0,
            culled_total: 0,
            superseded: 0,
            cancelled: 0,
            empty: 0,
            requested: 0,
            predicted: 0,
            sent: 0,
            bytes: 0,
        }
    }

    /// The work a new viewpoint needs. Viewpoints older than one already
    /// seen are ignored (they arrived out of order).
    pub fn viewpoint(&mut self, vp: &pb::Viewpoint) -> Result<Work, SessionError> {
        if vp.seq <= self.last_seq && self.last_seq != 0 {
            return Ok(Work::default());
        }
        let camera = Camera::from_viewpoint(vp).map_err(|source| SessionError::BadViewpoint { seq: vp.seq, source })?;
        let velocity = vp.velocity.as_ref().map_or(glam::DVec3::ZERO, |v| glam::DVec3::new(v.x, v.y, v.z));
        let velocity = if velocity.is_finite() { velocity } else { glam::DVec3::ZERO };
        let view = View { camera, velocity, time_s: vp.client_time_ms * 1e-3 };
        self.last_seq = vp.seq;
        let d = decide(&self.scene, &view, &self.cache, &self.settings);
        self.visible = d.visible;
        self.valid = d.valid;
        self.culled_total += d.culled as u64;
        let key = |object| JobKey { session: self.id, object };
        let mut work = Work::default();
        for object in d.cancelled {
            if self.cache.abandon(object).is_some() {
                self.cancelled += 1;
                work.cancel.push(key(object));
            }
        }
        for object in d.retired {
            self.cache.retire(object);
            work.retire.push(object);
        }
        work.reprioritize = d.reprioritized.into_iter().map(|(o, p)| (key(o), p)).collect();
        self.requested += d.requests.len() as u64;
        self.predicted += d.requests.iter().filter(|r| r.predicted).count() as u64;
        for r in d.requests {
            work.submit.push(Job {
                key: key(r.object),
                generation: self.cache.request(&r, view.time_s),
                plane: r.plane,
                priority: r.priority,
                viewpoint_seq: vp.seq,
            });
        }
        Ok(work)
    }

    /// A finished job: ready to send if it is the newest request for its
    /// object; superseded ones and failures give `None`.
    pub fn finished(&mut self, r: JobResult) -> Option<Outcome> {
        let object = r.key.object;
        if let Ok(img) = &r.image {
            self.cache.cost.observe((img.width * img.height) as f64, r.render_ms);
        }
        match r.image {
            Ok(image) if self.cache.deliver(object, r.generation, r.plane).show() => {
                if image.covered() == 0 {
                    self.empty += 1;
                    return Some(Outcome::Nothing(object));
                }
                Some(Outcome::Impostor(Ready {
                    object,
                    generation: r.generation,
                    corners: r.plane.corners,
                    image,
                    viewpoint_seq: r.viewpoint_seq,
                    render_ms: r.render_ms,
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

    /// The wire update for a ready impostor, with its compressed payload
    /// and glass reflectance (empty where it shows no glass).
    pub fn update(&mut self, ready: &Ready, codec: pb::Codec, payload: Vec<u8>, reflectance: Vec<u8>) -> pb::ImpostorUpdate {
        self.sent += 1;
        self.bytes += (payload.len() + reflectance.len()) as u64;
        pb::ImpostorUpdate {
            object_id: ready.object,
            generation: ready.generation,
            corners: ready.corners.iter().map(|c| vec3(*c)).collect(),
            width: ready.image.width,
            height: ready.image.height,
            codec: codec as i32,
            payload,
            order: self.scene.object(ready.object).map(|o| o.draw_order()),
            viewpoint_seq: ready.viewpoint_seq,
            render_ms: ready.render_ms,
            reflectance,
        }
    }

    pub fn stats(&self) -> pb::Stats {
        let reuse = self.cache.reuse;
        pb::Stats {
            viewpoint_seq: self.last_seq,
            jobs_pending: self.cache.pending() as u32,
            objects_visible: self.visible as u32,
            impostors_valid: self.valid as u32,
            impostors_sent: self.sent,
            bytes_sent: self.bytes,
            jobs_superseded: self.superseded,
            objects_culled: self.culled_total,
            jobs_cancelled: self.cancelled,
            jobs_requested: self.requested,
            mean_lifetime_s: if reuse.replaced > 0 { reuse.achieved_s / reuse.replaced as f64 } else { 0.0 },
            mean_expected_lifetime_s: if reuse.bounded > 0 { reuse.expected_s / reuse.bounded as f64 } else { 0.0 },
            jobs_predicted: self.predicted,
            impostors_empty: self.empty,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_cluster::scene::synthetic;

    fn session() -> Session {
        let scene = Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 4, ..Default::default() }));
        Session::new(7, scene, Settings::default())
    }

    fn vp(seq: u64, x: f64) -> pb::Viewpoint {
        let cam = Camera::from_pose(&format!("{x},-200,40,90,-10").parse().unwrap(), 60.0, 320, 240).unwrap();
        cam.to_viewpoint(seq)
    }

    fn result(job: &Job) -> JobResult {
        JobResult {
            key: job.key,
            generation: job.generation,
            plane: job.plane,
            viewpoint_seq: job.viewpoint_seq,
            image: Ok(Image { width: job.plane.width, height: job.plane.height, rgba: vec![255; (job.plane.width * job.plane.height * 4) as usize], reflectance: None }),
            render_ms: 1.0,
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
            let u = s.update(&ready, pb::Codec::RawRgba, vec![1, 2, 3], vec![4, 5]);
            assert_eq!(u.corners.len(), 4);
            assert!(u.order.is_some());
            assert_eq!(u.reflectance, vec![4, 5]);
        }
        let st = s.stats();
        assert_eq!((st.viewpoint_seq, st.jobs_pending), (1, 0));
        assert_eq!(st.impostors_sent as usize, jobs.len());
        assert_eq!(st.bytes_sent as usize, 5 * jobs.len());
    }

    #[test]
    fn a_superseded_result_shows_only_until_something_newer_has() {
        let mut s = session();
        let first = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        let second = s.viewpoint(&vp(2, 60.0)).unwrap().submit;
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

    #[test]
    fn an_empty_image_retires_instead_of_crossing_the_network() {
        let mut s = session();
        let jobs = s.viewpoint(&vp(1, 0.0)).unwrap().submit;
        let mut r = result(&jobs[0]);
        r.image = Ok(Image { width: 2, height: 2, rgba: vec![0; 16], reflectance: None });
        assert!(matches!(s.finished(r), Some(Outcome::Nothing(o)) if o == jobs[0].key.object));
        assert_eq!(s.stats().impostors_empty, 1);
        assert_eq!(s.stats().jobs_pending as usize, jobs.len() - 1);
    }
}
