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
    100.0 * report(train, test, name, params, single).correct_rate
}

fn report(train: &Dataset, test: &Dataset, name: &str, params: &[&str], single: bool) -> Report {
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
    Report::evaluate(&model, test, single).unwrap()
}

/// Issue #19, item 1: with their defaults, as a new user trains them, the multi-label
/// classifiers keep the true class in the set at least as often as scikit-learn's 1-NN minus 2
/// points, split-and-merge with a false-positive rate (FP / CR) of at most 50 %, and the SVM is
/// within 1 point of scikit-learn's SVC (gamma="scale"). The thesis preset still gives what it
/// gave: the radius of 3-D sets admits almost nothing of wine's 13-D set.
#[test]
fn the_defaults_scale_with_the_dimension() {
    // (data, scikit-learn 1-NN, SVC default: the README of ../shared/data/tabular)
    for (name, one_nn, svc) in [
        ("iris", 96.49, 96.49),
        ("wine", 95.59, 100.0),
        ("digits", 97.36, 97.80),
    ] {
        let (train, test) = load(name);
        let sm = report(&train, &test, "rbf-split-merge", &[], false);
        let rbf = report(&train, &test, "rbf", &[], false);
        let svm = accuracy(&train, &test, "svm", &[], false);
        let (cr, fp) = (100.0 * sm.correct_rate, 100.0 * sm.false_positive_rate);
        eprintln!(
            "{name:7} split-and-merge CR {cr:6.2} FP {fp:5.1}; conventional CR {:6.2} FP {:5.1}; svm {svm:6.2}",
            100.0 * rbf.correct_rate,
            100.0 * rbf.false_positive_rate
        );
        assert!(cr >= one_nn - 2.0, "{name}: split-and-merge CR {cr:.2}");
        assert!(fp <= 50.0, "{name}: split-and-merge FP {fp:.1}");
        assert!(
            100.0 * rbf.correct_rate >= one_nn - 2.0,
            "{name}: conventional CR {:.2}",
            100.0 * rbf.correct_rate
        );
        assert!(svm >= svc - 1.0, "{name}: SVM {svm:.2} vs SVC {svc}");
    }
    let (train, test) = load("wine");
    let thesis = report(&train, &test, "rbf-split-merge", &["preset=thesis"], false);
    assert!(thesis.correct_rate < 0.2, "{}", thesis.correct_rate);
    let sigma_one = accuracy(&train, &test, "svm", &["preset=thesis"], false);
    assert!(sigma_one < 95.0, "{sigma_one}");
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
        // The thesis's settings, whose figures these floors keep (the defaults are checked by
        // `the_defaults_scale_with_the_dimension`).
        let split_merge = accuracy(&train, &test, "rbf-split-merge", &["preset=thesis"], true);
        let svm_thesis = accuracy(&train, &test, "svm", &["preset=thesis"], false);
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
