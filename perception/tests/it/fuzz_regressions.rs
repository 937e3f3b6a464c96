//! The PCD and PLY fuzz-target body (`cartomatic_perception::io::fuzz_cloud`) over the seed corpus
//! (`fuzz/seeds/`, made by `cargo run -p cartomatic-server --example fuzz_seeds`) and over every
//! input a fuzzer found a crash with (`fuzz/regressions/<target>/`), without the fuzzer.
//! RELIABILITY.md, "Fuzzing".
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_perception::io::{fuzz_cloud, parse_pcd, parse_ply};
use std::path::{Path, PathBuf};

fn inputs(target: &str) -> Vec<(PathBuf, bool, Vec<u8>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz");
    let mut out = Vec::new();
    for (dir, is_seed) in [("seeds", true), ("regressions", false)] {
        let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
            continue;
        };
        for e in entries {
            let path = e.unwrap().path();
            if path.is_file() {
                let bytes = std::fs::read(&path).unwrap();
                out.push((path, is_seed, bytes));
            }
        }
    }
    out.sort();
    out
}

/// Every input of `target` holds the reader invariants; every seed parses to its 24 points.
fn check(target: &str, min_seeds: usize) {
    let all = inputs(target);
    let name = format!("fuzz.{target}");
    assert!(
        all.len() >= min_seeds,
        "seed corpus missing: {} inputs",
        all.len()
    );
    for (path, is_seed, bytes) in &all {
        fuzz_cloud(bytes, &name);
        if *is_seed {
            let cloud = match target {
                "ply" => parse_ply(bytes, path),
                _ => parse_pcd(bytes, path),
            }
            .unwrap();
            assert_eq!(cloud.len(), 24, "{}", path.display());
        }
    }
}

#[test]
fn pcd_inputs_hold_the_reader_invariants_and_seeds_parse() {
    check("pcd", 9);
}

#[test]
fn ply_inputs_hold_the_reader_invariants_and_seeds_parse() {
    check("ply", 4);
}
