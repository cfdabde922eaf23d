//! The near field (sec. 3.2, 6.5): terrain tiles so close that eq. 4 says
//! no impostor of them would last a single frame at the camera's speed (the
//! ground under a walker's feet is the whole view's worst parallax). Such a
//! tile is not split further; it is drawn as what it is, a heightfield: the
//! renderer makes a top-down image of its lit ground ([`GroundPatch`]: the
//! sun with its shadows from the whole scene, the sky's light, the ground
//! classes; not the buildings and trees standing on it, which stay
//! impostors), and the client drapes it over the tile's height grid. The
//! ground is lambertian, so that radiance is the same from every eye: the
//! draped patch shows no parallax at any speed and is never re-rendered
//! while the tile stays near. It takes the tile's place in the back-to-front
//! order, so what stands on the tile is still drawn after it.
//!
//! The patch covers the whole tile at [`FIRST_PATCH_LEVEL`] (50 cm), which
//! is as fine as the screen needs from a few tens of metres on: the ground
//! at distance r from an eye h above it spans r^2 / (h f) metres per pixel
//! along the view (f the focal length in pixels), and a texture's mip level
//! follows that, the longer side of the footprint. Closer in, the tile's
//! [`DetailBlocks`] (16 m squares at 12.5 cm) are drawn over it, asked for
//! where that footprint is finer than the patch ([`detail_radius`]), ranked
//! by the blur they take away, and dropped once the eye has moved well
//! away; so a walker's renders follow the disc of ground at their feet
//! instead of whole tiles, and start-up waits on a few hundred square
//! metres of fine ground instead of whole 160 m tiles of it.
//!
//! Splitting tiles further along the terrain quadtree was the other way:
//! it only moves the problem (the piece under the eye is still within a
//! metre or two, so eq. 4 still gives it no frame of reuse) and multiplies
//! the renders of a moving camera, where the patch costs one render per tile
//! walked onto.

use crate::{allowed_motion_of, Decision, ImpostorCache, Request, Settings, View, REFERENCE_SPEED, TURN_PRIORITY, UNCOVERED_ERROR_PX};
use trompe_core::camera::Camera;
use trompe_core::impostor::{screen_area, ImpostorPlane};
use trompe_core::scene::{NodeKind, Scene, SceneObject};
pub use trompe_core::target::{level_texel, DetailBlocks, GroundPatch, RenderTarget, DETAIL_LEVEL, FIRST_PATCH_LEVEL, PATCH_TEXEL_M};

/// Display frames of eq. 4 reuse (at 60 Hz) below which a tile is drawn
/// from its patch: not even one.
const ENTER_FRAMES: f64 = 1.0;
/// Frames above which a tile drawn from its patch goes back to an
/// impostor. Far above ENTER_FRAMES so a tile on the boundary does not
/// switch back and forth as the camera moves.
const LEAVE_FRAMES: f64 = 30.0;
/// The display rate eq. 4 counts frames at.
const DISPLAY_HZ: f64 = 60.0;
/// Seconds of the camera's motion the detail radius reaches ahead, so the
/// blocks a walker steps towards are there before the ground under them is
/// magnified.
const DETAIL_LEAD_S: f64 = 2.0;
/// A detail block is dropped once the eye is farther from it than this
/// times the detail radius (or its tile is no longer drawn from a patch):
/// well outside, so walking back and forth does not render it again.
const DETAIL_KEEP: f64 = 1.5;
/// The eye's height above the ground taken for the detail radius, at
/// least: at the ground itself the footprint formula would ask for none.
const MIN_EYE_HEIGHT_M: f64 = 0.5;

