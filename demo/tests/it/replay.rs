//! `cartomatic-replay`: a run's log replayed through the fusion gives the run's own map and
//! score (a lockstep run logs every observation it applied, in order), and a setting changed
//! with `--set` changes what the fusion makes of the same views.

use cartomatic_demo::demo::{self, DemoOptions, Score};
use std::process::Command;
use std::time::Duration;

/// The replay binary's score of `dir`'s run, with `extra` arguments.
fn replay(opts: &DemoOptions, extra: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_cartomatic-replay"))
        .args(["--seed", &opts.seed.to_string()])
        .args(["--robots", &opts.robots.to_string()])
        .args(["--objects", &opts.objects.to_string()])
        .arg("--cache-dir")
        .arg(&opts.cache_dir)
        .arg("--json")
        .args(extra)
        .arg(&opts.log_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The replay binary run with `args` fails, saying `what`.
fn fails_with(args: &[&std::ffi::OsStr], what: &str) {
    let out = Command::new(env!("CARGO_BIN_EXE_cartomatic-replay"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains(what), "{stderr}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replayed_log_gives_the_runs_map_and_a_changed_setting_changes_it() {
    let (opts, dir) = crate::small_demo("replay", 30.0);
    let opts = DemoOptions {
        lockstep: true,
        ..opts
    };
    let d = demo::start(opts.clone()).await.unwrap();
    let report = d.finish(Duration::from_secs(10)).await.unwrap();
    assert!(report.score.confirmed >= 2, "{:?}", report.score);
    let live: Score = report.score;
    assert_eq!(replay(&opts, &[]), serde_json::to_value(&live).unwrap());
    // Every observation its own object: more objects than the run's map has.
    let apart = replay(
        &opts,
        &[
            "--set",
            "association.max_gate_radius_m=0.001",
            "--set",
            "association.merge=false",
        ],
    );
    assert!(
        apart["objects"].as_u64().unwrap() > live.objects as u64,
        "{apart} against {live:?}"
    );
    // A setting that is not one is refused, clearly; so is a log that does not exist.
    let no_key: [&std::ffi::OsStr; 3] = [
        "--set".as_ref(),
        "association.no_such_key=1".as_ref(),
        opts.log_dir.as_ref(),
    ];
    fails_with(&no_key, "no setting association.no_such_key");
    let missing = dir.join("no-such-log");
    fails_with(&[missing.as_ref()], "no such file or folder");
    std::fs::remove_dir_all(&dir).ok();
}
