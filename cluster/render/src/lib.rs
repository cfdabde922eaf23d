//! The renderer: turns an object and an impostor plane into antialiased,
//! premultiplied RGBA texels, and a camera into a full reference frame, with
//! the same rays, sampling and lighting in both, so a frame test measures
//! only the impostor approximation.
//!
//! Primary rays of an impostor see only its own object (a BVH built the
//! first time the object is rendered); the light ([`light`]: penumbra
//! limit maps for the sun, sky-light grids for the sky) is built from the
//! whole scene, region by region, the first time a sample needs it.
//! A terrain tile's impostor also keeps terrain hits within
//! [`SEAM_TEXELS`] texels outside the tile, so neighbouring tiles overlap
//! instead of leaving a seam where both edges are partly transparent.
//! Objects standing on the terrain are held out by it: where terrain lies
//! in front of the object, its impostor is transparent, so the parts of a
//! building below ground never paint over the ground drawn before it.
//!
//! Window glass reflects the sky (paper 6.2) as seen from the viewer, so it
//! is not baked into impostors, which outlive the view: an impostor carries
//! its glass fraction and normal per texel ([`Image::reflectance`]) for the
//! browser to add the reflection, and a reference frame adds the same
//! ([`shade::reflection`]) to every sample.
//!
//! Tile impostors trace the terrain simplified as far as their view allows
//! ([`terrain_lod`]); the holdout, shadow rays and reference frames keep
//! the full grid. A block's impostor is its tiles' and what stands on
//! them in one: the terrain as for a tile over the block's rectangle, and
//! in front of it the block's other leaves.

pub mod embree;
mod ground_albedo;
mod light;
pub mod penumbra;
mod shade;
pub mod skylight;
pub mod terrain_lod;

pub use shade::{reflection, GLASS_F0};

use embree::census::{self, RayCount};
use embree::{BuildQuality, Bvh, Device, SceneBuilder, SceneError, SceneHit};
use glam::DVec3;
pub use light::{Lighting, SUN_DIAMETER_DEG};
use rayon::prelude::*;
use std::sync::{Arc, OnceLock};
use trompe_core::camera::Camera;
use trompe_core::ground_detail::{DetailKind, FINEST_SHIPPED_M};
use trompe_core::hash::{mix64, GOLDEN_GAMMA};
pub use trompe_core::image::{Image, ImageError};
use trompe_core::impostor::ImpostorPlane;
use trompe_core::scene::{NodeKind, Scene};
use trompe_core::target::{GroundPatch, RenderTarget};

/// The most texels a job may ask one impostor to have: four times the
/// director's largest (2048 x 1536), so that a forged or corrupt job
/// cannot ask for an allocation the machine does not have.
pub const MAX_JOB_TEXELS: u64 = 4 * 2048 * 1536;

/// How far past its own edge a terrain tile's impostor reaches, in texels.
pub const SEAM_TEXELS: f64 = 1.5;

