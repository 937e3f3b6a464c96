//! The server's fuzz-target bodies (`cartomatic_server::fuzz`) over the seed corpus
//! (`fuzz/seeds/`, made by `cargo run -p cartomatic-server --example fuzz_seeds`) and over every
//! input a fuzzer found a crash with (`fuzz/regressions/<target>/`), without the fuzzer.
//! RELIABILITY.md, "Fuzzing".
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_fusion::validate::{self, Limits};
use cartomatic_server::fuzz;
use std::path::{Path, PathBuf};

fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut out = Vec::new();
    for dir in ["seeds", "regressions"] {
        let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
            continue;
        };
        for e in entries {
            let path = e.unwrap().path();
            if path.is_file() {
                let bytes = std::fs::read(&path).unwrap();
                out.push((path, bytes));
            }
        }
    }
    out.sort();
    out
}

fn name(path: &Path) -> &str {
    path.file_name().and_then(|n| n.to_str()).unwrap()
}

#[test]
fn observation_inputs_never_panic_and_seeds_are_what_they_say() {
    let all = inputs("observation");
    assert!(all.len() >= 16, "seed corpus missing: {} inputs", all.len());
    let limits = Limits::default();
    for (path, bytes) in &all {
        fuzz::observation(bytes);
        let (key, payload) = fuzz::split_key(bytes);
        let verdict = validate::observation(key, payload, &limits);
        let n = name(path);
        if n.starts_with("hostile-") {
            assert!(verdict.is_err(), "{n} was accepted");
        } else if path
            .parent()
            .and_then(|p| p.parent())
            .is_some_and(|p| p.ends_with("seeds"))
        {
            assert!(verdict.is_ok(), "{n}: {verdict:?}");
        }
    }
}

#[test]
fn mcap_inputs_never_panic_and_full_seeds_replay_completely() {
    let all = inputs("mcap_replay");
    assert!(all.len() >= 4, "seed corpus missing: {} inputs", all.len());
    for (path, bytes) in &all {
        let report = fuzz::mcap_replay(bytes);
        let n = name(path);
        if n == "zstd.mcap" || n == "plain-small-chunks.mcap" {
            assert_eq!(report.observations, 12, "{n}");
            assert_eq!(report.statuses, 1, "{n}");
            assert_eq!(report.admin_actions, 2, "{n}");
            assert_eq!(report.bad_records, 0, "{n}");
        }
        if n.ends_with("-cut.mcap") {
            // Cut inside the data: the rest is lost, the complete chunks before are read.
            let applied = report.observations + report.statuses + report.admin_actions;
            assert!(applied < 15, "{n}: {report:?}");
        }
    }
}

#[test]
fn the_key_split_only_takes_a_cartomatic_first_line() {
    let (k, p) = fuzz::split_key(b"cartomatic/v1/robots/r2/observations\n{}");
    assert_eq!((k, p), ("cartomatic/v1/robots/r2/observations", &b"{}"[..]));
    let (k, p) = fuzz::split_key(b"{\"a\":1}\n{}");
    assert_eq!((k, p), (fuzz::DEFAULT_KEY, &b"{\"a\":1}\n{}"[..]));
    let long = format!("cartomatic/{}\n{{}}", "x".repeat(100));
    assert_eq!(fuzz::split_key(long.as_bytes()).0, fuzz::DEFAULT_KEY);
}

#[test]
fn a_record_overrunning_its_chunk_is_a_corrupt_file_not_a_panic() {
    // Found by the mcap_replay fuzz target: mcap 0.26's reader overflows on it (see `read_mcap`).
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/regressions/mcap_replay/chunk-record-overruns-chunk.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let report = cartomatic_server::log::read_mcap(&bytes[..], &path, |_| {}).unwrap();
    assert!(report.truncated, "{report:?}");
    assert_eq!(
        report.error.as_deref(),
        Some("corrupt chunk: a record overruns its chunk")
    );
}