/// Whether terrain tile `o` is drawn from its ground patch for `view`:
/// no impostor of it would last [`ENTER_FRAMES`] display frames of motion
/// at the camera's speed (a still camera is taken to start walking
/// sideways). Eq. 4 decides where it says so; where it promises more, the
/// key points of a fresh impostor, that much motion later, have the last
/// word (eq. 4's thin bar at the box's centre is optimistic for a tile
/// whose near edge is far closer than its centre). A tile already drawn
/// from its patch keeps it until both promise [`LEAVE_FRAMES`].
pub fn is_near(o: &SceneObject, view: &View, settings: &Settings, patch_shown: bool) -> bool {
    if o.kind != NodeKind::Tile {
        return false;
    }
    let cam = &view.camera;
    let speed = view.velocity.length().max(REFERENCE_SPEED);
    let frames = allowed_motion_of(cam, &o.bounds, settings.threshold_px) * DISPLAY_HZ / speed;
    let needed = if patch_shown { LEAVE_FRAMES } else { ENTER_FRAMES };
    if frames < needed {
        return true;
    }
    let step = needed / DISPLAY_HZ * if view.velocity.length() > 1e-3 { view.velocity } else { cam.right * REFERENCE_SPEED };
    let mut next = *cam;
    next.eye += step;
    ImpostorPlane::plan(&o.bounds, cam, &settings.resolution)
        .is_some_and(|p| p.staleness(&o.bounds, &next).error_px() > settings.threshold_px)
}

/// The decision for a near-field tile in view: its patch at
/// [`FIRST_PATCH_LEVEL`], asked for once and ranked as any other render
/// (the finer ground near the eye comes as [`decide_detail`]'s blocks).
/// Returns false (nothing decided) when no impostor plane can be planned
/// for the tile, i.e. it is not in view after all.
pub(crate) fn decide_patch(
    scene: &Scene,
    o: &SceneObject,
    cam: &Camera,
    cache: &ImpostorCache,
    settings: &Settings,
    boost: f64,
    d: &mut Decision,
) -> bool {
    // The patch's screen footprint, for its priority: the tile's impostor
    // plane's.
    let Some(plane) = ImpostorPlane::plan(&o.bounds, cam, &settings.resolution) else { return false };
    let current = cache.current(o.id);
    let pending = cache.pending_generation(o.id).is_some();
    let patch_current = current.is_some_and(|c| c.target.is_ground());
    let Some(patch) = GroundPatch::at_level(scene, o.id, FIRST_PATCH_LEVEL) else { return false };
    d.visible += 1;
    let cost = cache.cost.estimate_ms(patch.texels() as f64);
    let shown_error = cache.shown(o.id).map(|c| c.error_px(&o.bounds, cam));
    let priority = crate::priority(screen_area(&plane, cam), shown_error, boost, cost);
    if patch_current {
        d.valid += 1;
        if pending {
            d.reprioritized.push((o.id, priority));
        }
    } else {
        d.requests.push(Request {
            object: o.id,
            target: RenderTarget::Ground(patch),
            priority,
            error_px: current.map_or(f64::INFINITY, |c| c.error_px(&o.bounds, cam)),
            expected_lifetime_s: f64::INFINITY,
            strata: None,
            predicted: false,
        });
    }
    true
}

/// How close to the eye the ground needs [`DetailBlocks`]: where a texel of
/// its tile's patch would span more than a screen pixel along the view (the
/// ground at distance r from an eye h above it spans r^2 / (h f) metres per
/// pixel, f the focal length in pixels), reaching [`DETAIL_LEAD_S`] of the
/// camera's motion further.
pub fn detail_radius(scene: &Scene, view: &View) -> f64 {
    let cam = &view.camera;
    (level_texel(FIRST_PATCH_LEVEL) * eye_height(scene, cam) * cam.focal_px()).sqrt() + view.velocity.length() * DETAIL_LEAD_S
}

fn eye_height(scene: &Scene, cam: &Camera) -> f64 {
    (cam.eye.z - scene.terrain.sample(cam.eye.x, cam.eye.y)).max(MIN_EYE_HEIGHT_M)
}

