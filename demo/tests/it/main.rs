//! The integration tests of `demo`, one binary (one link of the crate's dependencies); each
//! module is one former test file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod background;
mod explore;
mod heartbeats;
mod loadgen;
mod replay;
mod secure;
mod timeline;
mod training;

/// A small demo (two robots, eight objects, seed 11) of `duration_s`, its logs and model cache
/// in a fresh temporary folder named after `name`, which it returns too.
fn small_demo(
    name: &str,
    duration_s: f64,
) -> (cartomatic_demo::demo::DemoOptions, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("cartomatic-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = cartomatic_demo::demo::DemoOptions {
        robots: 2,
        objects: 8,
        seed: 11,
        duration_s,
        http: "127.0.0.1:0".into(),
        log_dir: dir.join("logs"),
        cache_dir: dir.join("cache"),
        progress_every: None,
        ..cartomatic_demo::demo::DemoOptions::default()
    };
    (opts, dir)
}
