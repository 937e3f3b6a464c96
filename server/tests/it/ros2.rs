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
