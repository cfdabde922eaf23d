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
//! Splitting tiles further along the terrain quadtree was the other way:
//! it only moves the problem (the piece under the eye is still within a
//! metre or two, so eq. 4 still gives it no frame of reuse) and multiplies
//! the renders of a moving camera, where the patch costs one render per tile
//! walked onto.

use crate::{allowed_motion_of, Decision, ImpostorCache, Request, Settings, View, REFERENCE_SPEED};
use trompe_core::camera::Camera;
use trompe_core::impostor::{screen_area, ImpostorPlane};
use trompe_core::scene::{NodeKind, Scene, SceneObject};
pub use trompe_core::target::{GroundPatch, RenderTarget, FIRST_PATCH_LEVEL, PATCH_TEXEL_M};

/// Display frames of eq. 4 reuse (at 60 Hz) below which a tile is drawn
/// from its patch: not even one.
const ENTER_FRAMES: f64 = 1.0;
/// Frames above which a tile drawn from its patch goes back to an
/// impostor. Far above ENTER_FRAMES so a tile on the boundary does not
/// switch back and forth as the camera moves.
const LEAVE_FRAMES: f64 = 30.0;
/// The display rate eq. 4 counts frames at.
const DISPLAY_HZ: f64 = 60.0;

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

/// The decision for a near-field tile in view: its patch, asked for twice:
/// first at [`FIRST_PATCH_LEVEL`], fast, ranked as any other render, then,
/// once that one shows, the finest, ranked below everything stale (what it
/// replaces shows no parallax). Returns false (nothing decided) when no
/// impostor plane can be planned for the tile, i.e. it is not in view
/// after all.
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
    // The level to ask for: none while a patch is on its way or the finest
    // shows; the finest once a coarser one shows; else the first.
    let (ask, level) = match current.map(|c| &c.target) {
        Some(RenderTarget::Ground(p)) if pending || p.level == 0 => (false, p.level),
        Some(RenderTarget::Ground(_)) => (true, 0),
        _ => (true, FIRST_PATCH_LEVEL),
    };
    let Some(patch) = GroundPatch::at_level(scene, o.id, level) else { return false };
    d.visible += 1;
    let cost = cache.cost.estimate_ms(patch.texels() as f64);
    let shown_error = cache.shown(o.id).map(|c| c.error_px(&o.bounds, cam));
    let priority = crate::priority(screen_area(&plane, cam), shown_error, boost, cost);
    let patch_current = current.is_some_and(|c| c.target.is_ground());
    if patch_current {
        d.valid += 1;
        if pending {
            d.reprioritized.push((o.id, priority));
        }
    }
    if ask {
        d.requests.push(Request {
            object: o.id,
            target: RenderTarget::Ground(patch),
            priority,
            error_px: if patch_current { 0.0 } else { current.map_or(f64::INFINITY, |c| c.error_px(&o.bounds, cam)) },
            expected_lifetime_s: f64::INFINITY,
            predicted: false,
        });
    }
    true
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

    /// A walking camera asks for the patch of the tile under it twice, the
    /// coarse first and then, once it shows, the finest, ranked below what
    /// is stale; then never again while it walks; the tile's impostor is
    /// not asked for; flying away brings the impostor back.
    #[test]
    fn a_near_tile_is_asked_for_once_as_a_patch() {
        let s = synthetic::generate(&synthetic::Params { trees: 0, ..Default::default() });
        let under = s.tiles.tile_at(0.0, -140.0).unwrap();
        let mut cache = ImpostorCache::default();
        let settings = Settings::default();
        let mut patches = Vec::new();
        for step in 0..20 {
            let mut v = walker(&s, 0.0, -140.0 + 0.3 * step as f64, 1.7);
            v.velocity = DVec3::new(0.0, 6.0, 0.0);
            v.time_s = step as f64 * 0.05;
            let d = decide(&s, &v, &cache, &settings);
            for r in &d.requests {
                if r.object == under {
                    let RenderTarget::Ground(p) = r.target else { panic!("step {step}: {r:?}") };
                    patches.push((p.level, r.priority));
                }
                let g = cache.request(r, v.time_s);
                assert_eq!(cache.deliver(r.object, g, r.target), Delivery::Newest);
            }
            assert_eq!(cache.shown(under).unwrap().error_px(&s.objects[under as usize].bounds, &v.camera), 0.0);
        }
        assert_eq!(patches.len(), 2, "{patches:?}");
        assert_eq!((patches[0].0, patches[1].0), (FIRST_PATCH_LEVEL, 0), "coarse first, then the finest");
        assert!(patches[0].1 > 0.0 && patches[1].1 == 0.0, "the finest ranks below anything stale: {patches:?}");
        let (coarse, fine) = (GroundPatch::at_level(&s, under, FIRST_PATCH_LEVEL).unwrap(), GroundPatch::of(&s, under).unwrap());
        assert_eq!(16 * coarse.texels(), fine.texels(), "a sixteenth of the render");
        let far = looking(&s, 0.0, -140.0, 800.0, -80.0);
        let d = decide(&s, &far, &cache, &settings);
        let back = d.requests.iter().find(|r| r.object == under).expect("the tile is asked for as an impostor again");
        assert!(!back.target.is_ground());
    }
}
