//! Trees (sec. 6.5) end to end: grows the prototypes, renders one tree of
//! each species to PNG, builds a 10,000-tree forest of instances on the
//! synthetic terrain, and measures BVH builds and closest-hit rays/s of the
//! forest against the bare terrain, side by side.
//!
//! `cargo run --release -p trompe-render --example trees -- [out dir]`
//! (default `target/trees`).

use glam::{DAffine3, DVec2, DVec3, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use trompe_core::camera::Camera;
use trompe_core::geometry::{Material, Mesh};
use trompe_core::scene::source::Tree;
use trompe_core::scene::synthetic;
use trompe_core::scene::trees::{height_range, Placement, Prototypes, SPECIES};
use trompe_render::embree::{BuildQuality, Bvh, Device, SceneBuilder, SceneHit};
use trompe_render::Image;

const SUN: f32 = 2.2;
const SKY: f32 = 2.0;

fn srgb(l: f32) -> f32 {
    let l = l.clamp(0.0, 1.0);
    if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

struct World<'a> {
    bvh: &'a Bvh,
    protos: &'a Prototypes,
    placements: &'a [Placement],
    /// Top-level geometry id of the first instance (meshes come first).
    first_instance: u32,
    sun: Vec3,
}

impl World<'_> {
    fn albedo(&self, hit: &SceneHit, p: Vec3) -> (Vec3, bool) {
        match hit.instance {
            Some(i) => {
                let m = &self.protos.models[self.placements[(i - self.first_instance) as usize].prototype];
                (m.albedo[hit.prim as usize], m.mesh.materials[hit.prim as usize] == Material::Leaf)
            }
            None => {
                let patch = 0.5 + 0.5 * ((p.x * 0.05).sin() * (p.y * 0.043).cos());
                (Vec3::new(0.10, 0.20, 0.05).lerp(Vec3::new(0.2, 0.21, 0.09), patch), false)
            }
        }
    }

    fn shade(&self, o: Vec3, d: Vec3) -> Option<Vec3> {
        let hit = self.bvh.trace(o, d, 0.0, f32::INFINITY)?;
        let p = o + d * hit.t;
        let mut n = hit.ng.normalize_or_zero();
        if n.dot(d) > 0.0 {
            n = -n;
        }
        let (a, leaf) = self.albedo(&hit, p);
        let cos = n.dot(self.sun);
        // Leaves also pass a little of the sun through when lit from behind.
        let (side, gain) = if cos > 0.0 {
            (n, cos)
        } else if leaf {
            (-n, -0.4 * cos)
        } else {
            (n, 0.0)
        };
        let direct = if gain > 0.0 && !self.bvh.occluded(p + side * 0.01, self.sun, 0.0, f32::INFINITY) { SUN * gain } else { 0.0 };
        let sky = Vec3::new(0.45, 0.6, 0.85);
        let ambient = sky * (SKY * 0.5 * (0.55 + 0.45 * n.z));
        let lin = a * (Vec3::splat(direct) + ambient);
        Some(Vec3::new(srgb(lin.x), srgb(lin.y), srgb(lin.z)))
    }

    fn render(&self, cam: &Camera, strata: u32) -> Image {
        let (w, h) = (cam.width, cam.height);
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        use rayon::prelude::*;
        rgba.par_chunks_mut((w * 4) as usize).enumerate().for_each(|(j, row)| {
            for i in 0..w {
                let mut acc = Vec3::ZERO;
                for k in 0..strata * strata {
                    let (sx, sy) = (((k % strata) as f64 + 0.5) / strata as f64, ((k / strata) as f64 + 0.5) / strata as f64);
                    let d = cam.ray_dir(i as f64 + sx, j as f64 + sy).normalize().as_vec3();
                    acc += self.shade(cam.eye.as_vec3(), d).unwrap_or(Vec3::new(0.62, 0.74, 0.9));
                }
                let c = acc / (strata * strata) as f32;
                let px = &mut row[(i * 4) as usize..][..4];
                px[..3].copy_from_slice(&c.to_array().map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8));
                px[3] = 255;
            }
        });
        Image { width: w, height: h, rgba, reflectance: None }
    }
}

