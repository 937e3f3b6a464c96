//! Issue #19, item 2: robots whose localisations drift apart put one object in two places;
//! with `[association.drift]` the server learns their relative drift from the objects they
//! both see, and the map keeps one object each.

use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::Observation;

fn template() -> Observation {
    serde_json::from_str(include_str!("../../../data/observation.json")).unwrap()
}

/// Twelve objects 1.5 m apart around (6, 4).
fn objects() -> Vec<[f64; 2]> {
    (0..12)
        .map(|k| [3.0 + 1.5 * (k % 4) as f64, 2.5 + 1.5 * (k / 4) as f64])
        .collect()
}

/// `robot` at (6, 4) reports every object `offset` off (its pose drifted by that much), in
/// frame `frame` at `t_ms`.
fn frame(robot: &str, frame: u64, t_ms: u64, offset: [f64; 2]) -> Vec<Observation> {
    let base = template();
    objects()
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let mut o = base.clone();
            o.robot_id = robot.to_owned();
            o.frame_seq = frame;
            o.object_index = k as u32;
            o.stamp_ns = 1_765_560_000_000_000_000 + t_ms * 1_000_000;
            o.robot_pose.position = [6.0 + offset[0], 4.0 + offset[1], 0.0];
            o.position = [p[0] + offset[0], p[1] + offset[1], 0.2];
            o
        })
        .collect()
}

/// r2's drift after `t` s: 2 cm/s east, 0.5 cm/s north (0.8 m and 0.2 m after 40 s).
fn offset(t: f64) -> [f64; 2] {
    [0.02 * t, 0.005 * t]
}

/// r1 (no drift) and r2 (drifting) see the twelve objects once a second each for 40 s.
fn run(drift: bool) -> World {
    let mut cfg = CoreConfig::default();
    cfg.association.drift.enabled = drift;
    let mut world = World::new(cfg);
    for k in 0..40u64 {
        for o in frame("r1", k, k * 1000, [0.0, 0.0]) {
            world.ingest(&o);
        }
        for o in frame("r2", k, k * 1000 + 500, offset(k as f64 + 0.5)) {
            world.ingest(&o);
        }
    }
    world
}

#[test]
fn drifting_robots_get_one_object_each_as_their_drift_is_followed() {
    let without = run(false).objects(&Default::default()).len();
    assert!(without >= 20, "without drift estimation: {without} objects");
    let world = run(true);
    let objects = world.objects(&Default::default());
    assert_eq!(objects.len(), 12, "{objects:#?}");
    // Only relative drift is observable: r2's estimate minus r1's is its offset.
    let (r1, r2) = (world.drift("r1").unwrap(), world.drift("r2").unwrap());
    let rel = r2.mean - r1.mean;
    let [dx, dy] = offset(39.5);
    assert!(r2.updates > 100 && r1.updates > 100, "{r1:?} {r2:?}");
    assert!(
        (rel.x - dx).abs() < 0.1 && (rel.y - dy).abs() < 0.1,
        "relative drift {rel:?}, true ({dx}, {dy})"
    );
    // Every object is near its place: between the two robots' views, not off by r2's drift.
    for o in &objects {
        let near = objects_near(o.position);
        assert!(near < 0.4, "{:?} is {near} m from every object", o.position);
    }
}

fn objects_near(p: [f64; 3]) -> f64 {
    objects()
        .iter()
        .map(|q| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(f64::INFINITY, f64::min)
}
