//! End-to-end tests of Cartomatic (issue #7): the server and simulated robot agents on real
//! Zenoh sessions and a real HTTP server, on loopback. This library holds what the tests in
//! `tests/` share: the run of a scenario and its checks. The pieces are the ones `cartomatic-demo`
//! runs ([`cartomatic_demo::demo`]), so what passes here is what a user sees.

use cartomatic_classify::model::Model;
use cartomatic_demo::demo::{self, AgentHandle, Score, TruthObject};
use cartomatic_fusion::world::ObjectFilter;
use cartomatic_server::app::{self, Running, ServeOptions};
use cartomatic_sim::Simulation;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arena of the end-to-end runs (not one of the training database's 1 to 3).
pub const SEED: u64 = 7;
/// Robots of the end-to-end runs.
pub const ROBOTS: usize = 3;

/// A fresh folder under the system's temporary folder.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "cartomatic-e2e-{name}-{}-{}",
        std::process::id(),
        Instant::now().elapsed().as_nanos()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

/// The demo's model, trained once into a cache shared by the tests of one build.
pub fn model() -> (Model, PathBuf) {
    let cache = std::env::temp_dir().join("cartomatic-e2e-model-cache");
    demo::demo_model(None, &cache).unwrap_or_else(|e| panic!("demo model: {e}"))
}

/// A free TCP port on 127.0.0.1.
pub fn free_port() -> u16 {
    cartomatic_zenoh::loopback::free_port().unwrap_or_else(|e| panic!("no free port: {e}"))
}

/// `tcp/127.0.0.1:{port}`.
pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// Zenoh configuration: `mode`, listening on `listen`, connecting to `connect`.
pub fn zenoh(listen: &[String], connect: &[String], mode: &str) -> zenoh::Config {
    demo::zenoh_config(listen, connect, Some(mode)).unwrap_or_else(|e| panic!("{e}"))
}

/// [`zenoh`] for a peer connecting to `connect` that retries every 0.1–0.5 s (Zenoh's default
/// backs off to 4 s) until the endpoint is up (Zenoh's per-endpoint retry configuration).
pub fn zenoh_retrying(connect: &[String]) -> zenoh::Config {
    zenoh_retrying_as(connect, "peer")
}

/// [`zenoh_retrying`] in `mode` (`peer` or `client`).
pub fn zenoh_retrying_as(connect: &[String], mode: &str) -> zenoh::Config {
    let fast: Vec<String> = connect
        .iter()
        .map(|e| format!("{e}#retry_period_init_ms=100;retry_period_max_ms=500"))
        .collect();
    zenoh(&[], &fast, mode)
}

/// Starts the server of a demo arena on `zenoh`, logging to `log_dir` (replayed on start).
pub async fn start_server(
    sim: &Simulation,
    model_file: &Path,
    log_dir: &Path,
    zenoh: zenoh::Config,
) -> Running {
    app::start(ServeOptions {
        config: demo::server_config(sim, "127.0.0.1:0", log_dir, model_file),
        zenoh,
        replay: true,
        log: true,
        walls: Some(sim.arena.floor_plan()),
    })
    .await
    .unwrap_or_else(|e| panic!("server start: {e}"))
}

/// What a scenario starts from: the demo model, the end-to-end arena ([`SEED`], [`ROBOTS`],
/// 30 objects) and its truth, and a fresh log folder.
#[derive(Debug)]
pub struct Scenario {
    /// The demo model.
    pub model: Model,
    /// Its file (the server's calibration).
    pub model_file: PathBuf,
    /// The arena.
    pub sim: Simulation,
    /// Its objects.
    pub truth: Vec<TruthObject>,
    /// A fresh log folder for the server.
    pub log: PathBuf,
}

/// The [`Scenario`] of a test called `name`.
pub fn scenario(name: &str) -> Scenario {
    let (model, model_file) = model();
    let sim = demo::simulation(SEED, ROBOTS, 30);
    let truth = demo::truth_of(&sim);
    Scenario {
        model,
        model_file,
        sim,
        truth,
        log: temp_dir(name),
    }
}

/// [`start_server`] as a peer listening on `tcp/127.0.0.1:{port}`, the robots' direct endpoint.
pub async fn start_listening_server(
    sim: &Simulation,
    model_file: &Path,
    log_dir: &Path,
    port: u16,
) -> Running {
    start_server(
        sim,
        model_file,
        log_dir,
        zenoh(&[endpoint(port)], &[], "peer"),
    )
    .await
}

/// Starts one agent per robot of `sim`, each on `zenoh(robot)`, online `linger` after its
/// last frame.
pub fn start_agents(
    sim: &Simulation,
    model: &Model,
    frames: u64,
    rate_hz: f64,
    unpaced: bool,
    linger: Duration,
    zenoh: impl Fn(usize) -> zenoh::Config,
) -> Vec<AgentHandle> {
    (0..sim.robots.len())
        .map(|r| {
            demo::spawn_agent(
                sim,
                r,
                model,
                zenoh(r),
                rate_hz,
                frames,
                unpaced,
                Duration::from_secs_f64(r as f64 / (sim.robots.len() as f64 * rate_hz)),
                linger,
            )
            .unwrap_or_else(|e| panic!("agent: {e}"))
        })
        .collect()
}

/// Waits for the agents; observations published in all.
pub async fn join_agents(agents: Vec<AgentHandle>) -> u64 {
    let mut published = 0;
    for a in agents {
        let id = a.robot_id.clone();
        let stats = tokio::task::spawn_blocking(move || a.join())
            .await
            .unwrap_or_else(|e| panic!("{id}: {e}"))
            .unwrap_or_else(|e| panic!("{id}: {e}"));
        published += stats.observations_published;
    }
    published
}

/// Waits (up to `timeout`) until the server has accounted for `published` observations
/// (fused or refused as on a wall); returns the fused and on-wall counts.
pub async fn settle(server: &Running, published: u64, timeout: Duration) -> (u64, u64) {
    let start = Instant::now();
    loop {
        let c = server.shared.world().counts();
        if c.fused + c.on_wall >= published || start.elapsed() > timeout {
            return (c.fused, c.on_wall);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The server's rejections so far, `reason=count` for each reason with any.
pub fn rejected_by_reason(server: &Running) -> String {
    let m = &server.shared.metrics;
    cartomatic_fusion::validate::Reason::ALL
        .iter()
        .filter_map(|r| {
            let n = m
                .rejected
                .get_or_create(&cartomatic_server::metrics::ReasonLabel {
                    reason: r.label().to_owned(),
                })
                .get();
            (n > 0).then(|| format!("{}={n}", r.label()))
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The server's map against the truth.
pub fn score_of(server: &Running, truth: &[TruthObject]) -> Score {
    let objects = server.shared.world().objects(&ObjectFilter::default());
    demo::score(&objects, truth, 3)
}

/// The outcome: at least 95 % of the objects seen at least 3 times resolved with the
/// true class, all of them within 0.25 m of it, no duplicate, nothing where there is no
/// object; and enough of the arena seen for that to mean something.
pub fn assert_outcome(what: &str, s: &Score) {
    println!("{what}: {s:?}");
    assert!(
        s.eligible >= 20,
        "{what}: only {} objects seen ≥ 3 times",
        s.eligible
    );
    assert!(
        s.accuracy() >= 0.95,
        "{what}: {} of {} right ({:.1} %)",
        s.correct,
        s.eligible,
        100.0 * s.accuracy()
    );
    assert_eq!(
        s.far, 0,
        "{what}: objects farther than 0.25 m: max {:.3}",
        s.max_position_error_m
    );
    assert_eq!(s.duplicates, 0, "{what}: duplicate objects");
    assert_eq!(s.false_objects, 0, "{what}: objects where there is none");
}

/// Waits for the agents, then for the server to account for everything they published
/// (`settle` at most), and checks that all of it was fused or refused as a wall piece and that
/// the map passes [`assert_outcome`]; stops the server. Returns what was published.
pub async fn finish_and_check(
    what: &str,
    server: Running,
    agents: Vec<AgentHandle>,
    truth: &[TruthObject],
    settle_for: Duration,
) -> u64 {
    let published = join_agents(agents).await;
    let (fused, on_wall) = settle(&server, published, settle_for).await;
    let m = &server.shared.metrics;
    println!(
        "{what}: {published} published, {fused} fused, {on_wall} on walls; \
         Zenoh reported {} missed, {} cache refetches",
        m.samples_missed.get(),
        m.cache_refetches.get()
    );
    assert_eq!(
        fused + on_wall,
        published,
        "{what}: every published observation fused or refused as a wall piece \
         (rejected: {})",
        rejected_by_reason(&server)
    );
    assert_outcome(what, &score_of(&server, truth));
    server.shutdown().await;
    published
}

/// The `robot-agent` binary of this build (`target/<profile>/robot-agent`).
///
/// `cargo nextest run --workspace` builds it with the tests (robot-agent's own tests need it).
/// A partial build (`-p cartomatic-tests`) does not, and building it from here would resolve
/// other features than the workspace's and rebuild half the dependencies, so a missing binary,
/// or one older than the agent's sources, is an error that says what to run.
pub fn robot_agent_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|e| panic!("current exe: {e}"));
    // target/<profile>/deps/<test> -> target/<profile>/robot-agent
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("{} has no profile folder", exe.display()));
    let bin = dir.join("robot-agent");
    let built = std::fs::metadata(&bin)
        .and_then(|m| m.modified())
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}; build it with `cargo build --workspace --all-targets` \
                 (or run the tests with --workspace)",
                bin.display()
            )
        });
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let newest = [
        "robot-agent/src",
        "robot-agent/Cargo.toml",
        "perception/src",
        "classify/src",
        "sim/src",
        "zenoh/src",
        "proto/src",
    ]
    .iter()
    .filter_map(|p| newest_mtime(&root.join(p)))
    .max();
    assert!(
        newest.is_none_or(|n| n <= built),
        "{} is older than the agent's sources; rebuild it with \
         `cargo build --workspace --all-targets` (or run the tests with --workspace)",
        bin.display()
    );
    bin
}

