//! Issue #17: the fused map for ROS 2 (`[ros2]`): a `MarkerArray` (decoded by rclpy, ROS 2's
//! own CDR) and a `Detection3DArray` (decoded by mcap-ros2-support given the vision_msgs
//! definitions) on rmw_zenoh's keys with its attachment, the server's node and publications in
//! the ROS graph, and a deleted object's markers deleted.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use cartomatic_proto::{FusedObject, keys};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use zenoh::Wait;

const TOKEN: &str = "ros2-test-admin-token";

/// ros_peer.py's decoding of `payload` as `ty`.
fn decode(dir: &Path, payload: &[u8], ty: &str) -> serde_json::Value {
    let file = dir.join("msg.cdr");
    std::fs::write(&file, payload).unwrap();
    let out = Command::new(common::python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/python/ros_peer.py"
        ))
        .arg("decode")
        .arg(&file)
        .arg(ty)
        .env_remove("RMW_IMPLEMENTATION")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The next sample of `sub` whose payload satisfies `ok`.
fn next_where(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    mut ok: impl FnMut(&zenoh::sample::Sample) -> bool,
) -> zenoh::sample::Sample {
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(30) {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(500))
            && ok(&s)
        {
            return s;
        }
    }
    panic!("no matching sample in 30 s");
}

