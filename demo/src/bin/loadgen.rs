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
use cartomatic_proto::{CLASSES, Candidate, Pose, keys};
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

/// Load generator, raw Zenoh sink, HTTP latency poller and Prometheus counter watcher of the
/// Cartomatic load benchmark (bench/load.sh). Each command prints one JSON summary line on
/// stdout.
#[derive(Debug, Parser)]
#[command(name = "cartomatic-loadgen", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    /// repeated (robot_id, frame_seq, object_index) as a duplicate).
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
    init_tracing();
    let cli = Cli::parse();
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

fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("warn,cartomatic_loadgen=info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .init();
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

/// Grid spacing of the objects (m).
const SPACING: f64 = 1.5;
/// Position of the first object (m).
const ORIGIN: f64 = 1.0;
/// Standard deviation of the position noise in x and y (m).
const NOISE_XY: f64 = 0.03;
/// The position covariance every observation carries (m²).
const COVARIANCE: [[f64; 3]; 3] = [[0.004, 0.0, 0.0], [0.0, 0.004, 0.0], [0.0, 0.0, 0.001]];

/// Colour (hue in turns, saturation, value) of each class of [`CLASSES`].
const CLASS_HSV: [[f64; 3]; 10] = [
    [0.0, 0.1, 0.1],   // black_chair
    [0.6, 0.3, 0.3],   // wheeled_chair
    [0.15, 0.8, 0.9],  // yellow_chair
    [0.0, 0.05, 0.95], // white_box
    [0.6, 0.8, 0.7],   // blue_box
    [0.08, 0.9, 0.9],  // orange_cylinder
    [0.33, 0.8, 0.6],  // green_cylinder
    [0.0, 0.1, 0.5],   // fan
    [0.0, 0.9, 0.8],   // red_ball
    [0.3, 0.6, 0.4],   // plant
];

/// One object of the simulated arena.
#[derive(Debug, Clone)]
struct Object {
    centre: [f64; 3],
    class: usize,
    size: [f64; 3],
}

/// The fields of an observation after `robot_pose`, serialized once per variant.
#[derive(Serialize)]
struct Body<'a> {
    position: [f64; 3],
    position_covariance: [[f64; 3]; 3],
    size: [f64; 3],
    point_count: u64,
    features: Vec<f64>,
    candidates: Vec<Candidate>,
    classifier: &'a str,
    model_id: &'a str,
}

/// Objects on a grid, each robot spot's neighbourhood and pose, and pre-serialized observation
/// bodies (`variants` per object).
#[derive(Debug)]
struct World {
    objects: Vec<Object>,
    /// Object indices in the order robots walk them (boustrophedon over the grid).
    walk: Vec<usize>,
    /// For each object (a robot spot), the objects seen from there, nearest first.
    neighbours: Vec<Vec<usize>>,
    /// For each spot, `"robot_pose":{...}`.
    poses: Vec<Vec<u8>>,
    /// `bodies[object * variants + v]`: `"position":...,"model_id":"..."}` (no leading brace).
    bodies: Vec<Vec<u8>>,
    variants: usize,
}

/// A standard normal sample (Box-Muller).
fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.r#gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Columns of the grid of `n` objects (40 for 1000: a 40 x 25 grid).
fn grid_columns(n: usize) -> usize {
    ((n as f64 * 1.6).sqrt().ceil() as usize).clamp(1, n.max(1))
}

impl World {
    fn new(n: usize, per_frame: usize, variants: usize, seed: u64) -> Result<Self> {
        if n == 0 || per_frame == 0 || variants == 0 {
            bail!("--objects, --objects-per-frame and --variants must be positive");
        }
        let cols = grid_columns(n);
        let rows = n.div_ceil(cols);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let objects: Vec<Object> = (0..n)
            .map(|k| {
                let (i, j) = (k % cols, k / cols);
                let mut size = [0.0f64; 3];
                for s in &mut size {
                    *s = rng.gen_range(0.2..=0.8);
                }
                size.sort_by(|a, b| b.total_cmp(a));
                Object {
                    centre: [
                        ORIGIN + SPACING * i as f64,
                        ORIGIN + SPACING * j as f64,
                        0.5 * size[1],
                    ],
                    class: rng.gen_range(0..CLASSES.len()),
                    size,
                }
            })
            .collect();
        let mut walk = Vec::with_capacity(n);
        for j in 0..rows {
            let row: Vec<usize> = (0..cols).map(|i| j * cols + i).filter(|&k| k < n).collect();
            if j % 2 == 0 {
                walk.extend(row);
            } else {
                walk.extend(row.into_iter().rev());
            }
        }
        let per_frame = per_frame.min(n);
        let radius = (per_frame as f64).sqrt().ceil() as isize;
        let neighbours = (0..n)
            .map(|k| {
                let (i, j) = ((k % cols) as isize, (k / cols) as isize);
                let mut near: Vec<(isize, usize)> = Vec::new();
                for dj in -radius..=radius {
                    for di in -radius..=radius {
                        let (x, y) = (i + di, j + dj);
                        if x < 0 || y < 0 || x >= cols as isize {
                            continue;
                        }
                        let m = y as usize * cols + x as usize;
                        if m < n {
                            near.push((di * di + dj * dj, m));
                        }
                    }
                }
                near.sort();
                let mut out: Vec<usize> = near.into_iter().map(|(_, m)| m).collect();
                if out.len() < per_frame {
                    // A tiny or oddly shaped grid: fill up with the nearest by index.
                    let more: Vec<usize> = (0..n).filter(|m| !out.contains(m)).collect();
                    out.extend(more);
                }
                out.truncate(per_frame);
                out
            })
            .collect();
        // The robot stands between its spot's object and the neighbours below-left of it,
        // facing the object.
        let poses = objects
            .iter()
            .map(|o| {
                let yaw = std::f64::consts::FRAC_PI_4;
                let pose = Pose {
                    position: [o.centre[0] - 0.75, o.centre[1] - 0.75, 0.0],
                    orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
                };
                let mut v = b"\"robot_pose\":".to_vec();
                serde_json::to_writer(&mut v, &pose).context("encoding a pose")?;
                Ok(v)
            })
            .collect::<Result<Vec<_>>>()?;
        let mut bodies = Vec::with_capacity(n * variants);
        for o in &objects {
            for _ in 0..variants {
                bodies.push(body(o, &mut rng)?);
            }
        }
        Ok(Self {
            objects,
            walk,
            neighbours,
            poses,
            bodies,
            variants,
        })
    }
}