/// The newest modification time of a file or of the files under a folder.
fn newest_mtime(path: &Path) -> Option<std::time::SystemTime> {
    let meta = std::fs::metadata(path).ok()?;
    if meta.is_file() {
        return meta.modified().ok();
    }
    std::fs::read_dir(path)
        .ok()?
        .filter_map(|e| e.ok())
        .filter_map(|e| newest_mtime(&e.path()))
        .max()
}

/// What a server's log folder holds: per `(robot, session)`, the observations fused
/// (`/observations`) and refused as wall pieces (`/rejected`, reason `on_wall`), and how often
/// each `(robot, session, frame_seq, object_index)` occurs.
#[derive(Debug, Default)]
pub struct LogCount {
    /// Fused observations by `(robot, session)`.
    pub fused: std::collections::BTreeMap<(String, u32), u64>,
    /// Wall pieces by `(robot, session)`.
    pub on_wall: std::collections::BTreeMap<(String, u32), u64>,
    /// Occurrences of each observation id in either channel.
    pub ids: std::collections::HashMap<(String, u32, u64, u32), u32>,
}

impl LogCount {
    /// Reads every log file of `dir`.
    pub fn of(dir: &Path) -> Self {
        use cartomatic_proto::Observation;
        use cartomatic_server::log::{Channel, read_dir};
        let mut c = LogCount::default();
        read_dir(dir, |rec| {
            let (obs, wall) = match rec.channel {
                Channel::Observations => (serde_json::from_slice::<Observation>(&rec.data), false),
                Channel::Rejected => {
                    let r: serde_json::Value = serde_json::from_slice(&rec.data)
                        .unwrap_or_else(|e| panic!("rejected record: {e}"));
                    if r["reason"] != "on_wall" {
                        return;
                    }
                    let payload = r["payload"].as_str().unwrap_or_default();
                    (serde_json::from_str::<Observation>(payload), true)
                }
                _ => return,
            };
            let o = obs.unwrap_or_else(|e| panic!("logged observation: {e}"));
            let run = (o.robot_id.clone(), o.session);
            *if wall { &mut c.on_wall } else { &mut c.fused }
                .entry(run)
                .or_default() += 1;
            *c.ids
                .entry((o.robot_id, o.session, o.frame_seq, o.object_index))
                .or_default() += 1;
        })
        .unwrap_or_else(|e| panic!("reading the log: {e}"));
        c
    }

    /// Fused and wall pieces of one run.
    pub fn accounted(&self, robot: &str, session: u32) -> u64 {
        let k = (robot.to_owned(), session);
        self.fused.get(&k).copied().unwrap_or(0) + self.on_wall.get(&k).copied().unwrap_or(0)
    }

    /// The sessions of `robot` in the log.
    pub fn sessions(&self, robot: &str) -> Vec<u32> {
        let mut s: Vec<u32> = self
            .fused
            .keys()
            .chain(self.on_wall.keys())
            .filter(|(r, _)| r == robot)
            .map(|(_, s)| *s)
            .collect();
        s.sort_unstable();
        s.dedup();
        s
    }
}
