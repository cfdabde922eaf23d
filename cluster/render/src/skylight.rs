//! The sky-light grid (sec. 6.4.2): sky light and first-bounce light from
//! above, on a coarse voxel grid swept once from the top down (fig. 17).
//!
//! The geometry is first rasterized into voxels of isotropic occlusion
//! and emission, an RGBA alpha-weighted colour: alpha, the fraction of
//! the voxel's cross-section that blocks light falling through it, and
//! RGB, the light its sunlit surfaces reflect downwards. Only surfaces
//! a vertical ray meets count (roofs, leaves, not walls), so light
//! diffuses through walls: at a wall's foot that leaves about half the
//! sky, as the diffusion's edge profile is half way there. The sweep then
//! carries the light crossing each horizontal plane down to the next:
//! each voxel absorbs alpha of what enters it, adds its emission, and
//! what leaves spreads over its neighbours below with a binomial kernel
//! whose weights sum to one, so radiant energy is neither created nor
//! destroyed on the way (light that would leave the grid sideways is
//! reflected back in). Diffusion stands in for the spread of directions
//! of the sky's light: each metre of depth widens the lateral spread's
//! variance by [`SPREAD_M`] square metres, whatever the voxels' width.
//!
//! A grid keeps only the columns' planes where the light differs from
//! the open sky's, down to just below the ground.

use glam::{DVec3, Vec3};

/// Lateral variance of the spread per metre of depth (m^2 per m). Under
/// the middle of a tree crown 8 m across whose lowest leaves are 4 m up,
/// this lets through about 60% of the sky (the crown hides the sky within
/// 45 degrees of the zenith: half of its light).
pub const SPREAD_M: f64 = 4.0;
/// Depth of a layer, metres.
pub const LAYER: f64 = 1.0;
/// Rays per column are `SUBSAMPLES^2`.
const SUBSAMPLES: usize = 2;

/// The voxels of a grid: `nx * ny` columns of voxels `cell` metres wide
/// from `(x0, y0)`, `nz` layers `LAYER` deep below `z_top`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridSpec {
    pub x0: f64,
    pub y0: f64,
    pub cell: f64,
    pub nx: usize,
    pub ny: usize,
    pub z_top: f64,
    pub nz: usize,
}

impl GridSpec {
    /// The spread of one layer as passes of a 3-tap kernel
    /// `[w, 1 - 2w, w]` (variance 2w cells^2 each, w at most 1/4).
    fn passes(&self) -> (usize, f32) {
        let variance = SPREAD_M * LAYER / (self.cell * self.cell);
        let m = (variance / 0.5).ceil().max(1.0);
        (m as usize, (variance / (2.0 * m)) as f32)
    }

    fn layer(&self, z: f64) -> Option<usize> {
        let k = ((self.z_top - z) / LAYER).floor();
        (k >= 0.0 && k < self.nz as f64).then_some(k as usize)
    }
}

/// What a vertical ray down a column meets, from the top down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ColumnHit {
    /// A surface at height `z`, and the light it sends downwards per
    /// unit of horizontal area.
    Surface { z: f64, emission: Vec3 },
    /// The ground: the column ends (the ground is the receiver, not an
    /// occluder).
    Ground { z: f64 },
}

/// Occlusion (alpha) and emission (RGB) per voxel, layer by layer
/// (`(k * ny + j) * nx + i`), and the lowest layer each column's ground
/// lies in.
#[derive(Clone, Debug)]
pub struct Voxels {
    pub spec: GridSpec,
    pub alpha: Vec<f32>,
    pub emission: Vec<Vec3>,
    ground: Vec<usize>,
}

