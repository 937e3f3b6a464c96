//! Issue #2 regression: segmentation quality on the 12 labelled mOSD table-top scenes.
//!
//! For each ground-truth object (object id = label / 10 for labels ≥ 20), the best IoU with a
//! found object; an object is recovered at IoU ≥ 0.7. The peer (Open3D 0.20: RANSAC plane, then
//! DBSCAN at eps 0.01 m) recovers 23 of 59 (`bench/compare-mosd.sh`). The floors below are this
//! pipeline's own figures with the default parameters (the same for every file): the test fails
//! if any file falls below them.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_perception::eval::{best_iou_per_object, mosd_object_id};
use cartomatic_perception::{FloorMode, Perception, PerceptionConfig, SegmentationMode};

/// (file, objects, recovered by connectivity, recovered by edge-aware).
const EXPECTED: [(&str, usize, usize, usize); 12] = [
    ("learn0", 2, 2, 2),
    ("learn17", 2, 0, 2),
    ("learn25", 2, 0, 2),
    ("learn36", 3, 1, 1),
    ("test0", 2, 2, 2),
    ("test16", 3, 0, 3),
    ("test24", 2, 2, 2),
    ("test31", 3, 1, 3),
    ("test35", 4, 2, 3),
    ("test50", 7, 3, 7),
    ("test55", 14, 6, 11),
    ("test60", 15, 4, 9),
];

fn recovered(mode: SegmentationMode) -> Vec<(String, usize, usize, Vec<f64>)> {
    let mut config = PerceptionConfig::default();
    config.segmentation.mode = mode;
    let mut perception = Perception::new(config);
    EXPECTED
        .iter()
        .map(|(name, _, _, _)| {
            let cloud = common::load(&format!("labeled_mosd/{name}.pcd"));
            let labels = cloud.labels.clone().expect("mOSD files have labels");
            let frame = perception.process(&cloud, &FloorMode::Auto);
            let segments: Vec<Vec<u32>> = frame.objects.into_iter().map(|o| o.indices).collect();
            let scores = best_iou_per_object(&labels, &segments, mosd_object_id);
            let ious: Vec<f64> = scores.iter().map(|s| s.best_iou).collect();
            let rec = ious.iter().filter(|&&i| i >= 0.7).count();
            (name.to_string(), scores.len(), rec, ious)
        })
        .collect()
}

fn check(
    mode: SegmentationMode,
    pick: impl Fn(&(&str, usize, usize, usize)) -> usize,
    goal: usize,
) {
    let results = recovered(mode);
    let mut total = 0;
    for ((name, objects, rec, ious), expected) in results.iter().zip(&EXPECTED) {
        eprintln!("{mode:?} {name:<8} {rec:>2}/{objects:<2} {ious:.3?}");
        assert_eq!(*objects, expected.1, "{name}: ground-truth object count");
        assert!(
            *rec >= pick(expected),
            "{name}: {rec} recovered, expected at least {}",
            pick(expected)
        );
        total += rec;
    }
    eprintln!("{mode:?}: {total} of 59");
    assert!(
        total >= goal,
        "{mode:?} recovered {total} of 59, goal {goal}"
    );
    // Both modes find every object of the two box scenes.
    for name in ["learn0", "test0"] {
        let (_, objects, rec, _) = results.iter().find(|r| r.0 == name).unwrap();
        assert_eq!(rec, objects, "{name}: box scene objects");
    }
}

#[test]
fn issue2_connectivity_matches_the_open3d_peer() {
    check(SegmentationMode::Connectivity, |e| e.2, 23);
}

#[test]
fn issue2_edge_aware_recovers_at_least_45_of_59() {
    check(SegmentationMode::EdgeAware, |e| e.3, 45);
}
