//! The scene builder: turns a [`SceneSource`] (elevation and map features)
//! into a renderable [`Scene`]: terrain tiles, a node per building with a
//! child node per wall and one for the roof, and the classified ground the
//! shader reads its albedo from.

use super::ground::GroundMap;
use super::source::{Building, RoofShape, SceneSource};
use super::trees::Prototypes;
use super::{HeightField, NodeKind, Scene, SceneObject, TileGrid};
use crate::camera::Pose;
use crate::geometry::{Aabb, Material, Mesh};
use crate::sky::{SkyConditions, SunError};
use glam::{DVec2, DVec3, Vec3};

/// How far building walls sink below the lowest ground they stand on, by
/// default, so no gap shows on slopes.
pub const FOUNDATION_DEPTH: f64 = 1.5;

#[derive(Clone, Debug)]
pub struct BuildParams {
    /// Prototype variants per tree species.
    pub tree_variants: usize,
    /// Height-grid cells along each side of a terrain tile.
    pub cells_per_tile: usize,
    /// How far building walls sink below the lowest ground they stand on,
    /// so no gap shows on slopes.
    pub foundation_depth: f64,
    /// When the sky is seen (the sun's place in it follows from the
    /// source's latitude and longitude) and how hazy it is.
    pub sky: SkyConditions,
    pub start: Option<Pose>,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams { tree_variants: 6, cells_per_tile: 32, foundation_depth: FOUNDATION_DEPTH, sky: SkyConditions::default(), start: None }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BuildError {
    #[error("elevation grid is {nx}x{ny}; it needs at least 2x2 samples")]
    TooSmall { nx: usize, ny: usize },
    #[error("elevation grid holds {got} heights, but {nx}x{ny} needs {want}")]
    HeightCount { got: usize, want: usize, nx: usize, ny: usize },
    #[error("elevation spacing {0} m is not a positive number")]
    Spacing(f64),
    #[error("elevation grid from ({x}, {y}) spanning {span} m reaches beyond {MAX_EXTENT_M} m of the scene origin")]
    Extent { x: f64, y: f64, span: f64 },
    #[error("elevation sample {index} is {value}, not a finite height")]
    Height { index: usize, value: f32 },
    #[error("building \"{name}\": {reason}")]
    Building { name: String, reason: String },
    #[error("the sun: {0}")]
    Sun(#[from] SunError),
}

/// How far from the scene origin terrain may reach, metres (1000 km:
/// scenes are relative to an origin in their own projected system, and a
/// projection is good over a few hundred kilometres at most).
pub const MAX_EXTENT_M: f64 = 1e6;

/// Builds the scene. Buildings that lie outside the terrain are an error
/// naming the building; the input is never modified.
pub fn from_source(src: &SceneSource, params: &BuildParams) -> Result<Scene, BuildError> {
    let e = &src.elevation;
    if e.nx < 2 || e.ny < 2 {
        return Err(BuildError::TooSmall { nx: e.nx, ny: e.ny });
    }
    if e.heights.len() != e.nx * e.ny {
        return Err(BuildError::HeightCount { got: e.heights.len(), want: e.nx * e.ny, nx: e.nx, ny: e.ny });
    }
    if !(e.spacing > 0.0 && e.spacing.is_finite()) {
        return Err(BuildError::Spacing(e.spacing));
    }
    let span = e.spacing * (e.nx.max(e.ny) - 1) as f64;
    if !(e.min.x.abs() <= MAX_EXTENT_M && e.min.y.abs() <= MAX_EXTENT_M && span <= MAX_EXTENT_M) {
        return Err(BuildError::Extent { x: e.min.x, y: e.min.y, span });
    }
    if let Some((index, &value)) = e.heights.iter().enumerate().find(|(_, h)| !h.is_finite()) {
        return Err(BuildError::Height { index, value });
    }
    let terrain = HeightField { min_x: e.min.x, min_y: e.min.y, spacing: e.spacing, nx: e.nx, ny: e.ny, heights: e.heights.clone() };
    let c = params.cells_per_tile.max(1);
    let (cells_x, cells_y) = (e.nx - 1, e.ny - 1);
    let tiles = TileGrid {
        min_x: e.min.x,
        min_y: e.min.y,
        tile_size: c as f64 * e.spacing,
        nx: cells_x.div_ceil(c) as u32,
        ny: cells_y.div_ceil(c) as u32,
    };
    let mut objects = Vec::new();
    for ty in 0..tiles.ny as usize {
        for tx in 0..tiles.nx as usize {
            let (i0, j0) = (tx * c, ty * c);
            let mesh = tile_mesh(&terrain, i0, j0, c.min(cells_x - i0), c.min(cells_y - j0));
            let id = objects.len() as u32;
            objects.push(SceneObject::leaf(
                id,
                format!("terrain tile {tx},{ty}"),
                NodeKind::Tile,
                (ty * tiles.nx as usize + tx) as u32,
                0,
                mesh,
            ));
        }
    }
    let mut cut: Vec<u32> = (0..objects.len() as u32).collect();
    for b in &src.buildings {
        let id = add_building(&mut objects, &terrain, &tiles, b, params.foundation_depth)?;
        cut.push(id);
    }
    let prototypes = Prototypes::generate(params.tree_variants.max(1));
    let mut trees_on: Vec<Vec<u32>> = vec![Vec::new(); (tiles.nx * tiles.ny) as usize];
    for (k, t) in src.trees.iter().enumerate() {
        let Some(tile) = tiles.tile_at(t.position.x, t.position.y) else { continue };
        if !(t.height > 0.0 && t.height.is_finite()) {
            continue;
        }
        let placement = prototypes.place(t, terrain.sample(t.position.x, t.position.y));
        let b = placement.bounds(&prototypes.models[placement.prototype]);
        let mut touched = Vec::new();
        for (x, y) in [(b.min.x, b.min.y), (b.max.x, b.min.y), (b.min.x, b.max.y), (b.max.x, b.max.y)] {
            if let Some(t) = tiles.tile_at(x, y) {
                if !touched.contains(&t) {
                    touched.push(t);
                }
            }
        }
        let id = objects.len() as u32;
        let mut o = SceneObject::leaf(id, format!("tree {}", k + 1), NodeKind::Tree, tile, 1, Mesh::default());
        o.bounds = b;
        o.tiles = touched;
        o.instance = Some(placement);
        objects.push(o);
        trees_on[tile as usize].push(id);
    }
    // Each tile's trees under one grove node: the director shows the grove
    // from afar and its trees up close.
    for (tile, members) in trees_on.into_iter().enumerate() {
        if members.is_empty() {
            continue;
        }
        let id = objects.len() as u32;
        let mut g = SceneObject::group(id, format!("grove on tile {tile}"), NodeKind::Grove, tile as u32, 1);
        let mut b = Aabb::EMPTY;
        let mut touched: Vec<u32> = Vec::new();
        for m in &members {
            let o = &mut objects[*m as usize];
            o.parent = Some(id);
            b.grow(o.bounds.min);
            b.grow(o.bounds.max);
            for t in &o.tiles {
                if !touched.contains(t) {
                    touched.push(*t);
                }
            }
        }
        g.bounds = b;
        g.tiles = touched;
        g.children = members;
        objects.push(g);
        cut.push(id);
    }
    let roots = super::blocks::add_blocks(&mut objects, &tiles, &cut);
    let mut bounds = Aabb::EMPTY;
    for o in &objects {
        bounds.grow(o.bounds.min);
        bounds.grow(o.bounds.max);
    }
    let ground = GroundMap::new(src, &bounds);
    // The sun and sky of the source's place, seen from its origin.
    let (sun, sky) = params.sky.build(src.latitude_deg, src.longitude_deg, src.origin.z)?;
    let start = params.start.unwrap_or_else(|| default_start(&src.buildings, &terrain, &bounds));
    Ok(Scene {
        id: src.name.to_lowercase().replace(' ', "-"),
        name: src.name.clone(),
        origin: src.origin,
        bounds,
        terrain,
        tiles,
        objects,
        cut,
        roots,
        ground,
        orthophoto: src.orthophoto.clone(),
        trees: std::sync::Arc::new(prototypes),
        sun: sun.direction(),
        sky: std::sync::Arc::new(sky),
        start,
        terrain_tree: Default::default(),
    })
}

/// Eye height of the default start view over the ground.
pub const START_EYE_HEIGHT_M: f64 = 1.7;
/// How far the default start view keeps from every building's walls.
pub const START_CLEARANCE_M: f64 = 3.0;

/// The default start view: at eye height on open ground nearest the
/// middle of the scene ([`open_ground`]), level, looking at the middle
/// (east where it stands there).
fn default_start(buildings: &[Building], terrain: &HeightField, bounds: &Aabb) -> Pose {
    let middle = DVec2::new(0.5 * (bounds.min.x + bounds.max.x), 0.5 * (bounds.min.y + bounds.max.y));
    let at = open_ground(buildings, terrain, middle).unwrap_or(middle);
    let look = middle - at;
    let yaw_deg = if look.length() > 1e-6 { look.y.atan2(look.x).to_degrees() } else { 90.0 };
    Pose { eye: DVec3::new(at.x, at.y, terrain.sample(at.x, at.y) + START_EYE_HEIGHT_M), yaw_deg, pitch_deg: 0.0 }
}

/// How far from the middle the default start view is looked for.
pub const START_SEARCH_M: f64 = 250.0;

/// The point nearest `from` on the terrain, within [`START_SEARCH_M`],
/// that lies outside every building's footprint by at least
/// [`START_CLEARANCE_M`]: rings 1 m apart are walked outwards, each
/// counter-clockwise from east in steps of about 1 m, so the answer
/// depends on the scene alone. `None` where no such point exists.
fn open_ground(buildings: &[Building], terrain: &HeightField, from: DVec2) -> Option<DVec2> {
    let lo = DVec2::new(terrain.min_x, terrain.min_y);
    let hi = lo + DVec2::new((terrain.nx - 1) as f64, (terrain.ny - 1) as f64) * terrain.spacing;
    let reach = START_SEARCH_M.min((hi - lo).length()).ceil();
    // Only the buildings near enough to the search disc to matter, with
    // their boxes grown by the clearance.
    let near: Vec<(&Building, DVec2, DVec2)> = buildings
        .iter()
        .map(|b| {
            let (l, h) = b.footprint.iter().fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(l, h), p| (l.min(*p), h.max(*p)));
            (b, l - START_CLEARANCE_M, h + START_CLEARANCE_M)
        })
        .filter(|(_, l, h)| l.cmple(from + reach).all() && h.cmpge(from - reach).all())
        .collect();
    let clear = |p: DVec2| {
        p.cmpge(lo).all()
            && p.cmple(hi).all()
            && near.iter().all(|(b, l, h)| {
                !(p.cmpge(*l).all() && p.cmple(*h).all())
                    || (!super::ground::inside(&b.footprint, p) && ring_distance(&b.footprint, p) >= START_CLEARANCE_M)
            })
    };
    let reach = reach as usize;
    (0..=reach).find_map(|r| {
        let steps = ((std::f64::consts::TAU * r as f64).ceil() as usize).max(1);
        (0..steps).map(|k| from + DVec2::from_angle(std::f64::consts::TAU * k as f64 / steps as f64) * r as f64).find(|&p| clear(p))
    })
}

/// Distance from `p` to the nearest edge of the closed ring `ring`.
fn ring_distance(ring: &[DVec2], p: DVec2) -> f64 {
    (0..ring.len())
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
            let t = ((p - a).dot(b - a) / (b - a).length_squared().max(1e-12)).clamp(0.0, 1.0);
            p.distance(a + (b - a) * t)
        })
        .fold(f64::INFINITY, f64::min)
}

