//! A session replayed under a simulated clock: a stored camera path at the
//! display's 60 Hz, viewpoints at 20 Hz to the gateway's own [`Session`]
//! (the director, the held updates of a split or merge, the swaps that
//! reveal them, empty renders that retire instead of crossing the
//! network), a server of P workers taking the queued renders best first,
//! each busy for the cost model's time, and a network link of fixed
//! bandwidth and latency that carries the session's messages in order.
//! The client keeps them as the browser's impostor cache does (held
//! updates undrawn until revealed, replacements crossfading), and
//! [`Simulation::client`] is what the display holds at every frame.
//!
//! The clock only ever advances by modelled costs, so a run is the same on
//! any machine and for any P; the renders themselves (real pixels, or none)
//! come from the caller's [`Render`].

use glam::DVec3;
use serde::Serialize;
use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use trompe_core::camera::Camera;
use trompe_core::impostor::{screen_area, ImpostorPlane, Resolution};
use trompe_core::job::{Job as SessionJob, JobResult};
use trompe_core::scene::Scene;
use trompe_core::target::RenderTarget;
use trompe_director::session::{Outcome, Payload, Session};
use trompe_director::{CostModel, ImpostorCache, Settings};
use trompe_proto::v1 as pb;
use trompe_render::Image;

use crate::path::CameraPath;

pub use crate::path::DISPLAY_HZ;
/// How often the display sends a viewpoint: every third frame.
pub const VIEWPOINT_EVERY: usize = 3;
/// The browser's crossfade (web/src/impostor-cache.ts DEFAULT_FADE_MS).
pub const FADE_S: f64 = 0.150;

/// The simulated server.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Server {
    pub workers: usize,
    /// Per-job render time by texels, measured on this machine for one
    /// worker: the director's own model, and the charge for a render
    /// whose Embree queries are not known (a replay without pixels).
    pub fixed_ms: f64,
    pub ms_per_mtexel: f64,
    /// What one Embree query of a render costs one worker here, by what is
    /// rendered: the charge for every render whose queries are counted.
    pub per_ray: Option<RayCost>,
}

/// One worker's time per Embree query, in nanoseconds, with the shading,
/// sampling and packing that go with it, measured per kind of render: an
/// impostor's rays meet its own object's BVH, a ground patch's the
/// terrain's, a whole frame's the scene's, and each costs what it costs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RayCost {
    pub impostor_ns: f64,
    pub ground_ns: f64,
    pub frame_ns: f64,
}

impl Server {
    pub fn cost(&self) -> CostModel {
        CostModel { fixed_ms: self.fixed_ms, ms_per_mtexel: self.ms_per_mtexel }
    }

    /// One worker's seconds for a render of `target` at `strata` (none:
    /// the renderer's own) that took `rays` Embree queries, if counted.
    pub fn render_s(&self, settings: &Settings, target: &RenderTarget, strata: Option<u32>, rays: Option<u64>) -> f64 {
        match (self.per_ray, rays) {
            (Some(c), Some(n)) => n as f64 * if target.is_ground() { c.ground_ns } else { c.impostor_ns } * 1e-9,
            _ => self.cost().estimate_ms(target.texels() as f64 * settings.samples_factor(strata)) * 1e-3,
        }
    }

    /// One worker's seconds for a whole frame of `texels` at `samples`
    /// times the renderer's samples that took `rays` queries, if counted.
    pub fn frame_s(&self, texels: f64, samples: f64, rays: Option<f64>) -> f64 {
        match (self.per_ray, rays) {
            (Some(c), Some(n)) => n * c.frame_ns * 1e-9,
            _ => self.cost().estimate_ms(texels * samples) * 1e-3,
        }
    }
}

/// The simulated network between the gateway and the client.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Network {
    /// Link bandwidth, megabits per second (infinite: no serialization).
    pub mbit_s: f64,
    pub latency_s: f64,
}

impl Default for Network {
    fn default() -> Self {
        Network { mbit_s: 100.0, latency_s: 0.03 }
    }
}