#[test]
fn the_map_goes_to_ros2_as_markers_and_detections() {
    let (model, test) = common::model_and_test();
    let truth = common::arena_with(5, 8.0, 6.0, 41, 1.0, false);
    let stream = common::stream(&truth, 2, 6, 8.0, 6.0, &model, &test, 42);
    let dir = std::env::temp_dir().join(format!("cartomatic-ros2-out-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("server.toml");
    std::fs::write(&config, "[ros2]\nenabled = true\nperiod_ms = 200\n").unwrap();
    let (zp, hp) = (common::free_port(), common::free_port());
    let base = format!("http://127.0.0.1:{hp}");
    let mut server = common::spawn_server(
        zp,
        hp,
        &dir.join("logs"),
        &["--config".as_ref(), config.as_os_str()],
        &[("CARTOMATIC_ADMIN_TOKEN", TOKEN)],
    );
    let session = common::session_connected_to(zp);
    let markers = session
        .declare_subscriber("0/cartomatic/markers/visualization_msgs::msg::dds_::MarkerArray_/*")
        .wait()
        .unwrap();
    let detections = session
        .declare_subscriber("0/cartomatic/objects/vision_msgs::msg::dds_::Detection3DArray_/*")
        .wait()
        .unwrap();
    let publisher = session
        .declare_publisher(keys::observations("r1").unwrap())
        .wait()
        .unwrap();
    let publisher2 = session
        .declare_publisher(keys::observations("r2").unwrap())
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    for o in &stream {
        let p = if o.robot_id == "r1" {
            &publisher
        } else {
            &publisher2
        };
        p.put(serde_json::to_vec(o).unwrap()).wait().unwrap();
    }
    let objects = || -> Vec<FusedObject> {
        let (_, body) = common::http_get(&format!("{base}/api/v1/objects"));
        let v: serde_json::Value = serde_json::from_str(&body).unwrap();
        serde_json::from_value(v["objects"].clone()).unwrap()
    };
    let start = Instant::now();
    while objects().iter().map(|o| o.observations).sum::<u64>() < stream.len() as u64 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "observations not fused"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let map = objects();
    assert!(map.len() >= 3, "{} objects", map.len());

    // The whole map, as rclpy reads it: a box and a label per object.
    let n = map.len();
    let s = next_where(&markers, |s| {
        let v = decode(
            &dir,
            &s.payload().to_bytes(),
            "visualization_msgs/msg/MarkerArray",
        );
        v["markers"].as_array().map(Vec::len) == Some(2 * n)
    });
    assert_eq!(s.attachment().map(|a| a.len()), Some(33));
    let v = decode(
        &dir,
        &s.payload().to_bytes(),
        "visualization_msgs/msg/MarkerArray",
    );
    let ms = v["markers"].as_array().unwrap();
    for o in &map {
        let id = cartomatic_ros::markers::marker_id(&o.id);
        let cube = ms
            .iter()
            .find(|m| m["ns"] == "objects" && m["id"] == id)
            .expect("a box");
        assert_eq!(cube["type"], 1);
        assert_eq!(cube["header"]["frame_id"], "map");
        assert!((cube["pose"]["position"]["x"].as_f64().unwrap() - o.position[0]).abs() < 1e-9);
        let label = ms
            .iter()
            .find(|m| m["ns"] == "labels" && m["id"] == id)
            .expect("a label");
        assert_eq!(label["type"], 9);
        let class = o.class.clone().unwrap_or_else(|| "?".into());
        assert!(
            label["text"].as_str().unwrap().starts_with(&class),
            "{label}"
        );
    }

    // The map as detections, decoded by mcap-ros2-support.
    let s = next_where(&detections, |s| {
        let v = decode(
            &dir,
            &s.payload().to_bytes(),
            "vision_msgs/msg/Detection3DArray",
        );
        v["detections"].as_array().map(Vec::len) == Some(n)
    });
    let v = decode(
        &dir,
        &s.payload().to_bytes(),
        "vision_msgs/msg/Detection3DArray",
    );
    let mut ids: Vec<String> = v["detections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["id"].as_str().unwrap().to_owned())
        .collect();
    ids.sort();
    let mut want: Vec<String> = map.iter().map(|o| o.id.clone()).collect();
    want.sort();
    assert_eq!(ids, want);

    // In the ROS graph: the node and its two publications.
    let tokens: Vec<String> = session
        .liveliness()
        .get("@ros2_lv/0/**")
        .wait()
        .unwrap()
        .iter()
        .take_while(|_| true)
        .filter_map(|r| r.result().ok().map(|s| s.key_expr().as_str().to_owned()))
        .collect();
    assert!(
        tokens
            .iter()
            .any(|t| t.contains("/NN/%/%cartomatic/cartomatic_server")),
        "{tokens:?}"
    );
    assert!(tokens.iter().any(|t| t.contains("/MP/%/%cartomatic/cartomatic_server/%cartomatic%markers/visualization_msgs::msg::dds_::MarkerArray_/RIHS01_86cb")), "{tokens:?}");
    assert!(tokens.iter().any(|t| t.contains("/MP/%/%cartomatic/cartomatic_server/%cartomatic%objects/vision_msgs::msg::dds_::Detection3DArray_/")), "{tokens:?}");

    // A deleted object's markers are deleted.
    let gone = &map[0].id;
    let status = ureq::delete(&format!("{base}/api/v1/admin/objects/{gone}"))
        .header("Authorization", &format!("Bearer {TOKEN}"))
        .call()
        .map(|r| r.status().as_u16())
        .unwrap_or(0);
    assert_eq!(status, 204);
    let id = cartomatic_ros::markers::marker_id(gone);
    let s = next_where(&markers, |s| {
        let v = decode(
            &dir,
            &s.payload().to_bytes(),
            "visualization_msgs/msg/MarkerArray",
        );
        v["markers"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["id"] == id && m["action"] == 2)
    });
    let v = decode(
        &dir,
        &s.payload().to_bytes(),
        "visualization_msgs/msg/MarkerArray",
    );
    let deletes: Vec<&serde_json::Value> = v["markers"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["action"] == 2)
        .collect();
    assert_eq!(deletes.len(), 2, "{deletes:?}");
    common::stop_gracefully(&mut server);
    std::fs::remove_dir_all(&dir).ok();
}

/// An `OccupancyGrid` from ros_peer.py (rclpy's CDR): `occupied` cells at 100, the rest 0.
fn grid_cdr(dir: &Path, frame: &str, w: u32, h: u32, occupied: &[(u32, u32)]) -> Vec<u8> {
    let spec = dir.join("grid.json");
    let out = dir.join("grid.cdr");
    let v = serde_json::json!({
        "frame": frame, "resolution": 0.05, "width": w, "height": h, "origin": [0.0, 0.0],
        "occupied": occupied.iter().map(|&(c, r)| [c, r]).collect::<Vec<_>>(),
    });
    std::fs::write(&spec, v.to_string()).unwrap();
    let st = Command::new(common::python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/python/ros_peer.py"
        ))
        .arg("encode-grid")
        .arg(&spec)
        .arg(&out)
        .env_remove("RMW_IMPLEMENTATION")
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::read(out).unwrap()
}

/// `name`'s value in the server's `/metrics` (the sum over its labels matching `labels`).
fn metric(base: &str, name: &str, labels: &str) -> f64 {
    let (_, body) = common::http_get(&format!("{base}/metrics"));
    body.lines()
        .filter(|l| l.starts_with(name) && l.contains(labels))
        .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
        .sum()
}

fn wait_for(what: &str, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(start.elapsed() < Duration::from_secs(30), "{what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `[ros2.wall_map]`: the mapping team's `/map` (rclpy's `OccupancyGrid`, published as
/// rmw_zenoh publishes a TRANSIENT_LOCAL topic) masks the observations on its walls, not those
/// on a small blob (an object the LIDAR sees); a map in another frame is refused and counted;
/// a restarted server replays the same decisions from its log and fetches the map again from
/// the publisher's cache.
#[test]
fn an_occupancy_map_masks_its_walls_live_and_after_a_restart() {
    let (model, test) = common::model_and_test();
    let truth = common::arena_with(5, 8.0, 6.0, 41, 1.0, false);
    let mut stream = common::stream(&truth, 2, 20, 8.0, 6.0, &model, &test, 43);
    assert!(stream.len() >= 30);
    stream.truncate(30);
    // The first 5 beside the wall, before the map; then 10 beside the wall, 10 on the small
    // blob, 5 in the open.
    for (k, o) in stream.iter_mut().enumerate() {
        let (x, y) = match k {
            0..5 => (1.5 + 0.5 * k as f64, 3.12),
            5..15 => (1.2 + 0.5 * (k - 5) as f64, 3.12),
            15..25 => (2.0, 1.0),
            _ => (1.0 + 0.5 * (k - 25) as f64, 5.0),
        };
        o.position[0] = x;
        o.position[1] = y;
    }
    let dir = std::env::temp_dir().join(format!("cartomatic-ros2-map-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // 8 × 6 m at 5 cm: a wall on row 60 (y 3.00–3.05) from x = 1 to 7, a 15 cm blob at (2, 1).
    let (w, h) = (160, 120);
    let mut cells: Vec<(u32, u32)> = (20..140).map(|c| (c, 60)).collect();
    cells.extend((39..42).flat_map(|c| (19..22).map(move |r| (c, r))));
    let map = grid_cdr(&dir, "map", w, h, &cells);
    let odom_map = grid_cdr(&dir, "odom", w, h, &cells);

    let config = dir.join("server.toml");
    std::fs::write(
        &config,
        "[ros2]\nenabled = true\n[ros2.wall_map]\nenabled = true\n",
    )
    .unwrap();
    let (zp, hp) = (common::free_port(), common::free_port());
    let base = format!("http://127.0.0.1:{hp}");
    let args = ["--config".as_ref(), config.as_os_str()];
    let mut server = common::spawn_server(zp, hp, &dir.join("logs"), &args, &[]);
    let session = common::session_connected_to(zp);
    // As rmw_zenoh publishes a TRANSIENT_LOCAL topic (slam_toolbox's /map): an advanced
    // publisher with a cache, the attachment on each sample.
    let graph = cartomatic_ros::rmw::Graph::new(0, "/", "slam_toolbox").unwrap();
    let key = graph
        .topic_key("/map", &cartomatic_ros::types::OCCUPANCY_GRID)
        .unwrap();
    use zenoh_ext::AdvancedPublisherBuilderExt;
    let publisher = session
        .declare_publisher(key)
        .cache(zenoh_ext::CacheConfig::default().max_samples(1))
        .sample_miss_detection(zenoh_ext::MissDetectionConfig::default())
        .publisher_detection()
        .wait()
        .unwrap();
    let mut seq = 0i64;
    let mut put = |cdr: &[u8]| {
        let a = cartomatic_ros::rmw::Attachment::next(&mut seq, 1, [7; 16]);
        publisher
            .put(cdr.to_vec())
            .attachment(a.encode().to_vec())
            .wait()
            .unwrap();
    };
    let obs = session
        .declare_publisher(keys::observations("r1").unwrap())
        .wait()
        .unwrap();
    let obs2 = session
        .declare_publisher(keys::observations("r2").unwrap())
        .wait()
        .unwrap();
    let send = |batch: &[cartomatic_proto::Observation]| {
        for o in batch {
            let p = if o.robot_id == "r1" { &obs } else { &obs2 };
            p.put(serde_json::to_vec(o).unwrap()).wait().unwrap();
        }
    };
    let counts = |base: &str| -> Option<serde_json::Value> {
        let (s, body) = common::http_get(&format!("{base}/api/v1/health"));
        (s == 200)
            .then(|| serde_json::from_str::<serde_json::Value>(&body).ok())?
            .map(|v| v["counts"].clone())
    };
    let arrived = |n: u64| {
        counts(&base).is_some_and(|c| {
            c["fused"].as_u64().unwrap_or(0) + c["on_wall"].as_u64().unwrap_or(0) == n
        })
    };
    // Before any map: nothing is a wall.
    std::thread::sleep(Duration::from_millis(300));
    send(&stream[..5]);
    wait_for("the first observations in", || arrived(5));
    assert_eq!(counts(&base).unwrap()["on_wall"], 0);
    wait_for("the server's map subscription", || {
        put(&odom_map);
        metric(
            &base,
            "cartomatic_wall_maps_refused_total",
            "reason=\"frame\"",
        ) >= 1.0
    });
    put(&map);
    wait_for("the map applied", || {
        metric(&base, "cartomatic_wall_maps_total", "") == 1.0
    });
    send(&stream[5..]);
    wait_for("the observations in", || arrived(30));
    let live = counts(&base).unwrap();
    assert_eq!(live["on_wall"], 10, "{live}");
    assert_eq!(live["fused"], 20, "{live}");
    let described = |base: &str| -> Vec<String> {
        let (_, body) = common::http_get(&format!("{base}/api/v1/objects"));
        let v: serde_json::Value = serde_json::from_str(&body).unwrap();
        let objects: Vec<FusedObject> = serde_json::from_value(v["objects"].clone()).unwrap();
        let mut d: Vec<String> = objects.iter().map(|o| common::describe(o, true)).collect();
        d.sort();
        d
    };
    let before = described(&base);
    common::stop_gracefully(&mut server);

    // The same map from the log: the map applied where it was, so the 5 fused before it are
    // fused again (a mask from the start would refuse them); the refused ones are not in the
    // observations log. The map is fetched again from the publisher's cache.
    let hp2 = common::free_port();
    let base2 = format!("http://127.0.0.1:{hp2}");
    let mut server = common::spawn_server(zp, hp2, &dir.join("logs"), &args, &[]);
    let replayed = counts(&base2).unwrap();
    assert_eq!(replayed["fused"], 20, "{replayed}");
    assert_eq!(replayed["on_wall"], 0, "{replayed}");
    assert_eq!(described(&base2), before);
    wait_for("the map fetched from the publisher's cache", || {
        metric(&base2, "cartomatic_wall_maps_total", "") == 1.0
    });
    common::stop_gracefully(&mut server);
    drop(publisher);
    std::fs::remove_dir_all(&dir).ok();
}