/// A terrain tile at full resolution: the grid cells it covers, each split
/// along its flatter fold ([`HeightField::folds_sw_ne`]).
fn tile_mesh(h: &HeightField, i0: usize, j0: usize, cells_x: usize, cells_y: usize) -> Mesh {
    let mut m = Mesh::default();
    let side = cells_x + 1;
    for j in 0..=cells_y {
        for i in 0..=cells_x {
            let (gi, gj) = (i0 + i, j0 + j);
            let x = h.min_x + gi as f64 * h.spacing;
            let y = h.min_y + gj as f64 * h.spacing;
            m.vertices.push(Vec3::new(x as f32, y as f32, h.at(gi, gj)));
        }
    }
    for j in 0..cells_y {
        for i in 0..cells_x {
            let v = |di: usize, dj: usize| ((j + dj) * side + i + di) as u32;
            let (a, b, c, d) = (v(0, 0), v(1, 0), v(1, 1), v(0, 1));
            if h.folds_sw_ne(i0 + i, j0 + j) {
                m.push_triangle([a, b, c], Material::Terrain);
                m.push_triangle([a, c, d], Material::Terrain);
            } else {
                m.push_triangle([a, b, d], Material::Terrain);
                m.push_triangle([b, c, d], Material::Terrain);
            }
        }
    }
    m
}