/// Which queued render a free worker takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Priority {
    /// The director's priority (area x error x importance / cost, sec. 4.4.4).
    Director,
    /// Oldest request first.
    Fifo,
}

impl Priority {
    pub fn name(self) -> &'static str {
        match self {
            Priority::Director => "director",
            Priority::Fifo => "fifo",
        }
    }
}

/// A render a worker has started.
#[derive(Clone, Copy, Debug)]
pub struct Job {
    pub object: u32,
    /// A quad facing the viewpoint, or a near-field ground patch.
    pub target: RenderTarget,
    /// Strata per texel side (none: the renderer's own): an upgrade's.
    pub strata: Option<u32>,
}

/// What rendering a job gave: the image (when pixels are rendered) and
/// its size on the wire.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: Option<Arc<Image>>,
    pub bytes: u64,
    /// The Embree queries it took, where they were counted.
    pub rays: Option<u64>,
}

/// Renders the jobs started in one frame (all at once, so a caller can
/// render them in parallel).
pub type Render<'a> = dyn FnMut(&[Job]) -> Vec<Rendered> + 'a;

/// One image the client has for an object.
#[derive(Clone, Debug)]
pub struct Shown {
    pub generation: u64,
    pub target: RenderTarget,
    pub image: Option<Arc<Image>>,
    pub arrived_s: f64,
    /// The viewpoint the render answered (its job's).
    pub viewpoint_seq: u64,
}

/// What the client has for an object: its image and, for a crossfade's
/// length after a replacement, the image it replaced.
#[derive(Clone, Debug)]
pub struct ClientEntry {
    pub current: Shown,
    pub outgoing: Option<Shown>,
}

impl ClientEntry {
    /// Opacities of the outgoing and current images at `t`
    /// (web/src/impostor-cache.ts fadeWeights: the new one ramps up over
    /// the old at full opacity, then the old one ramps down under it).
    pub fn weights(&self, t: f64) -> (f32, f32) {
        match &self.outgoing {
            None => (0.0, 1.0),
            Some(_) => {
                let s = ((t - self.current.arrived_s) / FADE_S).clamp(0.0, 1.0);
                ((2.0 * (1.0 - s)).min(1.0) as f32, (2.0 * s).min(1.0) as f32)
            }
        }
    }
}

/// Totals of a run so far.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Totals {
    pub renders: usize,
    /// Of the renders, near-field ground patches.
    pub patches: usize,
    pub texels: u64,
    /// Of the renders, upgrades of good-enough impostors to more samples
    /// ([`Settings::upgrade_strata`]).
    pub upgrades: usize,
    /// Server render time, worker-seconds (the cost model's).
    pub render_s: f64,
    /// Of it, ground patches' and upgrades'.
    pub patch_render_s: f64,
    pub upgrade_render_s: f64,
    /// Impostor bytes sent to the client (superseded and empty renders
    /// are not sent).
    pub bytes: u64,
    /// Updates the client received.
    pub delivered: usize,
    pub cancelled: usize,
    pub culled: usize,
    /// Of the culled, hidden by terrain or buildings.
    pub occluded: usize,
    pub viewpoints: usize,
}

/// A queued render, in the order a worker takes them.
struct Queued {
    priority: f64,
    /// Request order, for FIFO and ties.
    seq: u64,
    job: SessionJob,
}

/// A render a worker is busy with until `done_s`.
struct Rendering {
    done_s: f64,
    /// What it cost its worker.
    busy_s: f64,
    job: SessionJob,
    image: Option<Arc<Image>>,
    bytes: u64,
}

/// A message on its way to the client.
#[allow(clippy::large_enum_variant)] // Updates are most messages: boxing them buys nothing.
enum Message {
    Update {
        object: u32,
        generation: u64,
        held: bool,
        target: RenderTarget,
        image: Option<Arc<Image>>,
        viewpoint_seq: u64,
        /// The render was an upgrade: settling does not wait for it.
        upgrade: bool,
    },
    Swap(pb::ImpostorSwap),
}