/// What primary rays may hit.
#[derive(Clone, Copy)]
enum Primary<'a> {
    /// The whole scene (reference frames).
    World,
    /// One node's leaves (`ids[geom]` is the leaf hit), hidden where
    /// `holdout` lies in front of them.
    Object { bvh: &'a Bvh, ids: &'a [u32], holdout: Option<&'a Bvh> },
    /// One terrain tile and a seam of `reach` metres per metre of distance
    /// around its xy rectangle, traced in `terrain` (the full grid, or a
    /// simplified level whose hits are shaded as the full grid under them
    /// when `simplified`). For a block (`id` no tile's), its tiles'
    /// rectangle, and in front of it `standing` (a BVH of what stands on
    /// them, held out by the full grid as in `Object`).
    Tile { id: u32, terrain: &'a Bvh, simplified: bool, lo: [f64; 2], hi: [f64; 2], reach: f64, standing: Option<(&'a Bvh, &'a [u32])> },
}

/// Render quality shared by impostors and reference frames.
#[derive(Clone, Copy, Debug)]
pub struct Quality {
    /// Stratified samples per pixel are `strata * strata`.
    pub strata: u32,
    /// Where those samples disagree by more than [`REFINE_SPREAD`] on a
    /// channel (an edge, foliage against the sky), `(2 strata)^2` more are
    /// taken and all are averaged: the noise goes where it shows, and flat
    /// pixels cost no more.
    pub refine: bool,
    /// Which stream of sample positions: 0, the one impostors and frames
    /// share (a fresh impostor's texel takes a full frame's samples for
    /// its pixel); a reference takes [`Quality::independent`]'s, so that
    /// what is compared with it shares none of its noise.
    pub stream: u64,
}

impl Quality {
    /// `strata * strata` samples per pixel, refined where they disagree.
    pub fn new(strata: u32) -> Self {
        Quality { strata, refine: true, stream: 0 }
    }

    /// Exactly `strata * strata` samples per pixel.
    pub fn uniform(strata: u32) -> Self {
        Quality { strata, refine: false, stream: 0 }
    }

    /// The same samples per pixel at positions independent of every other
    /// stream's: a reference's.
    pub fn independent(self) -> Self {
        Quality { stream: 0x9e37_79b9_7f4a_7c15, ..self }
    }
}

impl Default for Quality {
    fn default() -> Self {
        Quality::new(2)
    }
}

/// The spread (largest less smallest, 0..1) of a channel over a pixel's
/// first samples past which [`Quality::refine`] takes more: a tenth of the
/// range, about 25 of 255.
pub const REFINE_SPREAD: f32 = 0.05;

/// The mean of `sample` over a pixel's stratified samples (see
/// [`Quality::refine`]); the first `judged` channels decide refinement.
fn pixel_mean<const K: usize>(q: Quality, seed: u64, judged: usize, mut sample: impl FnMut(f64, f64) -> [f32; K]) -> [f32; K] {
    let mut acc = [0f32; K];
    let (mut lo, mut hi) = ([f32::INFINITY; K], [f32::NEG_INFINITY; K]);
    let mut count = 0u32;
    let seed = seed ^ q.stream;
    for (sx, sy) in stratified(q.strata, seed) {
        let v = sample(sx, sy);
        for k in 0..K {
            acc[k] += v[k];
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
        count += 1;
    }
    if q.refine && (0..judged.min(K)).any(|k| hi[k] - lo[k] > REFINE_SPREAD) {
        for (sx, sy) in stratified(2 * q.strata, seed ^ 0x5851_f42d_4c95_7f2d) {
            let v = sample(sx, sy);
            for k in 0..K {
                acc[k] += v[k];
            }
            count += 1;
        }
    }
    let inv = 1.0 / count as f32;
    acc.map(|a| a * inv)
}

/// One shaded sample: its colour, and how much of it is window glass facing which way.
struct Sample {
    color: [f32; 3],
    glass: f32,
    normal: glam::Vec3,
}

/// The Embree renderer for one scene.
pub struct Renderer {
    scene: Arc<Scene>,
    device: Device,
    /// Every object, for shadow rays and reference frames; geometry index is
    /// the object id.
    world: Bvh,
    /// Node id of each geometry in `world` (the leaves with geometry).
    world_ids: Vec<u32>,
    /// The terrain tiles alone: the holdout for objects standing on them,
    /// and what tile impostors are traced against.
    terrain: Bvh,
    /// Object id of each geometry in `terrain`.
    terrain_ids: Vec<u32>,
    /// Per node, once first needed: a BVH of its leaves and the node id of
    /// each of its geometries.
    objects: Vec<OnceLock<(Bvh, Vec<u32>)>>,
    /// One BVH per tree model, instanced by every tree that uses it.
    prototypes: Vec<Arc<Bvh>>,
    /// Penumbra limit maps and sky-light grids, per region, once needed.
    light: Lighting,
    /// Simplified terrain levels for tile impostors, and whether to use them.
    lod: terrain_lod::TerrainLod,
    terrain_lod: bool,
    quality: Quality,
    /// Ground patches rendered, by the id they are kept under and their
    /// level, kept for whoever asks next: the ground is lambertian and a
    /// patch has no eye, so its image is the same whichever session asks
    /// and whenever (a second visitor's near field, a walker coming back).
    ground_memo: std::sync::Mutex<Memo<(u32, u32)>>,
    /// Impostors rendered, by object and exact plane: the same plane is
    /// the same image, which happens where sessions see the same view, as
    /// every visitor's first view at a common window size is.
    impostor_memo: std::sync::Mutex<Memo<(u32, String, u32)>>,
}

/// The most strata a job may ask for: 64 samples per texel, 320 where
/// they disagree, the bench's reference quality.
pub const MAX_JOB_STRATA: u32 = 8;

/// Bytes of ground patches a renderer keeps: some 160 whole-tile patches
/// at 50 cm, or a thousand detail blocks.
const GROUND_MEMO_BYTES: usize = 64 << 20;
/// Bytes of impostors a renderer keeps: a few start views at 1024x768.
const IMPOSTOR_MEMO_BYTES: usize = 32 << 20;

/// Images a renderer has made, the least recently used dropped past a
/// budget of bytes.
struct Memo<K: std::hash::Hash + Eq> {
    images: lru::LruCache<K, Arc<(Image, RayCount)>>,
    bytes: usize,
    budget: usize,
}

impl<K: std::hash::Hash + Eq> Memo<K> {
    fn new(budget: usize) -> Self {
        Memo { images: lru::LruCache::unbounded(), bytes: 0, budget }
    }

    fn get(&mut self, key: &K) -> Option<Arc<(Image, RayCount)>> {
        self.images.get(key).cloned()
    }

    fn put(&mut self, key: K, image: Arc<(Image, RayCount)>) {
        let size = |(i, _): &(Image, RayCount)| i.rgba.len() + i.reflectance.as_ref().map_or(0, |r| r.len());
        self.bytes += size(&image);
        if let Some(old) = self.images.put(key, image) {
            self.bytes -= size(&old);
        }
        while self.bytes > self.budget {
            let Some((_, old)) = self.images.pop_lru() else { break };
            self.bytes -= size(&old);
        }
    }
}

/// A render as the renderer answered it.
#[derive(Clone, Debug)]
pub struct Traced {
    pub image: Image,
    /// It is one made before, kept by the renderer.
    pub reused: bool,
    /// The Embree queries making it took (when it was made, for one reused).
    pub rays: RayCount,
}

/// `make()`, or the image `memo` has under `key` (then reused); what is
/// made is kept there with the queries it took, wherever rayon ran them.
fn memoized<K: std::hash::Hash + Eq, E>(
    memo: &std::sync::Mutex<Memo<K>>,
    key: K,
    make: impl FnOnce() -> Result<Image, E>,
) -> Result<Traced, E> {
    let lock = || memo.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(made) = lock().get(&key) {
        return Ok(Traced { image: made.0.clone(), reused: true, rays: made.1 });
    }
    let (image, rays) = census::counted(make);
    let image = image?;
    lock().put(key, Arc::new((image.clone(), rays)));
    Ok(Traced { image, reused: false, rays })
}

/// A BVH of the given nodes' own geometry: meshes as they are, trees as
/// instances of their prototype; geometry id k belongs to `ids[k]`.
fn build_nodes(device: &Device, scene: &Scene, prototypes: &[Arc<Bvh>], ids: &[u32], quality: BuildQuality) -> Result<Bvh, SceneError> {
    let mut b = SceneBuilder::new(device, quality);
    for id in ids {
        let o = &scene.objects[*id as usize];
        match &o.instance {
            Some(p) => b.add_instance(&prototypes[p.prototype], &p.transform)?,
            None => b.add_mesh(&o.mesh)?,
        };
    }
    Ok(b.build()?)
}

impl Renderer {
    pub fn new(scene: Arc<Scene>, quality: Quality) -> Result<Self, SceneError> {
        let device = Device::new()?;
        let prototypes = scene
            .trees
            .models
            .iter()
            .map(|m| SceneBuilder::single(&device, &m.mesh, BuildQuality::High).map(Arc::new))
            .collect::<Result<Vec<_>, _>>()?;
        let world_ids: Vec<u32> =
            scene.objects.iter().filter(|o| o.children.is_empty() && scene.has_geometry(o.id)).map(|o| o.id).collect();
        let world = build_nodes(&device, &scene, &prototypes, &world_ids, BuildQuality::Medium)?;
        let tiles: Vec<_> = scene.objects.iter().filter(|o| o.kind == trompe_core::scene::NodeKind::Tile).collect();
        let terrain = device.build(tiles.iter().map(|o| &o.mesh), BuildQuality::Medium)?;
        let terrain_ids = tiles.iter().map(|o| o.id).collect();
        let objects = scene.objects.iter().map(|_| OnceLock::new()).collect();
        let light = Lighting::new(&scene);
        let lod = terrain_lod::TerrainLod::default();
        let (ground_memo, impostor_memo) =
            (std::sync::Mutex::new(Memo::new(GROUND_MEMO_BYTES)), std::sync::Mutex::new(Memo::new(IMPOSTOR_MEMO_BYTES)));
        Ok(Renderer {
            scene,
            device,
            world,
            world_ids,
            terrain,
            terrain_ids,
            objects,
            prototypes,
            light,
            lod,
            terrain_lod: true,
            quality,
            ground_memo,
            impostor_memo,
        })
    }

    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    pub fn quality(&self) -> Quality {
        self.quality
    }

    pub fn lighting(&self) -> &Lighting {
        &self.light
    }

    /// Whether tile impostors use simplified terrain (on by default; off
    /// they trace the full grid, for comparison).
    pub fn set_terrain_lod(&mut self, on: bool) {
        self.terrain_lod = on;
    }

    /// The terrain level a tile's impostor on `plane` is traced at (0: the
    /// full grid), by [`terrain_lod::level_for`].
    pub fn tile_level(&self, id: u32, plane: &ImpostorPlane) -> usize {
        let o = &self.scene.objects[id as usize];
        if !self.terrain_lod || !matches!(o.kind, NodeKind::Tile | NodeKind::Block) || self.scene.terrain_tree().is_none() {
            return 0;
        }
        terrain_lod::level_for(&o.bounds, plane.eye(), plane.texel_angle())
    }

    /// Simplified terrain level `level` (1 or more), where the scene has a
    /// terrain quadtree.
    fn lod_level(&self, level: usize) -> Result<Option<&terrain_lod::Level>, SceneError> {
        let Some(tree) = self.scene.terrain_tree().filter(|_| level > 0) else { return Ok(None) };
        let tiles: Vec<u32> = self.terrain_ids.iter().map(|id| self.scene.objects[*id as usize].tile).collect();
        Ok(Some(self.lod.level(&self.device, tree, &tiles, level)?))
    }

    /// Triangles of the terrain mesh a tile's impostor on `plane` traces.
    pub fn tile_triangles(&self, id: u32, plane: &ImpostorPlane) -> Result<usize, SceneError> {
        let k = self.terrain_ids.iter().position(|t| *t == id).expect("a terrain tile");
        Ok(match self.lod_level(self.tile_level(id, plane))? {
            None => self.scene.objects[id as usize].mesh.triangles.len(),
            Some(l) => l.triangles[k],
        })
    }

    /// Object BVHs built so far (the rest are never built unless needed).
    pub fn built_objects(&self) -> usize {
        self.objects.iter().filter(|o| o.get().is_some()).count()
    }

    /// The BVH of the leaves under `id` that stand on the terrain (a tile
    /// is traced in the renderer's terrain instead).
    fn object_bvh(&self, id: u32) -> Result<&(Bvh, Vec<u32>), SceneError> {
        let cell = &self.objects[id as usize];
        if let Some(b) = cell.get() {
            return Ok(b);
        }
        let standing = |l: &u32| self.scene.has_geometry(*l) && self.scene.objects[*l as usize].kind != NodeKind::Tile;
        let leaves: Vec<u32> = self.scene.leaves(id).into_iter().filter(standing).collect();
        let bvh = build_nodes(&self.device, &self.scene, &self.prototypes, &leaves, BuildQuality::High)?;
        Ok(cell.get_or_init(|| (bvh, leaves)))
    }

    /// The image of object `id` that `target` asks for: its impostor, or
    /// (for a terrain tile) its ground patch, which must be the one the
    /// scene gives that tile.
    pub fn render_target(&self, id: u32, target: &RenderTarget) -> Result<Image, String> {
        self.render_target_reusing(id, target, None).map(|(image, _)| image)
    }

    /// The renderer's quality with `strata` per side instead of its own
    /// (none: its own), as a job asks; refused outside 1..=[`MAX_JOB_STRATA`].
    pub fn quality_with(&self, strata: Option<u32>) -> Result<Quality, String> {
        match strata {
            None => Ok(self.quality),
            Some(s) if (1..=MAX_JOB_STRATA).contains(&s) => Ok(Quality { strata: s, ..self.quality }),
            Some(s) => Err(format!("a job asking for {s} strata is outside 1..={MAX_JOB_STRATA}")),
        }
    }

    /// [`Renderer::render_target`], and whether the image is one made
    /// before (kept by the renderer: the same ground patch, or an impostor
    /// on the very same plane) rather than rendered now.
    /// A job from elsewhere (a Redis queue) is checked first: an impostor
    /// of an object this scene has, no larger than [`MAX_JOB_TEXELS`], with
    /// finite corners; a ground patch the scene gives that object.
    /// An impostor takes `strata` per side (none: the renderer's quality),
    /// a ground patch always the renderer's: it is shared by every session.
    pub fn render_target_reusing(&self, id: u32, target: &RenderTarget, strata: Option<u32>) -> Result<(Image, bool), String> {
        self.render_target_traced(id, target, strata).map(|t| (t.image, t.reused))
    }

    /// [`Renderer::render_target_reusing`], with the Embree queries the
    /// image took: what a bench charges it.
    pub fn render_target_traced(&self, id: u32, target: &RenderTarget, strata: Option<u32>) -> Result<Traced, String> {
        let quality = self.quality_with(strata)?;
        match target {
            RenderTarget::Impostor(plane) => {
                if id as usize >= self.scene.objects.len() {
                    return Err(format!("no object {id}: the scene has {} objects", self.scene.objects.len()));
                }
                let texels = (plane.width as u64) * (plane.height as u64);
                if plane.width == 0 || plane.height == 0 || texels > MAX_JOB_TEXELS {
                    return Err(format!("an impostor of {}x{} texels is outside 1..={MAX_JOB_TEXELS} texels", plane.width, plane.height));
                }
                if !plane.corners.iter().all(|c| c.is_finite()) {
                    return Err(format!("the impostor plane of object {id} has corners that are not finite"));
                }
                // Debug prints every float to the bit (shortest round trip).
                memoized(&self.impostor_memo, (id, format!("{plane:?}"), quality.strata), || self.render_impostor_at(id, plane, quality))
                    .map_err(|e| e.to_string())
            }
            RenderTarget::Ground(patch) => match GroundPatch::for_object(&self.scene, id, patch.level) {
                Some(p) if p == *patch => memoized(&self.ground_memo, (p.object, p.level), || Ok::<_, String>(self.render_ground(&p))),
                Some(_) => Err(format!("the ground patch asked of object {id} is not that tile's")),
                None => Err(format!(
                    "object {id} is neither a terrain tile nor a block of one, and has no ground patch at level {}",
                    patch.level
                )),
            },
        }
    }

    /// The impostor image of object `id` on `plane`: premultiplied RGBA,
    /// transparent where the object is not.
    pub fn render_impostor(&self, id: u32, plane: &ImpostorPlane) -> Result<Image, SceneError> {
        self.render_impostor_at(id, plane, self.quality)
    }

    /// [`Renderer::render_impostor`] at `quality`.
    pub fn render_impostor_at(&self, id: u32, plane: &ImpostorPlane, quality: Quality) -> Result<Image, SceneError> {
        let object = &self.scene.objects[id as usize];
        let primary = if matches!(object.kind, NodeKind::Tile | NodeKind::Block) {
            let (lo, hi) = self.ground_rect(object);
            let level = self.lod_level(self.tile_level(id, plane))?;
            let terrain = level.map_or(&self.terrain, |l| &l.bvh);
            let standing = match object.kind {
                NodeKind::Block => Some(self.object_bvh(id)?).filter(|(_, ids)| !ids.is_empty()).map(|(bvh, ids)| (bvh, &ids[..])),
                _ => None,
            };
            Primary::Tile { id, terrain, simplified: level.is_some(), lo, hi, reach: SEAM_TEXELS * plane.texel_angle(), standing }
        } else {
            let (bvh, ids) = self.object_bvh(id)?;
            Primary::Object { bvh, ids, holdout: Some(&self.terrain) }
        };
        let (w, h) = (plane.width, plane.height);
        let eye = plane.eye();
        let pixel_angle = plane.texel_angle();
        let rays = plane.rays();
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        let mut reflectance = vec![0u8; (w * h * 4) as usize];
        let mut any_glass = false;
        for j in 0..h {
            for i in 0..w {
                // Seeded by the screen pixel, so a fresh impostor's texel
                // takes the very samples a full frame takes for that pixel.
                let (px, py) = plane.pixel(i, j);
                let (texel, glass) =
                    self.texel(primary, quality, seed(u32::MAX, px as u32, py as u32), PixelAngle::of(pixel_angle), |sx, sy| {
                        (eye, plane.sample_with(&rays, i, j, sx, sy))
                    });
                let k = ((j * w + i) * 4) as usize;
                rgba[k..k + 4].copy_from_slice(&texel);
                if let Some(g) = glass {
                    any_glass = true;
                    reflectance[k..k + 4].copy_from_slice(&g);
                }
            }
        }
        Ok(Image { width: w, height: h, rgba, reflectance: any_glass.then_some(reflectance) })
    }

    /// One premultiplied RGBA texel: the mean of the stratified samples,
    /// `ray(sx, sy)` giving each one's origin and direction; transparent
    /// where rays miss. With it, where any sample shows window glass, the
    /// texel's reflectance (ImpostorUpdate.reflectance's layout).
    fn texel(
        &self,
        primary: Primary,
        quality: Quality,
        seed: u64,
        angle: PixelAngle,
        ray: impl Fn(f64, f64) -> (DVec3, DVec3),
    ) -> ([u8; 4], Option<[u8; 4]>) {
        // Premultiplied colour and coverage, then glass and glass times its normal.
        let m = pixel_mean(quality, seed, 4, |sx, sy| {
            let (from, dir) = ray(sx, sy);
            match self.trace(primary, from, dir, angle) {
                Some(s) => {
                    [s.color[0], s.color[1], s.color[2], 1.0, s.glass, s.glass * s.normal.x, s.glass * s.normal.y, s.glass * s.normal.z]
                }
                None => [0.0; 8],
            }
        });
        let reflectance = (m[4] > 0.0).then(|| {
            let (g, n) = (m[4], glam::Vec3::new(m[5], m[6], m[7]).normalize_or_zero());
            [to_u8(g), to_u8(g * (n.x * 0.5 + 0.5)), to_u8(g * (n.y * 0.5 + 0.5)), to_u8(g * (n.z * 0.5 + 0.5))]
        });
        ([m[0], m[1], m[2], m[3]].map(to_u8), reflectance)
    }

    /// The ground patch of a terrain tile, or of one detail block of it:
    /// its lit ground seen from straight above, one texel per
    /// `patch.texel` square, opaque over the whole patch, with each texel's
    /// detail texture in its alpha ([`DetailKind::alpha`]); the detail
    /// itself is finer than any patch's texels and left to the client. Primary rays see only the terrain (what stands on it
    /// stays in its own impostors); shadow rays see the whole scene, and the
    /// shading is the reference frame's, which for the lambertian ground
    /// does not depend on where it is seen from.
    pub fn render_ground(&self, patch: &GroundPatch) -> Image {
        let b = self.scene.objects[patch.tile as usize].bounds;
        let primary = Primary::Tile {
            id: patch.tile,
            terrain: &self.terrain,
            simplified: false,
            lo: [b.min.x, b.min.y],
            hi: [b.max.x, b.max.y],
            reach: 1e-6,
            standing: None,
        };
        let above = b.max.z + 10.0;
        // Shaded at the texel's footprint, and never finer than the detail
        // texture's: the client adds that, so a patch must leave it out.
        let pixel_angle = patch.texel_x.max(patch.texel_y).max(FINEST_SHIPPED_M) / (above - b.min.z);
        // Its light, though, at each sample's own share of the texel: a
        // shadow's edge then falls where it is within the texel, and the
        // texel averages its samples, where a lookup at the whole texel's
        // footprint would blur the edge across texels.
        let angle = PixelAngle { surface: pixel_angle, light: pixel_angle / self.quality.strata.max(1) as f64 };
        let w = patch.width;
        let mut rgba = vec![0u8; (w * patch.height * 4) as usize];
        let tally = census::Tally::default();
        rgba.par_chunks_mut((w * 4) as usize)
            .enumerate()
            .for_each(|(j, row)| tally.count(|| self.ground_row(primary, patch, angle, above, j as u32, row)));
        census::add(tally.total());
        Image { width: w, height: patch.height, rgba, reflectance: None }
    }

    /// Row `j` of a ground patch ([`Renderer::render_ground`]).
    fn ground_row(&self, primary: Primary, patch: &GroundPatch, angle: PixelAngle, above: f64, j: u32, row: &mut [u8]) {
        for i in 0..patch.width {
            let (texel, _) = self.texel(primary, self.quality, seed(patch.object, i, j), angle, |sx, sy| {
                let (x, y) = patch.sample(i, j, sx, sy);
                (DVec3::new(x, y, above), DVec3::NEG_Z)
            });
            // Opaque: the alpha byte names the detail texture the
            // client adds to this texel's ground.
            let (x, y) = patch.sample(i, j, 0.5, 0.5);
            let alpha = DetailKind::alpha_of_class(self.scene.ground.class_at(x, y));
            row[(i * 4) as usize..][..4].copy_from_slice(&[texel[0], texel[1], texel[2], alpha]);
        }
    }

    /// A full frame of the whole scene from `cam` at the renderer's
    /// quality: what screen shipping would send.
    pub fn render_frame(&self, cam: &Camera) -> Image {
        self.render_frame_at(cam, self.quality)
    }

    /// A full frame at `quality`: with more samples than impostors get, the
    /// converged ground truth a composite is compared with, so that the
    /// comparison counts the sampling noise of what is shown.
    pub fn render_frame_at(&self, cam: &Camera, quality: Quality) -> Image {
        let (w, h) = (cam.width, cam.height);
        let (rays, pixel_angle) = (cam.rays(), 1.0 / cam.focal_px());
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        let tally = census::Tally::default();
        rgba.par_chunks_mut((w * 4) as usize)
            .enumerate()
            .for_each(|(j, row)| tally.count(|| self.frame_row(quality, &rays, pixel_angle, cam.eye, j as u32, row)));
        census::add(tally.total());
        Image { width: w, height: h, rgba, reflectance: None }
    }

    /// Row `j` of a full frame ([`Renderer::render_frame_at`]).
    fn frame_row(&self, quality: Quality, rays: &trompe_core::camera::Rays, pixel_angle: f64, eye: DVec3, j: u32, row: &mut [u8]) {
        let sky = &self.scene.sky;
        for i in 0..(row.len() / 4) as u32 {
            let c = pixel_mean(quality, seed(u32::MAX, i, j), 3, |sx, sy| {
                let dir = rays.dir(i as f64 + sx, j as f64 + sy);
                match self.trace(Primary::World, eye, dir, PixelAngle::of(pixel_angle)) {
                    Some(s) if s.glass > 0.0 => {
                        let r = shade::reflection(&self.scene, dir.normalize(), s.normal);
                        [0, 1, 2].map(|k| s.color[k] + s.glass * r[k])
                    }
                    Some(s) => s.color,
                    None => sky.color(dir.normalize()),
                }
            });
            let px = &mut row[(i * 4) as usize..][..4];
            px[..3].copy_from_slice(&c.map(to_u8));
            px[3] = 255;
        }
    }

    /// The first surface along the ray, if any: its display-encoded colour, glass and facing normal.
    fn trace(&self, primary: Primary, eye: DVec3, dir: DVec3, angle: PixelAngle) -> Option<Sample> {
        let d = dir.normalize();
        let (o, dv) = (eye.as_vec3(), d.as_vec3());
        // The top-level geometry a hit belongs to: its instance, if any.
        let top = |h: &SceneHit| h.instance.unwrap_or(h.geom) as usize;
        // Where shading sees the hit from: the eye, except on simplified
        // terrain, whose hits move onto the full grid under them.
        let mut shading_eye = eye;
        let (hit, id) = match primary {
            Primary::World => {
                let hit = self.world.trace(o, dv, 0.0, f32::INFINITY)?;
                (hit, self.world_ids[top(&hit)])
            }
            Primary::Object { bvh, ids, holdout } => {
                let hit = bvh.trace(o, dv, 0.0, f32::INFINITY)?;
                if holdout.is_some_and(|h| h.occluded(o, dv, 0.0, hit.t * 0.9999)) {
                    return None;
                }
                (hit, ids[top(&hit)])
            }
            Primary::Tile { id, terrain, simplified, lo, hi, reach, standing } => {
                // What stands on a block is held out by the full grid, as
                // an object's impostor is: simplified terrain a little
                // above it would swallow the trees of a grazing view.
                let over = standing.and_then(|(bvh, ids)| bvh.trace(o, dv, 0.0, f32::INFINITY).map(|h| (h, ids[top(&h)])));
                if let Some(hit) = over.filter(|(h, _)| !self.terrain.occluded(o, dv, 0.0, h.t * 0.9999)) {
                    return self.sample(hit, d, eye, angle);
                }
                let mut hit = terrain.trace(o, dv, 0.0, f32::INFINITY)?;
                let mut p = eye + d * hit.t as f64;
                if simplified {
                    let (q, n) = full_grid_hit(&self.scene.terrain, eye, d, hit.t as f64);
                    (p, shading_eye) = (q, q - d * hit.t as f64);
                    hit.ng = n.as_vec3();
                    // Every terrain triangle is terrain: the full grid's
                    // first stands for the material.
                    hit.prim = 0;
                }
                // The seam, judged where the full grid is hit.
                let owner = self.terrain_ids[hit.geom as usize];
                let outside = (lo[0] - p.x).max(p.x - hi[0]).max(lo[1] - p.y).max(p.y - hi[1]);
                if (owner != id || simplified) && outside > reach * hit.t as f64 {
                    return None;
                }
                (hit, owner)
            }
        };
        self.sample((hit, id), d, shading_eye, angle)
    }

    /// The shaded sample of a hit on node `id`, seen along `d` from
    /// `shading_eye`.
    fn sample(&self, (hit, id): (SceneHit, u32), d: DVec3, shading_eye: DVec3, angle: PixelAngle) -> Option<Sample> {
        let surface = self.surface(&hit, id, angle);
        let (glass, normal) = shade::glass(&self.scene, shading_eye, d, hit.t, shade::facing(hit.ng, d), surface);
        Some(Sample { color: shade::shade(&self.scene, self, shading_eye, d, hit.t, hit.ng, surface), glass, normal })
    }

    /// The xy rectangle a tile's or block's terrain is kept within: its
    /// tiles' squares (a block's bounds also hold what overhangs them).
    fn ground_rect(&self, o: &trompe_core::scene::SceneObject) -> ([f64; 2], [f64; 2]) {
        if o.kind == NodeKind::Tile {
            return ([o.bounds.min.x, o.bounds.min.y], [o.bounds.max.x, o.bounds.max.y]);
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        // The terrain's geometries are the tiles in tile order.
        for t in &o.tiles {
            let tile = &self.scene.objects[self.terrain_ids[*t as usize] as usize].bounds;
            lo = [lo[0].min(tile.min.x), lo[1].min(tile.min.y)];
            hi = [hi[0].max(tile.max.x), hi[1].max(tile.max.y)];
        }
        (lo, hi)
    }

    /// What a hit on node `id` is made of.
    fn surface(&self, hit: &SceneHit, id: u32, angle: PixelAngle) -> shade::Surface {
        let PixelAngle { surface: pixel_angle, light: light_angle } = angle;
        let node = &self.scene.objects[id as usize];
        let wall_z = (node.bounds.min.z, node.bounds.max.z);
        match &node.instance {
            Some(p) => {
                let m = &self.scene.trees.models[p.prototype];
                shade::Surface {
                    material: m.mesh.materials[hit.prim as usize],
                    albedo: Some(m.albedo[hit.prim as usize]),
                    wall_z,
                    pixel_angle,
                    light_angle,
                }
            }
            None => shade::Surface { material: node.mesh.materials[hit.prim as usize], albedo: None, wall_z, pixel_angle, light_angle },
        }
    }
}

/// Radians per pixel a sample stands for: for its surface (how much of
/// the albedo's detail it averages) and for the light it receives.
#[derive(Clone, Copy, Debug)]
struct PixelAngle {
    surface: f64,
    light: f64,
}

impl PixelAngle {
    /// The same angle for both.
    fn of(angle: f64) -> Self {
        PixelAngle { surface: angle, light: angle }
    }
}

/// Where the ray `eye + t d` meets the full-resolution surface near its
/// hit at `t` on simplified terrain, and the normal there: a few Newton
/// steps along the ray on the height difference (exact within one
/// triangle), else the point of the full surface straight under or over
/// the simplified hit.
fn full_grid_hit(terrain: &trompe_core::scene::HeightField, eye: DVec3, d: DVec3, t: f64) -> (DVec3, DVec3) {
    let mut s = t;
    for _ in 0..4 {
        let p = eye + d * s;
        let (z, n) = terrain.surface(p.x, p.y);
        let gap = p.z - z;
        if gap.abs() < 1e-4 {
            return (DVec3::new(p.x, p.y, z), n);
        }
        // d(gap)/ds = d.z - grad . d.xy, with grad = -n.xy / n.z.
        let slope = d.z + (n.x * d.x + n.y * d.y) / n.z;
        if slope.abs() < 1e-6 {
            break;
        }
        s -= gap / slope;
        if (s - t).abs() > 0.05 * t {
            break;
        }
    }
    let p = eye + d * t;
    let (z, n) = terrain.surface(p.x, p.y);
    (DVec3::new(p.x, p.y, z), n)
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// A per-pixel seed, so images are the same on every run.
fn seed(object: u32, i: u32, j: u32) -> u64 {
    mix64(((object as u64) << 40) ^ ((j as u64) << 20) ^ i as u64)
}

/// n x n jittered stratified sample positions in the unit square.
fn stratified(n: u32, mut state: u64) -> impl Iterator<Item = (f64, f64)> {
    let mut next = move || {
        state = state.wrapping_add(GOLDEN_GAMMA);
        (mix64(state) >> 11) as f64 / (1u64 << 53) as f64
    };
    let inv = 1.0 / n as f64;
    (0..n * n).map(move |k| (((k % n) as f64 + next()) * inv, ((k / n) as f64 + next()) * inv))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use trompe_core::camera::Pose;
    use trompe_core::impostor::Resolution;
    use trompe_core::scene::synthetic;

    fn small_scene() -> Arc<Scene> {
        Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 6, ..Default::default() }))
    }

    #[test]
    fn pixels_whose_samples_disagree_take_more() {
        let calls = |q: Quality, f: fn(f64, f64) -> [f32; 2]| {
            let mut n = 0;
            let m = pixel_mean(q, 7, 1, |x, y| {
                n += 1;
                f(x, y)
            });
            (n, m)
        };
        // Flat: the first 2x2 only.
        assert_eq!(calls(Quality::new(2), |_, _| [0.5, 0.0]).0, 4);
        // An edge through the pixel: 4 + 16 samples, averaged alike.
        let (n, m) = calls(Quality::new(2), |x, _| [if x < 0.5 { 1.0 } else { 0.0 }, 0.0]);
        assert_eq!(n, 20);
        assert!((m[0] - 0.5).abs() < 1e-6, "half covered: {}", m[0]);
        // Only the judged channels decide; uniform quality never refines.
        assert_eq!(calls(Quality::new(2), |x, _| [0.5, x as f32]).0, 4);
        assert_eq!(calls(Quality::uniform(2), |x, _| [if x < 0.5 { 1.0 } else { 0.0 }, 0.0]).0, 4);
    }

    #[test]
    fn stratified_samples_fill_each_stratum_once() {
        let s: Vec<_> = stratified(3, 42).collect();
        assert_eq!(s.len(), 9);
        for (k, (x, y)) in s.iter().enumerate() {
            assert_eq!(((x * 3.0) as u32, (y * 3.0) as u32), (k as u32 % 3, k as u32 / 3));
        }
    }

    #[test]
    fn an_impostor_is_transparent_around_its_object_and_opaque_inside() {
        let scene = small_scene();
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let b = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Building).unwrap();
        let c = b.bounds.center();
        let cam =
            Camera::look(c + DVec3::new(-80.0, -60.0, 30.0), c - (c + DVec3::new(-80.0, -60.0, 30.0)), DVec3::Z, 60.0, 320, 240).unwrap();
        let plane = ImpostorPlane::plan(&b.bounds, &cam, &Resolution::default()).unwrap();
        let img = r.render_impostor(b.id, &plane).unwrap();
        assert_eq!(img.rgba.len(), (img.width * img.height * 4) as usize);
        let alpha = |i: u32, j: u32| img.rgba[((j * img.width + i) * 4 + 3) as usize];
        assert_eq!(alpha(0, 0), 0, "the corner of a box's impostor is background");
        assert_eq!(alpha(img.width / 2, img.height / 2), 255);
        // Premultiplied: no channel exceeds alpha.
        for p in img.rgba.chunks_exact(4) {
            assert!(p[0] <= p[3] && p[1] <= p[3] && p[2] <= p[3], "{p:?}");
        }
        // Antialiased edges: some texels are partly covered.
        assert!(img.rgba.chunks_exact(4).any(|p| p[3] > 0 && p[3] < 255));
        assert_eq!(r.built_objects(), 1, "only the rendered node's BVH is built");
    }

    /// A block's impostor is its parts' impostors on the same plane laid
    /// over one another back to front (tiles, then what stands on them,
    /// farthest first), built from one BVH of what stands on its tiles.
    #[test]
    fn a_block_renders_as_its_parts_composited() {
        let scene = small_scene();
        let mut r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        r.set_terrain_lod(false);
        let block = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Block && o.tiles.len() == 4).unwrap();
        let c = block.bounds.center();
        let eye = c + DVec3::new(-500.0, -400.0, 300.0);
        let cam = Camera::look(eye, c - eye, DVec3::Z, 60.0, 320, 240).unwrap();
        let plane = ImpostorPlane::plan(&block.bounds, &cam, &Resolution::default()).unwrap();
        let img = r.render_impostor(block.id, &plane).unwrap();
        assert_eq!(r.built_objects(), 1, "one BVH for the block, none for its parts");
        assert!(img.covered() * 3 > (img.width * img.height) as usize, "the block's ground covers its impostor");
        let mut parts: Vec<u32> = block.children.clone();
        parts.sort_by(|a, b| {
            let (a, b) = (&scene.objects[*a as usize], &scene.objects[*b as usize]);
            a.layer.cmp(&b.layer).then(b.bounds.center().distance(eye).total_cmp(&a.bounds.center().distance(eye)))
        });
        let mut over = vec![0f32; img.rgba.len()];
        for p in parts {
            let part = r.render_impostor(p, &plane).unwrap();
            for (dst, src) in over.chunks_exact_mut(4).zip(part.rgba.chunks_exact(4)) {
                let a = src[3] as f32 / 255.0;
                for k in 0..4 {
                    dst[k] = src[k] as f32 + dst[k] * (1.0 - a);
                }
            }
        }
        let composite =
            Image { width: img.width, height: img.height, rgba: over.iter().map(|v| v.round() as u8).collect(), reflectance: None };
        let e = rms(&img, &composite);
        assert!(e < 4.0, "block against its parts: RMS {e:.2}");
    }

    #[test]
    fn building_impostors_carry_their_windows_glass_and_tiles_none() {
        let scene = small_scene();
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let b = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Building).unwrap();
        let c = b.bounds.center();
        let eye = c + DVec3::new(-70.0, -50.0, 0.0);
        let cam = Camera::look(eye, c - eye, DVec3::Z, 60.0, 320, 240).unwrap();
        let plane = ImpostorPlane::plan(&b.bounds, &cam, &Resolution::default()).unwrap();
        let img = r.render_impostor(b.id, &plane).unwrap();
        let refl = img.reflectance.expect("a building's walls have windows");
        assert_eq!(refl.len(), img.rgba.len());
        let glass: Vec<_> = refl.chunks_exact(4).zip(img.rgba.chunks_exact(4)).filter(|(g, _)| g[0] > 0).collect();
        assert!(glass.len() > 50, "{} glass texels", glass.len());
        for (g, px) in &glass {
            // Glass is a fraction of what the texel covers, and lies in walls: its normal is horizontal.
            assert!(g[0] <= px[3], "{g:?} on {px:?}");
            if g[0] == 255 {
                let n = [1, 2, 3].map(|k| g[k] as f32 / 255.0 * 2.0 - 1.0);
                assert!(n[2].abs() < 0.02 && (n[0].hypot(n[1]) - 1.0).abs() < 0.02, "normal {n:?}");
            }
        }
        let tile = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Tile).unwrap();
        let cam =
            Camera::look(tile.bounds.center() + DVec3::new(0.0, -200.0, 150.0), DVec3::new(0.0, 200.0, -150.0), DVec3::Z, 60.0, 160, 120)
                .unwrap();
        let plane = ImpostorPlane::plan(&tile.bounds, &cam, &Resolution::default()).unwrap();
        assert_eq!(r.render_impostor(tile.id, &plane).unwrap().reflectance, None, "no glass, no channel");
    }

    #[test]
    fn glass_reflects_the_sky_by_fresnel_more_at_grazing_angles() {
        let scene = small_scene();
        let n = glam::Vec3::new(-1.0, 0.0, 0.0);
        let head_on = shade::reflection(&scene, DVec3::new(1.0, 0.0, 0.0), n);
        let sky = scene.sky.lookup(DVec3::new(-1.0, 0.0, 0.0));
        for k in 0..3 {
            assert!((head_on[k] - GLASS_F0 * sky[k]).abs() < 1e-6, "{head_on:?} vs f0 {sky:?}");
        }
        let d = DVec3::new(0.05, 1.0, 0.1).normalize();
        let grazing = shade::reflection(&scene, d, n);
        let mirror = scene.sky.lookup(DVec3::new(-d.x, d.y, d.z));
        assert!(grazing[2] > 0.6 * mirror[2] && grazing[2] <= mirror[2], "{grazing:?} vs {mirror:?}");
    }

    #[test]
    fn terrain_in_front_of_a_building_holds_it_out() {
        let scene = small_scene();
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let b = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Building).unwrap();
        // Look at the building's base from just above the ground: its
        // underground part is behind terrain and must stay transparent.
        let c = b.bounds.center();
        let ground = scene.terrain.sample(c.x - 60.0, c.y);
        let eye = DVec3::new(c.x - 60.0, c.y, ground + 0.5);
        let target = DVec3::new(c.x, c.y, b.bounds.min.z);
        let cam = Camera::look(eye, target - eye, DVec3::Z, 60.0, 200, 150).unwrap();
        let plane = ImpostorPlane::plan(&b.bounds, &cam, &Resolution::default()).unwrap();
        let img = r.render_impostor(b.id, &plane).unwrap();
        let bottom = &img.rgba[((img.height - 1) * img.width * 4) as usize..];
        assert!(bottom.chunks_exact(4).all(|p| p[3] == 0), "the below-ground base shows");
        assert!(img.covered() > 0);
    }

    #[test]
    fn a_reference_frame_shows_sky_above_and_ground_below() {
        let scene = small_scene();
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let pose: Pose = format!("0,0,{},0,0", scene.terrain.sample(0.0, 0.0) + 20.0).parse().unwrap();
        let cam = Camera::from_pose(&pose, 60.0, 64, 48).unwrap();
        let img = r.render_frame(&cam);
        let px = |i: u32, j: u32| &img.rgba[((j * 64 + i) * 4) as usize..][..3];
        let sky = scene.sky.color(cam.ray_dir(32.5, 0.5).normalize()).map(to_u8_f);
        let top = px(32, 0);
        for k in 0..3 {
            assert!((top[k] as i32 - sky[k] as i32).abs() <= 2, "top {top:?} vs sky {sky:?}");
        }
        assert!(px(32, 47) != top, "the bottom row is ground");
        assert!(img.rgba.chunks_exact(4).all(|p| p[3] == 255));
    }

    /// RMS difference of two images' bytes, RGBA, on the 0-255 scale.
    fn rms(a: &Image, b: &Image) -> f64 {
        let sq: f64 = a.rgba.iter().zip(&b.rgba).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum();
        (sq / a.rgba.len() as f64).sqrt()
    }

    #[test]
    fn simplified_tiles_look_like_the_full_grid_with_fewer_triangles() {
        let scene =
            Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 0, trees: 0, ..Default::default() }));
        let mut r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let (x, y) = (-300.0, -300.0);
        let pose: Pose = format!("{x},{y},{},45,-6", scene.terrain.sample(x, y) + 25.0).parse().unwrap();
        let cam = Camera::from_pose(&pose, 60.0, 640, 480).unwrap();
        let tiles: Vec<_> = scene.objects.iter().filter(|o| o.kind == trompe_core::scene::NodeKind::Tile).collect();
        let (mut full_tris, mut lod_tris, mut coarse, mut sq, mut bytes) = (0, 0, 0, 0.0, 0usize);
        let mut worst: f64 = 0.0;
        for o in &tiles {
            let Some(plane) = ImpostorPlane::plan(&o.bounds, &cam, &Resolution::default()) else { continue };
            r.set_terrain_lod(true);
            let level = r.tile_level(o.id, &plane);
            let (lod, n) = (r.render_impostor(o.id, &plane).unwrap(), r.tile_triangles(o.id, &plane).unwrap());
            r.set_terrain_lod(false);
            let (full, n_full) = (r.render_impostor(o.id, &plane).unwrap(), r.tile_triangles(o.id, &plane).unwrap());
            assert_eq!(n_full, o.mesh.triangles.len());
            coarse += (level > 0) as usize;
            (full_tris, lod_tris) = (full_tris + n_full, lod_tris + n);
            let e = rms(&lod, &full);
            worst = worst.max(e);
            sq += e * e * lod.rgba.len() as f64;
            bytes += lod.rgba.len();
        }
        let total = (sq / bytes as f64).sqrt();
        assert!(coarse >= 8, "only {coarse} of {} tiles were simplified", tiles.len());
        assert!(lod_tris * 2 < full_tris, "{lod_tris} triangles simplified against {full_tris} full");
        // Measured: RMS 0.59 (0-255) over all tiles' texels, 4.98 on the
        // worst tile (a far one 128x9 texels: the coverage of its far edge),
        // with 2304 of 32768 triangles. Colours agree wherever coverage does.
        assert!(total < 1.0 && worst < 6.5, "RMS {total:.3} over all tiles, {worst:.3} worst, {lod_tris} of {full_tris} triangles");
    }

    #[test]
    fn the_full_grid_surface_is_where_rays_meet_the_tile_meshes() {
        let scene = small_scene();
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let (x, y) = (rng.gen_range(-310.0..310.0), rng.gen_range(-310.0..310.0));
            let hit = r.terrain.trace(glam::Vec3::new(x as f32, y as f32, 1000.0), -glam::Vec3::Z, 0.0, f32::INFINITY).unwrap();
            let (z, n) = scene.terrain.surface(x, y);
            assert!((1000.0 - hit.t as f64 - z).abs() < 1e-3, "({x}, {y}): ray at {}, surface at {z}", 1000.0 - hit.t);
            assert!(hit.ng.normalize().as_dvec3().dot(n).abs() > 0.9999, "({x}, {y}): normal {n} against {}", hit.ng.normalize());
        }
    }

    fn to_u8_f(v: f32) -> u8 {
        to_u8(v)
    }

    /// A detail block is its tile's ground, texel for texel where their
    /// texels coincide (the same sample positions and seeds are not
    /// shared, so to sampling noise), and a ground patch asked for again,
    /// by any session, is the image made the first time, not a render;
    /// a forged block (another tile's, or at another level) is refused.
    #[test]
    fn detail_blocks_are_their_tiles_ground_and_patches_are_made_once() {
        let scene =
            Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 0, trees: 0, ..Default::default() }));
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let tile = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Tile && o.tile == 5).unwrap();
        let blocks = trompe_core::target::DetailBlocks::of(&scene);
        let id = blocks.ids(tile.id).nth(5).unwrap();
        let block = blocks.patch(&scene, id).unwrap();
        let fine = GroundPatch::of(&scene, tile.id).unwrap();
        let (a, reused) = r.render_target_reusing(id, &RenderTarget::Ground(block), None).unwrap();
        assert!(!reused);
        let whole = r.render_ground(&fine);
        // The block's texel (i, j) is the whole tile's (i + di, j + dj).
        let (di, dj) =
            (((block.min_x - fine.min_x) / fine.texel_x).round() as u32, ((fine.max_y - block.max_y) / fine.texel_y).round() as u32);
        let crop = Image {
            width: block.width,
            height: block.height,
            rgba: (0..block.height)
                .flat_map(|j| {
                    let row = ((j + dj) * whole.width + di) as usize * 4;
                    whole.rgba[row..row + block.width as usize * 4].to_vec()
                })
                .collect(),
            reflectance: None,
        };
        let e = rms(&a, &crop);
        assert!(e < 3.0, "block against its tile's patch: RMS {e}");
        let (b, reused) = r.render_target_reusing(id, &RenderTarget::Ground(block), None).unwrap();
        assert!(reused && a == b, "asked again, the same image, not rendered");
        let other = blocks.patch(&scene, blocks.ids(tile.id).nth(6).unwrap()).unwrap();
        assert!(r.render_target(id, &RenderTarget::Ground(other)).is_err(), "another block's patch under this id");
        let coarse = GroundPatch::at_level(&scene, tile.id, trompe_core::target::FIRST_PATCH_LEVEL).unwrap();
        let mut forged = coarse;
        forged.object = id;
        assert!(r.render_target(id, &RenderTarget::Ground(forged)).is_err(), "a block at the coarse level");
        // An impostor on the very same plane is the image made before; on
        // another plane it is rendered.
        let cam = Camera::from_pose(&"0,-200,40,90,-20".parse().unwrap(), 60.0, 160, 120).unwrap();
        let plane = trompe_core::impostor::ImpostorPlane::plan(&tile.bounds, &cam, &Default::default()).unwrap();
        let (first, reused) = r.render_target_reusing(tile.id, &RenderTarget::Impostor(plane), None).unwrap();
        assert!(!reused);
        let (again, reused) = r.render_target_reusing(tile.id, &RenderTarget::Impostor(plane), None).unwrap();
        assert!(reused && again == first);
        let moved = Camera::from_pose(&"0.5,-200,40,90,-20".parse().unwrap(), 60.0, 160, 120).unwrap();
        let other = trompe_core::impostor::ImpostorPlane::plan(&tile.bounds, &moved, &Default::default()).unwrap();
        assert!(!r.render_target_reusing(tile.id, &RenderTarget::Impostor(other), None).unwrap().1);
        // The same plane at more samples is another image, rendered anew;
        // strata no job may ask for are refused by name.
        let (finer, reused) = r.render_target_reusing(tile.id, &RenderTarget::Impostor(plane), Some(4)).unwrap();
        assert!(!reused && finer != first);
        assert_eq!(r.render_target_reusing(tile.id, &RenderTarget::Impostor(plane), Some(r.quality().strata)).unwrap().0, first);
        for bad in [0, MAX_JOB_STRATA + 1] {
            let e = r.render_target_reusing(tile.id, &RenderTarget::Impostor(plane), Some(bad)).unwrap_err();
            assert!(e.contains(&format!("{bad} strata")), "{e}");
        }
    }

    /// The patch is the reference frame's ground: looking straight down at
    /// a tile, the frame's pixels match the patch's texels at the same
    /// ground points (to a few levels of sampling noise), and the patch is
    /// opaque over all of its tile.
    #[test]
    fn a_ground_patch_is_the_ground_the_reference_frame_sees() {
        // Bare ground: the frame sees nothing the patch leaves out.
        let scene =
            Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 0, trees: 0, ..Default::default() }));
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        let tile = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Tile && o.tile == 5).unwrap();
        let patch = GroundPatch::of(&scene, tile.id).unwrap();
        let img = r.render_ground(&patch);
        assert_eq!(img.covered(), (patch.width * patch.height) as usize, "opaque over the whole tile");
        // Each texel's alpha names the detail texture of the ground at its centre.
        for (k, px) in img.rgba.chunks_exact(4).enumerate() {
            let (x, y) = patch.sample(k as u32 % patch.width, k as u32 / patch.width, 0.5, 0.5);
            assert_eq!(DetailKind::from_alpha(px[3]), DetailKind::of(scene.ground.class_at(x, y)), "texel {k}");
        }
        // A frame from 40 m straight above the tile's centre, 1 px = 1 texel.
        let c = tile.bounds.center();
        let h = scene.terrain.sample(c.x, c.y);
        let (w, fov) = (64u32, 2.0 * (0.5 * 64.0 * patch.texel_x / 40.0f64).atan().to_degrees());
        let cam = Camera::look(DVec3::new(c.x, c.y, h + 40.0), DVec3::new(0.0, 0.0001, -1.0), DVec3::Y, fov, w, w).unwrap();
        let frame = r.render_frame(&cam);
        let (mut sum, mut n) = (0.0, 0);
        for j in 8..56 {
            for i in 8..56 {
                let d = cam.ray_dir(i as f64 + 0.5, j as f64 + 0.5).normalize();
                let t = (h + 40.0 - scene.terrain.sample(c.x, c.y)) / -d.z;
                let p = cam.eye + d * t;
                let (ti, tj) = (((p.x - patch.min_x) / patch.texel_x) as u32, ((patch.max_y - p.y) / patch.texel_y) as u32);
                let a = &frame.rgba[((j * w + i) * 4) as usize..][..3];
                let b = &img.rgba[((tj * patch.width + ti) * 4) as usize..][..3];
                for k in 0..3 {
                    sum += (a[k] as f64 - b[k] as f64).powi(2);
                    n += 1;
                }
            }
        }
        let rms = (sum / n as f64).sqrt();
        assert!(rms < 6.0, "patch against frame: RMS {rms}");
    }

    /// A patch's light is looked up at each sample's share of its texel,
    /// so where a building's shadow falls on the tile, the patch's texels
    /// are the finer frame's pixels averaged over each texel: a frame from
    /// straight above at a quarter of a texel per pixel, box-filtered 4x4.
    /// (Looked up at the whole texel's footprint, the shadow's edges blur
    /// across texels.)
    #[test]
    fn a_ground_patch_has_the_shadows_of_a_finer_frame_averaged_over_its_texels() {
        let scene =
            Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 40, trees: 0, ..Default::default() }));
        let r = Renderer::new(scene.clone(), Quality::default()).unwrap();
        // Looking at where a building's shadow ends on the tile: a dark
        // texel a few texels from a lit one.
        let tile = scene.objects.iter().find(|o| o.kind == trompe_core::scene::NodeKind::Tile && o.tile == 5).unwrap();
        let patch = GroundPatch::of(&scene, tile.id).unwrap();
        let img = r.render_ground(&patch);
        let green = |i: u32, j: u32| img.rgba[((j * patch.width + i) * 4 + 1) as usize];
        let (ei, ej) = (30..patch.height - 30)
            .flat_map(|j| (30..patch.width - 30).map(move |i| (i, j)))
            .find(|&(i, j)| green(i, j) < 90 && green(i + 4, j) > 140 && green(i - 4, j) < 90)
            .expect("a shadow's edge on the tile");
        let (x, y) = patch.sample(ei, ej, 0.5, 0.5);
        let c = DVec3::new(x, y, 0.0);
        let h = scene.terrain.sample(c.x, c.y);
        let (side, sub) = (48u32, 4u32);
        let w = side * sub;
        let fov = 2.0 * (0.5 * side as f64 * patch.texel_x / 200.0f64).atan().to_degrees();
        let cam = Camera::look(DVec3::new(c.x, c.y, h + 200.0), DVec3::new(0.0, 0.0001, -1.0), DVec3::Y, fov, w, w).unwrap();
        let frame = r.render_frame(&cam);
        let (mut sum, mut n, mut shadowed) = (0.0, 0, 0);
        for j in 0..side {
            for i in 0..side {
                // The frame's block of sub x sub pixels over one texel,
                // where all of them see the ground (not the building).
                let ground_t = |i: u32, j: u32| {
                    let d = cam.ray_dir(i as f64 + 0.5, j as f64 + 0.5).normalize();
                    let hit = r.world.trace(cam.eye.as_vec3(), d.as_vec3(), 0.0, f32::INFINITY);
                    hit.is_some_and(|hit| {
                        (cam.eye.z + d.z * hit.t as f64
                            - scene.terrain.sample(cam.eye.x + d.x * hit.t as f64, cam.eye.y + d.y * hit.t as f64))
                        .abs()
                            < 0.05
                    })
                };
                if !(0..sub).all(|dj| (0..sub).all(|di| ground_t(i * sub + di, j * sub + dj))) {
                    continue;
                }
                let mut mean = [0.0f64; 3];
                for (dj, di) in (0..sub).flat_map(|dj| (0..sub).map(move |di| (dj, di))) {
                    let px = &frame.rgba[(((j * sub + dj) * w + i * sub + di) * 4) as usize..][..3];
                    for k in 0..3 {
                        mean[k] += px[k] as f64 / (sub * sub) as f64;
                    }
                }
                let d = cam.ray_dir((i * sub) as f64 + 0.5 * sub as f64, (j * sub) as f64 + 0.5 * sub as f64).normalize();
                let p = cam.eye + d * ((h + 200.0 - scene.terrain.sample(c.x, c.y)) / -d.z);
                let (ti, tj) = (((p.x - patch.min_x) / patch.texel_x) as u32, ((patch.max_y - p.y) / patch.texel_y) as u32);
                let b = &img.rgba[((tj.min(patch.height - 1) * patch.width + ti.min(patch.width - 1)) * 4) as usize..][..3];
                shadowed += (b[1] < 100) as usize;
                for k in 0..3 {
                    sum += (mean[k] - b[k] as f64).powi(2);
                    n += 1;
                }
            }
        }
        let rms = (sum / n as f64).sqrt();
        assert!(shadowed > 20, "the view holds a shadow: {shadowed} dark texels");
        // 6.7 here (sampling noise at the shadow's soft edges and the
        // frame's own light lookups); looked up at the texel's footprint,
        // 9.3.
        assert!(rms < 8.0, "patch against the finer frame: RMS {rms}, {shadowed} dark texels");
    }

    #[test]
    fn an_orthophoto_colours_the_ground_it_covers() {
        use glam::DVec2;
        use trompe_core::scene::build::{from_source, BuildParams};
        use trompe_core::scene::source::{Elevation, Orthophoto, SceneSource};
        // Flat ground; a photo red to the west of x = 0, blue to the east.
        let src = SceneSource {
            name: "photo".into(),
            origin: DVec3::ZERO,
            epsg: 0,
            latitude_deg: 40.0,
            longitude_deg: -88.0,
            elevation: Elevation { min: DVec2::splat(-80.0), spacing: 5.0, nx: 33, ny: 33, heights: vec![0.0; 33 * 33] },
            buildings: vec![],
            trees: vec![],
            ground: vec![],
            ways: vec![],
            orthophoto: Some(Orthophoto {
                min_x: -80.0,
                max_y: 80.0,
                pixel_size: 80.0,
                width: 2,
                height: 2,
                rgb: vec![200, 30, 30, 30, 30, 200, 200, 30, 30, 30, 30, 200],
            }),
        };
        let scene = Arc::new(from_source(&src, &BuildParams { tree_variants: 1, ..Default::default() }).unwrap());
        let r = Renderer::new(scene, Quality::uniform(1)).unwrap();
        let cam = Camera::look(DVec3::new(0.0, 0.0, 60.0), DVec3::new(0.0, 0.001, -1.0), DVec3::Y, 60.0, 40, 30).unwrap();
        let img = r.render_frame(&cam);
        let px = |i: u32, j: u32| &img.rgba[((j * 40 + i) * 4) as usize..][..3];
        let (west, east) = (px(5, 15), px(34, 15));
        assert!(west[0] > west[2] + 30, "west is red: {west:?}");
        assert!(east[2] > east[0] + 30, "east is blue: {east:?}");
    }
}
