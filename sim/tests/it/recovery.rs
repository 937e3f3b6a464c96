//! Issue #3: the simulator is deterministic, and the perception pipeline recovers the objects it
//! shows. Over 280 frames from four seeds and seven robots, every object with at least 500
//! visible pixels is scored by its best IoU with a found segment.
//!
//! The robot's perception parameters are used (`SimConfig::perception`: footprint merging with
//! compact groups, wall removal). The goal is 95 % at IoU ≥ 0.7; measured: 96.1 % (610
//! of 635). The misses are objects a few centimetres from a wall that stay joined to it, and
//! chairs whose thin legs vanish at depth edges so that a part falls outside the group.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_perception::eval::best_iou_per_object;
use cartomatic_perception::io::encode_pcd;
use cartomatic_perception::{FloorMode, Perception};
use cartomatic_sim::{SimConfig, Simulation};

/// Share of visible objects that must be recovered (the goal).
const RECOVERY_FLOOR: f64 = 0.95;

#[test]
fn same_seed_same_frames_byte_for_byte() {
    let c = SimConfig::default();
    let (a, b) = (Simulation::new(11, &c), Simulation::new(11, &c));
    assert_eq!(a.arena.ground_truth(), b.arena.ground_truth());
    for (r, t) in [(0, 0.0), (3, 17.5), (6, 60.0)] {
        let (fa, fb) = (a.frame(r, t), b.frame(r, t));
        assert_eq!(
            encode_pcd(&fa.cloud),
            encode_pcd(&fb.cloud),
            "robot {r} at {t} s"
        );
        assert_eq!(fa.reported_pose, fb.reported_pose);
    }
    let other = Simulation::new(12, &c);
    assert_ne!(
        encode_pcd(&a.frame(0, 5.0).cloud),
        encode_pcd(&other.frame(0, 5.0).cloud)
    );
}

#[test]
fn perception_recovers_the_visible_objects() {
    let c = SimConfig::default();
    let mut perception = Perception::new(c.perception());
    let (mut scored, mut recovered) = (0usize, 0usize);
    let mut misses = Vec::new();
    for seed in [1u64, 2, 3, 4] {
        let sim = Simulation::new(seed, &c);
        let mode = FloorMode::Calibrated(c.extrinsic().robot_from_camera());
        for r in 0..sim.robots.len() {
            for k in 0..10 {
                let t = 5.0 + 13.0 * k as f32;
                let frame = sim.frame(r, t);
                let labels = frame.cloud.labels.clone().unwrap();
                let result = perception.process(&frame.cloud, &mode);
                let segments: Vec<Vec<u32>> =
                    result.objects.into_iter().map(|o| o.indices).collect();
                for s in best_iou_per_object(&labels, &segments, |l| (l > 0).then_some(l)) {
                    if s.points < 500 {
                        continue;
                    }
                    scored += 1;
                    if s.best_iou >= 0.7 {
                        recovered += 1;
                    } else {
                        misses.push((seed, r, t, s.object, s.points, s.best_iou));
                    }
                }
            }
        }
    }
    let share = recovered as f64 / scored as f64;
    eprintln!(
        "recovered {recovered} of {scored} visible objects ({:.1} %)",
        100.0 * share
    );
    for m in &misses {
        eprintln!(
            "  miss: seed {} r{} t {} object {} ({} px) IoU {:.2}",
            m.0,
            m.1 + 1,
            m.2,
            m.3,
            m.4,
            m.5
        );
    }
    assert!(
        scored >= 100,
        "only {scored} objects seen: the test sees too little"
    );
    assert!(
        share >= RECOVERY_FLOOR,
        "recovered {:.1} % of visible objects",
        100.0 * share
    );
}
