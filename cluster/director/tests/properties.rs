//! Properties of eq. 3 and 4 over every input, NaN-free edges included
//! (the numerics suite, `trompe bench numerics`, measures the same edges).

use proptest::prelude::*;
use trompe_director::{allowed_motion, reuse_frames};

fn magnitude() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(f64::INFINITY), 1e-300..1e-3f64, 1e-3..1e3f64, 1e3..1e300f64]
}

proptest! {
    /// Eq. 4: never NaN or negative, fewer frames at a higher speed, more
    /// for more allowed motion.
    #[test]
    fn reuse_is_monotone(f in magnitude(), g in magnitude(), v in magnitude(), w in magnitude()) {
        let r = reuse_frames(f, 60.0, v);
        prop_assert!(r >= 0.0, "R({f}, {v}) = {r}");
        let (v0, v1) = (v.min(w), v.max(w));
        prop_assert!(reuse_frames(f, 60.0, v1) <= reuse_frames(f, 60.0, v0));
        let (f0, f1) = (f.min(g), f.max(g));
        prop_assert!(reuse_frames(f1, 60.0, v) >= reuse_frames(f0, 60.0, v));
    }

    /// Eq. 3: never NaN or negative, zero from z <= d, growing with z
    /// beyond d and as the content flattens.
    #[test]
    fn allowed_motion_is_monotone(z in 1e-3..1e5f64, dz in 0.0..1e4f64, d in 0.0..1e3f64, dd in 0.0..1e3f64) {
        let f = allowed_motion(z, d, 1.0, 512.0);
        prop_assert!(f >= 0.0, "f({z}, {d}) = {f}");
        if z <= d {
            prop_assert_eq!(f, 0.0);
        }
        prop_assert!(allowed_motion(z + dz, d, 1.0, 512.0) >= f);
        prop_assert!(allowed_motion(z, (d - dd).max(0.0), 1.0, 512.0) >= f);
    }
}
