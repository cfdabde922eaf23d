//! A session replayed under a simulated clock: a stored camera path at the
//! display's 60 Hz, viewpoints to the real director ([`decide`]) at 20 Hz,
//! a server of P workers taking the queued renders best first, each busy
//! for the cost model's time, and a network link of fixed bandwidth and
//! latency that sends each finished impostor in turn. What reaches the
//! client replaces what it shows (crossfading as the browser does), and
//! [`Simulation::client`] is what the display holds at every frame.
//!
//! The clock only ever advances by modelled costs, so a run is the same on
//! any machine and for any P; the renders themselves (real pixels, or none)
//! come from the caller's [`Render`].

use glam::DVec3;
use serde::Serialize;
use std::collections::{BinaryHeap, HashMap};
use std::sync::Arc;
use trompe_core::camera::Camera;
use trompe_core::impostor::ImpostorPlane;
use trompe_core::scene::Scene;
use trompe_core::target::{GroundPatch, Projection};
use trompe_director::{decide, CostModel, ImpostorCache, Settings, View};
use trompe_render::Image;

use crate::path::CameraPath;

/// The display's rate, and how often it sends a viewpoint.
pub const DISPLAY_HZ: f64 = 60.0;
pub const VIEWPOINT_EVERY: usize = 3;
/// The browser's crossfade (web/src/impostor-cache.ts DEFAULT_FADE_MS).
pub const FADE_S: f64 = 0.150;

/// The simulated server.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Server {
    pub workers: usize,
    /// Per-job render time, measured on this machine for one worker.
    pub fixed_ms: f64,
    pub ms_per_mtexel: f64,
}

impl Server {
    pub fn cost(&self) -> CostModel {
        CostModel { fixed_ms: self.fixed_ms, ms_per_mtexel: self.ms_per_mtexel }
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
    pub plane: ImpostorPlane,
    /// A quad facing the viewpoint, or a near-field ground patch.
    pub projection: Projection,
}

/// What rendering a job gave: the image (when pixels are rendered) and
/// its size on the wire.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: Option<Arc<Image>>,
    pub bytes: u64,
}

/// Renders the jobs started in one frame (all at once, so a caller can
/// render them in parallel).
pub type Render<'a> = dyn FnMut(&[Job]) -> Vec<Rendered> + 'a;

/// One image the client has for an object.
#[derive(Clone, Debug)]
pub struct Shown {
    pub generation: u64,
    pub plane: ImpostorPlane,
    pub projection: Projection,
    pub image: Option<Arc<Image>>,
    pub arrived_s: f64,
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
    /// Server render time, worker-seconds (the cost model's).
    pub render_s: f64,
    pub bytes: u64,
    pub delivered: usize,
    pub cancelled: usize,
    pub culled: usize,
    /// Of the culled, hidden by terrain or buildings.
    pub occluded: usize,
    pub viewpoints: usize,
}

struct Queued {
    priority: f64,
    /// Request order, for FIFO and ties.
    seq: u64,
    object: u32,
    generation: u64,
    plane: ImpostorPlane,
    projection: Projection,
}

struct InFlight {
    arrive_s: f64,
    object: u32,
    generation: u64,
    plane: ImpostorPlane,
    projection: Projection,
    image: Option<Arc<Image>>,
}

impl PartialEq for InFlight {
    fn eq(&self, o: &Self) -> bool {
        self.arrive_s == o.arrive_s
    }
}
impl Eq for InFlight {}
impl PartialOrd for InFlight {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for InFlight {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.arrive_s.total_cmp(&self.arrive_s)
    }
}

/// One session's replay.
pub struct Simulation<'a> {
    scene: &'a Scene,
    path: &'a CameraPath,
    settings: Settings,
    server: Server,
    network: Network,
    priority: Priority,
    pub cache: ImpostorCache,
    queue: Vec<Queued>,
    seq: u64,
    in_flight: BinaryHeap<InFlight>,
    worker_free: Vec<f64>,
    link_free: f64,
    prev: Option<(f64, DVec3)>,
    /// What the display holds, by object.
    pub client: HashMap<u32, ClientEntry>,
    pub totals: Totals,
}

impl<'a> Simulation<'a> {
    pub fn new(scene: &'a Scene, path: &'a CameraPath, settings: Settings, server: Server, network: Network, priority: Priority) -> Self {
        let mut cache = ImpostorCache::default();
        cache.cost = server.cost();
        Simulation {
            scene,
            path,
            settings,
            server,
            network,
            priority,
            cache,
            queue: Vec::new(),
            seq: 0,
            in_flight: BinaryHeap::new(),
            worker_free: vec![f64::NEG_INFINITY; server.workers.max(1)],
            link_free: f64::NEG_INFINITY,
            prev: None,
            client: HashMap::new(),
            totals: Totals::default(),
        }
    }

    /// Frames in the path at 60 Hz.
    pub fn frames(&self) -> usize {
        self.path.frames()
    }

    /// Holds the path's first pose, as a client waiting for its first
    /// settled frame, until everything asked for has arrived (at most
    /// `max_s`); returns how long that took. The path then starts at
    /// t = 0 with the totals and reuse counts cleared, so runs compare
    /// moving cameras, not start-up.
    pub fn settle(&mut self, render: &mut Render, max_s: f64) -> f64 {
        let first = -((max_s * DISPLAY_HZ / VIEWPOINT_EVERY as f64).ceil() as i64) * VIEWPOINT_EVERY as i64;
        let mut f = first;
        while f < 0 {
            self.step(f, render);
            f += 1;
            if f.rem_euclid(VIEWPOINT_EVERY as i64) == 0 && self.queue.is_empty() && self.in_flight.is_empty() {
                break;
            }
        }
        self.totals = Totals::default();
        self.cache.reuse = Default::default();
        (f - first) as f64 / DISPLAY_HZ
    }

