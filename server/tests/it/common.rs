//! Shared helpers of the server's tests: a real model, real candidate sets, and synthetic
//! multi-robot observation streams.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::{Dataset, FeatureSets};
use cartomatic_proto::{Candidate, Observation, Pose, THESIS_CLASSES};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

/// The simulated database checked in at `data/sim-db`.
pub fn sim_db() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/sim-db")
}

/// A split-and-merge RBF model trained on the simulated database, calibrated by 5-fold
/// cross-validation, and the held-out test set.
pub fn model_and_test() -> (Model, Dataset) {
    let train = Dataset::load_csv(&sim_db().join("train.csv")).unwrap();
    let test = Dataset::load_csv(&sim_db().join("test.csv")).unwrap();
    let spec = ClassifierSpec::parse("rbf-split-merge", &[]).unwrap();
    let model = Model::train(
        &train,
        &spec,
        &FeatureSets::default_for(train.dim),
        5,
        1,
        |_, _| {},
    )
    .unwrap();
    (model, test)
}

/// One true object.
#[derive(Debug, Clone)]
pub struct Truth {
    pub class: usize,
    pub centre: [f64; 3],
    pub radius: f64,
    pub height: f64,
}

/// Footprint radius and height of a class (roughly the simulator's models).
pub fn shape_of(class: usize) -> (f64, f64) {
    match THESIS_CLASSES[class] {
        "black_chair" | "wheeled_chair" | "yellow_chair" => (0.25, 0.9),
        "white_box" | "blue_box" => (0.2, 0.3),
        "orange_cylinder" | "green_cylinder" => (0.12, 0.4),
        "fan" => (0.18, 0.8),
        "red_ball" => (0.12, 0.24),
        _ => (0.2, 0.6),
    }
}

/// `n` objects in a `w × h` arena, footprints at least 0.3 m apart, plus a red ball and an
/// orange cylinder 0.3 m apart (edge to edge) near the middle.
pub fn arena(n: usize, w: f64, h: f64, seed: u64) -> Vec<Truth> {
    arena_with(n, w, h, seed, 0.3, true)
}

/// `n` objects in a `w × h` arena with footprints at least `clearance` apart; `close_pair`
/// adds the red ball and orange cylinder 0.3 m apart first.
pub fn arena_with(
    n: usize,
    w: f64,
    h: f64,
    seed: u64,
    clearance: f64,
    close_pair: bool,
) -> Vec<Truth> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out: Vec<Truth> = Vec::new();
    let ball = 8;
    let cyl = 5;
    let (rb, hb) = shape_of(ball);
    let (rc, hc) = shape_of(cyl);
    if close_pair {
        out.push(Truth {
            class: ball,
            centre: [w / 2.0, h / 2.0, hb / 2.0],
            radius: rb,
            height: hb,
        });
        out.push(Truth {
            class: cyl,
            centre: [w / 2.0 + rb + rc + 0.3, h / 2.0, hc / 2.0],
            radius: rc,
            height: hc,
        });
    }
    let target = out.len() + n;
    let mut tries = 0;
    while out.len() < target && tries < 100_000 {
        tries += 1;
        let class = rng.gen_range(0..THESIS_CLASSES.len());
        let (r, ht) = shape_of(class);
        let c = [rng.gen_range(0.5..w - 0.5), rng.gen_range(0.5..h - 0.5)];
        let free = out.iter().all(|o| {
            let d = ((o.centre[0] - c[0]).powi(2) + (o.centre[1] - c[1]).powi(2)).sqrt();
            d >= o.radius + r + clearance
        });
        if free {
            out.push(Truth {
                class,
                centre: [c[0], c[1], ht / 2.0],
                radius: r,
                height: ht,
            });
        }
    }
    out
}

/// Candidates as the agent publishes them, from a model prediction.
pub fn candidates(model: &Model, x: &[f64]) -> Vec<Candidate> {
    let p = model.predict(x).unwrap();
    let mut c: Vec<Candidate> = model
        .classes
        .iter()
        .zip(p.scores.iter().zip(&p.members))
        .map(|(name, (&score, &member))| Candidate {
            class: name.clone(),
            score,
            member,
        })
        .collect();
    c.sort_by(|a, b| b.score.total_cmp(&a.score));
    c
}

/// Robots wander the arena; each frame sees the objects within 4 m with probability 0.7.
/// The observed centroid is the visible surface's: shifted towards the robot by 0.4 r, plus
/// 3 cm noise. Candidate sets are the model's real predictions on held-out samples of the
/// object's true class. Objects whose prediction has no member are not published (as the
/// agent does).
pub fn stream(
    truth: &[Truth],
    robots: usize,
    frames: u64,
    w: f64,
    h: f64,
    model: &Model,
    test: &Dataset,
    seed: u64,
) -> Vec<Observation> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let by_class: Vec<Vec<usize>> = THESIS_CLASSES
        .iter()
        .map(|c| {
            let k = test.classes.iter().position(|n| n == c).unwrap();
            test.indices_of(k)
        })
        .collect();
    let template: Observation =
        serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
    let mut out = Vec::new();
    for f in 0..frames {
        for r in 0..robots {
            let pos = [rng.gen_range(0.0..w), rng.gen_range(0.0..h)];
            let mut index = 0;
            for t in truth {
                let dx = pos[0] - t.centre[0];
                let dy = pos[1] - t.centre[1];
                let d = (dx * dx + dy * dy).sqrt();
                if !(0.5..=4.0).contains(&d) || rng.gen_bool(0.3) {
                    continue;
                }
                let rows = &by_class[t.class];
                let row = rows[rng.gen_range(0..rows.len())];
                let cands = candidates(model, test.row(row));
                if !cands.iter().any(|c| c.member) {
                    continue;
                }
                let noise = |rng: &mut ChaCha8Rng| {
                    // Box-Muller, σ = 3 cm.
                    let (u1, u2): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
                    0.03 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
                };
                let shift = 0.4 * t.radius / d;
                let mut o = template.clone();
                o.robot_id = format!("r{}", r + 1);
                o.frame_seq = f;
                o.object_index = index;
                index += 1;
                o.stamp_ns = 1_765_560_000_000_000_000 + f * 200_000_000 + r as u64;
                o.robot_pose = Pose {
                    position: [pos[0], pos[1], 0.0],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                };
                o.position = [
                    t.centre[0] + dx * shift + noise(&mut rng),
                    t.centre[1] + dy * shift + noise(&mut rng),
                    t.centre[2] + noise(&mut rng),
                ];
                o.size = [t.height.max(2.0 * t.radius), 2.0 * t.radius, t.radius];
                o.features = test.row(row).to_vec();
                o.candidates = cands;
                o.model_id = model.model_id.clone();
                out.push(o);
            }
        }
    }
    out
}

