//! The gateway's input from clients under hostile bytes, as a fuzz harness
//! that runs as an ordinary test (proptest; `PROPTEST_CASES` sets how many
//! cases, and failures are kept in `proptest-regressions/` and run first):
//! - any bytes, and a real Hello with bytes flipped, cut or inserted, are
//!   decoded as a ClientMessage and put to admission: none panics, and
//!   nothing but the real answer is admitted;
//! - viewpoints with any numbers in every field (NaN, infinities, 1e308,
//!   any viewport) and in any order are taken or refused by a session with
//!   an error: none panics, and the work asked for stays within the scene.

use proptest::prelude::*;
use prost::Message as _;
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use trompe_core::scene::{synthetic, Scene};
use trompe_director::session::Session;
use trompe_director::Settings;
use trompe_gateway::auth::{self, Challenge, Token};
use trompe_proto::v1::{self as pb, client_message::Body, ClientMessage};

fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -300.0..300.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(1e308),
        1 => Just(-1e308),
        1 => Just(f64::MIN_POSITIVE),
        1 => any::<f64>(),
    ]
}

fn vec3() -> impl Strategy<Value = Option<pb::Vec3>> {
    prop::option::weighted(0.95, (number(), number(), number()).prop_map(|(x, y, z)| pb::Vec3 { x, y, z }))
}

fn size() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 1u32..400, 1 => Just(0u32), 1 => Just(8192u32), 1 => Just(8193u32), 1 => any::<u32>()]
}

fn viewpoint() -> impl Strategy<Value = pb::Viewpoint> {
    // Mostly a camera that could be real (over the campus, looking about),
    // so that the director's work is reached; the rest any numbers at all.
    let sane = (-320.0..320.0f64, -320.0..320.0f64, 1.0..80.0f64, 0.0..360.0f64, -89.0..89.0f64).prop_map(|(x, y, z, yaw, pitch)| {
        let (a, p) = (f64::to_radians(yaw), f64::to_radians(pitch));
        (
            Some(pb::Vec3 { x, y, z }),
            Some(pb::Vec3 { x: p.cos() * a.cos(), y: p.cos() * a.sin(), z: p.sin() }),
            Some(pb::Vec3 { x: 0.0, y: 0.0, z: 1.0 }),
        )
    });
    let pose = prop_oneof![3 => sane, 1 => (vec3(), vec3(), vec3())];
    (0u64..50, pose, prop_oneof![3 => 30.0..100.0f64, 1 => number()], size(), size(), number(), vec3()).prop_map(
        |(seq, (position, forward, up), fov_y_deg, width, height, client_time_ms, velocity)| pb::Viewpoint {
            seq,
            position,
            forward,
            up,
            fov_y_deg,
            width,
            height,
            client_time_ms,
            velocity,
        },
    )
}

#[test]
fn viewpoint_cases_reach_the_director() {
    // The property test's own cases: in a quarter of the sessions or more some viewpoint must
    // ask for renders, for it to test the director and not only refusals.
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    // Seeded: the same 64 cases every run.
    let config = Config { cases: 64, failure_persistence: None, ..Config::default() };
    let mut runner = TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha));
    let (taken, decided) = (std::cell::Cell::new(0u64), std::cell::Cell::new(0u64));
    runner
        .run(&prop::collection::vec(viewpoint(), 1..6), |vps| {
            let mut session = Session::new(2, scene(), Settings::default());
            let mut asked = false;
            for vp in vps {
                asked |= session.viewpoint(&vp).is_ok_and(|w| !w.submit.is_empty());
            }
            taken.set(taken.get() + 1);
            decided.set(decided.get() + asked as u64);
            Ok(())
        })
        .unwrap();
    let (taken, decided) = (taken.get(), decided.get());
    assert!(decided * 4 >= taken, "only {decided} of {taken} sessions asked for renders");
}

fn scene() -> Arc<Scene> {
    static SCENE: OnceLock<Arc<Scene>> = OnceLock::new();
    SCENE
        .get_or_init(|| Arc::new(synthetic::generate(&synthetic::Params { size: 640.0, tiles: 4, buildings: 4, ..Default::default() })))
        .clone()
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

fn mutate(mut bytes: Vec<u8>, mutations: Vec<Mutation>) -> Vec<u8> {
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
    bytes
}

proptest! {
    // Failing cases are kept beside this file and run first next time: the
    // corpus the suite replays (`PROPTEST_CASES` sets how many new ones).
    #![proptest_config(ProptestConfig {
        failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::Direct("tests/fuzz.proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn any_bytes_as_a_first_message_are_refused(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let key = Token::new("sesame").key();
        if let Ok(first) = ClientMessage::decode(bytes.as_slice()) {
            let refused = auth::admit(first, Challenge::new(Duration::from_secs(10)), &key);
            prop_assert!(refused.is_err(), "random bytes were admitted");
        }
    }

    #[test]
    fn a_real_answer_mutated_is_refused_unless_unchanged(mutations in prop::collection::vec(mutation(), 1..4)) {
        let token = Token::new("sesame");
        let challenge = Challenge::new(Duration::from_secs(10));
        let hello = auth::answer(&token, &challenge.message(), "fuzz");
        let genuine = ClientMessage { body: Some(Body::Hello(hello)) };
        let bytes = mutate(genuine.encode_to_vec(), mutations);
        if let Ok(first) = ClientMessage::decode(bytes.as_slice()) {
            let admitted = auth::admit(first.clone(), challenge, &token.key()).is_ok();
            // Only a message that still says what the genuine one says gets in.
            prop_assert_eq!(admitted, first == genuine, "{:?}", first);
        }
    }

    #[test]
    fn any_viewpoints_are_taken_or_refused_and_ask_only_for_the_scene(vps in prop::collection::vec(viewpoint(), 1..6)) {
        let scene = scene();
        let mut session = Session::new(1, scene.clone(), Settings::default());
        for vp in vps {
            let seq = vp.seq;
            match session.viewpoint(&vp) {
                Ok(work) => {
                    let mut objects: Vec<u32> = work.submit.iter().map(|j| j.key.object).collect();
                    objects.sort_unstable();
                    objects.dedup();
                    prop_assert_eq!(objects.len(), work.submit.len(), "one job per object");
                    prop_assert!(objects.iter().all(|o| (*o as usize) < scene.objects.len()), "{:?}", objects);
                    for j in &work.submit {
                        prop_assert!(j.priority.is_finite(), "object {} at priority {}", j.key.object, j.priority);
                        prop_assert!(j.target.texels() <= 4 * 2048 * 1536, "object {}: {} texels", j.key.object, j.target.texels());
                    }
                }
                Err(e) => prop_assert!(e.to_string().contains(&seq.to_string()), "{}", e),
            }
        }
    }
}
