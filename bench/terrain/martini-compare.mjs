// Triangle counts of Trompe's terrain quadtree (cluster/core/src/terrain) beside
// @mapbox/martini on the same height grids, at equal maximum vertical error.
// Runs the Rust side (bench/src/bin/terrain_counts.rs), which writes its
// counts and the grids as JSON, then meshes the grids with martini and
// prints one table per grid, and the fig. 6 screen-space counts.
//
//   npm run bench:terrain            (or: node bench/terrain/martini-compare.mjs [counts.json])
import { spawnSync } from 'node:child_process';
import { readFileSync } from 'node:fs';
import Martini from '@mapbox/martini';

function rustCounts() {
  if (process.argv[2]) return JSON.parse(readFileSync(process.argv[2], 'utf8'));
  const run = spawnSync('cargo', ['run', '--release', '--locked', '-q', '-p', 'trompe-bench', '--bin', 'terrain_counts'], {
    encoding: 'utf8',
    maxBuffer: 1 << 28,
    stdio: ['ignore', 'pipe', 'inherit'],
  });
  if (run.status !== 0) throw new Error(`terrain_counts exited with status ${run.status}`);
  return JSON.parse(run.stdout);
}

// Largest vertical distance between a grid sample and the mesh surface over
// it: the same measure the Rust side reports (TerrainTree::max_vertical_error).
function maxVerticalError(heights, size, vertices, triangles) {
  let worst = 0;
  for (let t = 0; t < triangles.length; t += 3) {
    const p = [0, 1, 2].map((k) => [vertices[2 * triangles[t + k]], vertices[2 * triangles[t + k] + 1]]);
    const z = p.map(([x, y]) => heights[y * size + x]);
    const [ux, uy, vx, vy] = [p[1][0] - p[0][0], p[1][1] - p[0][1], p[2][0] - p[0][0], p[2][1] - p[0][1]];
    const det = ux * vy - uy * vx;
    if (det === 0) continue;
    const [du, dv] = [z[1] - z[0], z[2] - z[0]];
    const gx = (du * vy - dv * uy) / det;
    const gy = (dv * ux - du * vx) / det;
    const s = Math.sign(det);
    const inside = (a, b, x, y) => ((b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])) * s >= 0;
    const xs = p.map((q) => q[0]);
    const ys = p.map((q) => q[1]);
    for (let y = Math.min(...ys); y <= Math.max(...ys); y++) {
      for (let x = Math.min(...xs); x <= Math.max(...xs); x++) {
        if (!inside(p[0], p[1], x, y) || !inside(p[1], p[2], x, y) || !inside(p[2], p[0], x, y)) continue;
        const e = Math.abs(heights[y * size + x] - (z[0] + gx * (x - p[0][0]) + gy * (y - p[0][1])));
        if (e > worst) worst = e;
      }
    }
  }
  return worst;
}

function martiniAt(tile, heights, size, maxError) {
  const mesh = tile.getMesh(maxError);
  return { triangles: mesh.triangles.length / 3, measured: maxVerticalError(heights, size, mesh.vertices, mesh.triangles) };
}

// Martini's error is checked at each bintree midpoint against its parent
// edge only, so its meshes can stray further than maxError; this finds the
// largest maxError whose mesh keeps every sample within `bound`.
function martiniWithin(tile, heights, size, bound) {
  let [lo, hi] = [0, bound];
  let best = martiniAt(tile, heights, size, 0);
  for (let k = 0; k < 20; k++) {
    const mid = 0.5 * (lo + hi);
    const m = martiniAt(tile, heights, size, mid);
    if (m.measured <= bound) {
      [lo, best] = [mid, m];
    } else {
      hi = mid;
    }
  }
  return { ...best, maxError: lo };
}

const pad = (s, n) => String(s).padStart(n);
const cell = (r) => `${pad(r.triangles, 7)} (${r.measured.toFixed(3)})`;

const counts = rustCounts();
for (const grid of counts.grids) {
  const size = grid.samples;
  const heights = Float32Array.from(grid.heights);
  const tile = new Martini(size).createTile(heights);
  const tiles = (size - 1) / grid.tile_cells;
  console.log(`\n${grid.name}: ${size}x${size} samples at ${grid.spacing_m} m; triangles (largest vertical error found, m)`);
  console.log(
    `${pad('max error', 9)} | ${pad('ours, quads', 17)} | ${pad('ours, bintree diag', 18)} | ${pad(`ours, ${tiles}x${tiles} tiles`, 18)} | ${pad('martini', 17)} | ${pad('martini within bound', 21)} | ours/martini`,
  );
  for (const row of grid.rows) {
    const e = row.max_error_m;
    const nominal = martiniAt(tile, heights, size, e);
    const within = martiniWithin(tile, heights, size, e);
    const ours = { triangles: row.ours.triangles, measured: row.ours.measured_error_m };
    const bintree = { triangles: row.ours_bintree_diagonals.triangles, measured: row.ours_bintree_diagonals.measured_error_m };
    const tiled = { triangles: row.ours_tiled.triangles, measured: row.ours_tiled.measured_error_m };
    console.log(
      `${pad(`${e} m`, 9)} | ${cell(ours)} | ${pad(cell(bintree), 18)} | ${pad(cell(tiled), 18)} | ${cell(nominal)} | ${pad(cell(within), 21)} | ${pad((ours.triangles / within.triangles).toFixed(2), 12)}`,
    );
  }
}
const s = counts.screen;
console.log(`\nFig. 6: campus from ${s.camera} (${s.width}x${s.height}, ${s.fov_y_deg} deg), screen-space error threshold`);
console.log(`preprocessing the 513x513 grid: ${s.preprocess_s.toFixed(2)} s`);
const full = s.rows.find((r) => r.threshold_px === 0);
console.log(`${pad('threshold', 9)} | ${pad('all tiles', 9)} | ${pad('in view (culled)', 16)} | ${pad('256 tile_mesh, ms', 17)} | time / time at 0 px`);
for (const r of s.rows) {
  const ratio = (r.tile_meshes_s / full.tile_meshes_s).toFixed(3);
  console.log(`${pad(`${r.threshold_px} px`, 9)} | ${pad(r.triangles, 9)} | ${pad(r.triangles_in_view, 16)} | ${pad((1000 * r.tile_meshes_s).toFixed(1), 17)} | ${pad(ratio, 19)}`);
}
