//! Issue #19, item 3 (the server's side): look requests. An object seen only from its west,
//! with two candidates left, is asked for from its east, over HTTP and on
//! `cartomatic/v1/server/look_requests`; once seen from every side and resolved, it is not.
//! The views of the arena's unseen floor are the explore targets, each naming its nearest
//! robot (as an object's viewpoints do); a robot's status pose shrinks what they show by what
//! its camera sees.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use cartomatic_proto::{Observation, keys};
use std::time::{Duration, Instant};

fn observation(frame: u64, robot_at: [f64; 2], classes: &[&str]) -> Observation {
    let mut o: Observation =
        serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
    o.robot_id = "r1".into();
    o.frame_seq = frame;
    o.object_index = 0;
    o.stamp_ns = 1_765_560_000_000_000_000 + frame * 200_000_000;
    o.robot_pose.position = [robot_at[0], robot_at[1], 0.0];
    o.position = [5.0, 3.0, 0.2];
    o.candidates = classes
        .iter()
        .map(|c| cartomatic_proto::Candidate {
            class: (*c).into(),
            score: 0.9,
            member: true,
        })
        .collect();
    o
}

/// The server's look requests over HTTP, polled until `done` holds (at most 10 s).
async fn requests_until(
    base: &str,
    what: &str,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let start = Instant::now();
    loop {
        let url = format!("{base}/api/v1/look-requests");
        let v = tokio::task::spawn_blocking(move || {
            let (_, body) = common::http_get(&url);
            serde_json::from_str::<serde_json::Value>(&body).unwrap()
        })
        .await
        .unwrap();
        if done(&v) {
            return v;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "{what}: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// A server on a 10 × 6 m arena, its config changed by `set`; a client session connected to
/// it, the look-request messages it receives, and its publisher of robot r1's observations.
async fn start(
    set: impl FnOnce(&mut cartomatic_server::config::ServerConfig),
) -> (
    cartomatic_server::app::Running,
    zenoh::Session,
    flume::Receiver<Vec<u8>>,
    zenoh::pubsub::Publisher<'static>,
) {
    use cartomatic_server::app::{self, ServeOptions};
    let port = common::free_port();
    let mut config = cartomatic_server::config::ServerConfig::default();
    config.http.bind = "127.0.0.1:0".into();
    config.arena.min = [0.0, 0.0, -0.5];
    config.arena.max = [10.0, 6.0, 2.0];
    set(&mut config);
    let mut zenoh = zenoh::Config::default();
    zenoh
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    zenoh
        .insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    let server = app::start(ServeOptions {
        config,
        zenoh,
        replay: false,
        log: false,
        walls: None,
    })
    .await
    .unwrap();
    let client = tokio::task::spawn_blocking(move || common::session_connected_to(port))
        .await
        .unwrap();
    let (tx, rx) = flume::unbounded();
    // For as long as the session lives.
    client
        .declare_subscriber(keys::SERVER_LOOK_REQUESTS)
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .background()
        .await
        .unwrap();
    let publisher = client
        .declare_publisher(keys::observations("r1").unwrap())
        .await
        .unwrap();
    (server, client, rx, publisher)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_ambiguous_object_seen_from_one_side_is_asked_for_from_the_other() {
    let (server, client, rx, publisher) = start(|_| ()).await;
    let base = format!("http://{}", server.http_addr);
    // Three views from 2 m west, each with both boxes in the set: ambiguous.
    for frame in 0..3 {
        let o = observation(
            frame,
            [3.0, 3.0 + 0.1 * frame as f64],
            &["white_box", "blue_box"],
        );
        publisher
            .put(serde_json::to_vec(&o).unwrap())
            .await
            .unwrap();
    }
    let requests = |base: String| async move {
        tokio::task::spawn_blocking(move || {
            let (_, body) = common::http_get(&format!("{base}/api/v1/look-requests"));
            serde_json::from_str::<serde_json::Value>(&body).unwrap()
        })
        .await
        .unwrap()
    };
    let start = Instant::now();
    // Until the three views are fused (the first alone gives a tentative object's request).
    let got = loop {
        let v = requests(base.clone()).await;
        if v["requests"][0]["views"] == 3 {
            break v;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "no request: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let r = &got["requests"][0];
    assert_eq!(r["status"], "ambiguous", "{got}");
    assert_eq!(r["views"], 3);
    let classes: Vec<&str> = r["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["class"].as_str().unwrap())
        .collect();
    assert!(
        classes.contains(&"white_box") && classes.contains(&"blue_box"),
        "{r}"
    );
    let v = &r["viewpoints"][0];
    assert_eq!(v["reason"], "unseen_side");
    // East of the object (x 5), at the training set's median distance, facing west.
    let (x, y) = (v["x"].as_f64().unwrap(), v["y"].as_f64().unwrap());
    assert!(x > 6.5 && (y - 3.0).abs() < 0.5, "{v}");
    assert!(v["yaw"].as_f64().unwrap().abs() > 2.5, "{v}");
    // The same list on Zenoh, within a period or two.
    let start = Instant::now();
    let zenoh_body = loop {
        let body = rx.recv_timeout(Duration::from_secs(3)).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        if v["requests"].as_array().is_some_and(|r| !r.is_empty()) {
            break v;
        }
        assert!(start.elapsed() < Duration::from_secs(10));
    };
    assert_eq!(zenoh_body["requests"][0]["object_id"], r["object_id"]);
    // Seen from the east and north and south too, as a white box only: resolved, no request.
    for (k, at) in [[7.0, 3.0], [5.0, 5.0], [5.0, 1.0], [7.0, 3.2], [5.2, 5.0]]
        .iter()
        .enumerate()
    {
        let o = observation(10 + k as u64, *at, &["white_box"]);
        publisher
            .put(serde_json::to_vec(&o).unwrap())
            .await
            .unwrap();
    }
    requests_until(&base, "still asked", |v| {
        v["requests"].as_array().is_some_and(|r| r.is_empty())
    })
    .await;

    // Explore targets: no robot has reported a pose yet, so the whole 10 × 6 m arena is
    // unseen; its best views, at most 16.
    let all = requests(base.clone()).await;
    assert_eq!(
        all["explore"].as_array().unwrap().len(),
        16,
        "the most kept: {all}"
    );
    assert!(
        all["explore"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v["reason"] == "unexplored")
    );
    // A robot at the west end facing east, at y 2.25 then 3.75, sees up to 3.5 m: what the
    // views would show shrinks by about what it saw (two cones of 5.9 m²).
    for (k, y) in [2.25, 3.75].into_iter().enumerate() {
        let status = serde_json::json!({
            "robot_id": "r1", "stamp_ns": 1_765_560_010_000_000_000u64 + k as u64,
            "pose": {"position": [0.5, y, 0.0], "orientation": [0.0, 0.0, 0.0, 1.0]},
            "frames_processed": 10, "frames_dropped": 0, "observations_published": 8,
            "observations_evicted": 0, "frame_rate_hz": 5.0, "processing_ms_p50": 10.0,
            "processing_ms_p99": 20.0, "errors": {}, "model_id": "sha256:00", "version": "0.1.0"
        });
        client
            .put(
                keys::status("r1").unwrap(),
                serde_json::to_vec(&status).unwrap(),
            )
            .await
            .unwrap();
    }
    let shown = |v: &serde_json::Value| -> f64 {
        v["explore"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["unseen_m2"].as_f64().unwrap())
            .sum()
    };
    let before = shown(&all);
    assert!(before > 40.0 && before <= 60.0, "{all}");
    let start = Instant::now();
    loop {
        let v = requests(base.clone()).await;
        if shown(&v) < before - 5.0 {
            // Each target names its nearest robot: the only one with a pose.
            assert!(
                v["explore"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .all(|t| t["nearest_robot"] == "r1"),
                "{v}"
            );
            // And none is in what the robot saw: standing west of x 2 facing east.
            assert!(
                v["explore"].as_array().unwrap().iter().all(|t| {
                    let (x, yaw) = (t["x"].as_f64().unwrap(), t["yaw"].as_f64().unwrap());
                    !(x < 2.0 && yaw.abs() < 0.3)
                }),
                "{v}"
            );
            // The density: the map's one object over the floor seen.
            assert!(v["objects_per_m2"].as_f64().unwrap() > 0.0, "{v}");
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "still unexplored: {v}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // A new ambiguous object at (8, 3), seen from its west: its viewpoints name their nearest
    // robot too (the others leave it to that robot for `handoff_s`).
    let mut o = observation(30, [6.0, 3.0], &["white_box", "blue_box"]);
    o.position = [8.0, 3.0, 0.2];
    publisher
        .put(serde_json::to_vec(&o).unwrap())
        .await
        .unwrap();
    let new_one = |v: &serde_json::Value| {
        v["requests"]
            .as_array()
            .and_then(|r| r.iter().find(|r| r["position"][0].as_f64() > Some(7.0)))
            .cloned()
    };
    let v = requests_until(&base, "not asked", |v| new_one(v).is_some()).await;
    let r = new_one(&v).unwrap();
    let points = r["viewpoints"].as_array().unwrap();
    assert!(!points.is_empty(), "{r}");
    assert!(points.iter().all(|p| p["nearest_robot"] == "r1"), "{r}");
    drop(publisher);
    let _ = client.close().await;
    server.shutdown().await;
}

/// With `[look] period_s = 0` the server puts no look requests by itself; its owner has it
/// put them (`Running::publish_look_requests`, the demo's lockstep runs), of the world as it
/// is at that moment, not of a snapshot up to a second old.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn look_requests_go_out_when_asked_with_no_period() {
    let (server, _client, rx, publisher) = start(|c| c.look.period_s = 0.0).await;
    let o = observation(0, [3.0, 3.0], &["white_box", "blue_box"]);
    publisher
        .put(serde_json::to_vec(&o).unwrap())
        .await
        .unwrap();
    let start = Instant::now();
    while server.shared.world().counters().fused < 1 {
        assert!(start.elapsed() < Duration::from_secs(10), "not fused");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    // Nothing by itself, for three of the default periods.
    assert!(rx.recv_timeout(Duration::from_secs(3)).is_err());
    // Asked at once after the fusion: the object is in the list (a snapshot could miss it).
    let put = server.publish_look_requests().await.unwrap().unwrap();
    assert_eq!(put.requests.len(), 1, "{put:?}");
    let body = rx.recv_timeout(Duration::from_secs(5)).unwrap();
    let got: cartomatic_proto::LookRequests = serde_json::from_slice(&body).unwrap();
    assert_eq!(got, put);
    assert_eq!(
        got.requests[0].status,
        cartomatic_proto::ObjectStatus::Tentative
    );
    assert!(
        rx.recv_timeout(Duration::from_millis(1500)).is_err(),
        "once"
    );
    server.shutdown().await;
}

/// A robot that joins after a list went out has it at once, not a period later: the server's
/// publisher caches its latest list, and an agent's subscriber asks for it (history). Here the
/// period is 30 s, so without the cache nothing would come before the test's limit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_that_joins_late_has_the_latest_list_at_once() {
    use zenoh_ext::AdvancedSubscriberBuilderExt;
    let (server, client, _rx, _publisher) = start(|c| c.look.period_s = 30.0).await;
    // The first list went out as the server started, before this session connected.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (tx, late) = flume::unbounded();
    let _sub = client
        .declare_subscriber(keys::SERVER_LOOK_REQUESTS)
        .history(cartomatic_zenoh::presets::history())
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .await
        .unwrap();
    let body = tokio::time::timeout(Duration::from_secs(5), late.recv_async())
        .await
        .expect("the cached list, within 5 s")
        .unwrap();
    let got: cartomatic_proto::LookRequests = serde_json::from_slice(&body).unwrap();
    // An empty map: no object requests, the whole arena to explore.
    assert!(got.requests.is_empty(), "{got:?}");
    assert!(!got.explore.is_empty(), "{got:?}");
    server.shutdown().await;
}

/// `[look] period_s`: 1 s by default, 0 for "only when asked", and nothing below 0 or not a
/// number (a clear error naming the key, not a silent "never").
#[test]
fn the_look_period_is_checked_as_loaded() {
    use cartomatic_server::config::ServerConfig;
    assert_eq!(ServerConfig::parse("").unwrap().look.period_s, 1.0);
    assert_eq!(
        ServerConfig::parse("[look]\nperiod_s = 0\n")
            .unwrap()
            .look
            .period_s,
        0.0
    );
    for bad in ["-1", "nan", "inf"] {
        let e = ServerConfig::parse(&format!("[look]\nperiod_s = {bad}\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("look.period_s"), "{bad}: {e}");
    }
}
