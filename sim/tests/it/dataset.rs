//! Issue #3: the labelled database from simulated views (small run): deterministic, pure
//! segments only, every class present, the split stratified over instances.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_sim::SimConfig;
use cartomatic_sim::dataset::{DatasetConfig, build, one_nn_accuracy};
use std::collections::HashMap;

#[test]
fn small_database_is_deterministic_pure_and_stratified() {
    let config = DatasetConfig {
        seed: 5,
        arenas: 1,
        views: 3,
        split_levels: 2,
        ..DatasetConfig::default()
    };
    let sim = SimConfig::default();
    let (a, report) = build(&config, &sim, |_, _| {});
    let (b, _) = build(&config, &sim, |_, _| {});
    assert_eq!(a, b, "same seed, same database");
    assert_eq!(report.views, 30 * 3);
    assert_eq!(report.views, a.len() + report.not_found + report.impure);
    assert!(a.len() >= 45, "only {} samples", a.len());
    assert!(a.iter().all(|s| s.purity >= 0.8));
    assert!(a.iter().all(|s| s.split.len() == 2 * 12));
    let mut classes: HashMap<usize, (usize, usize)> = HashMap::new();
    for s in &a {
        let e = classes.entry(s.class).or_default();
        if s.train { e.0 += 1 } else { e.1 += 1 }
    }
    assert_eq!(classes.len(), 10, "every class present");
    // All views of one instance are on one side of the split.
    let mut side: HashMap<(u64, u32), bool> = HashMap::new();
    for s in &a {
        assert_eq!(*side.entry((s.seed, s.object)).or_insert(s.train), s.train);
    }
    let acc = one_nn_accuracy(&a).unwrap();
    assert!((0.0..=1.0).contains(&acc));
}
