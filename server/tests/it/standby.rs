//! Issue #18, item 4: a standby server. The primary (`server serve`, a real process) is killed
//! with SIGKILL in the middle of a run; the standby, which followed the same Zenoh stream with
//! its own log, takes over the queryable, the updates and HTTP; its map equals that of an
//! uninterrupted run of the same stream; no observation is lost; a client of the updates ends
//! with the same map; at no time do two servers answer the queryable. The primary, restarted,
//! stays a standby (no hand-back) and follows the active server's admin actions.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use cartomatic_proto::{FusedObject, Observation, keys};
use cartomatic_server::log::{self, Channel};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::SampleKind;

const TOKEN: &str = "standby-test-token";

/// `server serve` connecting to the hub at `hub`, HTTP on `hp`, with `[failover]` as given;
/// returns once `/api/v1/health` says it is ready (200 when active, 503 as a standby).
fn spawn(dir: &Path, name: &str, role: &str, hub: u16, hp: u16) -> Child {
    let config = dir.join(format!("{name}.toml"));
    std::fs::write(
        &config,
        format!(
            "[failover]\nrole = \"{role}\"\nname = \"{name}\"\ntakeover_ms = 300\n\
             [ingest]\nresync_window_s = 0\n"
        ),
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_server"))
        .args(["serve", "--connect"])
        .arg(format!("tcp/127.0.0.1:{hub}"))
        .arg("--http")
        .arg(format!("127.0.0.1:{hp}"))
        .arg("--log-dir")
        .arg(dir.join(format!("{name}-logs")))
        .arg("--config")
        .arg(&config)
        .env("RUST_LOG", "warn")
        .env("CARTOMATIC_ADMIN_TOKEN", TOKEN)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while health(hp).is_none_or(|h| h["ready"] != true) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{name} not ready"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

/// `/api/v1/health` of the server on `hp`, whatever its status code.
fn health(hp: u16) -> Option<serde_json::Value> {
    let (status, body) = common::http_get(&format!("http://127.0.0.1:{hp}/api/v1/health"));
    (status != 0)
        .then(|| serde_json::from_str(&body).ok())
        .flatten()
}

fn fused(hp: u16) -> u64 {
    health(hp)
        .and_then(|h| h["counts"]["fused"].as_u64())
        .unwrap_or(0)
}

fn wait_fused(hp: u16, n: u64, what: &str) {
    let start = Instant::now();
    while fused(hp) < n {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{what}: {} of {n}",
            fused(hp)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn objects(hp: u16) -> Vec<FusedObject> {
    let (_, body) = common::http_get(&format!("http://127.0.0.1:{hp}/api/v1/objects"));
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    serde_json::from_value(v["objects"].clone()).unwrap()
}

/// The map by object id, described to 1e-6 m (ids are stable: the first observation's).
fn map_of(objects: &[FusedObject]) -> BTreeMap<String, String> {
    objects
        .iter()
        .map(|o| (o.id.clone(), common::describe(o, true)))
        .collect()
}

/// The replies to one query of the objects queryable.
fn answers(hub: &zenoh::Session) -> usize {
    hub.get(keys::SERVER_OBJECTS)
        .target(zenoh::query::QueryTarget::All)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(2))
        .wait()
        .unwrap()
        .iter()
        .filter(|r| r.result().is_ok())
        .count()
}

/// Puts `stream` from the hub, one robot publisher each, a frame every 40 ms.
fn publish(hub: &zenoh::Session, stream: &[Observation]) {
    let mut publishers = BTreeMap::new();
    let mut frame = None;
    for o in stream {
        if frame.is_some_and(|f| f != o.frame_seq) {
            std::thread::sleep(Duration::from_millis(40));
        }
        frame = Some(o.frame_seq);
        let p = publishers.entry(o.robot_id.clone()).or_insert_with(|| {
            hub.declare_publisher(keys::observations(&o.robot_id).unwrap())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .unwrap()
        });
        p.put(serde_json::to_vec(o).unwrap()).wait().unwrap();
    }
}

/// A hub every server connects to (the tent's router, in effect), listening on a free port.
fn hub() -> (zenoh::Session, u16) {
    let port = common::free_port();
    let mut c = zenoh::Config::default();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    (zenoh::open(c).wait().unwrap(), port)
}

fn wait_peers(hub: &zenoh::Session, n: usize) {
    let start = Instant::now();
    while hub.info().peers_zid().wait().count() < n {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "peers did not connect"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn observations_logged(dir: &Path) -> usize {
    let mut n = 0;
    log::read_dir(dir, |r| {
        n += usize::from(r.channel == Channel::Observations)
    })
    .unwrap();
    n
}

#[test]
fn the_standby_takes_over_from_a_killed_primary_and_loses_nothing() {
    let (model, test) = common::model_and_test();
    let truth = common::arena_with(12, 8.0, 6.0, 61, 1.0, false);
    let stream = common::stream(&truth, 3, 24, 8.0, 6.0, &model, &test, 62);
    eprintln!("{} observations", stream.len());
    let half = stream.len() / 2;
    // Cut between two frames.
    let cut = (half..stream.len())
        .find(|&i| stream[i].frame_seq != stream[half - 1].frame_seq)
        .unwrap();
    let dir = std::env::temp_dir().join(format!("cartomatic-standby-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();

    // The reference: one server, the whole stream, uninterrupted.
    let (hub_a, port_a) = hub();
    let hr = common::free_port();
    let mut reference = spawn(&dir, "reference", "primary", port_a, hr);
    wait_peers(&hub_a, 1);
    publish(&hub_a, &stream);
    wait_fused(hr, stream.len() as u64, "reference");
    let want = map_of(&objects(hr));
    common::stop_gracefully(&mut reference);
    drop(hub_a);

    // The pair.
    let (hub, port) = hub();
    let (hp, hs) = (common::free_port(), common::free_port());
    let mut primary = spawn(&dir, "tent", "primary", port, hp);
    let mut standby = spawn(&dir, "laptop", "standby", port, hs);
    wait_peers(&hub, 2);
    assert_eq!(health(hp).unwrap()["role"], "active");
    let h = health(hs).unwrap();
    assert_eq!(
        (h["role"].as_str(), h["status"].as_str()),
        (Some("standby"), Some("standby"))
    );
    assert_eq!(answers(&hub), 1, "only the primary answers the queryable");

    // A client of the updates, for the whole run.
    let client: Arc<Mutex<BTreeMap<String, FusedObject>>> = Arc::default();
    let c = Arc::clone(&client);
    let _updates = hub
        .declare_subscriber(keys::SERVER_UPDATES)
        .callback(move |s| {
            let mut map = c.lock().unwrap();
            match s.kind() {
                SampleKind::Put => {
                    let o: FusedObject = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
                    map.insert(o.id.clone(), o);
                }
                SampleKind::Delete => {
                    let id = s
                        .attachment()
                        .unwrap()
                        .try_to_string()
                        .unwrap()
                        .into_owned();
                    map.remove(&id);
                }
            }
        })
        .wait()
        .unwrap();
    // Never two answers: the queryable asked every 100 ms, on its own session.
    let stop = Arc::new(AtomicBool::new(false));
    let most = Arc::new(AtomicUsize::new(0));
    let prober = {
        let (stop, most) = (Arc::clone(&stop), Arc::clone(&most));
        let probe = zenoh::open(common::zenoh_connecting(&format!("tcp/127.0.0.1:{port}")))
            .wait()
            .unwrap();
        std::thread::spawn(move || {
            let mut probes = 0;
            while !stop.load(Ordering::Relaxed) {
                most.fetch_max(answers(&probe), Ordering::Relaxed);
                probes += 1;
                std::thread::sleep(Duration::from_millis(100));
            }
            probes
        })
    };

    publish(&hub, &stream[..cut]);
    wait_fused(hp, cut as u64, "primary");
    wait_fused(hs, cut as u64, "standby");
    // Its log flushed (once a second), so that it comes back with this half.
    std::thread::sleep(Duration::from_millis(1300));
    primary.kill().unwrap(); // SIGKILL, mid-run
    let killed = Instant::now();
    let _ = primary.wait();
    let rest = {
        let (hub, rest) = (hub.clone(), stream[cut..].to_vec());
        std::thread::spawn(move || publish(&hub, &rest))
    };
    let mut http_after = None;
    let mut query_after = None;
    while http_after.is_none() || query_after.is_none() {
        assert!(killed.elapsed() < Duration::from_secs(20), "no takeover");
        if http_after.is_none() && health(hs).is_some_and(|h| h["role"] == "active") {
            http_after = Some(killed.elapsed());
        }
        if query_after.is_none() && answers(&hub) == 1 {
            query_after = Some(killed.elapsed());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("standby took over: HTTP after {http_after:?}, the queryable after {query_after:?}");
    // The documented bound (`failover.rs`): the session's end is seen at once, then
    // `takeover_ms` (300 here) and the declarations.
    assert!(
        query_after.unwrap() < Duration::from_secs(5),
        "{query_after:?}"
    );
    rest.join().unwrap();
    wait_fused(hs, stream.len() as u64, "standby after the takeover");
    let (status, _) = common::http_get(&format!("http://127.0.0.1:{hs}/api/v1/health"));
    assert_eq!(status, 200);

    // The same map as the uninterrupted run, nothing lost, in its own log too.
    let got = map_of(&objects(hs));
    assert_eq!(got, want, "the standby's map is the uninterrupted run's");
    let metrics = common::http_get(&format!("http://127.0.0.1:{hs}/metrics")).1;
    assert!(
        metrics.contains("cartomatic_takeovers_total 1"),
        "{metrics}"
    );
    assert!(metrics.contains("cartomatic_server_active 1"), "{metrics}");
    // The client of the updates has the map too: the standby published what it missed.
    let start = Instant::now();
    loop {
        let seen = map_of(&client.lock().unwrap().values().cloned().collect::<Vec<_>>());
        if seen == got {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the updates' map differs: {} objects against {}",
            seen.len(),
            got.len()
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    // The primary comes back: it replays its log, finds the standby active and stays a
    // standby (no hand-back).
    let mut back = spawn(&dir, "tent", "primary", port, hp);
    let h = health(hp).unwrap();
    assert_eq!(h["role"], "standby", "{h}");
    assert_eq!(answers(&hub), 1);
    // It follows the active server's admin actions; its own admin routes refuse.
    // (An object it knows: the hub's publishers keep no cache, so what was put while it was
    // away is not fetched again, as it would be from real agents.)
    let id = objects(hp)[0].id.clone();
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let put = |port: u16| {
        agent
            .put(&format!(
                "http://127.0.0.1:{port}/api/v1/admin/objects/{id}/class"
            ))
            .header("Authorization", &format!("Bearer {TOKEN}"))
            .send_json(serde_json::json!({"class": "plant"}))
            .unwrap()
            .status()
            .as_u16()
    };
    assert_eq!(put(hp), 409, "a standby refuses admin actions");
    assert_eq!(put(hs), 200);
    let start = Instant::now();
    while objects(hp)
        .iter()
        .find(|o| o.id == id)
        .and_then(|o| o.class.clone())
        != Some("plant".into())
    {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "admin action not followed"
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    stop.store(true, Ordering::Relaxed);
    let probes = prober.join().unwrap();
    assert!(probes >= 10, "{probes}");
    assert_eq!(
        most.load(Ordering::Relaxed),
        1,
        "two servers answered one query"
    );
    common::stop_gracefully(&mut standby);
    common::stop_gracefully(&mut back);
    assert_eq!(
        observations_logged(&dir.join("laptop-logs")),
        stream.len(),
        "the standby's own log holds every observation"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A Zenoh router on a free port, connecting to `connect`.
fn router(connect: &[u16]) -> (zenoh::Session, u16) {
    let port = common::free_port();
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"router\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    let connect: Vec<String> = connect
        .iter()
        .map(|p| format!("\"tcp/127.0.0.1:{p}\""))
        .collect();
    c.insert_json5("connect/endpoints", &format!("[{}]", connect.join(",")))
        .unwrap();
    (zenoh::open(c).wait().unwrap(), port)
}

/// A network split heals: two servers, each active on its side (two routers not linked), see
/// each other's token once a third router links the sides; the one whose name sorts last steps
/// down, and from then on one server answers.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn after_a_split_heals_one_of_two_active_servers_steps_down() {
    use cartomatic_server::app::{self, ServeOptions};
    use cartomatic_server::config::ServerConfig;
    let (_r1, p1) = router(&[]);
    let (_r2, p2) = router(&[]);
    let options = |name: &str, port: u16| {
        let mut config = ServerConfig::default();
        config.http.bind = "127.0.0.1:0".into();
        config.failover.name = name.into();
        config.failover.takeover_ms = 100;
        let mut zenoh = common::zenoh_connecting(&format!("tcp/127.0.0.1:{port}"));
        zenoh.insert_json5("mode", "\"client\"").unwrap();
        ServeOptions {
            config,
            zenoh,
            replay: false,
            log: false,
            walls: None,
        }
    };
    let a = app::start(options("alpha", p1)).await.unwrap();
    let b = app::start(options("beta", p2)).await.unwrap();
    assert!(
        a.shared.is_active() && b.shared.is_active(),
        "each active on its side"
    );
    // The split heals.
    let (bridge, _) = router(&[p1, p2]);
    let start = Instant::now();
    let mut stable = 0;
    while stable < 10 {
        assert!(
            start.elapsed() < Duration::from_secs(15),
            "still two active servers"
        );
        let replies = tokio::task::block_in_place(|| answers(&bridge));
        stable = if a.shared.is_active() && !b.shared.is_active() && replies == 1 {
            stable + 1
        } else {
            0
        };
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    a.shutdown().await;
    b.shutdown().await;
}