/// One noisy observation of `o`, serialized from `position` on (no leading brace).
fn body(o: &Object, rng: &mut impl Rng) -> Result<Vec<u8>> {
    let position = [
        o.centre[0] + NOISE_XY * gaussian(rng),
        o.centre[1] + NOISE_XY * gaussian(rng),
        o.centre[2],
    ];
    let mut size: [f64; 3] = o.size.map(|s| (s + 0.01 * gaussian(rng)).max(0.05));
    size.sort_by(|a, b| b.total_cmp(a));
    let [h, s, v] = CLASS_HSV[o.class];
    let mut features = Vec::with_capacity(12);
    features.extend(size);
    features.extend(size.map(|e| e / 12f64.sqrt()));
    let angle = std::f64::consts::TAU * h;
    features.extend([
        s * angle.cos() + 0.02 * gaussian(rng),
        s * angle.sin() + 0.02 * gaussian(rng),
        v + 0.02 * gaussian(rng),
    ]);
    for _ in 0..3 {
        features.push(0.01 + 0.005 * rng.r#gen::<f64>());
    }
    // The multi-label set: the true class with probability 0.9, each other with 0.15, never
    // empty; members score above every non-member.
    let mut member: Vec<bool> = (0..CLASSES.len())
        .map(|c| rng.gen_bool(if c == o.class { 0.9 } else { 0.15 }))
        .collect();
    if !member.iter().any(|&m| m) {
        member[o.class] = true;
    }
    let mut candidates: Vec<Candidate> = CLASSES
        .iter()
        .zip(member)
        .map(|(class, member)| Candidate {
            class: (*class).to_string(),
            score: if member {
                rng.gen_range(0.5..1.0)
            } else {
                rng.gen_range(0.0..0.45)
            },
            member,
        })
        .collect();
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let body = Body {
        position,
        position_covariance: COVARIANCE,
        size,
        point_count: rng.gen_range(300..5000),
        features,
        candidates,
        classifier: "rbf-split-merge",
        model_id: "sha256:loadgen",
    };
    let mut v = serde_json::to_vec(&body).context("encoding an observation")?;
    v.remove(0); // the leading '{'
    Ok(v)
}

/// Writes one observation: the identity fields, then the spot's pose and the variant's body.
fn write_observation(
    out: &mut Vec<u8>,
    robot_id: &str,
    frame_seq: u64,
    object_index: u32,
    stamp_ns: u64,
    pose: &[u8],
    body: &[u8],
) {
    out.clear();
    out.reserve(96 + robot_id.len() + pose.len() + body.len());
    out.extend_from_slice(b"{\"robot_id\":\"");
    out.extend_from_slice(robot_id.as_bytes());
    // Writing to a Vec cannot fail.
    let _ = write!(
        out,
        "\",\"frame_seq\":{frame_seq},\"object_index\":{object_index},\"stamp_ns\":{stamp_ns},"
    );
    out.extend_from_slice(pose);
    out.push(b',');
    out.extend_from_slice(body);
}

/// The id of simulated robot `r` of `robots`: `load-007` (at least three digits).
fn robot_name(r: usize, robots: usize) -> String {
    let width = robots.saturating_sub(1).to_string().len().max(3);
    format!("load-{r:0width$}")
}

/// One simulated robot.
#[derive(Debug)]
struct Robot {
    id: String,
    key: String,
    /// Frames published so far.
    frames: u64,
    /// Where it started in the walk.
    start: usize,
    rng: ChaCha8Rng,
}

// ---------------------------------------------------------------------------------------------
// publish
// ---------------------------------------------------------------------------------------------

/// A plain or an advanced publisher.
enum Publisher {
    Raw(zenoh::pubsub::Publisher<'static>),
    Advanced(zenoh_ext::AdvancedPublisher<'static>),
}

impl Publisher {
    fn put(&self, payload: Vec<u8>) -> zenoh::Result<()> {
        match self {
            Publisher::Raw(p) => p.put(payload).wait(),
            Publisher::Advanced(p) => p.put(payload).wait(),
        }
    }

    fn matching(&self) -> zenoh::Result<bool> {
        Ok(match self {
            Publisher::Raw(p) => p.matching_status().wait()?.matching(),
            Publisher::Advanced(p) => p.matching_status().wait()?.matching(),
        })
    }
}

/// What one publishing thread does.
struct Worker {
    robots: Vec<Robot>,
    publishers: Vec<Publisher>,
    /// Observations this worker publishes (count mode).
    quota: Option<u64>,
    /// Its share of the rate (observations/s; 0: unpaced).
    rate: f64,
}

/// Counters shared with the progress reporter.
#[derive(Debug, Default)]
struct Progress {
    published: AtomicU64,
    bytes: AtomicU64,
    errors: AtomicU64,
    /// Times a session lost a peer or router it had when publishing started.
    disconnects: AtomicU64,
}

/// The peers and routers `session` is connected to.
fn neighbours_of(session: &zenoh::Session) -> BTreeSet<String> {
    let info = session.info();
    let mut out: BTreeSet<String> = info.peers_zid().wait().map(|z| z.to_string()).collect();
    out.extend(info.routers_zid().wait().map(|z| z.to_string()));
    out
}

/// The JSON summary of `publish`.
#[derive(Debug, Serialize)]
struct PublishSummary {
    command: &'static str,
    mode: &'static str,
    robots: usize,
    objects: usize,
    sessions: usize,
    published: u64,
    errors: u64,
    /// Times a session lost a peer it had at the start (a closed transport: samples put
    /// meanwhile are lost unless recovered from the cache).
    disconnects: u64,
    bytes: u64,
    mean_payload_bytes: f64,
    elapsed_s: f64,
    rate_per_s: f64,
    mb_per_s: f64,
    target_rate_per_s: f64,
    start_unix_ns: u64,
    end_unix_ns: u64,
}

fn publish(a: &PublishArgs) -> Result<()> {
    if a.robots == 0 || a.sessions == 0 {
        bail!("--robots and --sessions must be positive");
    }
    if !(a.rate >= 0.0 && a.rate.is_finite()) {
        bail!("--rate must be a finite number >= 0");
    }
    if let Some(d) = a.duration
        && !(d > 0.0 && d.is_finite())
    {
        bail!("--duration must be a positive number of seconds");
    }
    let t0 = Instant::now();
    let world = Arc::new(World::new(
        a.objects,
        a.objects_per_frame,
        a.variants,
        a.seed,
    )?);
    tracing::info!(
        objects = world.objects.len(),
        variants = world.variants,
        mean_body_bytes =
            world.bodies.iter().map(Vec::len).sum::<usize>() as f64 / world.bodies.len() as f64,
        ms = t0.elapsed().as_millis() as u64,
        "world generated"
    );
    let sessions = a.sessions.min(a.robots);
    let mut zenoh_args = a.zenoh.clone();
    if zenoh_args.zenoh_config.is_none()
        && zenoh_args.connect.is_empty()
        && zenoh_args.listen.is_empty()
    {
        zenoh_args.connect = vec!["tcp/127.0.0.1:7447".to_string()];
    }
    let mut config = zenoh_args.config().context("zenoh configuration")?;
    let block_timeout = a
        .block_timeout
        .or(a.zenoh.zenoh_config.is_none().then_some(60.0));
    if let Some(secs) = block_timeout {
        if !(secs > 0.0 && secs.is_finite()) {
            bail!("--block-timeout must be a positive number of seconds");
        }
        let micros = (secs * 1e6).round() as i64;
        config
            .insert_json5(
                "transport/link/tx/queue/congestion_control/block/wait_before_close",
                &micros.to_string(),
            )
            .map_err(|e| anyhow::anyhow!("{e}"))
            .context("setting the block timeout")?;
    }
    let mut workers: Vec<Worker> = (0..sessions)
        .map(|_| Worker {
            robots: Vec::new(),
            publishers: Vec::new(),
            quota: None,
            rate: 0.0,
        })
        .collect();
    for r in 0..a.robots {
        let id = robot_name(r, a.robots);
        let key = keys::observations(&id).with_context(|| format!("robot id {id}"))?;
        let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
        rng.set_stream(1 + r as u64);
        let start = r * world.walk.len() / a.robots;
        if let Some(w) = workers.get_mut(r % sessions) {
            w.robots.push(Robot {
                id,
                key,
                frames: 0,
                start,
                rng,
            });
        }
    }
    // Shares of the count and of the rate, by robots.
    let mut assigned = 0u64;
    for (k, w) in workers.iter_mut().enumerate() {
        let share = w.robots.len() as f64 / a.robots as f64;
        w.rate = a.rate * share;
        if let Some(count) = a.count {
            let upto = count * (k as u64 + 1) / sessions as u64;
            w.quota = Some(upto - assigned);
            assigned = upto;
        }
    }

    let mut opened = Vec::with_capacity(sessions);
    for k in 0..sessions {
        let session = zenoh::open(config.clone())
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("opening zenoh session {k}"))?;
        opened.push(session);
    }
    let deadline = Instant::now() + Duration::from_secs_f64(a.connect_timeout.max(0.0));
    for (k, s) in opened.iter().enumerate() {
        loop {
            let info = s.info();
            if info.peers_zid().wait().next().is_some()
                || info.routers_zid().wait().next().is_some()
            {
                break;
            }
            if Instant::now() > deadline {
                bail!(
                    "zenoh session {k} saw no peer or router within {} s (endpoints {:?})",
                    a.connect_timeout,
                    zenoh_args.connect
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    for (w, session) in workers.iter_mut().zip(&opened) {
        for robot in &w.robots {
            let builder = session
                .declare_publisher(robot.key.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(CongestionControl::Block);
            let publisher = if a.raw {
                Publisher::Raw(
                    builder
                        .wait()
                        .map_err(|e| anyhow::anyhow!("{e}"))
                        .with_context(|| format!("declaring the publisher of {}", robot.id))?,
                )
            } else {
                Publisher::Advanced(
                    builder
                        .cache(CacheConfig::default().max_samples(a.cache_samples.max(1)))
                        // No heartbeat here (the agent has one, at 5 Hz it is harmless): under
                        // sustained Block congestion, zenoh 1.10's heartbeat task and blocked
                        // puts deadlock in the transport pipeline (seen with gdb: the
                        // heartbeat waits on StageIn, the TX task on Current). With a
                        // continuous stream, gaps are detected from the next sample's
                        // sequence number instead.
                        .sample_miss_detection(MissDetectionConfig::default())
                        .publisher_detection()
                        .wait()
                        .map_err(|e| anyhow::anyhow!("{e}"))
                        .with_context(|| format!("declaring the publisher of {}", robot.id))?,
                )
            };
            w.publishers.push(publisher);
        }
    }
    let deadline = Instant::now() + Duration::from_secs_f64(a.match_timeout.max(0.0));
    for w in &workers {
        for (robot, p) in w.robots.iter().zip(&w.publishers) {
            while !p
                .matching()
                .map_err(|e| anyhow::anyhow!("{e}"))
                .context("matching status")?
            {
                if Instant::now() > deadline {
                    bail!(
                        "no subscriber matched {} within {} s: is the sink or server running?",
                        robot.key,
                        a.match_timeout
                    );
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    if !a.raw {
        std::thread::sleep(Duration::from_millis(a.settle_ms));
    }
    tracing::info!(
        sessions,
        robots = a.robots,
        mode = if a.raw { "raw" } else { "advanced" },
        "connected and matched; publishing"
    );

    let progress = Arc::new(Progress::default());
    let barrier = Arc::new(Barrier::new(sessions + 1));
    let run_for = a.duration.map(Duration::from_secs_f64);
    let per_frame = a.objects_per_frame.min(world.objects.len());
    let mut handles = Vec::with_capacity(sessions);
    for (k, w) in workers.into_iter().enumerate() {
        let (world, progress, barrier) = (world.clone(), progress.clone(), barrier.clone());
        let seq_start = a.seq_start;
        let handle = std::thread::Builder::new()
            .name(format!("publish-{k}"))
            .spawn(move || {
                run_worker(
                    w, &world, &progress, &barrier, run_for, per_frame, seq_start,
                )
            })
            .context("starting a publishing thread")?;
        handles.push(handle);
    }
    if let Some(path) = &a.started_file {
        std::fs::write(path, b"")
            .with_context(|| format!("creating the started file {}", path.display()))?;
    }
    let start_unix_ns = now_ns();
    let start = Instant::now();
    barrier.wait();
    let reporter_done = Arc::new(AtomicBool::new(false));
    let reporter = {
        let (progress, done) = (progress.clone(), reporter_done.clone());
        let watched: Vec<(zenoh::Session, BTreeSet<String>)> = opened
            .iter()
            .map(|s| (s.clone(), neighbours_of(s)))
            .collect();
        std::thread::spawn(move || report_progress(&progress, &done, start, &watched))
    };
    let mut end = start;
    for h in handles {
        match h.join() {
            Ok(t) => end = end.max(t),
            Err(_) => bail!("a publishing thread panicked"),
        }
    }
    let end_unix_ns = now_ns();
    reporter_done.store(true, Ordering::SeqCst);
    let _ = reporter.join();
    std::thread::sleep(Duration::from_millis(a.linger_ms));
    for s in opened {
        let _ = s.close().wait();
    }
    let elapsed = end.duration_since(start).as_secs_f64().max(1e-9);
    let published = progress.published.load(Ordering::SeqCst);
    let bytes = progress.bytes.load(Ordering::SeqCst);
    let errors = progress.errors.load(Ordering::SeqCst);
    let disconnects = progress.disconnects.load(Ordering::SeqCst);
    print_json(&PublishSummary {
        command: "publish",
        mode: if a.raw { "raw" } else { "advanced" },
        robots: a.robots,
        objects: world.objects.len(),
        sessions,
        published,
        errors,
        disconnects,
        bytes,
        mean_payload_bytes: bytes as f64 / published.max(1) as f64,
        elapsed_s: elapsed,
        rate_per_s: published as f64 / elapsed,
        mb_per_s: bytes as f64 / elapsed / 1e6,
        target_rate_per_s: a.rate,
        start_unix_ns,
        end_unix_ns,
    })?;
    if errors > 0 {
        bail!("{errors} puts failed");
    }
    Ok(())
}

/// Logs the progress once a second until `done`, and counts the sessions' lost peers.
fn report_progress(
    progress: &Progress,
    done: &AtomicBool,
    start: Instant,
    sessions: &[(zenoh::Session, BTreeSet<String>)],
) {
    let mut last = (Instant::now(), 0u64);
    let mut lost = vec![false; sessions.len()];
    while !done.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(100));
        for (k, (session, initial)) in sessions.iter().enumerate() {
            let now = neighbours_of(session);
            let missing = !initial.is_subset(&now);
            if missing && !lost[k] {
                progress.disconnects.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    session = k,
                    "lost a peer: samples put now are not delivered"
                );
            }
            lost[k] = missing;
        }
        if last.0.elapsed() >= Duration::from_secs(1) {
            let n = progress.published.load(Ordering::Relaxed);
            let rate = (n - last.1) as f64 / last.0.elapsed().as_secs_f64();
            tracing::info!(
                published = n,
                rate = rate.round(),
                elapsed_s = start.elapsed().as_secs_f64().round(),
                "progress"
            );
            last = (Instant::now(), n);
        }
    }
}

/// Publishes a worker's robots round-robin, one frame at a time, until its quota or the
/// duration; returns when its last put returned.
fn run_worker(
    mut w: Worker,
    world: &World,
    progress: &Progress,
    barrier: &Barrier,
    run_for: Option<Duration>,
    per_frame: usize,
    seq_start: u64,
) -> Instant {
    barrier.wait();
    let start = Instant::now();
    let mut sent = 0u64;
    let mut buf = Vec::new();
    let n = world.walk.len();
    'run: loop {
        for (robot, publisher) in w.robots.iter_mut().zip(&w.publishers) {
            if w.quota.is_some_and(|q| sent >= q) || run_for.is_some_and(|d| start.elapsed() >= d) {
                break 'run;
            }
            let spot = world.walk[(robot.start + robot.frames as usize) % n];
            let frame_seq = seq_start + robot.frames;
            let stamp_ns = now_ns();
            let mut bytes = 0u64;
            let mut frame_sent = 0u64;
            for (index, &object) in world.neighbours[spot].iter().take(per_frame).enumerate() {
                if w.quota.is_some_and(|q| sent + frame_sent >= q) {
                    break;
                }
                let variant = robot.rng.gen_range(0..world.variants);
                write_observation(
                    &mut buf,
                    &robot.id,
                    frame_seq,
                    index as u32,
                    stamp_ns,
                    &world.poses[spot],
                    &world.bodies[object * world.variants + variant],
                );
                bytes += buf.len() as u64;
                frame_sent += 1;
                if publisher.put(std::mem::take(&mut buf)).is_err() {
                    progress.errors.fetch_add(1, Ordering::Relaxed);
                }
            }
            robot.frames += 1;
            sent += frame_sent;
            progress.published.fetch_add(frame_sent, Ordering::Relaxed);
            progress.bytes.fetch_add(bytes, Ordering::Relaxed);
            if w.rate > 0.0 {
                // Observation `sent` is due `sent / rate` seconds after the start.
                let due = Duration::from_secs_f64(sent as f64 / w.rate);
                if let Some(wait) = due.checked_sub(start.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
        }
    }
    Instant::now()
}

// ---------------------------------------------------------------------------------------------
// sink
// ---------------------------------------------------------------------------------------------

/// What the sink's callback counts.
#[derive(Debug, Default)]
struct SinkCounters {
    received: AtomicU64,
    bytes: AtomicU64,
    invalid: AtomicU64,
    /// ns after the sink's start, plus one (0: none yet).
    first_ns: AtomicU64,
    last_ns: AtomicU64,
    robots: Mutex<BTreeSet<String>>,
}

/// The JSON summary of `sink`.
#[derive(Debug, Serialize)]
struct SinkSummary {
    command: &'static str,
    received: u64,
    expected: Option<u64>,
    bytes: u64,
    elapsed_s: f64,
    rate_per_s: f64,
    mb_per_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    invalid: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    robots: Option<usize>,
}

fn sink(a: &SinkArgs) -> Result<()> {
    let stop = stop_on_signal()?;
    let mut zenoh_args = a.zenoh.clone();
    if zenoh_args.zenoh_config.is_none()
        && zenoh_args.connect.is_empty()
        && zenoh_args.listen.is_empty()
    {
        zenoh_args.listen = vec!["tcp/127.0.0.1:7448".to_string()];
    }
    let session = zenoh_args.open().context("opening the zenoh session")?;
    // Kept alive for the whole run: dropping a declared key expression undeclares it.
    let mut declared = Vec::with_capacity(a.declare_keys);
    for r in 0..a.declare_keys {
        let key = keys::observations(&robot_name(r, a.declare_keys))?;
        declared.push(
            session
                .declare_keyexpr(key)
                .wait()
                .map_err(|e| anyhow::anyhow!("{e}"))
                .context("declaring a key expression")?,
        );
    }
    let counters = Arc::new(SinkCounters::default());
    let base = Instant::now();
    let check = a.check;
    let c = counters.clone();
    let subscriber = session
        .declare_subscriber(keys::ALL_OBSERVATIONS)
        .callback(move |sample| {
            let t = base.elapsed().as_nanos() as u64 + 1;
            let _ = c
                .first_ns
                .compare_exchange(0, t, Ordering::SeqCst, Ordering::SeqCst);
            c.last_ns.fetch_max(t, Ordering::SeqCst);
            let payload = sample.payload();
            c.bytes.fetch_add(payload.len() as u64, Ordering::Relaxed);
            if check {
                match serde_json::from_slice::<cartomatic_proto::Observation>(&payload.to_bytes()) {
                    Ok(o) => {
                        if let Ok(mut robots) = c.robots.lock()
                            && !robots.contains(&o.robot_id)
                        {
                            robots.insert(o.robot_id);
                        }
                    }
                    Err(_) => {
                        c.invalid.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            // Counted last, so that a reader seeing `received` sees everything else too.
            c.received.fetch_add(1, Ordering::SeqCst);
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("declaring the subscriber")?;
    tracing::info!(
        zid = %session.zid(),
        listen = ?zenoh_args.listen,
        connect = ?zenoh_args.connect,
        "sink ready on {}",
        keys::ALL_OBSERVATIONS
    );
    let deadline = base + Duration::from_secs_f64(a.timeout.max(0.0));
    let mut reported = (Instant::now(), 0u64);
    while !stop.load(Ordering::SeqCst) && Instant::now() < deadline {
        let received = counters.received.load(Ordering::SeqCst);
        if a.expect.is_some_and(|n| received >= n) {
            break;
        }
        if reported.0.elapsed() >= Duration::from_secs(1) {
            if received != reported.1 {
                tracing::info!(received, "progress");
            }
            reported = (Instant::now(), received);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let received = counters.received.load(Ordering::SeqCst);
    let bytes = counters.bytes.load(Ordering::SeqCst);
    let first = counters.first_ns.load(Ordering::SeqCst);
    let last = counters.last_ns.load(Ordering::SeqCst);
    let elapsed = last.saturating_sub(first) as f64 * 1e-9;
    // Rates over the span between the first and the last sample: the samples after the first.
    let (rate, mbps) = if received > 1 && elapsed > 0.0 {
        let frac = (received - 1) as f64 / received as f64;
        (
            (received - 1) as f64 / elapsed,
            bytes as f64 * frac / elapsed / 1e6,
        )
    } else {
        (0.0, 0.0)
    };
    let robots = if check {
        counters.robots.lock().ok().map(|r| r.len())
    } else {
        None
    };
    print_json(&SinkSummary {
        command: "sink",
        received,
        expected: a.expect,
        bytes,
        elapsed_s: elapsed,
        rate_per_s: rate,
        mb_per_s: mbps,
        invalid: check.then(|| counters.invalid.load(Ordering::SeqCst)),
        robots,
    })?;
    drop(subscriber);
    drop(declared);
    let _ = session.close().wait();
    if let Some(n) = a.expect
        && received < n
    {
        bail!("received {received} of the {n} samples expected");
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// poll
// ---------------------------------------------------------------------------------------------

/// The JSON summary of `poll`.
#[derive(Debug, Serialize)]
struct PollSummary {
    command: &'static str,
    url: String,
    requests: u64,
    errors: u64,
    elapsed_s: f64,
    p50_ms: Option<f64>,
    p90_ms: Option<f64>,
    p99_ms: Option<f64>,
    max_ms: Option<f64>,
    mean_ms: Option<f64>,
    last_status: Option<u16>,
    last_bytes: Option<usize>,
    /// Length of the `objects` array of the last successful answer.
    last_objects: Option<usize>,
    last_error: Option<String>,
    /// The ten slowest answers: `[seconds from the start, ms]`, slowest first (to see whether
    /// the tail is periodic).
    slowest: Vec<[f64; 2]>,
}

/// The `q` quantile of sorted `v` (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = (q * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted.get(rank.min(sorted.len()) - 1).copied()
}

/// Waits for `path` to exist, or for `stop`, up to `timeout`.
fn wait_for_file(path: &Path, timeout: Duration, stop: &AtomicBool) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while !path.exists() {
        if stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("{} did not appear within {timeout:?}", path.display());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

fn http_agent(timeout: Duration) -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(timeout))
        .build()
        .into()
}

fn poll(a: &PollArgs) -> Result<()> {
    let stop = stop_on_signal()?;
    if let Some(path) = &a.start_file {
        wait_for_file(
            path,
            Duration::from_secs_f64(a.start_timeout.max(0.0)),
            &stop,
        )?;
    }
    let agent = http_agent(Duration::from_millis(a.request_timeout_ms.max(1)));
    let interval = Duration::from_millis(a.interval_ms);
    let start = Instant::now();
    let end = a
        .duration
        .map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let (mut requests, mut errors) = (0u64, 0u64);
    // The body goes into a buffer kept from one request to the next (sized from
    // Content-Length), so that the measured time is the server's answer and its transfer, not
    // this client growing, zeroing and faulting in a fresh 2 MB vector each time.
    let mut body = Vec::new();
    // `[seconds from the start, ms]` of each successful answer.
    let mut timeline: Vec<[f64; 2]> = Vec::new();
    let mut last_ok: Option<Vec<u8>> = None;
    let mut last_status = None;
    let mut last_error = None;
    let mut next = start;
    while !stop.load(Ordering::SeqCst) && end.is_none_or(|e| Instant::now() < e) {
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        next += interval;
        let t = Instant::now();
        requests += 1;
        body.clear();
        let outcome = agent.get(&a.url).call().and_then(|mut r| {
            let status = r.status().as_u16();
            if let Some(n) = r.body().content_length() {
                body.reserve(usize::try_from(n).unwrap_or(0).min(1 << 30));
            }
            r.body_mut()
                .with_config()
                .limit(1 << 30)
                .reader()
                .read_to_end(&mut body)?;
            Ok(status)
        });
        let ms = t.elapsed().as_secs_f64() * 1e3;
        match outcome {
            Ok(status) => {
                last_status = Some(status);
                if (200..300).contains(&status) {
                    timeline.push([(t - start).as_secs_f64(), ms]);
                    // Keeps this answer; the buffer of the one before takes the next.
                    std::mem::swap(&mut body, last_ok.get_or_insert_with(Vec::new));
                } else {
                    errors += 1;
                    last_error = Some(format!("HTTP {status}"));
                }
            }
            Err(e) => {
                errors += 1;
                last_error = Some(e.to_string());
            }
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let mut latencies: Vec<f64> = timeline.iter().map(|&[_, ms]| ms).collect();
    let mean =
        (!latencies.is_empty()).then(|| latencies.iter().sum::<f64>() / latencies.len() as f64);
    latencies.sort_by(f64::total_cmp);
    timeline.sort_by(|a, b| b[1].total_cmp(&a[1]));
    timeline.truncate(10);
    let last_objects = last_ok.as_ref().and_then(|b| {
        serde_json::from_slice::<serde_json::Value>(b)
            .ok()?
            .get("objects")?
            .as_array()
            .map(Vec::len)
    });
    print_json(&PollSummary {
        command: "poll",
        url: a.url.clone(),
        requests,
        errors,
        elapsed_s: elapsed,
        p50_ms: quantile(&latencies, 0.5),
        p90_ms: quantile(&latencies, 0.9),
        p99_ms: quantile(&latencies, 0.99),
        max_ms: latencies.last().copied(),
        mean_ms: mean,
        last_status,
        last_bytes: last_ok.as_ref().map(Vec::len),
        last_objects,
        last_error,
        slowest: timeline,
    })
}

// ---------------------------------------------------------------------------------------------
// metrics
// ---------------------------------------------------------------------------------------------

/// Sums of the samples of a Prometheus text exposition, by metric name (labels summed over).
fn parse_prometheus(text: &str) -> BTreeMap<String, f64> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let (name, rest) = match line.find(['{', ' ']) {
            Some(i) => line.split_at(i),
            None => continue,
        };
        // Skip the labels (values may contain spaces and braces only inside quotes).
        let rest = if rest.starts_with('{') {
            let mut in_quotes = false;
            let mut escaped = false;
            let mut close = None;
            for (i, ch) in rest.char_indices() {
                match ch {
                    _ if escaped => escaped = false,
                    '\\' => escaped = true,
                    '"' => in_quotes = !in_quotes,
                    '}' if !in_quotes => {
                        close = Some(i);
                        break;
                    }
                    _ => {}
                }
            }
            match close {
                Some(i) => &rest[i + 1..],
                None => continue,
            }
        } else {
            rest
        };
        let Some(value) = rest
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<f64>().ok())
        else {
            continue;
        };
        *out.entry(name.to_string()).or_insert(0.0) += value;
    }
    out
}

/// The JSON summary of `metrics`.
#[derive(Debug, Serialize)]
struct MetricsSummary {
    command: &'static str,
    name: String,
    baseline: f64,
    #[serde(rename = "final")]
    final_value: f64,
    increase: f64,
    /// Scrape times (ns since the Unix epoch) of the first and the last change seen.
    first_change_unix_ns: Option<u64>,
    last_change_unix_ns: Option<u64>,
    /// Time between those two scrapes.
    span_s: Option<f64>,
    /// Rise of the counter between those two scrapes divided by `span_s`.
    rate_per_s: Option<f64>,
    scrapes: u64,
    scrape_errors: u64,
    reason: &'static str,
    /// The last reading of every `cartomatic_` sample, summed over labels.
    cartomatic: BTreeMap<String, f64>,
}

fn metrics(a: &MetricsArgs) -> Result<()> {
    let stop = stop_on_signal()?;
    let agent = http_agent(Duration::from_secs(5));
    let start = Instant::now();
    let deadline = start + Duration::from_secs_f64(a.timeout.max(0.0));
    let stall = Duration::from_secs_f64(a.stall_secs.max(0.0));
    let interval = Duration::from_millis(a.interval_ms.max(1));
    let (mut scrapes, mut scrape_errors) = (0u64, 0u64);
    let mut baseline: Option<f64> = None;
    let mut value = 0.0;
    // (instant, unix ns, value) of the first and the last change.
    let mut first: Option<(Instant, u64, f64)> = None;
    let mut last: Option<(Instant, u64, f64)> = None;
    let mut all = BTreeMap::new();
    let mut last_error = String::new();
    let reason = loop {
        if stop.load(Ordering::SeqCst) {
            break "signal";
        }
        if Instant::now() > deadline {
            break "timeout";
        }
        let scrape = agent.get(&a.url).call().and_then(|mut r| {
            let status = r.status().as_u16();
            Ok((status, r.body_mut().read_to_string()?))
        });
        let (at, at_ns) = (Instant::now(), now_ns());
        scrapes += 1;
        match scrape {
            Ok((200, text)) => {
                let parsed = parse_prometheus(&text);
                match parsed.get(&a.name) {
                    Some(&v) => {
                        if baseline.is_none() {
                            baseline = Some(v);
                        } else if v != value {
                            if first.is_none() {
                                first = Some((at, at_ns, v));
                            }
                            last = Some((at, at_ns, v));
                        }
                        value = v;
                    }
                    None => {
                        scrape_errors += 1;
                        last_error = format!("no sample named {} in {}", a.name, a.url);
                    }
                }
                all = parsed
                    .into_iter()
                    .filter(|(k, _)| k.starts_with("cartomatic_"))
                    .collect();
            }
            Ok((status, _)) => {
                scrape_errors += 1;
                last_error = format!("HTTP {status} from {}", a.url);
            }
            Err(e) => {
                scrape_errors += 1;
                last_error = format!("{}: {e}", a.url);
            }
        }
        if let Some(b) = baseline {
            if a.until.is_some_and(|u| value >= u) {
                break "until";
            }
            if a.increase.is_some_and(|n| value - b >= n) {
                break "increase";
            }
        }
        if let Some((t, _, _)) = last
            && at.duration_since(t) >= stall
        {
            break "stalled";
        }
        std::thread::sleep(interval);
    };
    let Some(baseline) = baseline else {
        bail!("never read {} from {}: {last_error}", a.name, a.url);
    };
    let (span_s, rate) = match (first, last) {
        (Some((t1, _, v1)), Some((t2, _, v2))) if t2 > t1 => {
            let span = t2.duration_since(t1).as_secs_f64();
            (Some(span), Some((v2 - v1) / span))
        }
        _ => (None, None),
    };
    let target = a.until.or(a.increase.map(|n| baseline + n));
    print_json(&MetricsSummary {
        command: "metrics",
        name: a.name.clone(),
        baseline,
        final_value: value,
        increase: value - baseline,
        first_change_unix_ns: first.map(|f| f.1),
        last_change_unix_ns: last.map(|l| l.1),
        span_s,
        rate_per_s: rate,
        scrapes,
        scrape_errors,
        reason,
        cartomatic: all,
    })?;
    if let Some(target) = target
        && value < target
    {
        bail!("{} reached {value}, not {target} ({reason})", a.name);
    }
    Ok(())
}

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
            write_observation(&mut buf, "load-042", 17, 3, 123, &w.poses[object], body);
            let o: Observation = serde_json::from_slice(&buf).unwrap();
            assert_eq!(
                (o.robot_id.as_str(), o.frame_seq, o.object_index),
                ("load-042", 17, 3)
            );
            assert_eq!(o.stamp_ns, 123);
            assert_eq!(o.features.len(), 12);
            assert_eq!(o.candidates.len(), CLASSES.len());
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
            write_observation(&mut buf, "r", 0, 0, 0, &w.poses[0], body);
            let o: Observation = serde_json::from_slice(&buf).unwrap();
            total += 1;
            for c in o.candidates.iter().filter(|c| c.member) {
                if c.class == CLASSES[object.class] {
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
