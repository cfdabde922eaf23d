//! From OpenStreetMap tags to scene features: buildings (ways and
//! multipolygon relations with `building=*`), `natural=tree` nodes,
//! `highway=*` ways (polygons of their width, flat-ended where they end
//! free), building parts (Simple 3D Buildings), and grass, park, parking,
//! water and paved pedestrian areas (squares), each projected into the
//! scene's UTM frame relative to its origin.
//!
//! Tag meanings follow the OSM wiki (Key:height, Key:building:levels,
//! Key:highway, Key:width, Simple 3D Buildings, Key:water).

use super::osm::{tag, MemberKind, OsmData, Tags};
use super::{ImportError, Skipped};
use glam::DVec2;
use std::collections::HashMap;
use std::path::Path;
use trompe_core::scene::build::check_building;
use trompe_core::scene::source::{Building, GroundArea, GroundClass, Polygon, RoofShape, Species, Tree, Way, WayEnd};

/// Storey height for `building:levels` (the OSM wiki's rule of thumb).
pub const LEVEL_HEIGHT_M: f64 = 3.0;
/// Wall height of a building with neither `height` nor `building:levels`.
pub const DEFAULT_BUILDING_HEIGHT_M: f64 = 8.0;
pub const DEFAULT_BROADLEAF_HEIGHT_M: f64 = 12.0;
pub const DEFAULT_CONIFER_HEIGHT_M: f64 = 15.0;

#[derive(Debug, Default)]
pub struct Features {
    pub buildings: Vec<Building>,
    pub trees: Vec<Tree>,
    pub ground: Vec<GroundArea>,
    pub ways: Vec<Way>,
    /// What was left out or ignored, by [`reason`].
    pub skipped: Skipped,
}

/// Why features are left out (or tags ignored): the keys of
/// [`Skipped::counts`].
pub mod reason {
    pub const MISSING_NODES: &str = "features with nodes the file does not hold";
    pub const MISSING_WAYS: &str = "relations with member ways the file does not hold";
    pub const OFF_THE_ELEVATION: &str = "features off the elevation model";
    pub const ACROSS_THE_EDGE: &str = "buildings across the elevation model's edge";
    pub const UNBUILDABLE: &str = "buildings whose shape cannot be built";
    pub const NOT_CLOSED: &str = "areas that do not close";
    pub const DEGENERATE: &str = "degenerate rings";
    pub const BAD_TAGS: &str = "tags that are not numbers (ignored)";
}

/// Where a feature is, for error messages.
#[derive(Clone, Copy, Debug)]
enum Id {
    Node(i64),
    Way(i64),
    Relation(i64),
}

impl std::fmt::Display for Id {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Id::Node(i) => write!(f, "node {i}"),
            Id::Way(i) => write!(f, "way {i}"),
            Id::Relation(i) => write!(f, "relation {i}"),
        }
    }
}

/// Road width in metres by `highway` class, and whether it is a footway.
/// Widths are typical carriageway widths (two lanes of about 3.5 m for
/// the larger classes); `width=*` overrides them.
fn highway_class(v: &str) -> Option<(GroundClass, f64)> {
    Some(match v {
        "footway" | "path" | "steps" | "bridleway" => (GroundClass::Sidewalk, 2.0),
        "cycleway" => (GroundClass::Sidewalk, 2.5),
        "pedestrian" => (GroundClass::Sidewalk, 5.0),
        "motorway" | "trunk" => (GroundClass::Road, 14.0),
        "primary" => (GroundClass::Road, 10.0),
        "secondary" => (GroundClass::Road, 9.0),
        "tertiary" => (GroundClass::Road, 8.0),
        "residential" | "unclassified" | "living_street" => (GroundClass::Road, 7.0),
        "motorway_link" | "trunk_link" | "primary_link" | "secondary_link" | "tertiary_link" => (GroundClass::Road, 7.0),
        "service" => (GroundClass::Road, 4.5),
        "track" => (GroundClass::Road, 3.0),
        // proposed, construction, platform, elevator, corridor, raceway,
        // bus_guideway...: nothing to paint on the ground.
        _ => return None,
    })
}

/// A way painted on the ground: `highway=*` of a known class, not an area.
fn is_painted_way(tags: &Tags) -> bool {
    let area = tag(tags, "area") == Some("yes") || area_class(tags).is_some();
    !area && tag(tags, "highway").and_then(highway_class).is_some()
}

