//! Classifier speed (issue #4): prediction per object (12-D, 10 classes) of the RBF networks
//! (target ≤ 1 µs), Classomatic (≤ 5 µs) and the SVM, and split-and-merge training on the
//! thesis's 561 training objects (≤ 20 ms), on the checked-in simulated database. The
//! scikit-learn peers are timed by `bench/classify_compare.sh`.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::split_merge::{SplitMergeClassifier, SplitMergeParams};
use cartomatic_classify::{Dataset, FeatureSets, Normaliser};
use criterion::{Criterion, criterion_group, criterion_main};
use std::path::Path;

fn data(file: &str) -> Dataset {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/sim-db/");
    Dataset::load_csv(&Path::new(dir).join(file)).unwrap()
}

fn classify(c: &mut Criterion) {
    let train = data("train.csv");
    let test = data("test.csv").with_classes(&train.classes).unwrap();
    let sets = FeatureSets::default_for(train.dim);
    let mut group = c.benchmark_group("predict");
    for (label, name, params) in [
        ("rbf", "rbf", vec![]),
        ("rbf_sigma8", "rbf", vec!["sigma_coefficient=8".to_string()]),
        ("rbf_split_merge", "rbf-split-merge", vec![]),
        ("classomatic", "classomatic", vec![]),
        ("svm", "svm", vec![]),
    ] {
        let spec = ClassifierSpec::parse(name, &params).unwrap();
        let model = Model::train(&train, &spec, &sets, 0, 0, |_, _| {}).unwrap();
        let mut i = 0;
        group.bench_function(label, |b| {
            b.iter(|| {
                i = (i + 1) % test.len();
                model.predict(std::hint::black_box(test.row(i))).unwrap()
            })
        });
    }
    group.finish();
    let mut part = train.clone();
    part.x.truncate(561 * train.dim);
    part.y.truncate(561);
    let part = Normaliser::fit(&part).apply(&part);
    c.bench_function("train/split_merge_561", |b| {
        b.iter(|| SplitMergeClassifier::train(&part, &sets, &SplitMergeParams::default()).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = classify
}
criterion_main!(benches);
