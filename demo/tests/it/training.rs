//! Issue #19, item 2: with `--hard`, the demo's model learns the hard arena's views too. Its
//! training rows are views of hard arenas (objects in touching clusters) through the hard
//! arena's perception, in the embedded database's columns.

use cartomatic_classify::data::Dataset;
use cartomatic_demo::demo;
use cartomatic_sim::dataset::DatasetConfig;

#[test]
fn the_hard_arenas_views_are_training_rows_of_the_embedded_databases_form() {
    let header = include_str!("../../../data/sim-db/train.csv")
        .lines()
        .next()
        .unwrap();
    let columns = header.split(',').count();
    // One hard arena, two views of each of its 60 objects.
    let config = DatasetConfig {
        arenas: 1,
        views: 2,
        ..DatasetConfig::default()
    };
    let rows = demo::hard_training_rows(&config);
    let n = rows.lines().count();
    // The training share (62 %) of the views that found their object: of 120 views, as the
    // hard arena holds 60 objects (a default arena's 30 would give at most 38 rows).
    assert!((40..=80).contains(&n), "{n} rows");
    let data = Dataset::parse_csv(&format!("{header}\n{rows}"), "hard.csv".as_ref()).unwrap();
    assert_eq!(data.dim, 12);
    // Every class of the arena (60 objects, the ten classes in turn) is there.
    assert_eq!(data.classes.len(), 10, "{:?}", data.classes);
    assert!(rows.lines().all(|l| l.split(',').count() == columns));
}