/// How many painted ways pass through or end at each node.
fn way_joins(data: &OsmData) -> HashMap<i64, u32> {
    let mut joins = HashMap::new();
    for w in data.ways.values().filter(|w| is_painted_way(&w.tags)) {
        let mut nodes = w.refs.clone();
        nodes.sort_unstable();
        nodes.dedup();
        for n in nodes {
            *joins.entry(n).or_insert(0) += 1;
        }
    }
    joins
}

/// A way's ends: round where it meets another painted way (so that the
/// two cover their corner) or closes on itself, flat where it ends free,
/// so that a short, wide way (steps 64 m wide) is a strip of its length.
fn way_ends(refs: &[i64], joins: &HashMap<i64, u32>) -> [WayEnd; 2] {
    let closed = refs.len() > 2 && refs.first() == refs.last();
    let end = |n: Option<&i64>| match n {
        _ if closed => WayEnd::Round,
        Some(n) if joins.get(n).copied().unwrap_or(0) > 1 => WayEnd::Round,
        _ => WayEnd::Flat,
    };
    [end(refs.first()), end(refs.last())]
}

/// A length tag: metres, with an optional "m", or feet with "ft" or "'".
pub fn parse_length(v: &str) -> Option<f64> {
    let s = v.trim();
    let (num, factor) = if let Some(n) = s.strip_suffix("ft") {
        (n, 0.3048)
    } else if let Some(n) = s.strip_suffix('\'') {
        (n, 0.3048)
    } else if let Some(n) = s.strip_suffix('m') {
        (n, 1.0)
    } else {
        (s, 1.0)
    };
    let x: f64 = num.trim().parse().ok()?;
    (x.is_finite() && x >= 0.0).then_some(x * factor)
}

struct Ctx<'a> {
    path: &'a Path,
    data: &'a OsmData,
    strict: bool,
    skipped: Skipped,
}

impl Ctx<'_> {
    /// A bad tag is an error in strict mode, else skipped and `None`.
    fn length(&mut self, id: Id, tags: &Tags, key: &str) -> Result<Option<f64>, ImportError> {
        let Some(v) = tag(tags, key) else { return Ok(None) };
        match parse_length(v) {
            Some(x) => Ok(Some(x)),
            None if !self.strict => {
                self.skipped.add(reason::BAD_TAGS, format!("{id}: {key}={v:?} is not a length; ignored"));
                Ok(None)
            }
            None => Err(ImportError::BadTag { path: self.path.to_owned(), element: id.to_string(), key: key.into(), value: v.into() }),
        }
    }

    /// Node positions of a way, or the missing node.
    fn way_points(&self, way: i64) -> Result<Vec<(f64, f64)>, i64> {
        let w = &self.data.ways[&way];
        w.refs.iter().map(|r| self.data.nodes.get(r).copied().ok_or(*r)).collect()
    }

    fn missing_node(&mut self, id: Id, way: i64, node: i64) -> Result<(), ImportError> {
        if !self.strict {
            self.skipped
                .add(reason::MISSING_NODES, format!("{id}: way {way} references node {node}, which the file does not hold; skipped"));
            Ok(())
        } else {
            Err(ImportError::MissingNode { path: self.path.to_owned(), way, node })
        }
    }
}

/// Joins way segments end to end into closed rings (an outer boundary of a
/// multipolygon may be split over several ways). Open leftovers are
/// returned as errors by the first way involved.
fn assemble_rings(mut segments: Vec<(i64, Vec<i64>)>) -> (Vec<Vec<i64>>, Vec<i64>) {
    let mut rings = Vec::new();
    let mut open = Vec::new();
    while let Some((id, mut ring)) = segments.pop() {
        loop {
            if ring.len() >= 4 && ring.first() == ring.last() {
                rings.push(ring);
                break;
            }
            let end = *ring.last().unwrap();
            let Some(k) = segments.iter().position(|(_, s)| s.first() == Some(&end) || s.last() == Some(&end)) else {
                open.push(id);
                break;
            };
            let (_, mut s) = segments.swap_remove(k);
            if s.first() != Some(&end) {
                s.reverse();
            }
            ring.extend_from_slice(&s[1..]);
        }
    }
    (rings, open)
}