fn signed_area(p: &[DVec2]) -> f64 {
    (0..p.len()).map(|i| p[i].perp_dot(p[(i + 1) % p.len()])).sum::<f64>() * 0.5
}

/// A ring without repeated or closing points.
fn clean_ring(ring: &[DVec2]) -> Vec<DVec2> {
    let mut r = ring.to_vec();
    r.dedup_by(|a, b| a.distance(*b) < 1e-3);
    if r.len() > 2 && r[0].distance(r[r.len() - 1]) < 1e-3 {
        r.pop();
    }
    r
}

/// Whether a building can be built wherever the terrain holds it: its
/// footprint, courtyards, height and roof are checked as the builder
/// checks them. The importer leaves out buildings this refuses.
pub fn check_building(b: &Building) -> Result<(), BuildError> {
    let (fp, holes) = outline(b)?;
    roof_mesh(&fp, &holes, b.height, b.roof).map_err(|reason| BuildError::Building { name: b.name.clone(), reason })?;
    Ok(())
}

/// A building's footprint (counter-clockwise) and courtyards (clockwise),
/// cleaned of repeated corners, or why they cannot be built.
fn outline(b: &Building) -> Result<(Vec<DVec2>, Vec<Vec<DVec2>>), BuildError> {
    let err = |reason: String| BuildError::Building { name: b.name.clone(), reason };
    let mut fp = clean_ring(&b.footprint);
    if fp.len() < 3 {
        return Err(err(format!("footprint has {} distinct corners; it needs at least 3", fp.len())));
    }
    if fp.iter().any(|p| !p.is_finite()) {
        return Err(err("footprint has a corner that is not a finite number".into()));
    }
    if !(b.height > 0.0 && b.height.is_finite()) {
        return Err(err(format!("height {} m is not a positive number", b.height)));
    }
    if !(b.min_height >= 0.0 && b.min_height < b.height) {
        return Err(err(format!("min_height {} m is not between 0 and its height {} m", b.min_height, b.height)));
    }
    let area = signed_area(&fp);
    if area.abs() < 1.0 {
        return Err(err(format!("footprint area {:.2} m² is too small", area.abs())));
    }
    if area < 0.0 {
        fp.reverse();
    }
    let mut holes = Vec::with_capacity(b.holes.len());
    for (k, h) in b.holes.iter().enumerate() {
        let mut h = clean_ring(h);
        if h.len() < 3 || h.iter().any(|p| !p.is_finite()) || signed_area(&h).abs() < 1e-6 {
            return Err(err(format!("courtyard {} is not a ring of 3 or more finite corners", k + 1)));
        }
        // Clockwise, so every wall runs with the building on its left.
        if signed_area(&h) > 0.0 {
            h.reverse();
        }
        holes.push(h);
    }
    Ok((fp, holes))
}

