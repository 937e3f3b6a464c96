//! Crash recovery: the server process is killed (SIGKILL) in the middle of a stream and
//! started again on the same log folder and endpoints. After the restart the object list must
//! equal the one an uninterrupted run makes of the same observations, and no observation may
//! be lost: the log replay rebuilds what was flushed, the robots' publication caches (zenoh-ext
//! advanced publishers, as the agent declares them) re-send the rest, and de-duplication keeps
//! each observation exactly once, in the final state and in the log.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use cartomatic_proto::{FusedObject, Observation, keys};
use cartomatic_server::log::{Channel, log_files, read_file};
use cartomatic_zenoh::presets;
use common::Truth;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh_ext::AdvancedPublisherBuilderExt;

struct Server {
    child: Child,
    base: String,
}

fn start_server(zenoh_port: u16, http_port: u16, dir: &Path, model: &Path) -> Server {
    let child = common::spawn_server(
        zenoh_port,
        http_port,
        &dir.join("logs"),
        &["--model".as_ref(), model.as_os_str()],
        &[],
    );
    Server {
        child,
        base: format!("http://127.0.0.1:{http_port}"),
    }
}

fn stop_gracefully(mut s: Server) {
    common::stop_gracefully(&mut s.child);
}

/// Publishes `stream` from one advanced publisher per robot (one session per robot), each
/// robot's frames at `period`; `after_half` runs once when half the frames are out.
fn publish(
    endpoint: &str,
    stream: &[Observation],
    period: Duration,
    published: &Arc<AtomicU64>,
) -> Vec<zenoh::Session> {
    let mut robots: Vec<String> = stream.iter().map(|o| o.robot_id.clone()).collect();
    robots.sort();
    robots.dedup();
    let mut sessions = Vec::new();
    let mut threads = Vec::new();
    for robot in robots {
        let session = zenoh::open(common::zenoh_connecting(endpoint))
            .wait()
            .unwrap();
        assert!(
            cartomatic_zenoh::loopback::wait_connected(&session, Duration::from_secs(10)),
            "{robot} did not connect"
        );
        let mine: Vec<Observation> = stream
            .iter()
            .filter(|o| o.robot_id == robot)
            .cloned()
            .collect();
        let s = session.clone();
        let published = Arc::clone(published);
        threads.push(std::thread::spawn(move || {
            let publisher = s
                .declare_publisher(keys::observations(&robot).unwrap())
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .cache(presets::cache(10_000))
                .sample_miss_detection(presets::miss_detection())
                .publisher_detection()
                .wait()
                .unwrap();
            // Let the server's subscriber discover the publisher.
            std::thread::sleep(Duration::from_millis(300));
            let mut frame = None;
            for o in &mine {
                if frame != Some(o.frame_seq) {
                    if frame.is_some() {
                        std::thread::sleep(period);
                    }
                    frame = Some(o.frame_seq);
                }
                publisher
                    .put(serde_json::to_vec(o).unwrap())
                    .wait()
                    .unwrap();
                published.fetch_add(1, Ordering::Relaxed);
            }
            // Keep the publisher (and its cache) alive until the test is done.
            publisher
        }));
        sessions.push(session);
    }
    let publishers: Vec<_> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    std::mem::forget(publishers);
    sessions
}

