//! `cartomatic-loadgen`: the load benchmark's tools (`bench/load.sh`).
//!
//! - `publish`: simulated robots publishing `Observation` JSON on
//!   `cartomatic/v1/robots/{robot_id}/observations`, as the agent does (advanced publishers with
//!   a cache, sample-miss detection and publisher detection), or with plain publishers (`--raw`)
//!   for the raw Zenoh throughput of the same payloads.
//! - `sink`: a plain Zenoh subscriber counting what arrives (the raw throughput's receiver).
//! - `poll`: GETs a URL repeatedly and reports the latency distribution of full responses.
//! - `metrics`: watches a Prometheus counter (the server's accepted observations) and reports
//!   how fast it rose.
//!
//! Every command prints one JSON summary line on stdout; progress and diagnostics go to stderr.
//! Runs are deterministic for a seed except for timestamps (`stamp_ns` is the time of sending).

/// mimalloc: see the dependency's comment in `server/Cargo.toml` (the load benchmark).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::{Context, Result, bail};
use cartomatic_proto::{Candidate, Pose, THESIS_CLASSES, keys};
use cartomatic_zenoh::{ZenohArgs, now_ns};
use clap::{Args, Parser, Subcommand};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh_ext::{AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

mod metrics;
mod poll;
mod publish;
mod sink;
mod world;

use metrics::*;
use poll::*;
use publish::*;
use sink::*;
use world::*;

/// Load generator, raw Zenoh sink, HTTP latency poller and Prometheus counter watcher of the
/// Cartomatic load benchmark (bench/load.sh). Each command prints one JSON summary line on
/// stdout.
#[derive(Debug, Parser)]
#[command(name = "cartomatic-loadgen", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log format on stderr: text (coloured only on a terminal) or JSON lines for log
    /// shippers. The level is `RUST_LOG`'s.
    #[arg(long, global = true, value_enum, default_value_t)]
    log_format: cartomatic_zenoh::logging::LogFormat,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Publish observations from simulated robots (advanced publishers as the agent, or --raw).
    Publish(PublishArgs),
    /// Count observations arriving on a plain Zenoh subscriber (raw throughput).
    Sink(SinkArgs),
    /// GET a URL repeatedly and report the latency of full responses.
    Poll(PollArgs),
    /// Watch a Prometheus counter and report how fast it rose.
    Metrics(MetricsArgs),
}