/// Adds a building group node and its wall and roof nodes; returns the
/// group's id.
fn add_building(
    objects: &mut Vec<SceneObject>,
    terrain: &HeightField,
    tiles: &TileGrid,
    b: &Building,
    foundation: f64,
) -> Result<u32, BuildError> {
    let err = |reason: String| BuildError::Building { name: b.name.clone(), reason };
    let (fp, holes) = outline(b)?;
    // Ground under the footprint: corners and a grid over its box.
    let (mut lo_xy, mut hi_xy) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for p in &fp {
        lo_xy = lo_xy.min(*p);
        hi_xy = hi_xy.max(*p);
    }
    let mut touched: Vec<u32> = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=8 {
        for l in 0..=8 {
            let (x, y) = (lo_xy.x + (hi_xy.x - lo_xy.x) * k as f64 / 8.0, lo_xy.y + (hi_xy.y - lo_xy.y) * l as f64 / 8.0);
            let Some(t) = tiles.tile_at(x, y) else {
                return Err(err(format!("corner ({x:.1}, {y:.1}) lies outside the terrain")));
            };
            if !touched.contains(&t) {
                touched.push(t);
            }
            let z = terrain.sample(x, y);
            lo = lo.min(z);
            hi = hi.max(z);
        }
    }
    let centroid = fp.iter().copied().sum::<DVec2>() / fp.len() as f64;
    let tile = tiles.tile_at(centroid.x, centroid.y).unwrap_or(touched[0]);
    // A part floating over the ground (min_height) has its walls' foot
    // there and a floor under it; one standing on the ground goes down
    // into its foundation.
    let floating = b.min_height > 0.0;
    let (base, top) = (if floating { lo + b.min_height } else { lo - foundation }, lo + b.height.max(hi - lo + 2.0));
    let group = objects.len() as u32;
    objects.push(SceneObject::group(group, b.name.clone(), NodeKind::Building, tile, 1));
    objects[group as usize].tiles = touched.clone();
    let mut children = Vec::new();
    let edges = std::iter::once(&fp).chain(&holes).flat_map(|r| (0..r.len()).map(move |i| (r[i], r[(i + 1) % r.len()])));
    for (i, (p, q)) in edges.enumerate() {
        let v = |p: DVec2, z: f64| Vec3::new(p.x as f32, p.y as f32, z as f32);
        let mut m = Mesh::default();
        m.push_quad([v(p, base), v(q, base), v(q, top), v(p, top)], Material::Brick);
        let id = objects.len() as u32;
        let mut wall = SceneObject::leaf(id, format!("{} wall {}", b.name, i + 1), NodeKind::Wall, tile, 1, m);
        wall.parent = Some(group);
        wall.tiles = touched.clone();
        objects.push(wall);
        children.push(id);
    }
    let mut roof = roof_mesh(&fp, &holes, top, b.roof).map_err(err)?;
    if floating {
        let floor = roof_mesh(&fp, &holes, base, RoofShape::Flat).map_err(err)?;
        let at = roof.vertices.len() as u32;
        roof.vertices.extend(floor.vertices);
        for (t, m) in floor.triangles.iter().zip(floor.materials) {
            roof.push_triangle(t.map(|i| i + at), m);
        }
    }
    let id = objects.len() as u32;
    let mut r = SceneObject::leaf(id, format!("{} roof", b.name), NodeKind::Roof, tile, 1, roof);
    r.parent = Some(group);
    r.tiles = touched;
    objects.push(r);
    children.push(id);
    let mut bounds = Aabb::EMPTY;
    for c in &children {
        let cb = objects[*c as usize].bounds;
        bounds.grow(cb.min);
        bounds.grow(cb.max);
    }
    let g = &mut objects[group as usize];
    g.children = children;
    g.bounds = bounds;
    Ok(group)
}

