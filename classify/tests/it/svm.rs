//! The one-vs-rest RBF SVM of thesis §5.4 on the tabular reference data sets
//! (`shared/data/tabular`), against scikit-learn's `SVC(C=1, gamma="scale")` accuracies
//! (iris 96.49%, wine 100%, digits 97.80%; sklearn is one-vs-one, ours one-vs-rest).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::svm::{Svm, SvmParams};
use cartomatic_classify::{Dataset, Normaliser};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn tabular(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/tabular")
        .join(name)
}

/// Normalised train and test sets of `name`.
fn load(name: &str) -> (Dataset, Dataset) {
    let train = Dataset::load_csv(&tabular(&format!("{name}_train.csv"))).unwrap();
    let test = Dataset::load_csv(&tabular(&format!("{name}_test.csv")))
        .unwrap()
        .with_classes(&train.classes)
        .unwrap();
    let norm = Normaliser::fit(&train);
    (norm.apply(&train), norm.apply(&test))
}

fn accuracy(svm: &Svm, test: &Dataset) -> f64 {
    let correct = (0..test.len())
        .filter(|&i| svm.predict(test.row(i)).best() == Some(test.y[i]))
        .count();
    correct as f64 / test.len() as f64
}

/// Trains both variants on `name`; asserts the scaled one reaches `scaled_floor` and the
/// thesis's σ = 1 reaches `sigma1_floor`. The floors are the measured accuracies (scaled: iris
/// 96.49%, wine 100%, digits 97.66%; σ = 1: iris 96.49%, wine 89.71%, digits 61.20%) less about
/// two points. σ = 1 is far too narrow for 13 or 64 normalised features (nearly every training
/// point becomes a support vector), hence its low floors.
fn check(name: &str, scaled_floor: f64, sigma1_floor: f64) {
    let (train, test) = load(name);
    for (scaled, floor) in [(true, scaled_floor), (false, sigma1_floor)] {
        let params = SvmParams {
            scaled,
            ..SvmParams::default()
        };
        let t = Instant::now();
        let svm = Svm::train(&train, &params).unwrap();
        let elapsed = t.elapsed();
        let acc = accuracy(&svm, &test);
        eprintln!(
            "{name}: {} σ = {:.3}: accuracy {:.2}% ({} test), {} support vectors of {}, \
             iterations {:?}, trained in {elapsed:.2?}",
            if scaled { "scaled" } else { "thesis" },
            svm.sigma,
            100.0 * acc,
            test.len(),
            svm.support_vectors().len(),
            train.len(),
            svm.iterations,
        );
        assert!(
            svm.converged.iter().all(|&c| c),
            "{name}: SMO did not converge"
        );
        let sv = svm.support_vectors();
        assert!(sv.windows(2).all(|w| w[0] < w[1]) && sv.iter().all(|&i| i < train.len()));
        assert!(
            acc >= floor,
            "{name} scaled={scaled}: accuracy {acc} < {floor}"
        );
    }
}

#[test]
fn svm_iris() {
    check("iris", 0.94, 0.94);
}

#[test]
fn svm_wine() {
    check("wine", 0.98, 0.87);
}

#[test]
fn svm_digits() {
    check("digits", 0.955, 0.58);
}
