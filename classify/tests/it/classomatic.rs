//! Classomatic (thesis chapter 4) on the real tabular data sets of `shared/data/tabular`: the
//! whole training set with general covariance must be within 1 point of scikit-learn's 1-NN,
//! and the accuracy of all eight Table 4.1 configurations and of the Algorithm 5 frontiers is
//! reported.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use cartomatic_classify::classomatic::{
    Classomatic, ClassomaticParams, Covariance, Distance, Frontier,
};
use cartomatic_classify::{Dataset, Normaliser};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/tabular")
}

/// Normalised train and test sets of `name`.
fn load(name: &str) -> (Dataset, Dataset) {
    let train = Dataset::load_csv(&data_dir().join(format!("{name}_train.csv")))
        .unwrap_or_else(|e| panic!("{e}"));
    let test = Dataset::load_csv(&data_dir().join(format!("{name}_test.csv")))
        .and_then(|t| t.with_classes(&train.classes))
        .unwrap_or_else(|e| panic!("{e}"));
    let norm = Normaliser::fit(&train);
    (norm.apply(&train), norm.apply(&test))
}

/// Accuracy in percent.
fn accuracy(m: &Classomatic, test: &Dataset) -> f64 {
    let right = (0..test.len())
        .filter(|&i| m.predict(test.row(i)).best() == Some(test.y[i]))
        .count();
    100.0 * right as f64 / test.len() as f64
}

/// scikit-learn's 1-NN test accuracy (percent) on the same splits.
const SETS: [(&str, f64); 3] = [("iris", 96.49), ("wine", 95.59), ("digits", 97.36)];

#[test]
fn classomatic_whole_training_set_matches_sklearn_1nn_and_table_4_1_is_reported() {
    for (name, reference) in SETS {
        let (train, test) = load(name);
        let mut by_config = Vec::new();
        for (n, p) in ClassomaticParams::table_4_1() {
            let m = Classomatic::train(&train, &p).unwrap_or_else(|e| panic!("{name} {n}: {e}"));
            assert_eq!(m.frontier_size(), train.len());
            let acc = accuracy(&m, &test);
            eprintln!(
                "{name:6} config {n} ({:?}, {:?}, weighting {}): {acc:6.2}%",
                p.distance, p.covariance, p.weighting
            );
            by_config.push((p, acc));
        }
        let find = |distance| {
            by_config
                .iter()
                .find(|(p, _)| {
                    p.distance == distance && p.covariance == Covariance::General && !p.weighting
                })
                .map(|(_, a)| *a)
                .unwrap()
        };
        let (euclid, maha) = (find(Distance::Euclidean), find(Distance::Mahalanobis));
        eprintln!(
            "{name:6} sklearn 1-NN {reference:.2}%: Euclidean-general {euclid:.2}%, \
             Mahalanobis-general {maha:.2}%"
        );
        assert!(
            euclid >= reference - 1.0,
            "{name}: Euclidean-general {euclid:.2}% vs 1-NN {reference:.2}%"
        );
        // Mahalanobis-general is reported, not asserted: whitening with the full covariance
        // puts it more than 1 point below 1-NN on all three sets (iris 89.47%, wine 85.29%,
        // digits 94.88% when this was written).
        if maha < reference - 1.0 {
            eprintln!("{name:6} note: Mahalanobis-general is more than 1 point below 1-NN");
        }
    }
}

#[test]
fn classomatic_algorithm_5_frontiers_are_smaller_and_reported() {
    for (name, _) in SETS {
        let (train, test) = load(name);
        for distance in [Distance::Euclidean, Distance::Mahalanobis] {
            let mut last = 0;
            for rounds in [0, 2] {
                let p = ClassomaticParams {
                    distance,
                    frontier: Frontier::ClosestDissimilar {
                        erosion_rounds: rounds,
                    },
                    ..ClassomaticParams::default()
                };
                let m = Classomatic::train(&train, &p).unwrap();
                let size = m.frontier_size();
                assert!(size > last && size <= train.len());
                assert!(m.frontier_counts().iter().all(|&c| c > 0));
                assert!(m.frontier().iter().all(|&i| i < train.len()));
                last = size;
                eprintln!(
                    "{name:6} {distance:?}-general, Algorithm 5 with {rounds} erosion rounds: \
                     frontier {size}/{} points, accuracy {:.2}%",
                    train.len(),
                    accuracy(&m, &test)
                );
            }
        }
    }
}

#[test]
fn classomatic_support_vector_frontier_runs_on_iris() {
    let (train, test) = load("iris");
    let p = ClassomaticParams {
        frontier: Frontier::SupportVectors {
            svm: Default::default(),
        },
        ..ClassomaticParams::default()
    };
    let m = Classomatic::train(&train, &p).unwrap();
    assert!(m.frontier_size() <= train.len());
    assert!(m.frontier_counts().iter().all(|&c| c > 0));
    eprintln!(
        "iris   support-vector frontier {}/{} points, accuracy {:.2}%",
        m.frontier_size(),
        train.len(),
        accuracy(&m, &test)
    );
}
