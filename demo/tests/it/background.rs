//! Issue #19, item 4: the demo's background class. Trained on the segments that the walls and
//! furniture of the training arenas (seeds 1–3) give the pipeline, it takes most of another
//! arena's non-object segments (seed 23, never trained on) and almost none of the database's
//! testing objects (instances never trained on either).

use cartomatic_classify::data::Dataset;
use cartomatic_demo::demo;
use cartomatic_sim::SimConfig;
use cartomatic_sim::dataset::{BACKGROUND, DatasetConfig, background};

fn best_is_background(model: &cartomatic_classify::model::Model, x: &[f64]) -> bool {
    let b = model.classes.iter().position(|c| c == BACKGROUND).unwrap();
    model.predict(x).unwrap().best() == Some(b)
}

#[test]
fn the_background_class_takes_wall_pieces_and_leaves_objects() {
    let dir = std::env::temp_dir().join(format!("cartomatic-bg-{}", std::process::id()));
    let (model, _) = demo::demo_model_with(
        None,
        &dir,
        demo::Training {
            background: true,
            hard: false,
        },
    )
    .unwrap();
    assert_eq!(model.classes.len(), 11, "{:?}", model.classes);
    // Another arena's non-object segments.
    let cfg = DatasetConfig {
        seed: 23,
        arenas: 1,
        ..DatasetConfig::default()
    };
    let walls = background(&cfg, &SimConfig::default(), 40, 200);
    assert!(walls.len() >= 30, "{} segments", walls.len());
    let taken = walls
        .iter()
        .filter(|f| best_is_background(&model, &f[..]))
        .count();
    let share = taken as f64 / walls.len() as f64;
    // The database's testing objects.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/sim-db/test.csv"
    ))
    .unwrap();
    let test = Dataset::parse_csv(&text, std::path::Path::new("test.csv")).unwrap();
    let lost = (0..test.len())
        .filter(|&i| best_is_background(&model, test.row(i)))
        .count();
    let lost_share = lost as f64 / test.len() as f64;
    eprintln!(
        "background: {taken} of {} wall segments, {lost} of {} objects",
        walls.len(),
        test.len()
    );
    assert!(share >= 0.8, "{share}");
    assert!(lost_share <= 0.05, "{lost_share}");
    std::fs::remove_dir_all(&dir).ok();
}
