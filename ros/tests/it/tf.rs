//! The TF buffer: chains, interpolation, static edges, loops, missing links, old samples.

use cartomatic_ros::tf::{TfBuffer, TfError};
use nalgebra::{Point3, UnitQuaternion};

const S: u64 = 1_000_000_000;

fn yaw(q: f64) -> [f64; 4] {
    let r = UnitQuaternion::from_euler_angles(0.0, 0.0, q);
    [r.i, r.j, r.k, r.w]
}

fn buffer() -> TfBuffer {
    let mut tf = TfBuffer::new(10.0);
    // REP-105: map → odom → base_link → camera_link → camera_optical.
    tf.insert("map", "odom", 0, [1.0, 0.0, 0.0], yaw(0.0), true)
        .expect("static");
    tf.insert(
        "odom",
        "base_link",
        10 * S,
        [0.0, 0.0, 0.0],
        yaw(0.0),
        false,
    )
    .expect("t10");
    tf.insert(
        "odom",
        "base_link",
        12 * S,
        [2.0, 0.0, 0.0],
        yaw(std::f64::consts::FRAC_PI_2),
        false,
    )
    .expect("t12");
    tf.insert(
        "base_link",
        "camera_link",
        0,
        [0.1, 0.0, 0.5],
        yaw(0.0),
        true,
    )
    .expect("static");
    tf
}

#[test]
fn a_chain_is_composed_and_interpolated_at_the_stamp() {
    let tf = buffer();
    let m = tf.lookup("map", "camera_link", 11 * S).expect("chain");
    // At t = 11: base_link at x = 1 in odom, yaw 45°; odom at x = 1 in map.
    let p = m * Point3::origin();
    let c = std::f64::consts::FRAC_1_SQRT_2;
    assert!((p.x - (2.0 + 0.1 * c)).abs() < 1e-9, "{p}");
    assert!((p.y - 0.1 * c).abs() < 1e-9, "{p}");
    assert!((p.z - 0.5).abs() < 1e-9);
    // The inverse lookup is the inverse.
    let back = tf.lookup("camera_link", "map", 11 * S).expect("inverse");
    assert!(((back * m).to_homogeneous() - nalgebra::Matrix4::identity()).norm() < 1e-9);
    // A leading slash is tolerated.
    assert!(tf.lookup("/map", "/camera_link", 11 * S).is_ok());
}

#[test]
fn no_extrapolation_but_static_edges_hold_at_any_time() {
    let tf = buffer();
    let e = tf
        .lookup("map", "camera_link", 13 * S)
        .expect_err("after the last sample");
    assert_eq!(e.kind(), "tf_extrapolation");
    // Below the dynamic edge only static ones: any time.
    assert!(tf.lookup("base_link", "camera_link", 99 * S).is_ok());
}

#[test]
fn missing_links_and_loops_are_errors() {
    let mut tf = buffer();
    let e = tf
        .lookup("map", "laser", 11 * S)
        .expect_err("unknown frame");
    assert!(matches!(e, TfError::MissingLink { .. }));
    tf.insert("world", "laser", 0, [0.0; 3], yaw(0.0), true)
        .expect("other tree");
    assert_eq!(
        tf.lookup("map", "laser", 11 * S).map_err(|e| e.kind()),
        Err("tf_missing_link")
    );
    // map's parent becomes camera_link: a loop.
    tf.insert("camera_link", "map", 0, [0.0; 3], yaw(0.0), true)
        .expect("stored");
    assert_eq!(
        tf.lookup("map", "camera_link", 11 * S)
            .map_err(|e| e.kind()),
        Err("tf_loop")
    );
}

#[test]
fn out_of_order_samples_are_sorted_and_too_old_ones_refused() {
    let mut tf = TfBuffer::new(2.0);
    tf.insert(
        "odom",
        "base_link",
        20 * S,
        [2.0, 0.0, 0.0],
        yaw(0.0),
        false,
    )
    .expect("t20");
    tf.insert(
        "odom",
        "base_link",
        19 * S,
        [1.0, 0.0, 0.0],
        yaw(0.0),
        false,
    )
    .expect("t19, late");
    let p = tf
        .lookup("odom", "base_link", 19 * S + S / 2)
        .expect("between")
        * Point3::origin();
    assert!((p.x - 1.5).abs() < 1e-9);
    let e = tf
        .insert("odom", "base_link", 10 * S, [0.0; 3], yaw(0.0), false)
        .expect_err("older than the cache");
    assert_eq!(e.kind(), "tf_out_of_order");
    for (bad, why) in [
        (
            tf.insert("a", "a", 0, [0.0; 3], yaw(0.0), false),
            "self parent",
        ),
        (
            tf.insert("a", "b", 0, [f64::NAN, 0.0, 0.0], yaw(0.0), false),
            "NaN",
        ),
        (
            tf.insert("a", "b", 0, [0.0; 3], [0.0; 4], false),
            "zero quaternion",
        ),
        (tf.insert("", "b", 0, [0.0; 3], yaw(0.0), false), "empty"),
    ] {
        assert_eq!(bad.map_err(|e| e.kind()), Err("tf_invalid"), "{why}");
    }
}