/// Bytes of a swap on the wire: a header and four per object id.
fn swap_bytes(s: &pb::ImpostorSwap) -> u64 {
    16 + 4 * (s.reveal.len() + s.retire.len()) as u64
}

/// The screen area of what `target` shows to `cam`: its plane's, or for a
/// ground patch the impostor plane's of the ground it covers.
pub fn target_area(scene: &Scene, target: &RenderTarget, cam: &Camera) -> f64 {
    match target {
        RenderTarget::Impostor(p) => screen_area(p, cam),
        RenderTarget::Ground(patch) => {
            ImpostorPlane::plan(&patch.bounds(scene), cam, &Resolution::default()).map_or(0.0, |p| screen_area(&p, cam))
        }
    }
}

/// One session's replay.
pub struct Simulation<'a> {
    path: &'a CameraPath,
    server: Server,
    network: Network,
    priority: Priority,
    settings: Settings,
    session: Session,
    queue: Vec<Queued>,
    seq: u64,
    rendering: Vec<Rendering>,
    link: VecDeque<(f64, Message)>,
    worker_free: Vec<f64>,
    link_free: f64,
    prev: Option<(f64, DVec3)>,
    viewpoint_seq: u64,
    /// What the display holds, by object.
    pub client: HashMap<u32, ClientEntry>,
    /// Received held, not yet revealed.
    held: HashMap<u32, Shown>,
    pub totals: Totals,
    /// Viewpoints that asked for renders, with their times, whose first
    /// update has not reached the screen yet.
    asked: VecDeque<(u64, f64)>,
    /// For each viewpoint on the path that asked for renders: the time
    /// from sending it to the first update on screen that answers it (or
    /// a later viewpoint), seconds.
    pub viewpoint_to_screen_s: Vec<f64>,
}

/// What the first settled frame took: simulated seconds from the first
/// viewpoint, and what the server rendered and sent for it.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Settled {
    pub seconds: f64,
    pub bytes: u64,
    pub renders: usize,
    pub texels: u64,
    /// Whether everything asked for arrived within the time allowed.
    pub complete: bool,
}

impl<'a> Simulation<'a> {
    pub fn new(scene: &Arc<Scene>, path: &'a CameraPath, settings: Settings, server: Server, network: Network, priority: Priority) -> Self {
        Simulation {
            path,
            server,
            network,
            priority,
            settings,
            session: Session::new(1, scene.clone(), settings).with_cost_model(server.cost()),
            queue: Vec::new(),
            seq: 0,
            rendering: Vec::new(),
            link: VecDeque::new(),
            worker_free: vec![f64::NEG_INFINITY; server.workers.max(1)],
            link_free: f64::NEG_INFINITY,
            prev: None,
            viewpoint_seq: 0,
            client: HashMap::new(),
            held: HashMap::new(),
            totals: Totals::default(),
            asked: VecDeque::new(),
            viewpoint_to_screen_s: Vec::new(),
        }
    }

    /// Frames in the path at 60 Hz.
    pub fn frames(&self) -> usize {
        self.path.frames()
    }

    /// What the session knows the client has (and has been promised).
    pub fn cache(&self) -> &ImpostorCache {
        self.session.cache()
    }

    /// Holds the path's first pose, as a client waiting for its first
    /// settled frame, until everything asked for has arrived (at most
    /// `max_s`); returns what that took. The path then starts at t = 0
    /// with the totals and reuse counts cleared, so runs compare moving
    /// cameras, not start-up.
    pub fn settle(&mut self, render: &mut Render, max_s: f64) -> Settled {
        let first = -((max_s * DISPLAY_HZ / VIEWPOINT_EVERY as f64).ceil() as i64) * VIEWPOINT_EVERY as i64;
        let mut f = first;
        let mut complete = false;
        while f < 0 {
            self.step(f, render);
            f += 1;
            if f.rem_euclid(VIEWPOINT_EVERY as i64) == 0 && self.only_upgrades_left() {
                complete = true;
                break;
            }
        }
        let t = self.totals;
        self.totals = Totals::default();
        self.session.reset_reuse();
        Settled { seconds: (f - first) as f64 / DISPLAY_HZ, bytes: t.bytes, renders: t.renders, texels: t.texels, complete }
    }