impl Voxels {
    /// Rasterizes the hits of `SUBSAMPLES^2` vertical rays per column;
    /// `column(x, y)` lists them from the top down.
    pub fn rasterize(spec: GridSpec, column: impl Fn(f64, f64) -> Vec<ColumnHit> + Sync) -> Voxels {
        let GridSpec { nx, ny, nz, .. } = spec;
        let weight = 1.0 / (SUBSAMPLES * SUBSAMPLES) as f32;
        // Column-major while rasterizing. Sequential: grids are built inside
        // a OnceLock on first need, often from a rayon task, where a parallel
        // build could steal a task that waits on that very lock.
        let columns: Vec<(Vec<f32>, Vec<Vec3>, usize)> = (0..nx * ny)
            .map(|c| {
                let (i, j) = (c % nx, c / nx);
                let mut alpha = vec![0f32; nz];
                let mut emission = vec![Vec3::ZERO; nz];
                let mut ground = nz;
                let mut blocked = vec![false; nz];
                for s in 0..SUBSAMPLES * SUBSAMPLES {
                    let x = spec.x0 + (i as f64 + ((s % SUBSAMPLES) as f64 + 0.5) / SUBSAMPLES as f64) * spec.cell;
                    let y = spec.y0 + (j as f64 + ((s / SUBSAMPLES) as f64 + 0.5) / SUBSAMPLES as f64) * spec.cell;
                    blocked.fill(false);
                    for hit in column(x, y) {
                        match hit {
                            ColumnHit::Ground { z } => {
                                ground = ground.min(spec.layer(z).unwrap_or(nz - 1));
                                break;
                            }
                            ColumnHit::Surface { z, emission: e } => {
                                if let Some(k) = spec.layer(z) {
                                    blocked[k] = true;
                                    emission[k] += e * weight;
                                }
                            }
                        }
                    }
                    for (a, b) in alpha.iter_mut().zip(&blocked) {
                        *a += if *b { weight } else { 0.0 };
                    }
                }
                (alpha, emission, ground)
            })
            .collect();
        let mut v =
            Voxels { spec, alpha: vec![0.0; nx * ny * nz], emission: vec![Vec3::ZERO; nx * ny * nz], ground: Vec::with_capacity(nx * ny) };
        for (c, (alpha, emission, ground)) in columns.into_iter().enumerate() {
            for k in 0..nz {
                v.alpha[k * nx * ny + c] = alpha[k].min(1.0);
                v.emission[k * nx * ny + c] = emission[k];
            }
            v.ground.push(ground);
        }
        v
    }
}

/// Where the radiant energy of one sweep went (sums over columns of light
/// per unit area, times the column area: watts in display-linear units).
#[derive(Clone, Copy, Debug, Default)]
pub struct Budget {
    pub from_sky: DVec3,
    pub emitted: DVec3,
    pub absorbed: DVec3,
    pub out_bottom: DVec3,
}

/// Index `t` mirrored back into 0..n (half-sample symmetric).
fn reflect(t: isize, n: usize) -> usize {
    let n = n as isize;
    let t = if t < 0 {
        -t - 1
    } else if t >= n {
        2 * n - t - 1
    } else {
        t
    };
    t.clamp(0, n - 1) as usize
}

/// One pass of the kernel `[w, 1 - 2w, w]` along x or y, scattering each
/// cell's light to its neighbours: the sum is kept exactly.
fn spread(from: &[Vec3], to: &mut [Vec3], nx: usize, ny: usize, along_x: bool, w: f32) {
    to.fill(Vec3::ZERO);
    let kernel = [w, 1.0 - 2.0 * w, w];
    for j in 0..ny {
        for i in 0..nx {
            let l = from[j * nx + i];
            for (o, w) in kernel.iter().enumerate() {
                let o = o as isize - 1;
                let (ti, tj) = if along_x { (reflect(i as isize + o, nx), j) } else { (i, reflect(j as isize + o, ny)) };
                to[tj * nx + ti] += l * *w;
            }
        }
    }
}

