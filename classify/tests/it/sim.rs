//! Issue #4 on the simulator's thesis-sized database (`data/sim-db`, 602 train / 328 test): the
//! thesis's Table 5.6 finding holds (split-and-merge reaches a correct rate like the
//! conventional algorithm's with less than half its false-positive rate) and the figures of
//! `docs/results.md` do not fall.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::report::Report;
use cartomatic_classify::{Dataset, FeatureSets};
use std::path::Path;

fn report(name: &str, params: &[&str]) -> Report {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/sim-db/");
    let train = Dataset::load_csv(&Path::new(dir).join("train.csv")).unwrap();
    let test = Dataset::load_csv(&Path::new(dir).join("test.csv")).unwrap();
    let params: Vec<String> = params.iter().map(|s| s.to_string()).collect();
    let spec = ClassifierSpec::parse(name, &params).unwrap();
    let model = Model::train(
        &train,
        &spec,
        &FeatureSets::default_for(train.dim),
        0,
        0,
        |_, _| {},
    )
    .unwrap();
    Report::evaluate(&model, &test, false).unwrap()
}

#[test]
fn split_and_merge_halves_the_false_positives_at_a_similar_correct_rate() {
    let novel = report("rbf-split-merge", &["k=5.5"]);
    let conventional = report("rbf", &["sigma_coefficient=8"]);
    let (n, c) = (novel.correct_rate, conventional.correct_rate);
    let (nf, cf) = (novel.false_positive_rate, conventional.false_positive_rate);
    eprintln!(
        "split-and-merge k=5.5: CR {:.2} % FP {:.2} %; conventional σ×8: CR {:.2} % FP {:.2} %",
        100.0 * n,
        100.0 * nf,
        100.0 * c,
        100.0 * cf
    );
    assert!(
        (n - c).abs() <= 0.03,
        "correct rates apart: {n:.3} vs {c:.3}"
    );
    assert!(nf < 0.5 * cf, "false positives {nf:.3} vs {cf:.3}");
    // Measured 93.29 % / 31.05 % at k = 4.5.
    let tight = report("rbf-split-merge", &[]);
    assert!(tight.correct_rate >= 0.91 && tight.false_positive_rate <= 0.34);
}

#[test]
fn single_label_figures_hold() {
    // (classifier, parameters, measured correct rate in docs/results.md)
    for (name, params, measured) in [
        ("classomatic", vec![], 0.9573),
        ("svm", vec![], 0.9726),
        ("svm", vec!["scaled=true"], 0.9604),
    ] {
        let r = report(name, &params);
        eprintln!("{name} {params:?}: {:.2} %", 100.0 * r.correct_rate);
        assert!(
            r.correct_rate >= measured - 0.02,
            "{name} {params:?}: {:.4}",
            r.correct_rate
        );
    }
}