/// A ring of node positions to a polygon: projected, without the repeated
/// closing point, counter-clockwise. `None` if degenerate.
fn polygon(ring: &[DVec2]) -> Option<Polygon> {
    let mut p: Vec<DVec2> = ring.to_vec();
    if p.len() > 1 && p.first() == p.last() {
        p.pop();
    }
    p.dedup();
    if p.len() < 3 {
        return None;
    }
    let area2: f64 = (0..p.len()).map(|i| p[i].perp_dot(p[(i + 1) % p.len()])).sum();
    if area2.abs() < 1e-6 {
        return None;
    }
    if area2 < 0.0 {
        p.reverse();
    }
    Some(p)
}

/// A paved pedestrian area: a square (`place=square`), an
/// `area:highway=*` outline, or a `highway=pedestrian`/`footway` way
/// tagged `area=yes`.
fn is_paved_area(tags: &Tags) -> bool {
    tag(tags, "area:highway").is_some()
        || tag(tags, "place") == Some("square")
        || (matches!(tag(tags, "highway"), Some("pedestrian" | "footway")) && tag(tags, "area") == Some("yes"))
}

/// The areas a feature may be, from its tags: parking, paving (drawn as
/// pavement, like sidewalks), water, grass.
fn area_class(tags: &Tags) -> Option<GroundClass> {
    if tag(tags, "amenity") == Some("parking") {
        Some(GroundClass::Parking)
    } else if is_paved_area(tags) {
        Some(GroundClass::Sidewalk)
    } else if is_water(tags) {
        Some(GroundClass::Water)
    } else if tag(tags, "landuse") == Some("grass") || tag(tags, "leisure") == Some("park") {
        Some(GroundClass::Grass)
    } else {
        None
    }
}

fn is_building(tags: &Tags) -> bool {
    tag(tags, "building").is_some_and(|v| v != "no")
}

/// A part of a building (OSM Simple 3D Buildings): a volume with its own
/// heights, which replaces the outline it lies in.
fn is_part(tags: &Tags) -> bool {
    tag(tags, "building:part").is_some_and(|v| v != "no")
}

/// Open water: lakes and ponds, rivers' areas, bays, reservoirs and basins.
fn is_water(tags: &Tags) -> bool {
    tag(tags, "natural").is_some_and(|v| v == "water" || v == "bay")
        || tag(tags, "waterway") == Some("riverbank")
        || tag(tags, "water").is_some()
        || tag(tags, "landuse").is_some_and(|v| v == "reservoir" || v == "basin")
}

/// The buildings drawn, by the Simple 3D Buildings rule: every part, and
/// every outline with no part inside it (an outline with parts is drawn
/// by its parts alone; its footprint stays on the ground).
fn drawn_buildings(candidates: Vec<(Building, bool)>) -> Vec<Building> {
    let parts: Vec<DVec2> = candidates
        .iter()
        .filter(|(_, part)| *part)
        .map(|(b, _)| b.footprint.iter().copied().sum::<DVec2>() / b.footprint.len() as f64)
        .collect();
    let has_parts = |b: &Building| {
        parts.iter().any(|&c| {
            trompe_core::scene::ground::inside(&b.footprint, c) && !b.holes.iter().any(|h| trompe_core::scene::ground::inside(h, c))
        })
    };
    candidates.into_iter().filter(|(b, part)| *part || !has_parts(b)).map(|(b, _)| b).collect()
}

/// A count of levels (`building:levels`, `building:min_level`): a bad one
/// is an error in strict mode, else skipped and `None`.
fn levels(cx: &mut Ctx, id: Id, tags: &Tags, key: &str) -> Result<Option<f64>, ImportError> {
    let Some(v) = tag(tags, key) else { return Ok(None) };
    match v.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(Some(x)),
        _ if !cx.strict => {
            cx.skipped.add(reason::BAD_TAGS, format!("{id}: {key}={v:?} is not a number; ignored"));
            Ok(None)
        }
        _ => Err(ImportError::BadTag { path: cx.path.to_owned(), element: id.to_string(), key: key.into(), value: v.into() }),
    }
}