    /// Whether all that is queued, rendering or on its way is upgrades:
    /// the first settled frame is the one with every impostor it asked
    /// for, and the upgrades that follow it are the path's to pay for.
    fn only_upgrades_left(&self) -> bool {
        self.queue.iter().all(|q| q.job.strata.is_some())
            && self.rendering.iter().all(|r| r.job.strata.is_some())
            && self.link.iter().all(|(_, m)| matches!(m, Message::Update { upgrade: true, .. }))
    }

    /// Advances to frame `f` (in turn; negative while settling) and returns its camera.
    pub fn step(&mut self, f: i64, render: &mut Render) -> Camera {
        let frame_dt = 1.0 / DISPLAY_HZ;
        let t = f as f64 * frame_dt;
        let cam = self.path.camera_at(t);
        self.finish_renders(t);
        self.receive(t);
        if f.rem_euclid(VIEWPOINT_EVERY as i64) == 0 {
            self.viewpoint(t, cam);
        }
        self.start_renders(t, frame_dt, render);
        cam
    }

    /// The session takes the renders finished by `t` (in the order they
    /// finished) and sends what the client should get.
    fn finish_renders(&mut self, t: f64) {
        self.rendering.sort_by(|a, b| a.done_s.total_cmp(&b.done_s));
        let done = self.rendering.partition_point(|r| r.done_s <= t);
        for r in self.rendering.drain(..done).collect::<Vec<_>>() {
            // No pixels rendered: a stand-in that covers its one texel, so
            // the session sends it as it would any visible render.
            let image = r.image.as_deref().cloned().unwrap_or_else(|| Image { width: 1, height: 1, rgba: vec![255; 4], reflectance: None });
            let result = JobResult {
                key: r.job.key,
                generation: r.job.generation,
                target: r.job.target,
                viewpoint_seq: r.job.viewpoint_seq,
                image: Ok(image),
                render_ms: r.busy_s * 1e3,
                reused: false,
            };
            match self.session.finished(result) {
                Some(Outcome::Impostor(ready)) => {
                    let update = self.session.update(&ready, Payload::default(), Payload::default());
                    let m = Message::Update {
                        object: ready.object,
                        generation: ready.generation,
                        held: update.held,
                        target: r.job.target,
                        image: r.image.clone(),
                        viewpoint_seq: r.job.viewpoint_seq,
                        upgrade: r.job.strata.is_some(),
                    };
                    self.send(r.done_s, r.bytes, m);
                    if update.held || ready.refines {
                        // A held update can complete its swap at once; a
                        // coarse patch asks for its finest; few renders
                        // left on their way, upgrades may follow.
                        let work = self.session.redecide();
                        self.apply(r.done_s, work);
                    }
                }
                Some(Outcome::Nothing(swap)) if !(swap.reveal.is_empty() && swap.retire.is_empty()) => {
                    self.send(r.done_s, swap_bytes(&swap), Message::Swap(swap))
                }
                Some(Outcome::Nothing(_)) | None => {}
            }
        }
    }

    /// Puts a message on the link at `ready_s`: it follows everything sent
    /// before it.
    fn send(&mut self, ready_s: f64, bytes: u64, m: Message) {
        let sent = self.link_free.max(ready_s) + bytes as f64 * 8.0 / (self.network.mbit_s * 1e6);
        self.link_free = sent;
        if matches!(m, Message::Update { .. }) {
            self.totals.bytes += bytes;
        }
        self.link.push_back((sent + self.network.latency_s, m));
    }

