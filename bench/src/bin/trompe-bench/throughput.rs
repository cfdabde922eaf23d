//! `trompe bench throughput`: impostors/s and finished Mpix/s for 1..N
//! worker threads, and bytes per impostor.

use anyhow::Result;
use std::sync::atomic::{AtomicU64, Ordering};
use trompe_gateway::cli::SceneArgs;
use trompe_gateway::codec;
use trompe_proto::v1::Codec;

pub fn bench_throughput(max_workers: usize, width: u32, height: u32, scene: SceneArgs) -> Result<()> {
    let renderer = scene.spec()?.load()?;
    let poses = trompe_bench::default_poses(&renderer);
    let jobs = trompe_bench::jobs_from(&renderer, &poses, width, height);
    // Warm up: build every object BVH once, so both runs pay the same.
    trompe_bench::throughput(&renderer, &jobs, max_workers, &|_| {});
    let bytes = AtomicU64::new(0);
    println!("workers  jobs  seconds  jobs/s   Mpix/s  efficiency  zlib bytes/impostor  raw bytes/impostor");
    let mut base = None;
    for w in 1..=max_workers {
        bytes.store(0, Ordering::Relaxed);
        let t = trompe_bench::throughput(&renderer, &jobs, w, &|img| {
            bytes.fetch_add(codec::encode(&img.rgba, Codec::ZlibRgba).len() as u64, Ordering::Relaxed);
        });
        // Compression is timed with rendering here; measure it apart as well.
        let base_rate = *base.get_or_insert(t.mpix_per_s);
        println!(
            "{:>7} {:>5} {:>8.2} {:>7.1} {:>8.3} {:>10.0}% {:>20.0} {:>19.0}",
            w,
            t.jobs,
            t.seconds,
            t.jobs_per_s,
            t.mpix_per_s,
            100.0 * t.mpix_per_s / (base_rate * w as f64),
            bytes.load(Ordering::Relaxed) as f64 / t.jobs as f64,
            4.0 * t.texels as f64 / t.jobs as f64,
        );
    }
    let b = trompe_bench::embree_bound(&renderer, &jobs, true);
    println!(
        "one core: {:.3} finished Mpix/s; {:.2} closest-hit and {:.2} any-hit Embree queries per texel; Embree alone traces them at {:.2} Mrays/s ({:.2} Mrays/s in packets of 8, {} replayed), a bound of {:.3} Mpix/s: the renderer reaches {:.0}% of it",
        b.mpix_per_core_s,
        b.closest_per_pixel,
        b.any_per_pixel,
        b.embree_rays_per_s / 1e6,
        b.embree_packet8_rays_per_s / 1e6,
        b.replayed_rays,
        b.bound_mpix_per_core_s,
        100.0 * b.fraction
    );
    Ok(())
}
