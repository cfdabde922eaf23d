//! The scene file reader under hostile input, as a fuzz harness that runs
//! as an ordinary test (proptest; `PROPTEST_CASES` sets how many cases,
//! and failures are kept in `proptest-regressions/` and run first): any
//! bytes, a valid file with bytes flipped, cut or inserted, and scenes with
//! any numbers in every field (NaN, infinities, 1e300, negatives, empty and
//! degenerate polygons) are decoded and built into a scene, or refused with
//! an error; nothing panics, and what decodes builds or is refused too.

use glam::{DVec2, DVec3};
use proptest::prelude::*;
use trompe_core::scene::build::{from_source, BuildParams};
use trompe_core::scene::file::{decode, encode};
use trompe_core::scene::source::*;

/// Any f64 a hostile file could carry, weighted towards the awkward ones.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -50.0..50.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => Just(f64::MIN_POSITIVE),
        1 => any::<f64>(),
    ]
}

fn point() -> impl Strategy<Value = DVec2> {
    (number(), number()).prop_map(|(x, y)| DVec2::new(x, y))
}

fn polygon() -> impl Strategy<Value = Vec<DVec2>> {
    prop_oneof![
        prop::collection::vec(point(), 0..8),
        prop::collection::vec((-20.0..20.0f64, -20.0..20.0f64).prop_map(|(x, y)| DVec2::new(x, y)), 3..8),
    ]
}

fn class() -> impl Strategy<Value = GroundClass> {
    prop_oneof![
        Just(GroundClass::Grass),
        Just(GroundClass::Sidewalk),
        Just(GroundClass::Road),
        Just(GroundClass::Parking),
        Just(GroundClass::Footprint),
        Just(GroundClass::Water)
    ]
}

fn elevation() -> impl Strategy<Value = Elevation> {
    (0usize..6, 0usize..6, number(), point(), any::<bool>()).prop_flat_map(|(nx, ny, spacing, min, exact)| {
        let n = if exact { nx * ny } else { (nx * ny + 1) % 40 };
        prop::collection::vec(prop_oneof![4 => -100.0..100.0f32, 1 => any::<f32>()], n).prop_map(move |heights| Elevation {
            min,
            spacing,
            nx,
            ny,
            heights,
        })
    })
}

fn source() -> impl Strategy<Value = SceneSource> {
    let building = (polygon(), prop::collection::vec(polygon(), 0..2), number(), number(), any::<bool>()).prop_map(
        |(footprint, holes, height, min_height, hipped)| Building {
            name: "b".into(),
            footprint,
            holes,
            height,
            min_height,
            roof: if hipped { RoofShape::Hipped } else { RoofShape::Flat },
        },
    );
    let tree = (point(), number(), any::<u64>(), 0..3u8).prop_map(|(position, height, seed, s)| Tree {
        position,
        species: [Species::Broadleaf, Species::Conifer, Species::Columnar][s as usize],
        height,
        seed,
    });
    let area = (class(), polygon(), prop::collection::vec(polygon(), 0..2)).prop_map(|(class, polygon, holes)| GroundArea {
        class,
        polygon,
        holes,
    });
    let end = |k: u8| [WayEnd::Round, WayEnd::Flat, WayEnd::Square][k as usize];
    let way = (class(), prop::collection::vec(point(), 0..5), number(), 0..3u8, 0..3u8).prop_map(move |(class, points, width, a, b)| Way {
        class,
        points,
        width,
        ends: [end(a), end(b)],
    });
    let photo =
        (number(), number(), number(), 0usize..4, 0usize..4, any::<bool>()).prop_map(|(min_x, max_y, pixel_size, width, height, exact)| {
            let n = if exact { width * height * 3 } else { width * height * 3 + 1 };
            Orthophoto { min_x, max_y, pixel_size, width, height, rgb: vec![128; n] }
        });
    (
        elevation(),
        prop::collection::vec(building, 0..3),
        prop::collection::vec(tree, 0..3),
        prop::collection::vec(area, 0..2),
        prop::collection::vec(way, 0..2),
        prop::option::of(photo),
        (number(), number(), number(), -95.0..95.0f64, -200.0..200.0f64),
    )
        .prop_map(|(elevation, buildings, trees, ground, ways, orthophoto, (ox, oy, oz, latitude_deg, longitude_deg))| SceneSource {
            name: "fuzz".into(),
            origin: DVec3::new(ox, oy, oz),
            epsg: 32616,
            latitude_deg,
            longitude_deg,
            elevation,
            buildings,
            trees,
            ground,
            ways,
            orthophoto,
        })
}

