//! Issue #4 on real data (`../shared/data/tabular`: iris, wine, digits; scikit-learn 1.9.1
//! references in its README). Every classifier goes through the model path a robot uses
//! (z-scores from the training file, then the classifier): Classomatic with the whole training
//! set and general covariance stays within 1 point of scikit-learn's 1-nearest-neighbour, and
//! the split-and-merge RBF networks in single-label mode and the SVM baseline keep their
//! measured figures (floors 2-3 points below them).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::report::Report;
use cartomatic_classify::{Dataset, FeatureSets};
use std::path::Path;

fn load(name: &str) -> (Dataset, Dataset) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/tabular/");
    let train = Dataset::load_csv(&Path::new(dir).join(format!("{name}_train.csv"))).unwrap();
    let test = Dataset::load_csv(&Path::new(dir).join(format!("{name}_test.csv")))
        .unwrap()
        .with_classes(&train.classes)
        .unwrap();
    (train, test)
}

fn accuracy(train: &Dataset, test: &Dataset, name: &str, params: &[&str], single: bool) -> f64 {
    let params: Vec<String> = params.iter().map(|s| s.to_string()).collect();
    let spec = ClassifierSpec::parse(name, &params).unwrap();
    let model = Model::train(
        train,
        &spec,
        &FeatureSets::default_for(train.dim),
        0,
        0,
        |_, _| {},
    )
    .unwrap();
    100.0 * Report::evaluate(&model, test, single).unwrap().correct_rate
}

#[test]
fn classifiers_on_iris_wine_and_digits() {
    // (data, scikit-learn 1-NN, split-and-merge single-label floor, SVM scaled floor)
    for (name, one_nn, sm_floor, svm_floor) in [
        ("iris", 96.49, 97.0, 94.0),
        ("wine", 95.59, 90.0, 98.0),
        ("digits", 97.36, 93.0, 95.5),
    ] {
        let (train, test) = load(name);
        let classomatic = accuracy(
            &train,
            &test,
            "classomatic",
            &[
                "distance=euclidean",
                "covariance=general",
                "weighting=false",
            ],
            false,
        );
        let mahalanobis = accuracy(
            &train,
            &test,
            "classomatic",
            &[
                "distance=mahalanobis",
                "covariance=general",
                "weighting=false",
            ],
            false,
        );
        let split_merge = accuracy(&train, &test, "rbf-split-merge", &[], true);
        let svm_thesis = accuracy(&train, &test, "svm", &[], false);
        let svm_scaled = accuracy(&train, &test, "svm", &["scaled=true"], false);
        eprintln!(
            "{name:7} 1-NN ref {one_nn:6.2}  classomatic (euclidean, general) {classomatic:6.2}  (mahalanobis) {mahalanobis:6.2}  split-merge single-label {split_merge:6.2}  svm σ=1 {svm_thesis:6.2}  svm scaled {svm_scaled:6.2}"
        );
        assert!(
            classomatic >= one_nn - 1.0,
            "{name}: classomatic {classomatic:.2} vs 1-NN {one_nn}"
        );
        assert!(
            split_merge >= sm_floor,
            "{name}: split-and-merge {split_merge:.2}"
        );
        assert!(svm_scaled >= svm_floor, "{name}: SVM {svm_scaled:.2}");
    }
}