/// A building's or part's wall top and foot above the ground, and its
/// roof, from `height` (to the top of the roof), `min_height`,
/// `building:levels` and `building:min_level` (counted from the ground,
/// [`LEVEL_HEIGHT_M`] each, as Simple 3D Buildings counts them) and
/// `roof:shape`/`roof:height`.
fn building_heights(cx: &mut Ctx, id: Id, tags: &Tags) -> Result<(f64, f64, RoofShape), ImportError> {
    let roof = match tag(tags, "roof:shape") {
        Some("hipped") => RoofShape::Hipped,
        _ => RoofShape::Flat,
    };
    let height = cx.length(id, tags, "height")?;
    let top_levels = levels(cx, id, tags, "building:levels")?.map(|l| l * LEVEL_HEIGHT_M);
    let min_height = match (cx.length(id, tags, "min_height")?, levels(cx, id, tags, "building:min_level")?) {
        (Some(h), _) => h,
        (None, Some(l)) => l * LEVEL_HEIGHT_M,
        _ => 0.0,
    };
    // `height` is to the top of the roof; a hipped roof's own height
    // comes off it to leave the walls.
    let roof_height = if roof == RoofShape::Hipped { cx.length(id, tags, "roof:height")?.unwrap_or(0.0) } else { 0.0 };
    let height = match (height, top_levels) {
        (Some(h), _) => (h - roof_height).max(min_height + 1.0).max(1.0),
        (None, Some(l)) if l > min_height => l,
        _ => DEFAULT_BUILDING_HEIGHT_M.max(min_height + LEVEL_HEIGHT_M),
    };
    Ok((height, min_height, roof))
}

/// A closed ring with the tags that say what it is, and the inner rings
/// it leaves out, in (longitude, latitude).
type Ring<'a> = (Id, &'a Tags, Vec<(f64, f64)>, Vec<Vec<(f64, f64)>>);

/// The outer rings of multipolygon buildings and areas, each with the
/// inner rings inside it.
fn relation_rings<'a>(cx: &mut Ctx<'a>) -> Result<Vec<Ring<'a>>, ImportError> {
    let data = cx.data;
    let mut rings = Vec::new();
    for r in &data.relations {
        if tag(&r.tags, "type") != Some("multipolygon") || !(is_building(&r.tags) || is_part(&r.tags) || area_class(&r.tags).is_some()) {
            continue;
        }
        let (mut segments, mut inner) = (Vec::new(), Vec::new());
        let mut complete = true;
        for m in r.members.iter().filter(|m| m.kind == MemberKind::Way && matches!(m.role.as_str(), "outer" | "inner" | "")) {
            let Some(w) = data.ways.get(&m.id) else {
                if !cx.strict {
                    cx.skipped.add(reason::MISSING_WAYS, format!("relation {}: way {} is not in the file; relation skipped", r.id, m.id));
                    complete = false;
                    break;
                }
                return Err(ImportError::MissingWay { path: cx.path.to_owned(), relation: r.id, way: m.id });
            };
            if let Some(&node) = w.refs.iter().find(|n| !data.nodes.contains_key(n)) {
                cx.missing_node(Id::Relation(r.id), m.id, node)?;
                complete = false;
                break;
            }
            if m.role == "inner" { &mut inner } else { &mut segments }.push((m.id, w.refs.clone()));
        }
        if !complete {
            continue;
        }
        let (closed, open) = assemble_rings(segments);
        let (holes, open_inner) = assemble_rings(inner);
        for (w, role) in open.into_iter().map(|w| (w, "outer")).chain(open_inner.into_iter().map(|w| (w, "inner"))) {
            cx.skipped.add(reason::NOT_CLOSED, format!("relation {}: {role} way {w} does not close a ring; left out", r.id));
        }
        let at = |ring: &[i64]| -> Vec<(f64, f64)> { ring.iter().map(|n| data.nodes[n]).collect() };
        let holes: Vec<Vec<(f64, f64)>> = holes.iter().map(|h| at(h)).collect();
        for ring in closed {
            let pts = at(&ring);
            let outline: Vec<DVec2> = pts.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
            let within =
                holes.iter().filter(|h| trompe_core::scene::ground::inside(&outline, DVec2::new(h[0].0, h[0].1))).cloned().collect();
            rings.push((Id::Relation(r.id), &r.tags, pts, within));
        }
    }
    Ok(rings)
}

/// How far inside the elevation model's edge a building's corners must
/// lie (so rounding never puts one off the terrain).
const EDGE_MARGIN_M: f64 = 0.01;