/// The light crossing every plane of the grid downwards, top plane first
/// (`(nz + 1) * nx * ny`, plane by plane), for `sky` falling on the top.
pub fn sweep(v: &Voxels, sky: Vec3) -> (Vec<Vec3>, Budget) {
    let GridSpec { nx, ny, nz, .. } = v.spec;
    let n = nx * ny;
    let area = v.spec.cell * v.spec.cell;
    let (passes, w) = v.spec.passes();
    let mut planes = Vec::with_capacity((nz + 1) * n);
    planes.resize(n, sky);
    let mut b = Budget { from_sky: sky.as_dvec3() * (n as f64 * area), ..Budget::default() };
    let (mut passed, mut half) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
    for k in 0..nz {
        let (mut absorbed, mut emitted) = (DVec3::ZERO, DVec3::ZERO);
        let layer = &planes[k * n..(k + 1) * n];
        for c in 0..n {
            let (a, e) = (v.alpha[k * n + c], v.emission[k * n + c]);
            absorbed += (layer[c] * a).as_dvec3();
            emitted += e.as_dvec3();
            passed[c] = layer[c] * (1.0 - a) + e;
        }
        b.absorbed += absorbed * area;
        b.emitted += emitted * area;
        for _ in 0..passes {
            spread(&passed, &mut half, nx, ny, true, w);
            spread(&half, &mut passed, nx, ny, false, w);
        }
        planes.extend_from_slice(&passed);
    }
    b.out_bottom = planes[nz * n..].iter().map(|l| l.as_dvec3()).sum::<DVec3>() * area;
    (planes, b)
}

/// One region's sky light: the light from above at any point, as a
/// multiple of the open sky's.
#[derive(Clone, Debug)]
pub struct SkyLightGrid {
    /// Corner of the first stored column.
    x0: f64,
    y0: f64,
    pub cell: f64,
    nx: usize,
    ny: usize,
    z_top: f64,
    nz: usize,
    sky: Vec3,
    /// Per stored column: its first stored plane and where its planes
    /// start in `light`; planes above the first are open sky, those below
    /// the last repeat it.
    columns: Vec<(u32, u32, u32)>,
    light: Vec<Vec3>,
}

