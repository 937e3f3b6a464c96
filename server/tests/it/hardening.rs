//! Issue #16: a faulty or hostile robot, a full disk or a slow client must not hurt the map.
//! Each test is one scenario of the issue, named after it, against the real core thread (the
//! queue the Zenoh callbacks feed, its checks, its world and its MCAP log in a temporary
//! folder).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_fusion::validate::Limits;
use cartomatic_fusion::world::{CoreConfig, World};
use cartomatic_proto::{Observation, keys};
use cartomatic_server::core::{self, CoreOptions, CoreReport};
use cartomatic_server::log::{Channel, LogConfig, LogWriter};
use cartomatic_server::queue::Input;
use cartomatic_server::service::Shared;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cartomatic-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The real core thread over an empty world, logging to `log_dir`.
pub struct Core {
    pub shared: Arc<Shared>,
    handle: std::thread::JoinHandle<CoreReport>,
}

impl Core {
    pub fn start(log_dir: &Path, opts: CoreOptions) -> Self {
        Self::start_with(log_dir, opts, CoreConfig::default())
    }

    pub fn start_with(log_dir: &Path, opts: CoreOptions, cfg: CoreConfig) -> Self {
        let log = LogConfig {
            dir: log_dir.to_path_buf(),
            ..LogConfig::default()
        };
        Self::start_full(&log, opts, cfg, None)
    }

    pub fn start_full(
        log: &LogConfig,
        opts: CoreOptions,
        cfg: CoreConfig,
        token: Option<&str>,
    ) -> Self {
        let (shared, rx) = Shared::new(World::new(cfg), token.map(str::to_owned));
        let log = LogWriter::create(log).unwrap();
        let handle = core::spawn(Arc::clone(&shared), rx, Some(log), opts).unwrap();
        shared.set_ready(true);
        Self { shared, handle }
    }

    /// Queues an observation as a Zenoh callback does, received now.
    pub fn put(&self, obs: &Observation) {
        self.put_raw(
            &keys::observations(&obs.robot_id).unwrap(),
            serde_json::to_vec(obs).unwrap(),
        );
    }

    pub fn put_raw(&self, key: &str, payload: Vec<u8>) {
        self.shared
            .input
            .send(Input::Observation {
                key: key.to_owned(),
                payload,
                received_ns: cartomatic_zenoh::now_ns(),
                received: Instant::now(),
            })
            .unwrap();
    }

    /// Waits until everything queued so far is applied and logged.
    pub fn flush(&self) {
        let (done, wait) = tokio::sync::oneshot::channel();
        self.shared.input.send(Input::Flush { done }).unwrap();
        wait.blocking_recv().unwrap();
    }

    pub fn stop(self) -> CoreReport {
        self.shared.input.send(Input::Shutdown).unwrap();
        self.handle.join().unwrap()
    }
}

/// The example observation (`data/observation.json`) as robot `robot`'s run `session`, frame
/// `frame`, stamped now.
pub fn observation(robot: &str, session: u32, frame: u64) -> Observation {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/observation.json"
    ))
    .unwrap();
    let mut o: Observation = serde_json::from_str(&text).unwrap();
    o.robot_id = robot.to_owned();
    o.session = session;
    o.frame_seq = frame;
    o.object_index = 0;
    o.stamp_ns = cartomatic_zenoh::now_ns();
    o
}

/// `(reason, detail)` of every `/rejected` record in `log_dir`.
pub fn rejections(log_dir: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    cartomatic_server::log::read_dir(log_dir, |rec| {
        if rec.channel == Channel::Rejected {
            let v: serde_json::Value = serde_json::from_slice(&rec.data).unwrap();
            out.push((
                v["reason"].as_str().unwrap().to_owned(),
                v["detail"].as_str().unwrap().to_owned(),
            ));
        }
    })
    .unwrap();
    out
}