/// The error a detail block takes away, for its priority: how many screen
/// pixels beyond one a texel of its tile's patch spans at distance `r`
/// (the patch's blur there), at least a quarter pixel (it is wanted, if
/// last) and capped where missing impostors rank.
fn magnification_px(scene: &Scene, cam: &Camera, r: f64) -> f64 {
    let h = eye_height(scene, cam);
    (level_texel(FIRST_PATCH_LEVEL) * h * cam.focal_px() / (r * r).max(h * h) - 1.0).clamp(0.25, UNCOVERED_ERROR_PX)
}

/// The near field's detail blocks for `view`. Each block of the near tiles
/// `near` (those decided this view) that lies within [`detail_radius`], is
/// seen by the camera or by the turn `ahead`, and whose tile's patch the
/// client has, is asked for unless it is there or on its way, ranked by the
/// blur it takes away (eased over [`DETAIL_LEAD_S`] for a moving eye; the
/// turn's at [`TURN_PRIORITY`]). A block shown or on its way is dropped
/// once [`DETAIL_KEEP`] radii away, or once its tile's patch is gone; one
/// on its way is cancelled once out of sight.
pub(crate) fn decide_detail(
    scene: &Scene,
    view: &View,
    cache: &ImpostorCache,
    settings: &Settings,
    near: &[u32],
    ahead: Option<&Camera>,
    d: &mut Decision,
) {
    let blocks = DetailBlocks::of(scene);
    let cam = &view.camera;
    let radius = detail_radius(scene, view);
    let has_patch = |tile: u32| cache.shown(tile).is_some_and(|c| c.target.is_ground());
    let mut known: Vec<u32> = cache.ids().filter(|id| blocks.tile_of(*id).is_some()).collect();
    known.sort_unstable();
    known.dedup();
    for id in known {
        let bounds = blocks.patch(scene, id).map(|p| p.bounds(scene));
        let far = bounds.is_none_or(|b| b.distance(cam.eye) > DETAIL_KEEP * radius);
        let seen = |c: &Camera| bounds.is_some_and(|b| c.may_see(&b, 1.0));
        if far || !blocks.tile_of(id).is_some_and(has_patch) {
            d.cancelled.extend(cache.pending_generation(id).map(|_| id));
            d.retired.extend(cache.shown(id).map(|_| id));
        } else if !seen(cam) && !ahead.is_some_and(seen) {
            d.cancelled.extend(cache.pending_generation(id).map(|_| id));
        }
    }
    let lead = view.velocity.length() * DETAIL_LEAD_S;
    for &tile in near.iter().filter(|t| has_patch(**t)) {
        for patch in blocks.ids(tile).filter_map(|id| blocks.patch(scene, id)) {
            let bounds = patch.bounds(scene);
            let r = bounds.distance(cam.eye);
            if r > radius {
                continue;
            }
            let (eye, scale) = if cam.may_see(&bounds, 1.0) {
                (cam, 1.0)
            } else {
                match ahead.filter(|a| a.may_see(&bounds, 1.0)) {
                    Some(a) => (a, TURN_PRIORITY),
                    None => continue,
                }
            };
            let Some(plane) = ImpostorPlane::plan(&bounds, eye, &settings.resolution) else { continue };
            d.visible += 1;
            if cache.current(patch.object).is_some() {
                d.valid += 1;
                continue;
            }
            let cost = cache.cost.estimate_ms(patch.texels() as f64);
            let blur = magnification_px(scene, cam, (r - lead).max(0.0));
            d.requests.push(Request {
                object: patch.object,
                target: RenderTarget::Ground(patch),
                priority: screen_area(&plane, eye) * blur * scale / cost,
                error_px: blur,
                expected_lifetime_s: f64::INFINITY,
                strata: None,
                predicted: scale < 1.0,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decide, Delivery};
    use glam::DVec3;
    use trompe_core::camera::Pose;
    use trompe_core::scene::synthetic;

    fn walker(s: &Scene, x: f64, y: f64, z: f64) -> View {
        looking(s, x, y, z, 0.0)
    }

    fn looking(s: &Scene, x: f64, y: f64, z: f64, pitch_deg: f64) -> View {
        let ground = s.terrain.sample(x, y);
        let c = Camera::from_pose(&Pose { eye: DVec3::new(x, y, ground + z), yaw_deg: 90.0, pitch_deg }, 60.0, 1024, 768).unwrap();
        View::still(c)
    }

    #[test]
    fn a_patch_covers_its_tile_on_the_terrain_grid() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, buildings: 0, ..Default::default() });
        let tile = &s.objects[s.tiles.tile_at(0.0, -140.0).unwrap() as usize];
        let p = GroundPatch::of(&s, tile.id).unwrap();
        assert!(GroundPatch::of(&s, s.cut.iter().copied().find(|id| s.objects[*id as usize].kind != NodeKind::Tile).unwrap_or(u32::MAX))
            .is_none());
        assert!(p.texel_x <= PATCH_TEXEL_M && p.texel_y <= PATCH_TEXEL_M);
        let c = p.corners(&s);
        assert_eq!((c[0].x, c[0].y, c[2].x, c[2].y), (tile.bounds.min.x, tile.bounds.max.y, tile.bounds.max.x, tile.bounds.min.y));
        let g = p.drape(&s);
        assert_eq!(g.heights.len(), (g.nx * g.ny) as usize);
        assert_eq!((g.min_x, g.min_y), (tile.bounds.min.x, tile.bounds.min.y));
        assert!((g.min_x + (g.nx - 1) as f64 * g.spacing - tile.bounds.max.x).abs() < 1e-9);
        // The grid's heights are the tile mesh's vertices.
        for v in &tile.mesh.vertices {
            let (i, j) = (((v.x as f64 - g.min_x) / g.spacing).round() as u32, ((v.y as f64 - g.min_y) / g.spacing).round() as u32);
            assert_eq!(g.heights[(j * g.nx + i) as usize], v.z);
        }
    }

    #[test]
    fn the_tile_under_a_walker_is_near_and_distant_ones_are_not() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, ..Default::default() });
        let st = Settings::default();
        let v = walker(&s, 0.0, -140.0, 1.7);
        let under = &s.objects[s.tiles.tile_at(0.0, -140.0).unwrap() as usize];
        assert!(is_near(under, &v, &st, false));
        let near: Vec<&SceneObject> = s.objects.iter().filter(|o| is_near(o, &v, &st, false)).collect();
        assert!(near.len() <= 9, "{} tiles near a walker", near.len());
        assert!(near.iter().all(|o| o.kind == NodeKind::Tile));
        // High above, nothing is near; a patch already shown is kept a while.
        let high = walker(&s, 0.0, -140.0, 600.0);
        assert!(!is_near(under, &high, &st, false));
    }

    /// Hysteresis: rising straight up from the walker, a tile already drawn
    /// from its patch keeps it well above the height where a tile not yet
    /// drawn so would enter the near field (eq. 4's 30 frames against 1),
    /// and both give it up high enough.
    #[test]
    fn a_shown_patch_is_kept_above_the_height_where_a_tile_enters() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, ..Default::default() });
        let st = Settings::default();
        let under = &s.objects[s.tiles.tile_at(0.0, -140.0).unwrap() as usize];
        let highest = |shown: bool| {
            (0..1200).map(|k| 1.7 + 0.5 * k as f64).filter(|z| is_near(under, &walker(&s, 0.0, -140.0, *z), &st, shown)).fold(0.0, f64::max)
        };
        let (enter, leave) = (highest(false), highest(true));
        println!("near up to {enter} m for a tile entering, {leave} m for one whose patch is shown");
        assert!(enter >= 1.7, "the tile under a walker enters the near field");
        // Measured 93.7 and 172.2 m on the campus: the band is 1.8 times
        // the entering height; without hysteresis it would be empty.
        assert!(leave > 1.5 * enter, "entering up to {enter} m, leaving above {leave} m");
        assert!(leave < 600.0, "kept up to {leave} m");
        let between = walker(&s, 0.0, -140.0, 130.0);
        assert!(!is_near(under, &between, &st, false) && is_near(under, &between, &st, true), "130 m up: a patch is kept, not begun");
    }

    /// A still camera is judged as if it started walking sideways at the
    /// reference speed, and a moving one by its own motion: where eq. 4
    /// alone would keep a tile an impostor, the key points of a fresh
    /// impostor after that motion decide.
    #[test]
    fn a_still_camera_is_judged_as_if_it_walked_sideways() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, ..Default::default() });
        let st = Settings::default();
        let tiles: Vec<&SceneObject> = s.objects.iter().filter(|o| o.kind == NodeKind::Tile).collect();
        let mut by_key_points = 0;
        for (x, y) in [(0.0, -140.0), (0.0, -161.0), (79.0, -140.0), (-2.0, 2.0)] {
            for z in [1.7, 6.0, 25.0] {
                let still = walker(&s, x, y, z);
                let cam = still.camera;
                let sideways = View { velocity: cam.right * REFERENCE_SPEED, ..still };
                for o in &tiles {
                    let near = is_near(o, &still, &st, false);
                    assert_eq!(near, is_near(o, &sideways, &st, false), "tile {} from ({x}, {y}, {z})", o.id);
                    let eq4_frames = allowed_motion_of(&cam, &o.bounds, st.threshold_px) * DISPLAY_HZ / REFERENCE_SPEED;
                    by_key_points += (near && eq4_frames >= ENTER_FRAMES) as usize;
                }
            }
        }
        assert!(by_key_points > 0, "no tile was near by its key points alone");
        println!("{by_key_points} tiles near by their key points alone");
    }

    /// A walking camera asks for the patch of the tile under it once, then
    /// for the detail blocks at its feet as they come within the detail
    /// radius, each once, ranked by the blur they take away; blocks left
    /// behind are dropped; the tile's impostor is not asked for; flying
    /// away brings the impostor back and drops the detail.
    #[test]
    fn a_near_tile_is_asked_for_once_as_a_patch_and_its_detail_follows_the_walker() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, ..Default::default() });
        let blocks = DetailBlocks::of(&s);
        let under = s.tiles.tile_at(0.0, -140.0).unwrap();
        let mut cache = ImpostorCache::default();
        let settings = Settings::default();
        let mut patches = Vec::new();
        let mut detail: Vec<(u32, f64)> = Vec::new();
        let mut retired = Vec::new();
        for step in 0..60 {
            let mut v = walker(&s, 0.0, -140.0 + step as f64, 1.7);
            v.velocity = DVec3::new(0.0, 1.5, 0.0);
            v.time_s = step as f64 / 1.5;
            let d = decide(&s, &v, &cache, &settings);
            for id in &d.retired {
                cache.retire(*id);
                retired.push(*id);
            }
            let radius = detail_radius(&s, &v);
            for r in &d.requests {
                if r.object == under {
                    let RenderTarget::Ground(p) = r.target else { panic!("step {step}: {r:?}") };
                    patches.push(p.level);
                }
                if let (Some(_), RenderTarget::Ground(p)) = (blocks.tile_of(r.object), r.target) {
                    assert_eq!(p, GroundPatch::for_object(&s, r.object, DETAIL_LEVEL).unwrap());
                    let dist = p.bounds(&s).distance(v.camera.eye);
                    assert!(dist <= radius, "block {} asked at {dist} m, radius {radius}", r.object);
                    assert!(r.priority > 0.0);
                    detail.push((r.object, dist));
                }
                let g = cache.request(r, v.time_s);
                assert_eq!(cache.deliver(r.object, g, r.target), Delivery::Newest);
            }
            assert_eq!(cache.shown(under).unwrap().error_px(&s.objects[under as usize].bounds, &v.camera), 0.0);
        }
        assert_eq!(patches, vec![FIRST_PATCH_LEVEL], "the tile's patch once, coarse");
        let mut ids: Vec<u32> = detail.iter().map(|(id, _)| *id).collect();
        ids.sort_unstable();
        let asked = ids.len();
        ids.dedup();
        assert_eq!(ids.len(), asked, "a block is asked for once while the walker goes on: {detail:?}");
        // 60 m of walking north over 16 m blocks: the blocks ahead come in.
        assert!(asked >= 12, "{asked} detail blocks");
        retired.retain(|id| blocks.tile_of(*id).is_some());
        assert!(!retired.is_empty(), "blocks left behind are dropped");
        // The fine ground in a settled view costs far less than the
        // whole tile at the finest level would.
        let fine: u32 = ids.iter().filter(|id| !retired.contains(id)).map(|id| blocks.patch(&s, *id).unwrap().texels()).sum();
        assert!(4 * fine < GroundPatch::of(&s, under).unwrap().texels(), "{fine} texels of detail");
        let far = looking(&s, 0.0, -140.0, 800.0, -80.0);
        let d = decide(&s, &far, &cache, &settings);
        let back = d.requests.iter().find(|r| r.object == under).expect("the tile is asked for as an impostor again");
        assert!(!back.target.is_ground());
        assert!(d.requests.iter().all(|r| blocks.tile_of(r.object).is_none()), "no detail from high up");
        let kept: Vec<u32> = ids.iter().copied().filter(|id| !retired.contains(id)).collect();
        assert!(kept.iter().all(|id| d.retired.contains(id)), "all detail dropped from high up");
    }

    /// A still walker, settled: every block of the near tiles within the
    /// detail radius that the camera sees is there, none outside it, and
    /// the blocks nearest the feet rank first.
    #[test]
    fn a_settled_walker_has_the_detail_at_its_feet() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, buildings: 0, ..Default::default() });
        let blocks = DetailBlocks::of(&s);
        let v = walker(&s, 3.0, -141.0, 1.7);
        let settings = Settings::default();
        let shown = crate::settled(&s, &v, &settings);
        let radius = detail_radius(&s, &v);
        assert!((15.0..40.0).contains(&radius), "radius {radius} m at 1.7 m, 1024 x 768, 60 degrees");
        let have: Vec<u32> = shown.iter().map(|(id, _)| *id).filter(|id| blocks.tile_of(*id).is_some()).collect();
        assert!(!have.is_empty());
        for tile in shown.iter().filter(|(id, t)| s.object(*id).is_some() && t.is_ground()).map(|(id, _)| *id) {
            for p in blocks.ids(tile).filter_map(|id| blocks.patch(&s, id)) {
                let b = p.bounds(&s);
                let wanted = b.distance(v.camera.eye) <= radius && v.camera.may_see(&b, 1.0);
                assert_eq!(have.contains(&p.object), wanted, "block {} at {} m", p.object, b.distance(v.camera.eye));
            }
        }
        // From nothing: the ranks of the detail asked for once the tiles'
        // patches show.
        let mut cache = ImpostorCache::default();
        for (id, target) in shown.iter().filter(|(id, _)| blocks.tile_of(*id).is_none()) {
            let r = Request {
                object: *id,
                target: *target,
                priority: 1.0,
                error_px: 0.0,
                expected_lifetime_s: 1.0,
                predicted: false,
                strata: None,
            };
            let g = cache.request(&r, 0.0);
            cache.deliver(*id, g, *target);
        }
        let d = decide(&s, &v, &cache, &settings);
        let ranked: Vec<(f64, f64)> =
            d.requests.iter().filter_map(|r| Some((blocks.patch(&s, r.object)?.bounds(&s).distance(v.camera.eye), r.error_px))).collect();
        assert_eq!(ranked.len(), have.len());
        for w in ranked.windows(2).filter(|w| w[0].0 + 1.0 < w[1].0) {
            assert!(w[0].1 >= w[1].1, "nearer blocks are blurrier: {ranked:?}");
        }
        assert!(ranked.iter().any(|(_, e)| *e >= UNCOVERED_ERROR_PX), "the ground at the feet is badly magnified");
    }
}