    /// Advances to frame `f` (in turn; negative while settling) and returns its camera.
    pub fn step(&mut self, f: i64, render: &mut Render) -> Camera {
        let frame_dt = 1.0 / DISPLAY_HZ;
        let t = f as f64 * frame_dt;
        let cam = self.path.camera_at(t);
        // Arrivals: what the link has delivered by now.
        while self.in_flight.peek().is_some_and(|j| j.arrive_s <= t) {
            let j = self.in_flight.pop().unwrap();
            if self.cache.deliver(j.object, j.generation, j.plane, j.projection).show() {
                self.totals.delivered += 1;
                let shown =
                    Shown { generation: j.generation, plane: j.plane, projection: j.projection, image: j.image, arrived_s: j.arrive_s };
                match self.client.get_mut(&j.object) {
                    Some(e) if e.current.generation < j.generation => {
                        let old = std::mem::replace(&mut e.current, shown);
                        e.outgoing = Some(old);
                    }
                    Some(_) => {}
                    None => {
                        self.client.insert(j.object, ClientEntry { current: shown, outgoing: None });
                    }
                }
            }
        }
        for e in self.client.values_mut() {
            if e.outgoing.is_some() && t - e.current.arrived_s >= FADE_S {
                e.outgoing = None;
            }
        }
        if f.rem_euclid(VIEWPOINT_EVERY as i64) == 0 {
            self.viewpoint(t, cam);
        }
        // Free workers take the best queued jobs.
        let mut started: Vec<(Job, u64, f64)> = Vec::new();
        let cost = self.server.cost();
        for w in 0..self.worker_free.len() {
            while self.worker_free[w] <= t + frame_dt && !self.queue.is_empty() {
                let q = self.queue.remove(0);
                let texels = match q.projection {
                    Projection::Perspective => q.plane.width * q.plane.height,
                    Projection::TopDown => {
                        self.totals.patches += 1;
                        GroundPatch::of(self.scene, q.object).map_or(0, |p| p.texels())
                    }
                } as f64;
                let busy = cost.estimate_ms(texels) * 1e-3;
                let done = self.worker_free[w].max(t) + busy;
                self.worker_free[w] = done;
                self.totals.renders += 1;
                self.totals.texels += texels as u64;
                self.totals.render_s += busy;
                started.push((Job { object: q.object, plane: q.plane, projection: q.projection }, q.generation, done));
            }
        }
        if !started.is_empty() {
            let jobs: Vec<Job> = started.iter().map(|s| s.0).collect();
            let rendered = render(&jobs);
            // The link sends finished impostors in the order they finish.
            let mut order: Vec<usize> = (0..started.len()).collect();
            order.sort_by(|&a, &b| started[a].2.total_cmp(&started[b].2));
            for k in order {
                let (job, generation, done) = started[k];
                let r = &rendered[k];
                let send = self.link_free.max(done) + r.bytes as f64 * 8.0 / (self.network.mbit_s * 1e6);
                self.link_free = send;
                self.totals.bytes += r.bytes;
                self.in_flight.push(InFlight {
                    arrive_s: send + self.network.latency_s,
                    object: job.object,
                    generation,
                    plane: job.plane,
                    projection: job.projection,
                    image: r.image.clone(),
                });
            }
        }
        cam
    }

    fn viewpoint(&mut self, t: f64, cam: Camera) {
        let velocity = self.prev.map_or(DVec3::ZERO, |(pt, pe)| (cam.eye - pe) / (t - pt).max(1e-6));
        self.prev = Some((t, cam.eye));
        self.totals.viewpoints += 1;
        let d = decide(self.scene, &View { camera: cam, velocity, time_s: t }, &self.cache, &self.settings);
        self.totals.culled += d.culled;
        self.totals.occluded += d.occluded;
        for o in &d.cancelled {
            self.cache.abandon(*o);
            self.queue.retain(|q| q.object != *o);
            self.totals.cancelled += 1;
        }
        for o in &d.retired {
            self.cache.retire(*o);
            self.client.remove(o);
        }
        for (o, p) in &d.reprioritized {
            if let Some(q) = self.queue.iter_mut().find(|q| q.object == *o) {
                q.priority = *p;
            }
        }
        for r in &d.requests {
            let generation = self.cache.request(r, t);
            self.queue.retain(|q| q.object != r.object);
            self.seq += 1;
            self.queue.push(Queued {
                priority: r.priority,
                seq: self.seq,
                object: r.object,
                generation,
                plane: r.plane,
                projection: r.projection,
            });
        }
        match self.priority {
            Priority::Director => self.queue.sort_by(|a, b| b.priority.total_cmp(&a.priority).then(a.seq.cmp(&b.seq))),
            Priority::Fifo => self.queue.sort_by_key(|q| q.seq),
        }
    }

    /// Queued and in-flight work, for the end of a run.
    pub fn backlog(&self) -> (usize, usize) {
        (self.queue.len(), self.in_flight.len())
    }
}