/// `publish`: simulated robots walking over a grid of objects.
#[derive(Debug, Args)]
struct PublishArgs {
    /// Simulated robots (ids load-000, load-001, ...).
    #[arg(long, default_value_t = 100)]
    robots: usize,
    /// Objects, on a grid with 1.5 m spacing starting at (1, 1) (1000 objects: 40 x 25).
    #[arg(long, default_value_t = 1000)]
    objects: usize,
    /// Objects per frame: the ones nearest the robot's current spot.
    #[arg(long, default_value_t = 5)]
    objects_per_frame: usize,
    /// Total observations per second over all robots; 0 publishes as fast as possible.
    #[arg(long, default_value_t = 0.0)]
    rate: f64,
    /// Publish for this many seconds (with --count: whichever ends first).
    #[arg(long, value_name = "SECS", required_unless_present = "count")]
    duration: Option<f64>,
    /// Publish this many observations in total (with --duration: whichever ends first).
    #[arg(long, value_name = "N")]
    count: Option<u64>,
    /// Seed of the world (classes, sizes, noise) and of the robots' choices.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Plain publishers (no cache, no miss detection, no publisher detection): raw Zenoh.
    #[arg(long)]
    raw: bool,
    /// Zenoh sessions the robots are split across.
    #[arg(long, default_value_t = 4)]
    sessions: usize,
    /// Pre-generated noisy observations per object (position noise, candidate sets, features).
    #[arg(long, default_value_t = 8)]
    variants: usize,
    /// First frame_seq of every robot (give a later run a higher one: the server treats a
    /// repeated (robot_id, frame_seq, object_index) as a duplicate). Each million is a new
    /// run of the robots (`session` 1 + seq_start / 1,000,000).
    #[arg(long, default_value_t = 0)]
    seq_start: u64,
    /// Samples kept in each advanced publisher's cache (the agent keeps 10000 per robot; with
    /// 100 robots that would be about 1 GB of payloads in the generator).
    #[arg(long, default_value_t = 1000)]
    cache_samples: usize,
    /// Seconds to wait for every session to see a peer or router.
    #[arg(long, default_value_t = 15.0)]
    connect_timeout: f64,
    /// Seconds to wait for every publisher to have a matching subscriber.
    #[arg(long, default_value_t = 15.0)]
    match_timeout: f64,
    /// Pause after matching (advanced mode only) so that advanced subscribers detect the
    /// publishers, and fetch their (still empty) caches, before the first sample (ms). The
    /// server fetches every cache again about 1.5 s after a new peer appears.
    #[arg(long, default_value_t = 2500)]
    settle_ms: u64,
    /// Keep the sessions open this long after the last put so queued samples are delivered (ms).
    #[arg(long, default_value_t = 1000)]
    linger_ms: u64,
    /// How long a put may stay blocked on a full queue before Zenoh closes the transport (s;
    /// Zenoh's `transport/link/tx/queue/congestion_control/block/wait_before_close`, 5 s by
    /// default). A slow subscriber then slows the publisher down instead of losing samples to a
    /// closed transport. Default: 60 s unless a --zenoh-config file is given.
    #[arg(long, value_name = "SECS")]
    block_timeout: Option<f64>,
    /// Create this file when publishing starts (for `poll --start-file`).
    #[arg(long, value_name = "FILE")]
    started_file: Option<PathBuf>,
    /// Zenoh (default: connect to tcp/127.0.0.1:7447 when no endpoint or file is given).
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// `sink`: a plain subscriber on every robot's observations.
#[derive(Debug, Args)]
struct SinkArgs {
    /// Stop when this many samples have arrived (otherwise at the timeout or on a signal).
    #[arg(long, value_name = "N")]
    expect: Option<u64>,
    /// Give up after this many seconds (exit status 1 when fewer than --expect arrived).
    #[arg(long, value_name = "SECS", default_value_t = 300.0)]
    timeout: f64,
    /// Decode every sample as an Observation; count the invalid ones and the robots.
    #[arg(long)]
    check: bool,
    /// Declare the observation keys of robots load-000 .. load-(N-1) on the sink's session
    /// before subscribing. Zenoh then resolves each sample's key to a declared resource and
    /// reuses its cached route, instead of matching every sample against the wildcard
    /// subscription (about twice as fast on loopback; four times with advanced publishers).
    #[arg(long, value_name = "ROBOTS", default_value_t = 0)]
    declare_keys: usize,
    /// Zenoh (default: listen on tcp/127.0.0.1:7448 when no endpoint or file is given).
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// `poll`: repeated GETs.
#[derive(Debug, Args)]
struct PollArgs {
    /// The URL (its answer should be `{"objects": [...]}` for the object count).
    #[arg(long, default_value = "http://127.0.0.1:8080/api/v1/objects")]
    url: String,
    /// Stop after this many seconds (otherwise on SIGINT/SIGTERM).
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
    /// Time between the starts of two requests (ms); a slow answer delays the next one.
    #[arg(long, default_value_t = 20)]
    interval_ms: u64,
    /// Timeout of one request (ms); a timed-out request counts as an error.
    #[arg(long, default_value_t = 5000)]
    request_timeout_ms: u64,
    /// Wait for this file to exist before the first request (`publish --started-file`).
    #[arg(long, value_name = "FILE")]
    start_file: Option<PathBuf>,
    /// Give up waiting for --start-file after this many seconds.
    #[arg(long, default_value_t = 120.0)]
    start_timeout: f64,
}

/// `metrics`: a Prometheus counter watched over time.
#[derive(Debug, Args)]
struct MetricsArgs {
    /// The Prometheus text endpoint.
    #[arg(long, default_value = "http://127.0.0.1:8080/metrics")]
    url: String,
    /// The counter (samples of that exact name are summed over their labels).
    #[arg(long, default_value = "cartomatic_observations_accepted_total")]
    name: String,
    /// Stop when the counter reaches this value (exit status 1 if it never does).
    #[arg(long, value_name = "VALUE")]
    until: Option<f64>,
    /// Stop when the counter has risen this much above its first reading (exit status 1 if it
    /// never does).
    #[arg(long, value_name = "N")]
    increase: Option<f64>,
    /// Stop when the counter has not changed for this long after rising (s).
    #[arg(long, default_value_t = 5.0)]
    stall_secs: f64,
    /// Time between scrapes (ms).
    #[arg(long, default_value_t = 50)]
    interval_ms: u64,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
}

fn main() {
    let cli = Cli::parse();
    cartomatic_zenoh::logging::init(cli.log_format, "warn,cartomatic_loadgen=info");
    let result = match cli.command {
        Command::Publish(a) => publish(&a),
        Command::Sink(a) => sink(&a),
        Command::Poll(a) => poll(&a),
        Command::Metrics(a) => metrics(&a),
    };
    if let Err(e) = result {
        eprintln!("cartomatic-loadgen: error: {e:#}");
        std::process::exit(1);
    }
}

/// Prints `value` as one JSON line on stdout.
fn print_json(value: &impl Serialize) -> Result<()> {
    let line = serde_json::to_string(value).context("encoding the summary")?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}").context("writing the summary")?;
    out.flush().context("writing the summary")
}

/// A flag set on SIGINT or SIGTERM (by a small thread with its own runtime).
fn stop_on_signal() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the signal runtime")?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            rt.block_on(async {
                #[cfg(unix)]
                {
                    use tokio::signal::unix::{SignalKind, signal};
                    match signal(SignalKind::terminate()) {
                        Ok(mut term) => {
                            tokio::select! {
                                _ = tokio::signal::ctrl_c() => {}
                                _ = term.recv() => {}
                            }
                        }
                        Err(_) => {
                            let _ = tokio::signal::ctrl_c().await;
                        }
                    }
                }
                #[cfg(not(unix))]
                {
                    let _ = tokio::signal::ctrl_c().await;
                }
            });
            flag.store(true, Ordering::SeqCst);
        })
        .context("starting the signal thread")?;
    Ok(stop)
}