    /// The client takes what has arrived by `t`, as web/src/impostor-cache.ts does.
    fn receive(&mut self, t: f64) {
        while self.link.front().is_some_and(|(arrive, _)| *arrive <= t) {
            let (arrived_s, m) = self.link.pop_front().unwrap();
            match m {
                Message::Update { object, generation, held, target, image, viewpoint_seq, .. } => {
                    let newer = |s: &Shown| s.generation >= generation;
                    if self.client.get(&object).is_some_and(|e| newer(&e.current)) || self.held.get(&object).is_some_and(newer) {
                        continue;
                    }
                    self.totals.delivered += 1;
                    let shown = Shown { generation, target, image, arrived_s, viewpoint_seq };
                    if held {
                        self.held.insert(object, shown);
                    } else {
                        self.held.remove(&object);
                        self.show(object, shown);
                    }
                }
                Message::Swap(s) => {
                    for o in &s.retire {
                        self.held.remove(o);
                        self.client.remove(o);
                    }
                    for o in &s.reveal {
                        if let Some(shown) = self.held.remove(o) {
                            self.show(*o, Shown { arrived_s, ..shown });
                        }
                    }
                }
            }
        }
        for e in self.client.values_mut() {
            if e.outgoing.is_some() && t - e.current.arrived_s >= FADE_S {
                e.outgoing = None;
            }
        }
    }

    fn show(&mut self, object: u32, shown: Shown) {
        // Every viewpoint that asked for work up to the one this render
        // answers now has its first update on screen.
        let answered = self.asked.partition_point(|(seq, _)| *seq <= shown.viewpoint_seq);
        for (_, t) in self.asked.drain(..answered) {
            if t >= 0.0 {
                self.viewpoint_to_screen_s.push(shown.arrived_s - t);
            }
        }
        match self.client.get_mut(&object) {
            Some(e) if e.current.generation < shown.generation => {
                let old = std::mem::replace(&mut e.current, shown);
                e.outgoing = Some(old);
            }
            Some(_) => {}
            None => {
                self.client.insert(object, ClientEntry { current: shown, outgoing: None });
            }
        }
    }

    /// Free workers take the best queued jobs: one each at a time, so that
    /// what a render cost (its queries, known once it is rendered) says
    /// when its worker is free for the next.
    fn start_renders(&mut self, t: f64, frame_dt: f64, render: &mut Render) {
        loop {
            let free: Vec<usize> = (0..self.worker_free.len()).filter(|w| self.worker_free[*w] <= t + frame_dt).collect();
            let taken: Vec<(usize, SessionJob)> =
                free.into_iter().zip(std::iter::from_fn(|| (!self.queue.is_empty()).then(|| self.queue.remove(0).job))).collect();
            if taken.is_empty() {
                return;
            }
            let jobs: Vec<Job> = taken.iter().map(|(_, j)| Job { object: j.key.object, target: j.target, strata: j.strata }).collect();
            let rendered = render(&jobs);
            for ((w, job), r) in taken.into_iter().zip(rendered) {
                let busy_s = self.server.render_s(&self.settings, &job.target, job.strata, r.rays);
                let done_s = self.worker_free[w].max(t) + busy_s;
                self.worker_free[w] = done_s;
                self.totals.patches += job.target.is_ground() as usize;
                self.totals.upgrades += job.strata.is_some() as usize;
                self.totals.renders += 1;
                self.totals.texels += job.target.texels() as u64;
                self.totals.render_s += busy_s;
                if job.target.is_ground() {
                    self.totals.patch_render_s += busy_s;
                }
                if job.strata.is_some() {
                    self.totals.upgrade_render_s += busy_s;
                }
                self.rendering.push(Rendering { done_s, busy_s, job, image: r.image, bytes: r.bytes });
            }
        }
    }

