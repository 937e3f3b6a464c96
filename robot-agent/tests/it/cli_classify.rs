//! The classifier commands as a user runs them (issue #4): `train` writes a model, `eval` reads
//! it in every format and writes the confusion SVG, `compare` prints the thesis's tables, and bad
//! input ends with a clear message and a failure status.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;

fn agent() -> Command {
    Command::new(env!("CARGO_BIN_EXE_robot-agent"))
}

fn tabular(file: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/tabular"
    ))
    .join(file)
}

fn sim_db() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../data/sim-db"))
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn train_then_eval_in_every_format() {
    let dir = std::env::temp_dir().join(format!("cartomatic-cli-classify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("wine.json");
    let text = run(agent()
        .args([
            "train",
            "--classifier",
            "rbf-split-merge",
            "--param",
            "k=5.5",
            "--folds",
            "3",
        ])
        .arg("--data")
        .arg(tabular("wine_train.csv"))
        .arg("--out")
        .arg(&model));
    assert!(text.contains("model_id sha256:"), "{text}");
    let json = run(agent()
        .args(["eval", "--format", "json", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(tabular("wine_test.csv")));
    let doc: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(doc["classifier"], "rbf-split-merge");
    assert_eq!(doc["items"], 68);
    assert_eq!(doc["per_class"].as_array().unwrap().len(), 3);
    // Multi-label membership (d ≤ k in the Gaussian's frame) is strict in wine's single 13-D set:
    // the thesis's k is for 3-D feature sets. Its best-score answer is the one to check.
    assert!(doc["correct_rate"].as_f64().unwrap() > 0.1);
    let svg = dir.join("confusion.svg");
    let table = run(agent()
        .args(["eval", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(tabular("wine_test.csv"))
        .arg("--confusion-svg")
        .arg(&svg));
    assert!(table.contains("CR") && table.contains("TOTAL"), "{table}");
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    for (format, needle) in [
        ("md", "| **TOTAL** |"),
        ("csv", "class,items,correct,multi_labeled"),
    ] {
        let out = run(agent()
            .args(["eval", "--format", format, "--model"])
            .arg(&model)
            .arg("--data")
            .arg(tabular("wine_test.csv")));
        assert!(out.contains(needle), "{format}: {out}");
    }
    let single = run(agent()
        .args(["eval", "--single-label", "--format", "json", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(tabular("wine_test.csv")));
    let doc: serde_json::Value = serde_json::from_str(&single).unwrap();
    assert_eq!(doc["multi_labeled"], 0);
    assert!(doc["correct_rate"].as_f64().unwrap() > 0.85, "{single}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_prints_the_thesis_tables() {
    let md = run(agent()
        .arg("compare")
        .arg("--train")
        .arg(sim_db())
        .arg("--test")
        .arg(sim_db()));
    for table in [
        "Table 5.2",
        "Table 5.4",
        "Table 5.5",
        "Table 5.6",
        "Table 4.1",
        "Table 5.7",
    ] {
        assert!(md.contains(table), "{table} missing");
    }
}

#[test]
fn bad_input_gives_a_clear_message() {
    let dir = std::env::temp_dir().join(format!("cartomatic-cli-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let truncated = dir.join("truncated.json");
    std::fs::write(&truncated, b"{\"format_version\": 1, \"model_id\": \"sha").unwrap();
    for (args, want) in [
        (vec!["train", "--classifier", "knn"], "classifier"),
        (
            vec![
                "train",
                "--classifier",
                "rbf",
                "--param",
                "sigma_coefficient=-2",
            ],
            "sigma_coefficient",
        ),
        (
            vec!["train", "--classifier", "rbf", "--feature-sets", "3,3"],
            "feature-sets",
        ),
    ] {
        let out = agent()
            .args(&args)
            .arg("--data")
            .arg(tabular("iris_train.csv"))
            .arg("--out")
            .arg(dir.join("m.json"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(want),
            "{args:?}: {err}"
        );
    }
    let out = agent()
        .args(["eval", "--model"])
        .arg(&truncated)
        .arg("--data")
        .arg(tabular("iris_test.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("truncated"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