/// A small valid scene, the seed the byte mutations start from.
fn valid() -> SceneSource {
    SceneSource {
        name: "seed".into(),
        origin: DVec3::new(500_000.0, 4_600_000.0, 200.0),
        epsg: 32616,
        latitude_deg: 42.0,
        longitude_deg: -87.0,
        elevation: Elevation {
            min: DVec2::new(-40.0, -40.0),
            spacing: 10.0,
            nx: 9,
            ny: 9,
            heights: (0..81).map(|i| (i % 7) as f32).collect(),
        },
        buildings: vec![Building {
            name: "Hall".into(),
            footprint: vec![DVec2::new(0.0, 0.0), DVec2::new(10.0, 0.0), DVec2::new(10.0, 6.0), DVec2::new(0.0, 6.0)],
            holes: vec![],
            height: 12.0,
            min_height: 0.0,
            roof: RoofShape::Hipped,
        }],
        trees: vec![Tree { position: DVec2::new(-20.0, 15.0), species: Species::Broadleaf, height: 9.0, seed: 5 }],
        ground: vec![GroundArea {
            class: GroundClass::Parking,
            polygon: vec![DVec2::new(-30.0, -30.0), DVec2::new(-20.0, -30.0), DVec2::new(-20.0, -20.0)],
            holes: vec![],
        }],
        ways: vec![Way {
            class: GroundClass::Road,
            points: vec![DVec2::new(-35.0, 0.0), DVec2::new(35.0, 0.0)],
            width: 6.0,
            ends: Default::default(),
        }],
        orthophoto: None,
    }
}

fn build(src: &SceneSource) {
    // Built or refused: either is an answer, a panic is not.
    let _ = from_source(src, &BuildParams { tree_variants: 1, ..BuildParams::default() });
}

#[derive(Clone, Debug)]
enum Mutation {
    Flip { at: usize, bits: u8 },
    Cut { at: usize },
    Insert { at: usize, bytes: Vec<u8> },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1..=255u8).prop_map(|(at, bits)| Mutation::Flip { at, bits }),
        any::<usize>().prop_map(|at| Mutation::Cut { at }),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
    ]
}

proptest! {
    // Failing cases are kept beside this file and run first next time: the
    // corpus the suite replays (`PROPTEST_CASES` sets how many new ones).
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("tests/fuzz_scene_file.proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_bytes_are_read_or_refused(bytes in prop::collection::vec(any::<u8>(), 0..512), magic in any::<bool>()) {
        let mut bytes = bytes;
        if magic {
            // Past the magic, so the rest of the reader is reached too.
            bytes.splice(0..0, file::MAGIC.iter().copied().chain(1u32.to_le_bytes()));
        }
        if let Ok(src) = decode(&bytes) {
            build(&src);
        }
    }

    #[test]
    fn a_valid_file_mutated_is_read_or_refused(mutations in prop::collection::vec(mutation(), 1..4)) {
        let mut bytes = encode(&valid());
        for m in mutations {
            let n = bytes.len().max(1);
            match m {
                Mutation::Flip { at, bits } => {
                    if let Some(b) = bytes.get_mut(at % n) {
                        *b ^= bits;
                    }
                }
                Mutation::Cut { at } => bytes.truncate(at % n),
                Mutation::Insert { at, bytes: more } => {
                    let at = (at % n).min(bytes.len());
                    bytes.splice(at..at, more);
                }
            }
        }
        if let Ok(src) = decode(&bytes) {
            build(&src);
        }
    }

    /// Any numbers in every field: written, read back the same, and built
    /// or refused.
    #[test]
    fn scenes_with_any_numbers_round_trip_and_are_built_or_refused(src in source()) {
        match decode(&encode(&src)) {
            Ok(back) => {
                // NaN is not equal to itself: compare through Debug, where
                // the wire's one zero stands for both signed zeros (the
                // same rewrite on both sides, so only that is forgiven).
                let text = |s: &SceneSource| format!("{s:?}").replace("-0.0", "0.0");
                prop_assert_eq!(text(&back), text(&src));
                build(&back);
            }
            // What the writer wrote is well formed: only its values may be refused.
            Err(e) => prop_assert!(matches!(e, file::DecodeError::Invalid { .. }), "{e:?}"),
        }
    }
}

use trompe_core::scene::file;

#[test]
fn the_seed_scene_is_valid() {
    let src = decode(&encode(&valid())).unwrap();
    assert!(from_source(&src, &BuildParams { tree_variants: 1, ..BuildParams::default() }).is_ok());
}

/// What the harness found: a 2 x 2 grid 1e29 m apart, and ground features
/// at 1e300, once overflowed the ground map's bucket count and panicked.
/// Such a grid is refused, naming its extent; a map over bounds that are
/// not finite still answers.
#[test]
fn a_grid_reaching_past_1000_km_is_refused_and_the_ground_map_is_bounded() {
    let mut src = valid();
    src.elevation = Elevation { min: DVec2::new(27.0, 0.0), spacing: 9.1e28, nx: 2, ny: 2, heights: vec![0.0; 4] };
    src.ground[0].polygon = vec![DVec2::ZERO, DVec2::new(1e300, -45.0), DVec2::new(1e300, 0.0)];
    let e = from_source(&src, &BuildParams::default()).unwrap_err();
    assert!(matches!(e, trompe_core::scene::build::BuildError::Extent { .. }), "{e}");
    assert!(e.to_string().contains("1000000 m"), "{e}");
    for bounds in [
        trompe_core::geometry::Aabb::new(DVec3::splat(-1e300), DVec3::splat(1e300)),
        trompe_core::geometry::Aabb::new(DVec3::splat(f64::NEG_INFINITY), DVec3::splat(f64::INFINITY)),
    ] {
        let map = trompe_core::scene::ground::GroundMap::new(&src, &bounds);
        let _ = map.class_at(0.0, 0.0);
        let _ = map.class_at(f64::NAN, 1e300);
    }
}