fn wait_fused(base: &str, n: u64, secs: u64) {
    let start = Instant::now();
    let mut last = None;
    while start.elapsed().as_secs() < secs {
        last = common::fused_count(base);
        if last == Some(n) {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("server fused {last:?} of {n} observations");
}

fn missing_report(dir: &Path, expected: &BTreeSet<(String, u64, u32)>) -> String {
    let (_, got) = logged_ids(dir);
    let mut by_robot: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    for m in expected.difference(&got) {
        by_robot.entry(m.0.clone()).or_default().push(m.1);
    }
    format!("{by_robot:?}")
}

/// The object list once it holds all `n` observations (`GET /api/v1/objects` answers from
/// the core's snapshot, at most a few ticks behind the fused count).
fn objects(base: &str, n: u64) -> Vec<FusedObject> {
    let start = Instant::now();
    loop {
        let (s, body) = common::http_get(&format!("{base}/api/v1/objects"));
        assert_eq!(s, 200);
        let v: serde_json::Value = serde_json::from_str(&body).unwrap();
        let list: Vec<FusedObject> = serde_json::from_value(v["objects"].clone()).unwrap();
        if list.iter().map(|o| o.observations).sum::<u64>() == n
            || start.elapsed() > Duration::from_secs(5)
        {
            return list;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The object list without ids (assigned in arrival order), by truth object.
fn summary(truth: &[Truth], objs: &[FusedObject]) -> Vec<(usize, String)> {
    let mut v: Vec<(usize, String)> = objs
        .iter()
        .map(|o| {
            let (i, _) = truth
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    (
                        i,
                        (t.centre[0] - o.position[0]).hypot(t.centre[1] - o.position[1]),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            (i, common::describe(o, true))
        })
        .collect();
    v.sort();
    v
}

fn logged_ids(dir: &Path) -> (u64, BTreeSet<(String, u64, u32)>) {
    let mut total = 0;
    let mut ids = BTreeSet::new();
    for f in log_files(&dir.join("logs")).unwrap() {
        read_file(&f, |rec| {
            if rec.channel == Channel::Observations {
                let o: Observation = serde_json::from_slice(&rec.data).unwrap();
                total += 1;
                ids.insert((o.robot_id, o.frame_seq, o.object_index));
            }
        })
        .unwrap();
    }
    (total, ids)
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cartomatic-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Streams observations of 4 robots over 14 objects (`frames` frames each, 100 ms apart) to
/// a server killed with SIGKILL `kills` times during the stream (each time when another
/// `1 / (kills + 1)` of it is out, down 500 ms, then started again on the same folder and
/// endpoints), and checks against an uninterrupted run of the same stream: the same map,
/// every observation in the final state, each logged exactly once.
fn killed_run_ends_like_an_uninterrupted_run(kills: u64, frames: u64) {
    let (model, test) = common::model_and_test();
    let (w, h) = (12.0, 8.0);
    let truth = common::arena_with(14, w, h, 21, 1.0, false);
    let stream = common::stream(&truth, 4, frames, w, h, &model, &test, 22);
    let n = stream.len() as u64;
    let expected: BTreeSet<(String, u64, u32)> = stream
        .iter()
        .map(|o| (o.robot_id.clone(), o.frame_seq, o.object_index))
        .collect();
    assert_eq!(expected.len() as u64, n);
    let period = Duration::from_millis(100);

    // Uninterrupted run.
    let dir_a = temp_dir(&format!("recovery-a{kills}"));
    let model_path = dir_a.join("model.json");
    model.save(&model_path).unwrap();
    let (zp, hp) = (common::free_port(), common::free_port());
    let endpoint = format!("tcp/127.0.0.1:{zp}");
    let server = start_server(zp, hp, &dir_a, &model_path);
    let published = Arc::new(AtomicU64::new(0));
    let sessions = publish(&endpoint, &stream, period, &published);
    wait_fused(&server.base, n, 60);
    let a = objects(&server.base, n);
    stop_gracefully(server);
    drop(sessions);

    // Killed `kills` times, each time restarted on the same folder and endpoints.
    let dir_b = temp_dir(&format!("recovery-b{kills}"));
    let (zp, hp) = (common::free_port(), common::free_port());
    let endpoint = format!("tcp/127.0.0.1:{zp}");
    let server = start_server(zp, hp, &dir_b, &model_path);
    let published = Arc::new(AtomicU64::new(0));
    let killer = {
        let (published, dir_b, model_path) =
            (Arc::clone(&published), dir_b.clone(), model_path.clone());
        std::thread::spawn(move || {
            let mut server = server;
            let mut at = Vec::new();
            for k in 1..=kills {
                while published.load(Ordering::Relaxed) < n * k / (kills + 1) {
                    std::thread::sleep(Duration::from_millis(5));
                }
                server.child.kill().unwrap();
                server.child.wait().unwrap();
                at.push(published.load(Ordering::Relaxed));
                // Robots keep publishing while the server is down.
                std::thread::sleep(Duration::from_millis(500));
                server = start_server(zp, hp, &dir_b, &model_path);
            }
            (server, at)
        })
    };
    let (server, sessions, killed_at) = std::thread::scope(|s| {
        let h = s.spawn(|| publish(&endpoint, &stream, period, &published));
        let (server, at) = killer.join().unwrap();
        (server, h.join().unwrap(), at)
    });
    println!("server killed after {killed_at:?} of {n} observations");
    assert_eq!(killed_at.len() as u64, kills);
    assert!(
        killed_at.iter().all(|&k| k < n),
        "every kill came before the stream ended: {killed_at:?} of {n}"
    );
    if let Err(e) = std::panic::catch_unwind(|| wait_fused(&server.base, n, 30)) {
        stop_gracefully(server);
        println!(
            "missing (robot -> frames): {}",
            missing_report(&dir_b, &expected)
        );
        std::panic::resume_unwind(e);
    }
    let b = objects(&server.base, n);
    let (s_metrics, metrics) = common::http_get(&format!("{}/metrics", server.base));
    assert_eq!(s_metrics, 200);
    let dup_line = metrics
        .lines()
        .find(|l| l.starts_with("cartomatic_messages_rejected_total{reason=\"duplicate\"}"))
        .unwrap_or_default()
        .to_owned();
    stop_gracefully(server);
    drop(sessions);

    // Same map.
    let (sa, sb) = (summary(&truth, &a), summary(&truth, &b));
    assert_eq!(sa, sb);
    // Nothing lost, nothing twice: in the log ...
    let (total, ids) = logged_ids(&dir_b);
    assert_eq!(ids, expected, "log of the killed run");
    assert_eq!(total, n, "each observation logged exactly once");
    let (total_a, ids_a) = logged_ids(&dir_a);
    assert_eq!((total_a, ids_a), (n, expected));
    println!(
        "{n} observations, {} objects, {kills} kills; after the last restart: {dup_line}",
        b.len()
    );
    let _ = std::fs::remove_dir_all(&dir_a);
    let _ = std::fs::remove_dir_all(&dir_b);
}

#[test]
fn sigkill_mid_stream_loses_nothing_and_ends_like_an_uninterrupted_run() {
    killed_run_ends_like_an_uninterrupted_run(1, 40);
}

/// Issue #8: at least 10 server kills in one run.
#[test]
fn ten_sigkills_in_one_run_lose_nothing_and_end_like_an_uninterrupted_run() {
    killed_run_ends_like_an_uninterrupted_run(10, 250);
}