/// `project` maps (longitude, latitude) to scene coordinates; `extent` is
/// the elevation model's (south-west and north-east corners in them).
/// Ways, areas and trees with a point on it are kept (the ground is
/// painted where the terrain is); buildings only if they lie wholly on it.
pub fn extract(
    path: &Path,
    data: &OsmData,
    strict: bool,
    project: &dyn Fn(f64, f64) -> Option<DVec2>,
    (lo, hi): (DVec2, DVec2),
) -> Result<Features, ImportError> {
    let inside = |p: DVec2| p.cmpge(lo).all() && p.cmple(hi).all();
    let well_inside = |p: DVec2| p.cmpge(lo + EDGE_MARGIN_M).all() && p.cmple(hi - EDGE_MARGIN_M).all();
    let mut cx = Ctx { path, data, strict, skipped: Skipped::default() };
    let mut f = Features::default();
    let proj = |pts: &[(f64, f64)]| -> Option<Vec<DVec2>> { pts.iter().map(|&(lon, lat)| project(lon, lat)).collect() };

    // Closed rings with the tags that say what they are, and the inner
    // rings they leave out: ways first, then the outer rings of multipolygon
    // relations with the inner rings inside each.
    let mut rings: Vec<Ring> = Vec::new();
    let mut way_ids: Vec<i64> = data.ways.keys().copied().collect();
    way_ids.sort_unstable();
    let joins = way_joins(data);
    for &id in &way_ids {
        let w = &data.ways[&id];
        let wanted = is_building(&w.tags) || is_part(&w.tags) || area_class(&w.tags).is_some() || tag(&w.tags, "highway").is_some();
        if !wanted {
            continue;
        }
        let pts = match cx.way_points(id) {
            Ok(p) => p,
            Err(node) => {
                cx.missing_node(Id::Way(id), id, node)?;
                continue;
            }
        };
        let area = tag(&w.tags, "area") == Some("yes") || area_class(&w.tags).is_some();
        if let Some(hw) = tag(&w.tags, "highway").filter(|_| !area) {
            let Some((class, default_width)) = highway_class(hw) else { continue };
            let width = cx.length(Id::Way(id), &w.tags, "width")?.filter(|&x| x > 0.0).unwrap_or(default_width);
            let Some(points) = proj(&pts) else { continue };
            if points.len() < 2 {
                continue;
            }
            if !points.iter().any(|&p| inside(p)) {
                cx.skipped.add(reason::OFF_THE_ELEVATION, format!("way {id}: off the elevation model"));
                continue;
            }
            f.ways.push(Way { class, points, width, ends: way_ends(&w.refs, &joins) });
            continue;
        }
        let closed = w.refs.len() >= 4 && w.refs.first() == w.refs.last();
        if !closed {
            cx.skipped.add(reason::NOT_CLOSED, format!("way {id}: an area that is not closed; skipped"));
            continue;
        }
        rings.push((Id::Way(id), &w.tags, pts, Vec::new()));
    }
    rings.extend(relation_rings(&mut cx)?);

    let mut footprints = Vec::new();
    // Buildings and building parts, each marked whether it is a part.
    let mut candidates: Vec<(Building, bool)> = Vec::new();
    for (id, tags, pts, inner) in rings {
        let Some(poly) = proj(&pts).and_then(|p| polygon(&p)) else {
            cx.skipped.add(reason::DEGENERATE, format!("{id}: a degenerate ring; skipped"));
            continue;
        };
        let mut holes = Vec::with_capacity(inner.len());
        for h in inner {
            match proj(&h).and_then(|p| polygon(&p)) {
                Some(p) => holes.push(p),
                None => cx.skipped.add(reason::DEGENERATE, format!("{id}: a degenerate inner ring; left out")),
            }
        }
        if !poly.iter().any(|&p| inside(p)) {
            cx.skipped.add(reason::OFF_THE_ELEVATION, format!("{id}: off the elevation model"));
            continue;
        }
        if is_building(tags) || is_part(tags) {
            let (height, min_height, roof) = building_heights(&mut cx, id, tags)?;
            let name = tag(tags, "name").map(str::to_owned).unwrap_or_else(|| id.to_string());
            let building = Building { name, footprint: poly, holes, height, min_height, roof };
            if !building.footprint.iter().all(|&p| well_inside(p)) {
                cx.skipped.add(reason::ACROSS_THE_EDGE, format!("{id} ({}): crosses the elevation model's edge", building.name));
                continue;
            }
            if let Err(e) = check_building(&building) {
                cx.skipped.add(reason::UNBUILDABLE, format!("{id}: {e}"));
                continue;
            }
            footprints.push(GroundArea {
                class: GroundClass::Footprint,
                polygon: building.footprint.clone(),
                holes: building.holes.clone(),
            });
            candidates.push((building, is_part(tags)));
        } else if let Some(class) = area_class(tags) {
            f.ground.push(GroundArea { class, polygon: poly, holes });
        }
    }
    f.buildings = drawn_buildings(candidates);
    // Water is painted over parks and grass, parking and paving over
    // both, footprints over everything.
    f.ground.sort_by_key(|g| match g.class {
        GroundClass::Grass => 0,
        GroundClass::Water => 1,
        _ => 2,
    });
    f.ground.extend(footprints);

    for (id, tags) in &data.tagged_nodes {
        if tag(tags, "natural") != Some("tree") {
            continue;
        }
        let Some(&(lon, lat)) = data.nodes.get(id) else { continue };
        let Some(position) = project(lon, lat) else { continue };
        if !inside(position) {
            cx.skipped.add(reason::OFF_THE_ELEVATION, format!("node {id}: a tree off the elevation model"));
            continue;
        }
        let species = match tag(tags, "leaf_type") {
            Some("needleleaved") => Species::Conifer,
            _ => Species::Broadleaf,
        };
        let default = if species == Species::Conifer { DEFAULT_CONIFER_HEIGHT_M } else { DEFAULT_BROADLEAF_HEIGHT_M };
        let height = cx.length(Id::Node(*id), tags, "height")?.filter(|&h| h > 0.5).unwrap_or(default);
        f.trees.push(Tree { position, species, height, seed: *id as u64 });
    }
    f.skipped = cx.skipped;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths() {
        assert_eq!(parse_length("12"), Some(12.0));
        assert_eq!(parse_length(" 12.5 m"), Some(12.5));
        assert_eq!(parse_length("7m"), Some(7.0));
        assert!((parse_length("10 ft").unwrap() - 3.048).abs() < 1e-12);
        assert!((parse_length("10'").unwrap() - 3.048).abs() < 1e-12);
        assert_eq!(parse_length("tall"), None);
        assert_eq!(parse_length("-3"), None);
        assert_eq!(parse_length("3;4"), None);
    }

    #[test]
    fn rings_from_split_outer_ways() {
        // 1-2-3 and 3-4-1 (reversed as 1-4-3) close one ring; 7-8 stays open.
        let (rings, open) = assemble_rings(vec![(10, vec![1, 2, 3]), (11, vec![1, 4, 3]), (12, vec![7, 8])]);
        assert_eq!(open, vec![12]);
        assert_eq!(rings.len(), 1);
        let r = &rings[0];
        assert_eq!(r.first(), r.last());
        let mut inner: Vec<i64> = r[..r.len() - 1].to_vec();
        inner.sort();
        assert_eq!(inner, vec![1, 2, 3, 4]);
    }

    fn tags(kv: &[(&str, &str)]) -> Tags {
        kv.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect()
    }

    #[test]
    fn water_areas_by_every_tagging() {
        for kv in [
            ("natural", "water"),
            ("natural", "bay"),
            ("waterway", "riverbank"),
            ("water", "pond"),
            ("landuse", "reservoir"),
            ("landuse", "basin"),
        ] {
            assert_eq!(area_class(&tags(&[kv])), Some(GroundClass::Water), "{kv:?}");
        }
        assert_eq!(area_class(&tags(&[("natural", "wood")])), None);
        assert_eq!(area_class(&tags(&[("landuse", "grass")])), Some(GroundClass::Grass));
    }

    #[test]
    fn ways_end_round_at_joins_and_flat_where_free() {
        let joins: HashMap<i64, u32> = [(1, 1), (2, 2), (3, 1)].into();
        assert_eq!(way_ends(&[1, 2], &joins), [WayEnd::Flat, WayEnd::Round]);
        assert_eq!(way_ends(&[1, 3], &joins), [WayEnd::Flat; 2]);
        assert_eq!(way_ends(&[1, 3, 1], &joins), [WayEnd::Round; 2], "a closed way");
    }

    #[test]
    fn polygons_come_out_counter_clockwise_and_open() {
        let cw = [DVec2::new(0.0, 0.0), DVec2::new(0.0, 1.0), DVec2::new(1.0, 1.0), DVec2::new(1.0, 0.0), DVec2::new(0.0, 0.0)];
        let p = polygon(&cw).unwrap();
        assert_eq!(p.len(), 4);
        let area2: f64 = (0..4).map(|i| p[i].perp_dot(p[(i + 1) % 4])).sum();
        assert!(area2 > 0.0);
        assert!(polygon(&[DVec2::ZERO, DVec2::X, DVec2::ZERO]).is_none());
    }
}