/// A free loopback TCP port.
pub fn free_port() -> u16 {
    cartomatic_zenoh::loopback::free_port().unwrap()
}

/// A Zenoh peer configuration connecting to `endpoint`, multicast scouting off.
pub fn zenoh_connecting(endpoint: &str) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c
}

/// A peer session connected to the server listening on `tcp/127.0.0.1:{port}`, once the link
/// is up.
pub fn session_connected_to(port: u16) -> zenoh::Session {
    use zenoh::Wait;
    let session = zenoh::open(zenoh_connecting(&format!("tcp/127.0.0.1:{port}")))
        .wait()
        .unwrap();
    assert!(cartomatic_zenoh::loopback::wait_connected(
        &session,
        std::time::Duration::from_secs(10)
    ));
    session
}

/// GET `url`: status and body (status 0 when nothing answers).
pub fn http_get(url: &str) -> (u16, String) {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(std::time::Duration::from_secs(5)))
        .build()
        .into();
    match agent.get(url).call() {
        Ok(mut r) => {
            let status = r.status().as_u16();
            (status, r.body_mut().read_to_string().unwrap_or_default())
        }
        Err(_) => (0, String::new()),
    }
}

/// Waits until `GET url` answers 200 (panics after `secs`).
pub fn wait_http_ok(url: &str, secs: u64) {
    let start = std::time::Instant::now();
    while start.elapsed().as_secs() < secs {
        if http_get(url).0 == 200 {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    panic!("{url} did not answer 200 within {secs} s");
}

/// `counts.fused` from `/api/v1/health`.
pub fn fused_count(base: &str) -> Option<u64> {
    let (s, body) = http_get(&format!("{base}/api/v1/health"));
    if s != 200 {
        return None;
    }
    let v: serde_json::Value = serde_json::from_str(&body).ok()?;
    v["counts"]["fused"].as_u64()
}

/// Starts `server serve` (this package's binary) listening for Zenoh on `tcp/127.0.0.1:{zp}`
/// and for HTTP on `127.0.0.1:{hp}`, logging to `log_dir`, with `extra` arguments and `env`;
/// returns once `/api/v1/health` answers 200.
pub fn spawn_server(
    zp: u16,
    hp: u16,
    log_dir: &std::path::Path,
    extra: &[&std::ffi::OsStr],
    env: &[(&str, &str)],
) -> std::process::Child {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_server"))
        .args(["serve", "--listen"])
        .arg(format!("tcp/127.0.0.1:{zp}"))
        .arg("--http")
        .arg(format!("127.0.0.1:{hp}"))
        .arg("--log-dir")
        .arg(log_dir)
        .args(extra)
        .env("RUST_LOG", "warn")
        .envs(env.iter().copied())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_http_ok(&format!("http://127.0.0.1:{hp}/api/v1/health"), 60);
    child
}

/// One object as a line of text: class, status, confidence (to 1e-3), observation count,
/// robots, position and size (to 1e-6), and with `times` its seen range. For comparing maps
/// without their ids.
pub fn describe(o: &cartomatic_proto::FusedObject, times: bool) -> String {
    let mut s = format!(
        "{:?} {:?} {:.3} obs={} robots={:?} pos=({:.6},{:.6},{:.6}) size=({:.6},{:.6},{:.6})",
        o.class,
        o.status,
        o.confidence,
        o.observations,
        o.robots,
        o.position[0],
        o.position[1],
        o.position[2],
        o.size[0],
        o.size[1],
        o.size[2],
    );
    if times {
        s.push_str(&format!(" seen={}..{}", o.first_seen_ns, o.last_seen_ns));
    }
    s
}

/// Stops a server process with SIGTERM (its clean stop: the log flushed and closed); panics if
/// it is still running after 20 s.
pub fn stop_gracefully(child: &mut std::process::Child) {
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let start = std::time::Instant::now();
    while start.elapsed() < std::time::Duration::from_secs(20) {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let _ = child.kill();
    panic!("server did not stop on SIGTERM");
}

/// The tests' Python venv (`tests/python/setup-venv.sh`; `CARTOMATIC_PY` overrides it).
pub fn python() -> std::path::PathBuf {
    let p = std::env::var_os("CARTOMATIC_PY")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../.venv-ci/bin/python"
            ))
        });
    assert!(
        p.exists(),
        "no Python venv at {}: run tests/python/setup-venv.sh",
        p.display()
    );
    p
}
