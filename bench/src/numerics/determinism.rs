//! Determinism: the same seed gives the same scene, and the same impostor
//! and reference frame the same bytes, whatever the number of worker
//! threads. (The Rust and GLSL mirrors — sky map lookup, matrix root,
//! draw order — are pinned by `proto/golden` and `bench/golden`, which
//! both sides' tests read.)

use super::frames::bad_numbers;
use super::scenes::{self, Content, Placement};
use super::Case;
use trompe_core::scene::synthetic;
use trompe_core::scene::Scene;
use trompe_director::{decide, ImpostorCache, Settings, View};

/// Thread counts compared with one thread.
const THREADS: [usize; 2] = [2, 3];

fn pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    Ok(rayon::ThreadPoolBuilder::new().num_threads(threads).build()?)
}

pub fn cases() -> anyhow::Result<Vec<Case>> {
    Ok(vec![
        Case::none("same seed, same campus layout", "bytes of the encoded layout that differ between two runs", layout_differences()),
        Case::none(
            "same scene whatever the thread count",
            "meshes and bounds that differ from one thread's (2 and 3 threads)",
            scene_differences()?,
        ),
        Case::none(
            "same impostors and frame whatever the thread count",
            "bytes that differ from one thread's (2 and 3 threads)",
            render_differences()?,
        ),
    ])
}

fn layout_differences() -> usize {
    let p = synthetic::Params::default();
    let (a, b) = (trompe_core::scene::file::encode(&synthetic::layout(&p)), trompe_core::scene::file::encode(&synthetic::layout(&p)));
    a.iter().zip(&b).filter(|(x, y)| x != y).count() + a.len().abs_diff(b.len())
}

fn scene_in(threads: usize) -> anyhow::Result<Scene> {
    pool(threads)?.install(|| scenes::scene_of(&scenes::source(&Placement::LOCAL, Content::Campus), None))
}

fn scene_differences() -> anyhow::Result<usize> {
    let one = scene_in(1)?;
    let mut bad = 0;
    for t in THREADS {
        let other = scene_in(t)?;
        bad += one.objects.len().abs_diff(other.objects.len());
        bad += one
            .objects
            .iter()
            .zip(&other.objects)
            .filter(|(a, b)| a.bounds != b.bounds || a.mesh.vertices != b.mesh.vertices || a.mesh.triangles != b.mesh.triangles)
            .count();
    }
    Ok(bad)
}

/// Every impostor a new client is sent at one view, and the reference
/// frame, each rendered by a fresh renderer inside a pool of `threads`.
fn renders_in(threads: usize) -> anyhow::Result<Vec<Vec<u8>>> {
    pool(threads)?.install(|| {
        let r = scenes::renderer(&Placement::LOCAL, Content::Campus, None)?;
        let cam = scenes::camera(&Placement::LOCAL, glam::DVec3::new(-20.0, -90.0, 12.0), 70.0, -6.0, 96, 72);
        let d = decide(r.scene(), &View::still(cam), &ImpostorCache::default(), &Settings::default());
        anyhow::ensure!(bad_numbers(&d) == 0 && !d.requests.is_empty(), "the determinism view asks for nothing sound");
        let mut out: Vec<Vec<u8>> = d
            .requests
            .iter()
            .map(|q| r.render_target(q.object, &q.target).map(|i| i.rgba).map_err(anyhow::Error::msg))
            .collect::<Result<_, _>>()?;
        out.push(r.render_frame(&cam).rgba);
        Ok(out)
    })
}

fn render_differences() -> anyhow::Result<usize> {
    let one = renders_in(1)?;
    let mut bad = 0;
    for t in THREADS {
        let other = renders_in(t)?;
        bad += one.len().abs_diff(other.len());
        for (a, b) in one.iter().zip(&other) {
            bad += a.iter().zip(b).filter(|(x, y)| x != y).count() + a.len().abs_diff(b.len());
        }
    }
    Ok(bad)
}
