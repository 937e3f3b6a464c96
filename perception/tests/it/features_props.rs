//! Property tests of the global features (thesis §2.3, issue #2): the size and spread features do
//! not change under rotation and translation of an object, and hues near 0 and near 2π map to
//! nearby points of the HSV-cartesian colour space.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_perception::PointCloud;
use cartomatic_perception::features::colour::{hsv_cartesian, hsv_cartesian_block, rgb_to_hsv};
use cartomatic_perception::features::extract;
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random box-and-blob object: points on a box surface of the given extents plus a ball.
fn object(seed: u64, extents: [f64; 3]) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pts = Vec::new();
    for _ in 0..1500 {
        let mut p = Vector3::new(
            rng.gen_range(-0.5..0.5) * extents[0],
            rng.gen_range(-0.5..0.5) * extents[1],
            rng.gen_range(-0.5..0.5) * extents[2],
        );
        // Push to a random face so the object is a hollow box, like a depth sensor sees it.
        let k = rng.gen_range(0..3);
        p[k] = if rng.gen_bool(0.5) { 0.5 } else { -0.5 } * extents[k];
        pts.push(p);
    }
    for _ in 0..300 {
        let d = Vector3::new(
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
            rng.gen_range(-1.0..1.0),
        );
        pts.push(Vector3::new(extents[0] * 0.5, 0.0, 0.0) + d.normalize() * 0.05);
    }
    pts
}

fn features_of(points: &[Vector3<f64>]) -> cartomatic_perception::features::GlobalFeatures {
    let xyz: Vec<[f32; 3]> = points
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let rgb: Vec<[u8; 3]> = (0..xyz.len())
        .map(|i| [(i * 7 % 256) as u8, 120, 30])
        .collect();
    let cloud = PointCloud::unorganized(xyz, rgb);
    let all: Vec<u32> = (0..cloud.len() as u32).collect();
    extract(&cloud, &all).unwrap().features
}

proptest! {
    // Deterministic: a fixed seed, and no regression files written.
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(2),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn size_and_spread_are_invariant_under_rigid_motion(
        seed in 0u64..1000,
        // Distinct extents: with two near-equal spreads the principal axes, and so the PCA box,
        // are not defined (any rotation in that plane is as principal as another).
        ex in 0.6f64..1.0, ey in 0.25f64..0.45, ez in 0.05f64..0.15,
        roll in -3.1f64..3.1, pitch in -1.5f64..1.5, yaw in -3.1f64..3.1,
        tx in -5.0f64..5.0, ty in -5.0f64..5.0, tz in 0.5f64..5.0,
    ) {
        let pts = object(seed, [ex, ey, ez]);
        let r = Rotation3::from_euler_angles(roll, pitch, yaw);
        let t = Vector3::new(tx, ty, tz);
        let moved: Vec<_> = pts.iter().map(|p| r * p + t).collect();
        let (a, b) = (features_of(&pts), features_of(&moved));
        for k in 0..3 {
            // f32 storage of coordinates up to 5 m: micrometre-level agreement.
            prop_assert!((a.std_dev[k] - b.std_dev[k]).abs() < 1e-5, "std {:?} vs {:?}", a.std_dev, b.std_dev);
            prop_assert!((a.size[k] - b.size[k]).abs() < 1e-4, "size {:?} vs {:?}", a.size, b.size);
        }
        // Colour features do not depend on geometry at all.
        prop_assert_eq!(a.hsv_mean, b.hsv_mean);
    }

    #[test]
    fn hues_near_zero_and_near_two_pi_are_neighbours(
        v in 60u8..=255, s in 0.2f64..1.0, delta in 1u8..8,
    ) {
        // Red with a little green (H just above 0) and with a little blue (H just below 2π).
        let low = (v as f64 * (1.0 - s)).round() as u8;
        let a = [v, low.saturating_add(delta), low];
        let b = [v, low, low.saturating_add(delta)];
        let (ha, hb) = (rgb_to_hsv(a)[0], rgb_to_hsv(b)[0]);
        prop_assert!(ha < 0.5 && hb > std::f64::consts::TAU - 0.5, "hues {ha} {hb}");
        let (ca, cb) = (hsv_cartesian(a), hsv_cartesian(b));
        let d = ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2) + (ca[2] - cb[2]).powi(2)).sqrt();
        // The angular gap is ha + (2π − hb), tiny; in cartesian form the distance is at most that.
        let angular = ha + (std::f64::consts::TAU - hb);
        prop_assert!(d <= angular + 1e-9, "distance {d} for angular gap {angular}");
        prop_assert!((hb - ha) > 5.0, "angular values are far apart");
        let mut fast = Vec::new();
        hsv_cartesian_block(&[a, b], &mut fast);
        prop_assert!((fast[0][1] + fast[1][1]).abs() < 1e-5, "the vectorised form is mirror-symmetric too");
    }
}
