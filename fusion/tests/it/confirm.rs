//! Issue #19, item 2: an object one robot alone saw is confirmed (no longer `tentative`) after
//! `[association] confirm_solo_frames` frames, 3 by default; seen by two robots, after two.

use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::{Candidate, ObjectStatus, Observation};

/// The map's statuses after each frame of `robots` (one view of a box at (3, 2) per frame).
fn statuses(robots: &[&str], solo_frames: u64) -> Vec<ObjectStatus> {
    let mut cfg = CoreConfig::default();
    cfg.association.confirm_solo_frames = solo_frames;
    let mut world = World::new(cfg);
    let base: Observation =
        serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
    let mut out = Vec::new();
    for (k, robot) in robots.iter().enumerate() {
        let mut o = base.clone();
        o.robot_id = (*robot).into();
        o.frame_seq = k as u64;
        o.object_index = 0;
        o.stamp_ns = 1_765_560_000_000_000_000 + k as u64 * 200_000_000;
        o.robot_pose.position = [3.0, 0.5, 0.0];
        o.position = [3.0, 2.0, 0.15];
        o.size = [0.4, 0.3, 0.3];
        o.candidates = vec![Candidate {
            class: "blue_box".into(),
            score: 0.95,
            member: true,
        }];
        world.ingest(&o);
        let objects = world.objects(&Default::default());
        assert_eq!(objects.len(), 1, "{objects:?}");
        out.push(objects[0].status);
    }
    out
}

#[test]
fn one_robot_confirms_in_three_frames_and_two_robots_in_two() {
    use ObjectStatus::Tentative;
    let s = statuses(&["r1", "r1", "r1"], 3);
    assert_eq!(&s[..2], &[Tentative, Tentative]);
    assert_ne!(s[2], Tentative);
    let s = statuses(&["r1", "r2"], 3);
    assert_eq!(s[0], Tentative);
    assert_ne!(s[1], Tentative);
    // The former rule, two frames of one robot, is `confirm_solo_frames = 2`.
    let s = statuses(&["r1", "r1"], 2);
    assert_ne!(s[1], Tentative);
}

#[test]
fn no_solo_frames_is_refused() {
    let mut cfg = CoreConfig::default();
    cfg.association.confirm_solo_frames = 0;
    let e = cfg.association.validate().unwrap_err().to_string();
    assert!(e.contains("association.confirm_solo_frames"), "{e}");
}