    fn viewpoint(&mut self, t: f64, cam: Camera) {
        let velocity = self.prev.map_or(DVec3::ZERO, |(pt, pe)| (cam.eye - pe) / (t - pt).max(1e-6));
        self.prev = Some((t, cam.eye));
        self.totals.viewpoints += 1;
        self.viewpoint_seq += 1;
        let mut vp = cam.to_viewpoint(self.viewpoint_seq);
        vp.client_time_ms = t * 1e3;
        vp.velocity = Some(trompe_core::camera::vec3(velocity));
        // Culling counted per viewpoint (a redecision after a held update
        // counts again in the session's own totals).
        let before = self.session.stats();
        let work = self.session.viewpoint(&vp).expect("a path's camera is a valid viewpoint");
        if !work.submit.is_empty() {
            self.asked.push_back((self.viewpoint_seq, t));
        }
        let after = self.session.stats();
        self.totals.culled += (after.objects_culled - before.objects_culled) as usize;
        self.totals.occluded += (after.objects_occluded - before.objects_occluded) as usize;
        self.apply(t, work);
    }

    /// What a viewpoint (or a redecision) asks of the queue and the client.
    fn apply(&mut self, t: f64, work: trompe_director::session::Work) {
        for key in &work.cancel {
            self.queue.retain(|q| q.job.key != *key);
            self.totals.cancelled += 1;
        }
        if let Some(swap) = work.swap {
            self.send(t, swap_bytes(&swap), Message::Swap(swap));
        }
        for (key, p) in &work.reprioritize {
            if let Some(q) = self.queue.iter_mut().find(|q| q.job.key == *key) {
                q.priority = *p;
            }
        }
        for job in work.submit {
            self.queue.retain(|q| q.job.key != job.key);
            self.seq += 1;
            self.queue.push(Queued { priority: job.priority, seq: self.seq, job });
        }
        match self.priority {
            Priority::Director => self.queue.sort_by(|a, b| b.priority.total_cmp(&a.priority).then(a.seq.cmp(&b.seq))),
            Priority::Fifo => self.queue.sort_by_key(|q| q.seq),
        }
    }

    /// Queued and in-flight work, for the end of a run.
    pub fn backlog(&self) -> (usize, usize) {
        (self.queue.len(), self.rendering.len() + self.link.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::scene::synthetic;
    use trompe_core::target::GroundPatch;

    /// A render whose queries are counted is charged them at its kind's
    /// rate; one whose are not, the texel model's time.
    #[test]
    fn a_render_is_charged_its_queries_at_its_kinds_rate() {
        let scene = synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 6, trees: 40, ..Default::default() });
        let cam = Camera::from_pose(&scene.start, 60.0, 320, 240).unwrap();
        let tile = scene.objects.iter().position(|o| o.kind == trompe_core::scene::NodeKind::Tile).unwrap() as u32;
        let patch = (0..8).find_map(|level| GroundPatch::for_object(&scene, tile, level)).expect("a tile has a ground patch");
        let plane =
            scene.objects.iter().find_map(|o| ImpostorPlane::plan(&o.bounds, &cam, &Resolution::default())).expect("something in view");
        let (impostor, ground) = (RenderTarget::Impostor(plane), RenderTarget::Ground(patch));
        let rates = RayCost { impostor_ns: 200.0, ground_ns: 500.0, frame_ns: 800.0 };
        let server = Server { workers: 1, fixed_ms: 1.0, ms_per_mtexel: 1000.0, per_ray: Some(rates) };
        let settings = Settings::default();
        let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(near(server.render_s(&settings, &impostor, None, Some(1_000_000)), 0.2));
        assert!(near(server.render_s(&settings, &ground, None, Some(1_000_000)), 0.5));
        assert!(near(server.frame_s(1e6, 1.0, Some(1e6)), 0.8));
        // Unknown queries, or no rates: the texel model, samples and all.
        let texels = plane.width as f64 * plane.height as f64;
        assert!(near(server.render_s(&settings, &impostor, None, None), 1e-3 + texels * 1e-6));
        let by_texels = Server { per_ray: None, ..server };
        assert!(near(
            by_texels.render_s(&settings, &impostor, Some(4), Some(1_000_000)),
            1e-3 + texels * 1e-6 * settings.samples_factor(Some(4))
        ));
        assert!(near(by_texels.frame_s(1e6, 4.0, Some(1.0)), 1e-3 + 4.0));
    }
}