// ---------------------------------------------------------------------------------------------
// The simulated world
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use cartomatic_proto::Observation;

    #[test]
    fn grid_of_1000_is_40_by_25_within_the_arena() {
        let w = World::new(1000, 5, 2, 7).unwrap();
        assert_eq!(grid_columns(1000), 40);
        let max_x = w.objects.iter().map(|o| o.centre[0]).fold(0.0, f64::max);
        let max_y = w.objects.iter().map(|o| o.centre[1]).fold(0.0, f64::max);
        assert_eq!(max_x, 1.0 + 1.5 * 39.0);
        assert_eq!(max_y, 1.0 + 1.5 * 24.0);
        assert_eq!(w.walk.len(), 1000);
        assert_eq!(w.walk.iter().collect::<BTreeSet<_>>().len(), 1000);
        for (k, n) in w.neighbours.iter().enumerate() {
            assert_eq!(n.len(), 5);
            assert_eq!(n[0], k, "a spot's own object comes first");
        }
    }

    #[test]
    fn payloads_are_observations() {
        let w = World::new(50, 5, 3, 1).unwrap();
        let mut buf = Vec::new();
        for (k, body) in w.bodies.iter().enumerate() {
            let object = k / w.variants;
            write_observation(&mut buf, "load-042", 1, 17, 3, 123, &w.poses[object], body);
            let o: Observation = serde_json::from_slice(&buf).unwrap();
            assert_eq!(
                (o.robot_id.as_str(), o.frame_seq, o.object_index),
                ("load-042", 17, 3)
            );
            assert_eq!(o.stamp_ns, 123);
            assert_eq!(o.features.len(), 12);
            assert_eq!(o.candidates.len(), THESIS_CLASSES.len());
            assert!(o.candidates.windows(2).all(|p| p[0].score >= p[1].score));
            assert!(o.candidates.iter().any(|c| c.member));
            assert!(o.size[0] >= o.size[1] && o.size[1] >= o.size[2]);
            assert_eq!(o.position_covariance, COVARIANCE);
            let c = w.objects[object].centre;
            assert!((o.position[0] - c[0]).abs() < 0.2 && (o.position[1] - c[1]).abs() < 0.2);
            assert_eq!(o.model_id, "sha256:loadgen");
        }
    }

    #[test]
    fn worlds_are_deterministic() {
        let a = World::new(100, 5, 2, 9).unwrap();
        let b = World::new(100, 5, 2, 9).unwrap();
        let c = World::new(100, 5, 2, 10).unwrap();
        assert_eq!(a.bodies, b.bodies);
        assert_ne!(a.bodies, c.bodies);
    }

    #[test]
    fn true_class_is_usually_a_member() {
        let w = World::new(200, 5, 10, 3).unwrap();
        let mut buf = Vec::new();
        let (mut hit, mut others, mut total) = (0, 0, 0);
        for (k, body) in w.bodies.iter().enumerate() {
            let object = &w.objects[k / w.variants];
            write_observation(&mut buf, "r", 1, 0, 0, 0, &w.poses[0], body);
            let o: Observation = serde_json::from_slice(&buf).unwrap();
            total += 1;
            for c in o.candidates.iter().filter(|c| c.member) {
                if c.class == THESIS_CLASSES[object.class] {
                    hit += 1;
                } else {
                    others += 1;
                }
            }
        }
        let p_true = hit as f64 / total as f64;
        let p_other = others as f64 / (total * 9) as f64;
        assert!((0.85..0.95).contains(&p_true), "{p_true}");
        assert!((0.12..0.18).contains(&p_other), "{p_other}");
    }

    #[test]
    fn prometheus_text_is_parsed() {
        let text = "# HELP cartomatic_observations_accepted Accepted.\n\
            # TYPE cartomatic_observations_accepted counter\n\
            cartomatic_observations_accepted_total 1200\n\
            cartomatic_rejected_total{reason=\"bad }pose\"} 3\n\
            cartomatic_rejected_total{reason=\"stale\"} 4 1700000000\n\
            # EOF\n";
        let m = parse_prometheus(text);
        assert_eq!(m["cartomatic_observations_accepted_total"], 1200.0);
        assert_eq!(m["cartomatic_rejected_total"], 7.0);
    }

    #[test]
    fn quantiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), Some(50.0));
        assert_eq!(quantile(&v, 0.99), Some(99.0));
        assert_eq!(quantile(&v, 1.0), Some(100.0));
        assert_eq!(quantile(&[], 0.5), None);
    }
}