/// Closest-hit rays per second over every pixel centre of `cam`, one thread.
fn rays_per_second(bvh: &Bvh, cam: &Camera) -> (f64, f64) {
    let mut hits = 0usize;
    let t0 = Instant::now();
    for j in 0..cam.height {
        for i in 0..cam.width {
            let d = cam.ray_dir(i as f64 + 0.5, j as f64 + 0.5).normalize().as_vec3();
            hits += bvh.trace(cam.eye.as_vec3(), d, 0.0, f32::INFINITY).is_some() as usize;
        }
    }
    let n = (cam.width * cam.height) as f64;
    (n / t0.elapsed().as_secs_f64(), hits as f64 / n)
}

fn ground_quad(half: f32) -> Mesh {
    let mut m = Mesh::default();
    m.push_quad(
        [Vec3::new(-half, -half, 0.0), Vec3::new(half, -half, 0.0), Vec3::new(half, half, 0.0), Vec3::new(-half, half, 0.0)],
        Material::Terrain,
    );
    m
}

fn main() -> anyhow::Result<()> {
    let out = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "target/trees".into()));
    std::fs::create_dir_all(&out)?;
    let device = Device::new()?;

    let t0 = Instant::now();
    let protos = Prototypes::generate(trompe_core::scene::trees::PROTOTYPE_VARIANTS);
    println!("grew {} prototypes in {:.1} ms", protos.models.len(), t0.elapsed().as_secs_f64() * 1e3);
    for s in SPECIES {
        let ms: Vec<_> = (0..protos.variants).map(|v| protos.model(s, v)).collect();
        let tri = |f: &dyn Fn(&trompe_core::scene::trees::TreeModel) -> usize| {
            let v: Vec<usize> = ms.iter().map(|m| f(m)).collect();
            (v.iter().min().copied().unwrap(), v.iter().sum::<usize>() / v.len(), v.iter().max().copied().unwrap())
        };
        println!(
            "{s:?}: height {:.1} m, triangles min/mean/max {:?}, bark {:?}, leaves {:?}, nodes {:?}",
            ms[0].height,
            tri(&|m| m.mesh.triangles.len()),
            tri(&|m| m.bark_triangles()),
            tri(&|m| m.leaves),
            tri(&|m| m.nodes.len()),
        );
    }

    let t0 = Instant::now();
    let bvhs: Vec<Arc<Bvh>> =
        protos.models.iter().map(|m| SceneBuilder::single(&device, &m.mesh, BuildQuality::High).map(Arc::new)).collect::<Result<_, _>>()?;
    println!("prototype BVHs (High): {} models, {} triangles, {:.1} ms", bvhs.len(), protos.triangles(), t0.elapsed().as_secs_f64() * 1e3);

    // One tree of each species on a lawn.
    let sun = DVec3::new(-0.45, -0.6, 0.66).normalize().as_vec3();
    for s in SPECIES {
        let m = protos.model(s, 0);
        let at = Placement { prototype: protos.models.iter().position(|x| std::ptr::eq(x, m)).unwrap(), transform: DAffine3::IDENTITY };
        let mut b = SceneBuilder::new(&device, BuildQuality::Medium);
        b.add_mesh(&ground_quad(200.0))?;
        let first = b.add_instance(&bvhs[at.prototype], &at.transform)?;
        let bvh = b.build()?;
        let world = World { bvh: &bvh, protos: &protos, placements: &[at], first_instance: first, sun };
        let h = m.height;
        let eye = DVec3::new(-1.9 * h, -1.2 * h, 0.45 * h);
        let cam = Camera::look(eye, DVec3::new(0.0, 0.0, 0.45 * h) - eye, DVec3::Z, 35.0, 480, 480)?;
        let path = out.join(format!("{s:?}.png").to_lowercase());
        world.render(&cam, 3).write_png(&path)?;
        // A close-up of leaves, where their outline shows.
        let leafy = m.mesh.vertices[m.mesh.triangles[m.mesh.materials.iter().rposition(|x| *x == Material::Leaf).unwrap()][0] as usize];
        let eye = leafy.as_dvec3() + DVec3::new(-2.5, -1.5, 0.6);
        let cam = Camera::look(eye, leafy.as_dvec3() - eye, DVec3::Z, 40.0, 320, 320)?;
        world.render(&cam, 3).write_png(&out.join(format!("{s:?}-close.png").to_lowercase()))?;
        println!("wrote {}", path.display());
    }

    // The forest: 10,000 trees on the synthetic terrain.
    let scene = synthetic::generate(&synthetic::Params { buildings: 0, ..Default::default() });
    let tiles: Vec<&Mesh> = scene.objects.iter().filter(|o| o.layer == 0).map(|o| &o.mesh).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let trees: Vec<Tree> = (0..10_000u64)
        .map(|k| {
            let species = SPECIES[rng.gen_range(0..3)];
            let [lo, hi] = height_range(species);
            let position = DVec2::new(rng.gen_range(-500.0..500.0), rng.gen_range(-500.0..500.0));
            Tree { position, species, height: rng.gen_range(lo..hi), seed: k }
        })
        .collect();
    let placements: Vec<Placement> = trees.iter().map(|t| protos.place(t, scene.terrain.sample(t.position.x, t.position.y))).collect();

    let t0 = Instant::now();
    let mut b = SceneBuilder::new(&device, BuildQuality::Medium);
    for m in &tiles {
        b.add_mesh(m)?;
    }
    let bare = b.build()?;
    let bare_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t0 = Instant::now();
    let mut b = SceneBuilder::new(&device, BuildQuality::Medium);
    for at in &placements {
        b.add_instance(&bvhs[at.prototype], &at.transform)?;
    }
    let trees_only = b.build()?;
    let inst_ms = t0.elapsed().as_secs_f64() * 1e3;

    let t0 = Instant::now();
    let mut b = SceneBuilder::new(&device, BuildQuality::Medium);
    for m in &tiles {
        b.add_mesh(m)?;
    }
    let mut first = None;
    for at in &placements {
        let id = b.add_instance(&bvhs[at.prototype], &at.transform)?;
        first.get_or_insert(id);
    }
    let forest = b.build()?;
    let forest_ms = t0.elapsed().as_secs_f64() * 1e3;
    println!(
        "BVH builds (Medium): bare terrain {} triangles {bare_ms:.0} ms; 10,000 instances alone {inst_ms:.1} ms; \
         terrain + 10,000 trees {forest_ms:.0} ms, storing {} triangles (instanced: {} triangles)",
        bare.triangle_count(),
        forest.triangle_count(),
        placements.iter().map(|p| protos.models[p.prototype].mesh.triangles.len()).sum::<usize>(),
    );
    drop(trees_only);

    let ground = scene.terrain.sample(0.0, 0.0);
    let world = World { bvh: &forest, protos: &protos, placements: &placements, first_instance: first.unwrap(), sun };
    let views = [
        ("walker, level", Camera::look(DVec3::new(0.0, 0.0, ground + 1.7), DVec3::new(1.0, 0.3, 0.0), DVec3::Z, 60.0, 512, 384)?),
        (
            "above, looking down 25°",
            Camera::look(DVec3::new(-600.0, -600.0, ground + 250.0), DVec3::new(1.0, 1.0, -0.66), DVec3::Z, 60.0, 512, 384)?,
        ),
    ];
    for (name, cam) in &views {
        // Side by side, twice, so neither scene has a warm-cache advantage.
        let mut r = Vec::new();
        for _ in 0..2 {
            r.push((rays_per_second(&bare, cam), rays_per_second(&forest, cam)));
        }
        let ((b_rate, b_hit), (f_rate, f_hit)) = r[1];
        println!(
            "rays/s, 1 thread, {name}: bare terrain {:.2} M (hit {:.0}%), forest {:.2} M (hit {:.0}%), forest/bare {:.2}",
            b_rate / 1e6,
            b_hit * 100.0,
            f_rate / 1e6,
            f_hit * 100.0,
            f_rate / b_rate
        );
    }
    world.render(&views[0].1, 2).write_png(&out.join("forest-walker.png"))?;
    world.render(&views[1].1, 2).write_png(&out.join("forest-above.png"))?;
    println!("wrote {}", out.join("forest-*.png").display());
    Ok(())
}
