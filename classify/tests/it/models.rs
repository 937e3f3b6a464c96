//! Issue #4: model files and hyper-parameter validation. A model survives a save/load round trip
//! with the same predictions and `model_id`; a wrong, truncated, newer-version or edited file
//! gives a clear error; bad parameters are refused before training.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::model::{ClassifierSpec, FORMAT_VERSION, Model};
use cartomatic_classify::{Dataset, FeatureSets};
use std::path::Path;

fn iris() -> Dataset {
    Dataset::load_csv(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/tabular/iris_train.csv"
    )))
    .unwrap()
}

fn error_of(bytes: &[u8]) -> String {
    Model::from_json(bytes).err().unwrap_or_default()
}

#[test]
fn every_classifier_round_trips_through_its_file() {
    let data = iris();
    let dir = std::env::temp_dir().join(format!("cartomatic-models-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["rbf", "rbf-split-merge", "classomatic", "svm"] {
        let spec = ClassifierSpec::parse(name, &[]).unwrap();
        let sets = FeatureSets::default_for(data.dim);
        let model = Model::train(&data, &spec, &sets, 3, 7, |_, _| {}).unwrap();
        assert!(model.model_id.starts_with("sha256:"), "{name}");
        assert_eq!(model.calibration.folds, 3);
        assert_eq!(model.calibration.items.iter().sum::<usize>(), data.len());
        let path = dir.join(format!("{name}.json"));
        model.save(&path).unwrap();
        let back = Model::load(&path).unwrap();
        assert_eq!(back.model_id, model.model_id, "{name}");
        for i in 0..data.len() {
            assert_eq!(
                back.predict(data.row(i)).unwrap(),
                model.predict(data.row(i)).unwrap()
            );
        }
        assert!(
            model.predict(&[1.0, 2.0]).is_err(),
            "wrong length is an error, not a panic"
        );
        // The same data and seed give the same file.
        let again = Model::train(&data, &spec, &sets, 3, 7, |_, _| {}).unwrap();
        assert_eq!(again.model_id, model.model_id, "{name} is deterministic");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_model_files_give_clear_errors() {
    let data = iris();
    let spec = ClassifierSpec::parse("rbf-split-merge", &[]).unwrap();
    let model = Model::train(&data, &spec, &FeatureSets::default_for(4), 0, 0, |_, _| {}).unwrap();
    let json = serde_json::to_string_pretty(&model).unwrap();
    assert!(Model::from_json(json.as_bytes()).is_ok());
    assert!(error_of(&json.as_bytes()[..json.len() / 2]).contains("truncated"));
    assert!(error_of(b"# .PCD v0.7\nVERSION 0.7\n").contains("not JSON"));
    assert!(error_of(b"{\"objects\": []}").contains("no format_version"));
    let newer = json.replace(
        &format!("\"format_version\": {FORMAT_VERSION}"),
        &format!("\"format_version\": {}", FORMAT_VERSION + 1),
    );
    assert!(error_of(newer.as_bytes()).contains("newer version"));
    let edited = json.replacen("\"k\": 4.5", "\"k\": 9.5", 1);
    assert_ne!(edited, json);
    assert!(error_of(edited.as_bytes()).contains("does not match its model_id"));
    let missing = Model::load(Path::new("/nonexistent/model.json"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("cannot read"), "{missing}");
}

#[test]
fn hyper_parameters_are_validated_before_training() {
    for (name, params, want) in [
        ("rbf", vec!["sigma_coefficient=NaN"], "sigma_coefficient"),
        ("rbf", vec!["sigma_coefficient=0"], "sigma_coefficient"),
        ("rbf", vec!["learning_rate=-1"], "learning_rate"),
        ("rbf", vec!["epochs=0"], "epochs"),
        ("rbf", vec!["no_such=1"], "no_such"),
        ("rbf-split-merge", vec!["k=-4.5"], "k"),
        ("rbf-split-merge", vec!["min_points=1"], "min_points"),
        ("svm", vec!["sigma=0"], "sigma"),
        ("svm", vec!["c=-1"], "c"),
        ("knn", vec![], "classifier"),
        ("rbf", vec!["sigma_coefficient"], "key=value"),
    ] {
        let params: Vec<String> = params.into_iter().map(String::from).collect();
        let data = iris();
        let result = ClassifierSpec::parse(name, &params).and_then(|spec| {
            Model::train(&data, &spec, &FeatureSets::default_for(4), 0, 0, |_, _| {}).map(|_| ())
        });
        let e = result.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(want), "{name} {params:?}: {e:?}");
    }
    // A class with fewer points than split-and-merge's minimum.
    let mut data = iris();
    let keep: Vec<usize> = (0..data.len())
        .filter(|&i| data.y[i] != 0 || i % 10 == 0)
        .collect();
    data.x = keep.iter().flat_map(|&i| data.row(i).to_vec()).collect();
    data.y = keep.iter().map(|&i| data.y[i]).collect();
    let spec = ClassifierSpec::parse("rbf-split-merge", &[]).unwrap();
    let e = Model::train(&data, &spec, &FeatureSets::default_for(4), 0, 0, |_, _| {})
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("training points"), "{e}");
}