impl SkyLightGrid {
    /// Sweeps `voxels` for `sky` falling on the top, and keeps the columns
    /// from `margin` columns in on each side (less one, for interpolating
    /// at the edge), where the light differs from `sky`.
    pub fn build(voxels: &Voxels, sky: Vec3, margin: usize) -> SkyLightGrid {
        let spec = voxels.spec;
        let (planes, _) = sweep(voxels, sky);
        let keep = margin.saturating_sub(1);
        let (nx, ny) = (spec.nx - 2 * keep, spec.ny - 2 * keep);
        let n = spec.nx * spec.ny;
        let eps = 1e-3 * sky.max_element().max(1e-6);
        let mut columns = Vec::with_capacity(nx * ny);
        let mut light = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let c = (j + keep) * spec.nx + i + keep;
                let last = (voxels.ground[c] + 2).min(spec.nz);
                let first = (0..=last).find(|k| (planes[k * n + c] - sky).abs().max_element() > eps).unwrap_or(last + 1);
                columns.push((first as u32, (last + 1).saturating_sub(first) as u32, light.len() as u32));
                light.extend((first..=last).map(|k| planes[k * n + c]));
            }
        }
        SkyLightGrid {
            x0: spec.x0 + keep as f64 * spec.cell,
            y0: spec.y0 + keep as f64 * spec.cell,
            cell: spec.cell,
            nx,
            ny,
            z_top: spec.z_top,
            nz: spec.nz,
            sky,
            columns,
            light,
        }
    }

    fn plane(&self, column: usize, k: usize) -> Vec3 {
        let (first, len, at) = self.columns[column];
        let (first, len) = (first as usize, len as usize);
        if k < first || len == 0 {
            self.sky
        } else {
            self.light[at as usize + (k - first).min(len - 1)]
        }
    }

    /// Light from above at `q`, per channel as a multiple of the open
    /// sky's: bilinear across columns, linear between planes.
    pub fn ratio(&self, q: DVec3) -> Vec3 {
        let fi = ((q.x - self.x0) / self.cell - 0.5).clamp(0.0, (self.nx - 1) as f64);
        let fj = ((q.y - self.y0) / self.cell - 0.5).clamp(0.0, (self.ny - 1) as f64);
        let fk = ((self.z_top - q.z) / LAYER).clamp(0.0, self.nz as f64);
        let (i0, j0, k0) = (fi as usize, fj as usize, fk as usize);
        let (i1, j1, k1) = ((i0 + 1).min(self.nx - 1), (j0 + 1).min(self.ny - 1), (k0 + 1).min(self.nz));
        let (tx, ty, tz) = ((fi - i0 as f64) as f32, (fj - j0 as f64) as f32, (fk - k0 as f64) as f32);
        let at = |i: usize, j: usize| {
            let c = j * self.nx + i;
            self.plane(c, k0).lerp(self.plane(c, k1), tz)
        };
        let l = at(i0, j0).lerp(at(i1, j0), tx).lerp(at(i0, j1).lerp(at(i1, j1), tx), ty);
        l / self.sky.max(Vec3::splat(1e-6))
    }

    /// Light planes stored (memory is 12 bytes each).
    pub fn stored_planes(&self) -> usize {
        self.light.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(nx: usize, ny: usize, nz: usize) -> GridSpec {
        GridSpec { x0: 0.0, y0: 0.0, cell: 2.0, nx, ny, z_top: nz as f64 * LAYER, nz }
    }

    /// A roof 14 m up over x, y in 10..20 (its walls let diffused light
    /// through), two layers of glowing leaves 8 to 10 m up over x in
    /// 24..30, ground at 0.5 m.
    fn scene(x: f64, y: f64) -> Vec<ColumnHit> {
        let mut hits = Vec::new();
        if (10.0..20.0).contains(&x) && (10.0..20.0).contains(&y) {
            hits.push(ColumnHit::Surface { z: 14.0, emission: Vec3::ZERO });
        }
        if (24.0..30.0).contains(&x) && (4.0..30.0).contains(&y) {
            hits.push(ColumnHit::Surface { z: 9.5, emission: Vec3::new(0.02, 0.05, 0.01) });
            hits.push(ColumnHit::Surface { z: 8.2, emission: Vec3::new(0.01, 0.02, 0.0) });
        }
        hits.push(ColumnHit::Ground { z: 0.5 });
        hits
    }

    #[test]
    fn the_sweep_neither_creates_nor_destroys_radiant_energy() {
        let v = Voxels::rasterize(spec(20, 18, 16), scene);
        let sky = Vec3::new(0.3, 0.4, 0.6);
        let (_, b) = sweep(&v, sky);
        assert!(b.absorbed.min_element() > 0.0 && b.emitted.min_element() > 0.0);
        let into = b.from_sky + b.emitted;
        let out = b.absorbed + b.out_bottom;
        let err = ((into - out) / into).abs().max_element();
        assert!(err < 1e-5, "in {into} out {out}: relative error {err}");
        // With nothing in the way, all of it reaches the bottom.
        let empty = Voxels::rasterize(spec(7, 5, 9), |_, _| vec![]);
        let (planes, b) = sweep(&empty, sky);
        assert!(((b.out_bottom - b.from_sky) / b.from_sky).abs().max_element() < 1e-6);
        assert!(planes.iter().all(|l| (*l - sky).abs().max_element() < 1e-5));
    }

    #[test]
    fn light_under_a_roof_is_dim_and_under_glowing_leaves_tinted() {
        let v = Voxels::rasterize(spec(20, 18, 16), scene);
        let sky = Vec3::new(0.3, 0.4, 0.6);
        let g = SkyLightGrid::build(&v, sky, 1);
        let open = g.ratio(DVec3::new(3.0, 33.0, 1.0));
        assert!((open - Vec3::ONE).abs().max_element() < 0.02, "open ground {open}");
        let under_roof = g.ratio(DVec3::new(15.0, 15.0, 13.0));
        assert!(under_roof.max_element() < 0.2, "just under the roof {under_roof}");
        // At the foot of a wall about half the sky shows.
        let beside = g.ratio(DVec3::new(20.5, 15.0, 1.0));
        assert!(beside.max_element() < 0.7 && beside.min_element() > 0.3, "beside the building {beside}");
        let above = g.ratio(DVec3::new(15.0, 15.0, 15.0));
        assert!((above - Vec3::ONE).abs().max_element() < 0.01, "on the roof {above}");
        let under = g.ratio(DVec3::new(27.0, 18.0, 1.0));
        assert!(under.max_element() < 0.9, "under the leaves {under}");
        assert!(under.y > under.z, "the leaves' green bounce tints it: {under}");
        assert!(g.stored_planes() < 20 * 18 * 17, "open columns store nothing");
    }
}