/// Scenario 7: a frame number near 10¹⁵, one a billion frames ahead of its run a moment later,
/// or a stamp of `u64::MAX` would silence the robot's run (every later frame older than the
/// window) or clear its de-duplication window (a restart, which the audit turns into
/// refetches). Each is refused with its own reason, and the run goes on untouched.
#[test]
fn poisoned_counters_are_refused_and_the_run_goes_on() {
    let dir = temp_dir("poisoned-counters");
    let logs = dir.join("logs");
    let core = Core::start(
        &logs,
        CoreOptions {
            limits: Limits::default(),
            ..CoreOptions::default()
        },
    );
    for frame in 0..20 {
        core.put(&observation("r1", 5, frame));
    }
    let mut poisoned = observation("r1", 5, 1_000_000_000_000_000);
    core.put(&poisoned);
    poisoned.frame_seq = 1_000_000_000;
    core.put(&poisoned);
    let mut future = observation("r1", 5, 20);
    future.stamp_ns = u64::MAX;
    core.put(&future);
    future.stamp_ns = cartomatic_zenoh::now_ns() + 3 * 86_400_000_000_000;
    core.put(&future);
    for frame in 20..40 {
        core.put(&observation("r1", 5, frame));
    }
    // An hour-ahead robot clock is fine (clocks are not synchronised).
    let mut skewed = observation("r2", 9, 0);
    skewed.stamp_ns += 3_600_000_000_000;
    core.put(&skewed);
    core.flush();
    let counts = core.shared.world().counts();
    let report = core.stop();
    assert_eq!(counts.fused, 41, "{counts:?}");
    assert_eq!((counts.stale, counts.duplicates), (0, 0), "{counts:?}");
    assert_eq!(report.rejected, 4, "{report:?}");
    let reasons: Vec<String> = rejections(&logs).into_iter().map(|(r, _)| r).collect();
    assert_eq!(
        reasons,
        ["frame_jump", "frame_jump", "stamp_ahead", "stamp_ahead"],
        "each refused with its own reason"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Scenario 6: a file of zeros (what a power loss can leave) and a stray file in the log folder
/// stopped the start with an error. The server starts anyway, replays the rest, moves them to
/// `unreadable/`, counts them and says so in `/health` (`degraded`).
#[test]
fn an_unreadable_log_file_is_moved_aside_and_the_server_starts() {
    let dir = temp_dir("unreadable-log");
    let logs = dir.join("logs");
    let core = Core::start(&logs, CoreOptions::default());
    for frame in 0..10 {
        core.put(&observation("r1", 1, frame));
    }
    core.flush();
    assert_eq!(core.stop().fused, 10);
    std::fs::write(
        logs.join("cartomatic-00000000T000000-0.mcap"),
        vec![0u8; 65_536],
    )
    .unwrap();
    std::fs::write(logs.join("notes.mcap"), b"not a log").unwrap();

    let (zp, hp) = (crate::common::free_port(), crate::common::free_port());
    let mut child = crate::common::spawn_server(zp, hp, &logs, &[], &[]);
    let base = format!("http://127.0.0.1:{hp}");
    let (status, body) = crate::common::http_get(&format!("{base}/api/v1/health"));
    let health: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(status, 200, "{body}");
    assert_eq!(health["status"], "degraded", "{body}");
    assert_eq!(health["problems"].as_array().unwrap().len(), 2, "{body}");
    assert_eq!(
        health["counts"]["fused"], 10,
        "the readable file replayed: {body}"
    );
    let (_, metrics) = crate::common::http_get(&format!("{base}/metrics"));
    assert!(
        metrics
            .lines()
            .any(|l| l == "cartomatic_log_files_unreadable_total 2"),
        "{metrics}"
    );
    crate::common::stop_gracefully(&mut child);
    let aside = logs.join(cartomatic_server::replay::UNREADABLE_DIR);
    for name in ["cartomatic-00000000T000000-0.mcap", "notes.mcap"] {
        assert!(aside.join(name).is_file(), "{name} moved aside");
        assert!(!logs.join(name).exists(), "{name} out of the replay's way");
    }
    // The next start is clean.
    let mut child = crate::common::spawn_server(zp, hp, &logs, &[], &[]);
    let (_, body) = crate::common::http_get(&format!("{base}/api/v1/health"));
    let health: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(health["status"], "ok", "{body}");
    assert_eq!(health["counts"]["fused"], 10, "{body}");
    crate::common::stop_gracefully(&mut child);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Scenario 8: the start-up replay held the world's lock throughout, so `/health` (and every
/// route) hung until it ended. Now `/health` answers `starting` at once during a long replay.
#[test]
fn health_answers_starting_during_a_long_replay() {
    const N: u64 = 100_000;
    let dir = temp_dir("long-replay");
    let logs = dir.join("logs");
    let mut log = LogWriter::create(&LogConfig {
        dir: logs.clone(),
        ..LogConfig::default()
    })
    .unwrap();
    for i in 0..N {
        let robot = format!("r{}", i % 6 + 1);
        let mut o = observation(&robot, 1, i / 6);
        // Objects on a 0.5 m grid, each seen many times.
        let cell = (i * 7919) % 400;
        o.position = [
            -9.0 + 0.5 * (cell % 40) as f64,
            -4.0 + 0.5 * (cell / 40) as f64,
            0.2,
        ];
        log.write(
            Channel::Observations,
            o.stamp_ns,
            &serde_json::to_vec(&o).unwrap(),
        )
        .unwrap();
    }
    log.finish().unwrap();

    let (zp, hp) = (crate::common::free_port(), crate::common::free_port());
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_server"))
        .args(["serve", "--listen"])
        .arg(format!("tcp/127.0.0.1:{zp}"))
        .arg("--http")
        .arg(format!("127.0.0.1:{hp}"))
        .arg("--log-dir")
        .arg(&logs)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(std::time::Duration::from_secs(1)))
        .build()
        .into();
    let url = format!("http://127.0.0.1:{hp}/api/v1/health");
    let start = Instant::now();
    let (mut starting, mut unanswered, mut answered_once) = (0, 0, false);
    let body = loop {
        assert!(start.elapsed().as_secs() < 180, "never ready");
        match agent.get(&url).call() {
            Ok(mut r) => {
                answered_once = true;
                let body = r.body_mut().read_to_string().unwrap();
                let v: serde_json::Value = serde_json::from_str(&body).unwrap();
                match v["status"].as_str().unwrap() {
                    "starting" => starting += 1,
                    _ => break v,
                }
            }
            // Refused before the port is bound; after, a timeout.
            Err(_) if !answered_once => {}
            Err(_) => unanswered += 1,
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    crate::common::stop_gracefully(&mut child);
    println!("{starting} `starting` answers, {unanswered} unanswered within 1 s");
    assert_eq!(unanswered, 0, "every probe answered within a second");
    assert!(
        starting >= 3,
        "{starting} `starting` answers during the replay"
    );
    assert_eq!(body["counts"]["fused"], N, "{body}");
    let _ = std::fs::remove_dir_all(&dir);
}

impl Core {
    /// Applies an admin action through the queue, as the HTTP route does.
    pub fn admin(&self, action: cartomatic_fusion::records::AdminAction) {
        let (reply, answer) = tokio::sync::oneshot::channel();
        self.shared
            .input
            .send(Input::Admin {
                action,
                actor: "test".to_owned(),
                reply,
            })
            .unwrap();
        answer.blocking_recv().unwrap().unwrap();
    }
}

/// The id of the object at `xy` (within 0.3 m) in `world`, if any.
fn id_at(world: &World, xy: [f64; 2]) -> Option<String> {
    world
        .objects(&Default::default())
        .into_iter()
        .find(|o| (o.position[0] - xy[0]).hypot(o.position[1] - xy[1]) < 0.3)
        .map(|o| o.id)
}

/// Scenario 5: ids followed creation order, and a replay skips the rest of a file after a
/// corrupt chunk, so a later file's "delete obj-000006" hit another object. Ids now come
/// from each object's first observation: the delete still hits its object.
#[test]
fn an_admin_action_after_a_corrupt_chunk_still_hits_its_object() {
    let dir = temp_dir("ids-after-gap");
    let logs = dir.join("logs");
    let at = |robot: &str, session: u32, frame: u64, xy: [f64; 2]| {
        let mut o = observation(robot, session, frame);
        o.position = [xy[0], xy[1], 0.2];
        o
    };
    // File 1: objects A and B, then (a later chunk) C and D, each seen twice.
    let first: [[f64; 2]; 4] = [[-6.0, -6.0], [-3.0, -6.0], [0.0, -6.0], [3.0, -6.0]];
    let cfg = |zstd| LogConfig {
        dir: logs.clone(),
        zstd,
        chunk_size: 2048,
        ..LogConfig::default()
    };
    // As the server starts: the log folder replayed, then a new file.
    let start = |cfg: LogConfig| {
        let mut world = World::new(CoreConfig::default());
        cartomatic_server::replay::replay_dir(&mut world, &cfg.dir).unwrap();
        let (shared, rx) = Shared::new(world, None);
        let log = LogWriter::create(&cfg).unwrap();
        let handle =
            core::spawn(Arc::clone(&shared), rx, Some(log), CoreOptions::default()).unwrap();
        Core { shared, handle }
    };
    let core = start(cfg(false));
    let mut frame = 0;
    for xy in first {
        for _ in 0..2 {
            core.put(&at("r1", 1, frame, xy));
            frame += 1;
        }
        core.flush();
    }
    core.stop();
    // File 2 (a restart): objects E, F, G, H; then F is deleted by hand.
    let second: [[f64; 2]; 4] = [[-6.0, 6.0], [-3.0, 6.0], [0.0, 6.0], [3.0, 6.0]];
    let core = start(cfg(false));
    for (i, xy) in second.iter().enumerate() {
        for k in 0..2 {
            core.put(&at("r2", 2, (2 * i + k) as u64, *xy));
        }
    }
    core.flush();
    let f = id_at(&core.shared.world(), second[1]).unwrap();
    core.admin(cartomatic_fusion::records::AdminAction::Delete {
        object_id: f.clone(),
    });
    core.flush();
    core.stop();

    // The map as written: F gone, the seven others there.
    let replay = |logs: &Path| {
        let mut w = World::new(CoreConfig::default());
        let r = cartomatic_server::replay::replay_dir(&mut w, logs).unwrap();
        (w, r)
    };
    let (before, _) = replay(&logs);
    assert_eq!(before.len(), 7);
    assert!(id_at(&before, second[1]).is_none());

    // Corrupt the chunk that holds C's first observation (its CRC fails): the replay of file 1
    // stops there, so C and D are not rebuilt.
    let files = cartomatic_server::log::log_files(&logs).unwrap();
    assert_eq!(files.len(), 2);
    let mut bytes = std::fs::read(&files[0]).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let needle = br#""frame_seq":4,"#;
    let chunk = summary
        .chunk_indexes
        .iter()
        .find(|c| {
            let (s, e) = (
                c.chunk_start_offset as usize,
                (c.chunk_start_offset + c.chunk_length) as usize,
            );
            bytes[s..e].windows(needle.len()).any(|w| w == needle)
        })
        .expect("a chunk holding frame 4");
    let (s, e) = (
        chunk.chunk_start_offset as usize,
        (chunk.chunk_start_offset + chunk.chunk_length) as usize,
    );
    let pos = s + bytes[s..e]
        .windows(needle.len())
        .position(|w| w == needle)
        .unwrap();
    bytes[pos + 1] ^= 0x20;
    std::fs::write(&files[0], &bytes).unwrap();

    let (after, report) = replay(&logs);
    assert_eq!(report.truncated, vec![files[0].clone()], "{report:?}");
    assert_eq!(
        report.bad_records, 0,
        "the delete found its object: {report:?}"
    );
    assert!(id_at(&after, first[2]).is_none(), "C lost with its chunk");
    assert!(id_at(&after, second[1]).is_none(), "F deleted");
    for xy in [first[0], first[1], second[0], second[2], second[3]] {
        assert!(id_at(&after, xy).is_some(), "{xy:?} still there");
        assert_eq!(id_at(&after, xy), id_at(&before, xy), "same id at {xy:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Scenario 3: a robot reporting hundreds of tiny objects per frame on a grid created tracks
/// without limit. Its single-robot tracks are capped (the rest refused as `track_cap`), the
/// other robots' objects still come in, and its unconfirmed tracks expire once its stamps have
/// moved on.
#[test]
fn a_robot_reporting_a_grid_of_objects_cannot_grow_the_map_without_limit() {
    let dir = temp_dir("unbounded-tracks");
    let logs = dir.join("logs");
    let mut cfg = CoreConfig::default();
    cfg.association.max_tracks_per_robot = 200;
    cfg.association.max_tracks = 400;
    cfg.association.tentative_expiry_s = 10;
    let core = Core::start_with(&logs, CoreOptions::default(), cfg);
    let cell = |k: u64| {
        let (col, row) = (k % 30, (k / 30) % 30);
        [-17.5 + 1.2 * col as f64, -17.5 + 1.2 * row as f64]
    };
    let t0 = cartomatic_zenoh::now_ns() - 3_600_000_000_000;
    let flood = |frame: u64, stamp_ns: u64, first_cell: u64| {
        for i in 0..255u32 {
            let mut o = observation("r9", 1, frame);
            o.object_index = i;
            o.stamp_ns = stamp_ns;
            let xy = cell(first_cell + u64::from(i));
            o.position = [xy[0], xy[1], 0.05];
            o.size = [0.02, 0.02, 0.02];
            core.put(&o);
        }
    };
    // Two frames of 255 tiny objects each, all in different places.
    flood(0, t0, 0);
    flood(1, t0 + 100_000_000, 255);
    // Meanwhile two normal robots see five objects, twice each.
    let real: Vec<[f64; 2]> = (0..5).map(|k| [-16.0 + 3.0 * k as f64, 19.0]).collect();
    for robot in ["r1", "r2"] {
        for (k, xy) in real.iter().enumerate() {
            let mut o = observation(robot, 1, k as u64);
            o.position = [xy[0], xy[1], 0.2];
            core.put(&o);
        }
    }
    core.flush();
    let counts = core.shared.world().counts();
    assert_eq!(counts.track_cap, 510 - 200, "{counts:?}");
    assert_eq!(core.shared.world().len(), 200 + 5, "{counts:?}");
    // A minute later (its own clock), r9's next frames: its old tracks, seen once, expire.
    flood(2, t0 + 60_000_000_000, 510);
    core.flush();
    let world = core.shared.world();
    let counts = world.counts();
    let len = world.len();
    drop(world);
    assert!(counts.expired >= 200, "{counts:?}");
    assert!(len <= 200 + 5, "{len} tracks: {counts:?}");
    let objects = core.shared.world().objects(&Default::default());
    for xy in &real {
        assert!(
            objects
                .iter()
                .any(|o| (o.position[0] - xy[0]).hypot(o.position[1] - xy[1]) < 0.1),
            "the real object at {xy:?} is still there"
        );
    }
    let report = core.stop();
    assert!(report.rejected >= 310, "{report:?}");
    let reasons = rejections(&logs);
    assert!(
        !reasons.is_empty() && reasons.iter().all(|(r, _)| r == "track_cap"),
        "logged as track_cap"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A tmpfs of `size` mounted at `dir` for the test's life (root only: `None` otherwise).
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Option<Self> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Self(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// Scenario 4: on a full disk the log failed silently (an admin action answered 200 though
/// its flush failed; an abandoned writer's flush said Ok). Now, on a 2 MiB tmpfs filled up:
/// `/health` says `degraded` with the reason, `cartomatic_log_durable` is 0, an admin action is
/// refused with 503 and not applied; once space is back the log recovers by itself and the
/// next admin action is answered 200, `fsync`ed.
#[test]
fn a_full_disk_is_reported_and_admin_actions_are_refused_until_it_recovers() {
    use axum::body::Body;
    use axum::http::{Method, Request, StatusCode};
    use tower::ServiceExt;
    const TOKEN: &str = "a-long-enough-admin-token";
    let dir = temp_dir("full-disk");
    let Some(mnt) = Tmpfs::mount(&dir.join("mnt"), "2m") else {
        // Mounting needs root (CI runs as root, as this machine does).
        eprintln!("SKIPPED: cannot mount a tmpfs (not root)");
        return;
    };
    let logs = mnt.0.join("logs");
    let log_cfg = LogConfig {
        dir: logs.clone(),
        zstd: false,
        chunk_size: 16 * 1024,
        flush_period: std::time::Duration::from_millis(100),
        fsync_period: std::time::Duration::from_millis(200),
        ..LogConfig::default()
    };
    let core = Core::start_full(
        &log_cfg,
        CoreOptions::default(),
        CoreConfig::default(),
        Some(TOKEN),
    );
    let app = cartomatic_server::http::router(
        Arc::clone(&core.shared),
        &cartomatic_server::http::HttpConfig::default(),
    );
    let rt = tokio::runtime::Runtime::new().unwrap();
    let call = |method: Method, uri: &str, body: Option<serde_json::Value>| {
        let mut req = Request::builder().method(method).uri(uri);
        req = req.header("authorization", format!("Bearer {TOKEN}"));
        let req = match body {
            Some(b) => req
                .header("content-type", "application/json")
                .body(Body::from(b.to_string()))
                .unwrap(),
            None => req.body(Body::empty()).unwrap(),
        };
        rt.block_on(async {
            let r = app.clone().oneshot(req).await.unwrap();
            let status = r.status();
            let body = axum::body::to_bytes(r.into_body(), usize::MAX)
                .await
                .unwrap();
            (status, String::from_utf8_lossy(&body).into_owned())
        })
    };
    for frame in 0..2 {
        core.put(&observation("r1", 1, frame));
    }
    core.flush();
    let id = core.shared.world().objects(&Default::default())[0]
        .id
        .clone();
    let uri = format!("/api/v1/admin/objects/{id}/class");
    let (status, _) = call(Method::PUT, &uri, Some(serde_json::json!({"class": "fan"})));
    assert_eq!(status, StatusCode::OK);

    // Fill the disk, then keep the robot talking until the log fails.
    let filler = mnt.0.join("filler");
    let _ = std::fs::write(&filler, vec![7u8; 2 << 20]);
    let mut frame = 2;
    let start = Instant::now();
    while core.shared.log_not_durable().is_none() {
        assert!(start.elapsed().as_secs() < 30, "the log never failed");
        for _ in 0..50 {
            core.put(&observation("r1", 1, frame));
            frame += 1;
        }
        core.flush();
    }
    let (status, body) = call(Method::GET, "/api/v1/health", None);
    assert_eq!(status, StatusCode::OK, "{body}");
    let health: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(health["status"], "degraded", "{body}");
    assert!(
        health["problems"][0].as_str().unwrap().starts_with("log: "),
        "{body}"
    );
    let (_, metrics) = call(Method::GET, "/metrics", None);
    assert!(metrics.contains("cartomatic_log_durable 0"), "{metrics}");
    let errors: u64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("cartomatic_log_errors_total "))
        .unwrap()
        .parse()
        .unwrap();
    assert!(errors > 0);
    let (status, body) = call(
        Method::PUT,
        &uri,
        Some(serde_json::json!({"class": "white_box"})),
    );
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{body}");
    assert!(body.contains("not durable"), "{body}");
    assert_eq!(
        core.shared.world().objects(&Default::default())[0]
            .class
            .as_deref(),
        Some("fan"),
        "not applied"
    );

    // Space comes back: the log recovers on its own, and admin actions are durable again.
    std::fs::remove_file(&filler).unwrap();
    let start = Instant::now();
    while core.shared.log_not_durable().is_some() {
        assert!(start.elapsed().as_secs() < 30, "the log never recovered");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let (status, body) = call(
        Method::PUT,
        &uri,
        Some(serde_json::json!({"class": "white_box"})),
    );
    assert_eq!(status, StatusCode::OK, "{body}");
    let (_, body) = call(Method::GET, "/api/v1/health", None);
    assert!(body.contains("\"status\":\"ok\""), "{body}");
    core.stop();
    // What was written before and after the failure replays; the last action is there.
    let mut world = World::new(CoreConfig::default());
    let report = cartomatic_server::replay::replay_dir(&mut world, &logs).unwrap();
    assert_eq!(report.admin_actions, 2, "{report:?}");
    assert_eq!(
        world.objects(&Default::default())[0].class.as_deref(),
        Some("white_box")
    );
    drop(mnt);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Scenario 4: the log folder keeps to `[log].max_dir_bytes`: the oldest files go first, the
/// newest are kept and still replay.
#[test]
fn the_log_folder_keeps_to_its_retention_limit() {
    let dir = temp_dir("retention");
    let logs = dir.join("logs");
    let cfg = LogConfig {
        dir: logs.clone(),
        zstd: false,
        chunk_size: 16 * 1024,
        rotate_bytes: 64 * 1024,
        max_dir_bytes: 256 * 1024,
        ..LogConfig::default()
    };
    let mut log = LogWriter::create(&cfg).unwrap();
    let mut last_frame = 0;
    for frame in 0..1_000u64 {
        let o = observation("r1", 1, frame);
        log.write(
            Channel::Observations,
            o.stamp_ns,
            &serde_json::to_vec(&o).unwrap(),
        )
        .unwrap();
        last_frame = frame;
    }
    let pruned = log.files_pruned();
    log.finish().unwrap();
    let files = cartomatic_server::log::log_files(&logs).unwrap();
    let total: u64 = files
        .iter()
        .map(|f| std::fs::metadata(f).unwrap().len())
        .sum();
    assert!(pruned > 0, "some files deleted");
    assert!(
        total <= cfg.max_dir_bytes,
        "{total} bytes in {} files",
        files.len()
    );
    // The newest observations are the ones kept.
    let mut frames = Vec::new();
    cartomatic_server::log::read_dir(&logs, |rec| {
        if rec.channel == Channel::Observations {
            let o: Observation = serde_json::from_slice(&rec.data).unwrap();
            frames.push(o.frame_seq);
        }
    })
    .unwrap();
    assert_eq!(frames.last(), Some(&last_frame));
    assert!(frames[0] > 0, "the oldest went first");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A status report of `robot`, as an agent sends it.
fn status_report(robot: &str, frames: u64, published: u64) -> cartomatic_proto::RobotStatus {
    cartomatic_proto::RobotStatus {
        robot_id: robot.to_owned(),
        stamp_ns: cartomatic_zenoh::now_ns(),
        pose: None,
        frames_processed: frames,
        frames_dropped: 0,
        observations_published: published,
        observations_evicted: 0,
        frame_rate_hz: 5.0,
        processing_ms_p50: 10.0,
        processing_ms_p99: 20.0,
        errors: Default::default(),
        model_id: "test".to_owned(),
        version: "test".to_owned(),
    }
}

/// `(le, cumulative count)` of `robot`'s ingest latency histogram in a `/metrics` text.
fn latency_buckets(metrics: &str, robot: &str) -> Vec<(f64, u64)> {
    let tag = format!("robot=\"{robot}\"");
    metrics
        .lines()
        .filter(|l| {
            l.starts_with("cartomatic_robot_ingest_latency_seconds_bucket{") && l.contains(&tag)
        })
        .map(|l| {
            let le = l.split("le=\"").nth(1).unwrap().split('"').next().unwrap();
            let le = if le == "+Inf" {
                f64::INFINITY
            } else {
                le.parse().unwrap()
            };
            (le, l.rsplit(' ').next().unwrap().parse().unwrap())
        })
        .collect()
}

/// The upper bound of the bucket holding the `q` quantile.
fn quantile(buckets: &[(f64, u64)], q: f64) -> f64 {
    let total = buckets.last().map_or(0, |b| b.1);
    let want = (q * total as f64).ceil() as u64;
    buckets
        .iter()
        .find(|(_, n)| *n >= want)
        .map_or(f64::INFINITY, |(le, _)| *le)
}

/// Scenario 2: one robot publishing large valid observations as fast as its link takes them,
/// for a minute, beside six normal robots. Before, its observations all went into unbounded
/// queues. Now it gets its share (`[ingest].robot_rate`), the rest is dropped before decoding;
/// the six keep their ingest latency (p99 under 100 ms), lose nothing, and the server's memory
/// stays under 1 GiB.
#[test]
fn one_robot_flooding_for_a_minute_does_not_hurt_six_others() {
    use zenoh::Wait;
    use zenoh_ext::AdvancedPublisherBuilderExt;
    const FLOOD: std::time::Duration = std::time::Duration::from_secs(60);
    const MEMORY_CAP_KB: u64 = 1 << 20;
    let dir = temp_dir("flood");
    let (zp, hp) = (crate::common::free_port(), crate::common::free_port());
    let mut child =
        crate::common::spawn_server(zp, hp, &dir.join("logs"), &["--no-replay".as_ref()], &[]);
    let base = format!("http://127.0.0.1:{hp}");
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    // Six normal robots: 3 objects a frame at 5 Hz, a status a second.
    let normal: Vec<_> = (1..=6)
        .map(|r| {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let robot = format!("r{r}");
                let session = crate::common::session_connected_to(zp);
                let publisher = session
                    .declare_publisher(keys::observations(&robot).unwrap())
                    .cache(cartomatic_zenoh::presets::cache(10_000))
                    .sample_miss_detection(cartomatic_zenoh::presets::miss_detection())
                    .publisher_detection()
                    .wait()
                    .unwrap();
                let status = session
                    .declare_publisher(keys::status(&robot).unwrap())
                    .wait()
                    .unwrap();
                let mut published = 0u64;
                let mut frame = 0u64;
                let mut last_status = Instant::now();
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    for i in 0..3u32 {
                        let mut o = observation(&robot, 1, frame);
                        o.object_index = i;
                        o.position = [-6.0 + 2.0 * r as f64, -4.0 + 3.0 * f64::from(i), 0.2];
                        publisher
                            .put(serde_json::to_vec(&o).unwrap())
                            .wait()
                            .unwrap();
                        published += 1;
                    }
                    frame += 1;
                    if last_status.elapsed().as_millis() >= 1000 {
                        last_status = Instant::now();
                        let st = status_report(&robot, frame, published);
                        status.put(serde_json::to_vec(&st).unwrap()).wait().unwrap();
                    }
                    std::thread::sleep(std::time::Duration::from_millis(200));
                }
                // Statuses a while longer: the audit fetches anything missing.
                for _ in 0..10 {
                    let st = status_report(&robot, frame, published);
                    status.put(serde_json::to_vec(&st).unwrap()).wait().unwrap();
                    std::thread::sleep(std::time::Duration::from_millis(500));
                }
                drop(publisher);
                let _ = session.close().wait();
                (robot, published)
            })
        })
        .collect();
    // The flooder: 60 KiB valid observations (padded with JSON whitespace), as fast as the link
    // takes them (congestion control: block).
    let flooder = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let session = crate::common::session_connected_to(zp);
            let publisher = session
                .declare_publisher(keys::observations("r7").unwrap())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .unwrap();
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let mut o = observation("r7", 1, sent);
                let cell = sent % 900;
                o.position = [-15.0 + (cell % 30) as f64, -15.0 + (cell / 30) as f64, 0.2];
                let mut bytes = serde_json::to_vec(&o).unwrap();
                bytes.resize(60 * 1024, b' ');
                publisher.put(bytes).wait().unwrap();
                sent += 1;
            }
            let _ = session.close().wait();
            sent
        })
    };
    std::thread::sleep(FLOOD);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let flooded = flooder.join().unwrap();
    let published: Vec<(String, u64)> = normal.into_iter().map(|h| h.join().unwrap()).collect();

    // The six lose nothing (what the flood made the server drop comes back from their caches).
    let start = Instant::now();
    let robots = loop {
        let (_, body) = crate::common::http_get(&format!("{base}/api/v1/robots"));
        let v: serde_json::Value = serde_json::from_str(&body).unwrap_or_default();
        let got: std::collections::BTreeMap<String, u64> = v["robots"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|r| {
                        (
                            r["robot_id"].as_str().unwrap().to_owned(),
                            r["observations"].as_u64().unwrap(),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        let done = published.iter().all(|(r, n)| got.get(r) == Some(n));
        if done || start.elapsed().as_secs() > 60 {
            break got;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    };
    let (_, metrics) = crate::common::http_get(&format!("{base}/metrics"));
    let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
    let peak_kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok())
        .unwrap();
    crate::common::stop_gracefully(&mut child);
    let count = |reason: &str| -> u64 {
        metrics
            .lines()
            .find_map(|l| {
                l.strip_prefix(&format!(
                    "cartomatic_messages_rejected_total{{reason=\"{reason}\"}} "
                ))
            })
            .map_or(0, |v| v.trim().parse().unwrap())
    };
    let mut p99s = Vec::new();
    for (robot, n) in &published {
        let b = latency_buckets(&metrics, robot);
        p99s.push((robot.clone(), quantile(&b, 0.99)));
        assert_eq!(robots.get(robot), Some(n), "{robot} lost nothing");
    }
    println!(
        "flooder sent {flooded} (60 KiB each): rate_limited {}, overloaded {}, track_cap {}, \
         fused {:?}; six robots published {:?}; ingest latency p99 (bucket bound) {p99s:?}; \
         server peak RSS {} MiB",
        count("rate_limited"),
        count("overloaded"),
        count("track_cap"),
        robots.get("r7"),
        published,
        peak_kb / 1024
    );
    assert!(
        count("rate_limited") + count("overloaded") > 0,
        "the flood met its share"
    );
    for (robot, p99) in &p99s {
        assert!(*p99 < 0.1, "{robot}: p99 {p99} s");
    }
    assert!(peak_kb < MEMORY_CAP_KB, "peak RSS {peak_kb} kB");
    let _ = std::fs::remove_dir_all(&dir);
}