/// A flat roof (the footprint less its courtyards, triangulated by ear
/// clipping) or, for footprints close to rectangles without courtyards, a
/// hipped one rising a sixth of the shorter side (at most 6 m).
fn roof_mesh(fp: &[DVec2], holes: &[Vec<DVec2>], top: f64, shape: RoofShape) -> Result<Mesh, String> {
    let v = |p: DVec2, z: f64| Vec3::new(p.x as f32, p.y as f32, z as f32);
    let mut m = Mesh::default();
    if shape == RoofShape::Hipped && fp.len() == 4 && holes.is_empty() {
        let (a, b, c, d) = (fp[0], fp[1], fp[2], fp[3]);
        let right = |u: DVec2, w: DVec2| u.normalize().dot(w.normalize()).abs() < 0.05;
        if right(b - a, c - b) && right(c - b, d - c) {
            // Ridge along the longer side.
            let (a, b, c, d) = if a.distance(b) >= b.distance(c) { (a, b, c, d) } else { (b, c, d, a) };
            let short = b.distance(c);
            let inset = 0.5 * short;
            let dir = (b - a).normalize();
            let mid_ad = 0.5 * (a + d);
            let mid_bc = 0.5 * (b + c);
            let r0 = mid_ad + dir * inset;
            let r1 = mid_bc - dir * inset;
            let ridge = top + (short / 6.0).min(6.0);
            let base = m.vertices.len() as u32;
            m.vertices.extend([v(a, top), v(b, top), v(c, top), v(d, top), v(r0, ridge), v(r1, ridge)]);
            let (ia, ib, ic, id, i0, i1) = (base, base + 1, base + 2, base + 3, base + 4, base + 5);
            for t in [[ia, ib, i1], [ia, i1, i0], [ic, id, i0], [ic, i0, i1], [ib, ic, i1], [id, ia, i0]] {
                m.push_triangle(t, Material::Roof);
            }
            return Ok(m);
        }
    }
    let ring_points: Vec<DVec2> = fp.iter().chain(holes.iter().flatten()).copied().collect();
    let flat: Vec<f64> = ring_points.iter().flat_map(|p| [p.x, p.y]).collect();
    let starts: Vec<usize> = holes.iter().scan(fp.len(), |at, h| Some(std::mem::replace(at, *at + h.len()))).collect();
    let tris = earcutr::earcut(&flat, &starts, 2).map_err(|e| format!("footprint cannot be triangulated: {e:?}"))?;
    if tris.is_empty() {
        return Err("footprint cannot be triangulated (self-intersecting?)".into());
    }
    let base = m.vertices.len() as u32;
    m.vertices.extend(ring_points.iter().map(|p| v(*p, top)));
    for t in tris.chunks_exact(3) {
        m.push_triangle([base + t[0] as u32, base + t[1] as u32, base + t[2] as u32], Material::Roof);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::source::{Elevation, GroundArea, GroundClass};

    fn flat_source(buildings: Vec<Building>) -> SceneSource {
        SceneSource {
            name: "Test".into(),
            origin: DVec3::new(500_000.0, 4_400_000.0, 200.0),
            epsg: 32616,
            latitude_deg: 40.0,
            longitude_deg: -88.0,
            elevation: Elevation { min: DVec2::new(-100.0, -100.0), spacing: 5.0, nx: 41, ny: 41, heights: vec![1.0; 41 * 41] },
            buildings,
            trees: vec![],
            ground: vec![GroundArea {
                class: GroundClass::Road,
                polygon: vec![DVec2::new(-10.0, -100.0), DVec2::new(10.0, -100.0), DVec2::new(10.0, 100.0), DVec2::new(-10.0, 100.0)],
                holes: vec![],
            }],
            ways: vec![],
            orthophoto: None,
        }
    }

    fn rect(name: &str, x0: f64, y0: f64, x1: f64, y1: f64, roof: RoofShape) -> Building {
        Building {
            name: name.into(),
            footprint: vec![DVec2::new(x0, y0), DVec2::new(x1, y0), DVec2::new(x1, y1), DVec2::new(x0, y1)],
            holes: vec![],
            height: 12.0,
            min_height: 0.0,
            roof,
        }
    }

    #[test]
    fn a_building_becomes_a_group_of_walls_and_a_roof() {
        let s = from_source(
            &flat_source(vec![rect("Hall", 20.0, 20.0, 50.0, 35.0, RoofShape::Hipped)]),
            &BuildParams { cells_per_tile: 16, ..Default::default() },
        )
        .unwrap();
        // 40 cells / 16 per tile: 3 x 3 tiles, the last ones partial.
        assert_eq!((s.tiles.nx, s.tiles.ny), (3, 3));
        let group = s.objects.iter().find(|o| o.kind == NodeKind::Building).unwrap();
        assert_eq!(group.children.len(), 5);
        assert!(group.mesh.triangles.is_empty());
        let walls = group.children.iter().filter(|c| s.objects[**c as usize].kind == NodeKind::Wall).count();
        assert_eq!(walls, 4);
        for c in &group.children {
            let child = &s.objects[*c as usize];
            assert_eq!(child.parent, Some(group.id));
            assert!(group.bounds.contains(child.bounds.min) && group.bounds.contains(child.bounds.max));
        }
        // The cut holds the tiles and the building, not its parts; blocks
        // hold the cut.
        assert!(s.cut.contains(&group.id));
        assert!(s.cut.iter().all(|c| s.objects[*c as usize].parent.is_some_and(|p| s.objects[p as usize].kind == NodeKind::Block)));
        // Walls sink below the ground; the hipped roof rises above the eaves.
        assert!(group.bounds.min.z < 1.0 && group.bounds.max.z > 13.0 + 2.0);
        assert_eq!(s.origin, DVec3::new(500_000.0, 4_400_000.0, 200.0));
    }

    /// A building over the middle of the scene moves the default start
    /// view to the nearest open ground, the same every time, looking back
    /// at the middle.
    #[test]
    fn the_default_start_view_stands_on_open_ground() {
        let hall = rect("Hall", -20.0, -15.0, 25.0, 30.0, RoofShape::Flat);
        let shed = rect("Shed", -40.0, -30.0, -24.0, -10.0, RoofShape::Flat);
        let src = flat_source(vec![hall.clone(), shed.clone()]);
        let start = from_source(&src, &BuildParams::default()).unwrap().start;
        let eye = start.eye.truncate();
        for b in [&hall, &shed] {
            assert!(!super::super::ground::inside(&b.footprint, eye), "{eye} is inside {}", b.name);
            assert!(ring_distance(&b.footprint, eye) >= START_CLEARANCE_M - 1e-9, "{eye} is too close to {}", b.name);
        }
        assert!(eye.length() < 20.0 + START_CLEARANCE_M + 1.5, "{eye} is not the nearest open ground");
        assert!((start.eye.z - (1.0 + START_EYE_HEIGHT_M)).abs() < 1e-6);
        let to_middle = -eye.normalize();
        let yaw = start.yaw_deg.to_radians();
        assert!(DVec2::new(yaw.cos(), yaw.sin()).dot(to_middle) > 0.999, "yaw {} does not look at the middle", start.yaw_deg);
        assert_eq!(from_source(&src, &BuildParams::default()).unwrap().start, start);
        // With nothing in the way it stays in the middle, looking east; so
        // it does where nothing is open (one roof over all the terrain).
        let open = from_source(&flat_source(vec![]), &BuildParams::default()).unwrap().start;
        assert_eq!((open.eye.truncate(), open.yaw_deg), (DVec2::ZERO, 90.0));
        let covered = flat_source(vec![rect("Dome", -99.0, -99.0, 99.0, 99.0, RoofShape::Flat)]);
        let under = from_source(&covered, &BuildParams::default()).unwrap().start;
        assert_eq!((under.eye.truncate(), under.yaw_deg), (DVec2::ZERO, 90.0));
    }

    #[test]
    fn a_building_the_builder_refuses_is_refused_by_its_check() {
        check_building(&rect("Hall", 0.0, 0.0, 10.0, 10.0, RoofShape::Hipped)).unwrap();
        let tiny = rect("Kiosk", 0.0, 0.0, 0.5, 0.5, RoofShape::Flat);
        let e = check_building(&tiny).unwrap_err().to_string();
        assert!(e.contains("Kiosk") && e.contains("too small"), "{e}");
        let flat = Building { height: 0.0, ..rect("Slab", 0.0, 0.0, 10.0, 10.0, RoofShape::Flat) };
        assert!(check_building(&flat).unwrap_err().to_string().contains("not a positive number"));
    }

    #[test]
    fn partial_tiles_cover_the_whole_grid() {
        let s = from_source(&flat_source(vec![]), &BuildParams { cells_per_tile: 16, ..Default::default() }).unwrap();
        let cells: usize = s.objects.iter().filter(|o| o.kind == NodeKind::Tile).map(|o| o.mesh.triangles.len() / 2).sum();
        assert_eq!(cells, 40 * 40);
    }

    #[test]
    fn a_building_across_tiles_lists_every_tile_it_stands_on() {
        let s = from_source(
            &flat_source(vec![rect("Long", -30.0, 10.0, 30.0, 30.0, RoofShape::Flat)]),
            &BuildParams { cells_per_tile: 16, ..Default::default() },
        )
        .unwrap();
        let g = s.objects.iter().find(|o| o.kind == NodeKind::Building).unwrap();
        assert!(g.tiles.len() >= 2, "{:?}", g.tiles);
        assert!(g.draw_order().tiles.len() >= 2);
    }

    #[test]
    fn bad_buildings_are_named_in_the_error() {
        let bad = |b: Building| from_source(&flat_source(vec![b]), &BuildParams::default()).unwrap_err().to_string();
        let mut b = rect("Tiny", 0.0, 0.0, 0.5, 0.5, RoofShape::Flat);
        assert!(bad(b.clone()).contains("\"Tiny\""));
        b = rect("Outside", 500.0, 500.0, 520.0, 520.0, RoofShape::Flat);
        assert!(bad(b).contains("outside the terrain"));
        b = rect("Flat", 0.0, 0.0, 20.0, 20.0, RoofShape::Flat);
        b.height = f64::NAN;
        assert!(bad(b).contains("height"));
        b = rect("Line", 0.0, 0.0, 20.0, 20.0, RoofShape::Flat);
        b.footprint.truncate(2);
        assert!(bad(b).contains("corners"));
    }

    #[test]
    fn a_part_floats_from_its_min_height_to_its_height_with_a_floor() {
        let mut part = rect("Bridge", 20.0, 20.0, 40.0, 30.0, RoofShape::Flat);
        (part.min_height, part.height) = (6.0, 15.0);
        let s = from_source(&flat_source(vec![part.clone()]), &BuildParams::default()).unwrap();
        let named = |suffix: &'static str| s.objects.iter().filter(move |o| o.name.starts_with("Bridge") && o.name.contains(suffix));
        // The ground is 1 m above the origin everywhere.
        for w in named("wall") {
            assert_eq!((w.bounds.min.z, w.bounds.max.z), (7.0, 16.0), "{}: from min_height to height", w.name);
        }
        let roof = named("roof").next().unwrap();
        assert_eq!((roof.bounds.min.z, roof.bounds.max.z), (7.0, 16.0), "the roof and the floor under the part");
        part.min_height = 15.0;
        let e = from_source(&flat_source(vec![part]), &BuildParams::default()).unwrap_err().to_string();
        assert!(e.contains("\"Bridge\"") && e.contains("min_height 15"), "{e}");
    }

    #[test]
    fn bad_elevation_is_refused_with_the_reason() {
        let mut src = flat_source(vec![]);
        src.elevation.heights[7] = f32::NAN;
        let e = from_source(&src, &BuildParams::default()).unwrap_err();
        assert!(matches!(e, BuildError::Height { index: 7, .. }), "{e}");
        let mut src = flat_source(vec![]);
        src.elevation.heights.pop();
        assert!(matches!(from_source(&src, &BuildParams::default()), Err(BuildError::HeightCount { .. })));
        let mut src = flat_source(vec![]);
        src.elevation.spacing = 0.0;
        assert_eq!(from_source(&src, &BuildParams::default()).unwrap_err(), BuildError::Spacing(0.0));
    }

    #[test]
    fn a_courtyard_gets_walls_and_no_roof() {
        let mut b = rect("Court", 20.0, 20.0, 60.0, 50.0, RoofShape::Hipped);
        // Either winding: the builder orders it.
        b.holes = vec![vec![DVec2::new(30.0, 30.0), DVec2::new(30.0, 40.0), DVec2::new(45.0, 40.0), DVec2::new(45.0, 30.0)]];
        let s = from_source(&flat_source(vec![b]), &BuildParams::default()).unwrap();
        let group = s.objects.iter().find(|o| o.kind == NodeKind::Building).unwrap();
        let walls: Vec<_> = group.children.iter().map(|c| &s.objects[*c as usize]).filter(|o| o.kind == NodeKind::Wall).collect();
        assert_eq!(walls.len(), 8, "four outside, four round the courtyard");
        let roof = s.objects.iter().find(|o| o.kind == NodeKind::Roof).unwrap();
        let area: f32 = roof
            .mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| roof.mesh.vertices[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        assert!((area - (1200.0 - 150.0)).abs() < 0.1, "roof area {area}");
        assert_eq!(s.ground.class_at(25.0, 25.0), crate::scene::source::GroundClass::Footprint);
        assert_eq!(s.ground.class_at(40.0, 35.0), crate::scene::source::GroundClass::Grass, "open to the sky");
        let mut bad = rect("Bad", 20.0, 20.0, 60.0, 50.0, RoofShape::Flat);
        bad.holes = vec![vec![DVec2::new(30.0, 30.0), DVec2::new(31.0, 30.0)]];
        assert!(from_source(&flat_source(vec![bad]), &BuildParams::default()).unwrap_err().to_string().contains("courtyard 1"));
    }

    #[test]
    fn an_l_shaped_footprint_gets_a_flat_roof_over_its_whole_area() {
        let l = Building {
            name: "L".into(),
            footprint: [(0.0, 0.0), (30.0, 0.0), (30.0, 10.0), (10.0, 10.0), (10.0, 30.0), (0.0, 30.0)]
                .iter()
                .map(|(x, y)| DVec2::new(*x, *y))
                .collect(),
            holes: vec![],
            height: 9.0,
            min_height: 0.0,
            roof: RoofShape::Hipped,
        };
        let s = from_source(&flat_source(vec![l]), &BuildParams::default()).unwrap();
        let roof = s.objects.iter().find(|o| o.kind == NodeKind::Roof).unwrap();
        let area: f32 = roof
            .mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| roof.mesh.vertices[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        assert!((area - 500.0).abs() < 0.1, "roof area {area}");
    }
}
