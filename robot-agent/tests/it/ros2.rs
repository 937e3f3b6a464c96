//! Issue #17: the agent as a ROS 2 node over rmw_zenoh. A robot played by ROS 2's own code
//! (rclpy's `PointCloud2` of real Kinect frames, `/tf` from mcap-ros2-support's encoder, put by
//! the eclipse-zenoh Python client on rmw_zenoh's keys with its attachment) gives the agent the
//! `pcd:` source's observations; the agent's node, subscription and publication are in the
//! ROS graph (`@ros2_lv` liveliness, what `ros2 node list` reads); its `Detection3DArray`s
//! decode with mcap-ros2-support given the vision_msgs definitions. Following look requests
//! (issue #19, item 3), it hands each goal to the robot's navigation as a
//! `geometry_msgs/msg/PoseStamped` on `goal_pose`, which rclpy decodes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use crate::rosbag::{observe, prepare, same_observations};
use cartomatic_ros::frames::FrameConfig;
use cartomatic_ros::rmw::Graph;
use cartomatic_zenoh::ZenohArgs;
use robot_agent::node::{AgentConfig, Source, run_agent};
use robot_agent::record::Recording;
use robot_agent::ros2::Ros2Node;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use zenoh::Wait;

#[test]
fn a_ros2_robot_over_rmw_zenoh_gives_the_pcd_sources_observations() {
    live(false);
}

/// The same frames as most current drivers publish them: registered depth (`32FC1`), colour
/// (`bgr8`) and the depth camera's `CameraInfo` (K fitted to the Kinect's points), built with
/// sensor_msgs' classes; the agent projects them back into the organized cloud.
#[test]
fn a_ros2_robot_publishing_depth_and_colour_gives_the_pcd_sources_observations() {
    live(true);
}

fn live(images: bool) {
    let (dir, pcd_dir, extrinsic) = prepare(if images { "ros2-images" } else { "ros2-live" });
    let endpoint = common::loopback_endpoint();
    let session = ZenohArgs::endpoints(std::slice::from_ref(&endpoint), &[])
        .open()
        .unwrap();
    let mut config = AgentConfig::new("r1");
    config.extrinsic = extrinsic;
    config.publish_unrecognised = true;
    config.max_frames = Some(3);
    config.record = Some(dir.join("run.mcap"));
    // The cloud variant also follows look requests: a server's list, put every 100 ms, with
    // one viewpoint (any distance is within reach here).
    let look = (!images).then(|| {
        config.look = Some(robot_agent::look::LookFollow {
            max_distance_m: 1e6,
            ..Default::default()
        });
        let body = cartomatic_proto::LookRequests {
            requests: vec![cartomatic_proto::LookRequest {
                object_id: "o-7".into(),
                status: cartomatic_proto::ObjectStatus::Ambiguous,
                position: [2.0, 1.0, 0.3],
                candidates: vec![],
                views: 2,
                priority: 0.5,
                viewpoints: vec![cartomatic_proto::Viewpoint {
                    x: 0.25,
                    y: -1.5,
                    yaw: 1.25,
                    distance_m: 1.96,
                    reason: "unseen_side".into(),
                    nearest_robot: None,
                    unseen_m2: None,
                }],
            }],
            ..Default::default()
        };
        let goal_key = graph_goal_key();
        let received = Arc::new(std::sync::Mutex::new(Vec::<Vec<u8>>::new()));
        let sub = {
            let received = Arc::clone(&received);
            session
                .declare_subscriber(goal_key)
                .callback(move |s| {
                    received
                        .lock()
                        .unwrap()
                        .push(s.payload().to_bytes().to_vec())
                })
                .wait()
                .unwrap()
        };
        let publisher = session.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let putter = {
            let stop = Arc::clone(&stop);
            let json = serde_json::to_vec(&body).unwrap();
            std::thread::spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    publisher
                        .put(cartomatic_proto::keys::SERVER_LOOK_REQUESTS, json.clone())
                        .wait()
                        .unwrap();
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
            })
        };
        (received, sub, stop, putter)
    });
    let graph = Graph::new(0, "/", "cartomatic_agent").unwrap();
    let mut frames = FrameConfig::cloud_with_tf("/camera/depth/points");
    if images {
        frames.camera = cartomatic_ros::frames::CameraConfig::Images {
            depth: "/camera/depth/image_rect_raw".into(),
            colour: "/camera/color/image_raw".into(),
            info: "/camera/depth/camera_info".into(),
        };
    }
    let node = Ros2Node::join(&session, graph, frames).unwrap();
    let agent = {
        let config = config.clone();
        std::thread::spawn(move || {
            let stats = run_agent(
                &session,
                common::sim_model(),
                Source::Ros2 {
                    node: Box::new(node),
                },
                &config,
                Arc::new(AtomicBool::new(false)),
            );
            (stats, session)
        })
    };
    let mut child = Command::new(common::python())
        .arg(common::script("ros_peer.py"))
        .args(["publish".as_ref(), endpoint.as_ref(), dir.as_os_str()])
        .args(images.then_some("images"))
        .env_remove("RMW_IMPLEMENTATION")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let lines: Vec<String> = BufReader::new(child.stdout.take().unwrap())
        .lines()
        .map_while(Result::ok)
        .collect();
    assert!(child.wait().unwrap().success(), "{lines:?}");
    let (stats, _session) = agent.join().unwrap();
    let stats = stats.unwrap();
    assert_eq!(stats.frames_processed, 3, "{stats:?}");
    if let Some((received, _sub, stop, putter)) = look {
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        putter.join().unwrap();
        // One goal (the next waits for the navigation's timeout), as ROS 2 decodes it.
        assert_eq!(stats.look_goals, 1, "{stats:?}");
        let goals = received.lock().unwrap().clone();
        assert_eq!(goals.len(), 1);
        let file = dir.join("goal.cdr");
        std::fs::write(&file, &goals[0]).unwrap();
        let out = common::ros_peer(&[
            "decode".as_ref(),
            file.as_os_str(),
            "geometry_msgs/msg/PoseStamped".as_ref(),
        ]);
        let goal: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(goal["header"]["frame_id"], "map", "{goal}");
        let (p, q) = (&goal["pose"]["position"], &goal["pose"]["orientation"]);
        assert_eq!(
            (p["x"].as_f64(), p["y"].as_f64(), p["z"].as_f64()),
            (Some(0.25), Some(-1.5), Some(0.0))
        );
        let yaw = 2.0 * q["z"].as_f64().unwrap().atan2(q["w"].as_f64().unwrap());
        assert!((yaw - 1.25).abs() < 1e-9, "{goal}");
    }

    // The graph as rmw_zenoh's graph cache reads it.
    let graph: Vec<String> = serde_json::from_str(
        lines
            .iter()
            .find_map(|l| l.strip_prefix("GRAPH "))
            .expect("GRAPH line"),
    )
    .unwrap();
    let has = |kind: &str, needle: &str| {
        graph
            .iter()
            .any(|t| t.starts_with("@ros2_lv/0/") && t.contains(kind) && t.contains(needle))
    };
    assert!(has("/NN/%/%/cartomatic_agent", ""), "{graph:?}");
    let camera = if images {
        "/MS/%/%/cartomatic_agent/%camera%depth%image_rect_raw/sensor_msgs::msg::dds_::Image_/RIHS01_"
    } else {
        "/MS/%/%/cartomatic_agent/%camera%depth%points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_"
    };
    assert!(has(camera, "/2::,5:,:,:,,"), "{graph:?}");
    assert!(
        has("/MS/", "/%tf_static/tf2_msgs::msg::dds_::TFMessage_/"),
        "{graph:?}"
    );
    assert!(
        has(
            "/MP/",
            "/%detections/vision_msgs::msg::dds_::Detection3DArray_/RIHS01_793f5eab"
        ),
        "{graph:?}"
    );
    if !images {
        assert!(
            has(
                "/MP/",
                "/%goal_pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_10f3786d"
            ),
            "{graph:?}"
        );
    }

    // The observations equal the pcd: source's for the same files, poses and extrinsic.
    let recorded = Recording::read(&dir.join("run.mcap")).unwrap();
    let from_pcd = observe(Source::pcd_folder(&pcd_dir).unwrap(), &config);
    same_observations(&recorded.observations, &from_pcd);

    // The detections, decoded by mcap-ros2-support: one array per frame, every object, in map.
    let dets: Vec<serde_json::Value> = serde_json::from_str(
        lines
            .iter()
            .find_map(|l| l.strip_prefix("DETECTIONS "))
            .expect("DETECTIONS line"),
    )
    .unwrap();
    assert_eq!(dets.len(), 3, "{dets:?}");
    let mut n = 0;
    for (k, d) in dets.iter().enumerate() {
        assert_eq!(d["attachment"], 33);
        assert_eq!(d["sequence"], k as u64 + 1);
        assert_eq!(d["frame_id"], "map");
        let ids = d["ids"].as_array().unwrap();
        for (i, id) in ids.iter().enumerate() {
            let o = &recorded.observations[n + i];
            assert_eq!(
                id.as_str(),
                Some(format!("r1-{:08x}-{k}-{i}", o.session).as_str())
            );
            let p = &d["positions"][i];
            for c in 0..3 {
                assert!((p[c].as_f64().unwrap() - o.position[c]).abs() < 1e-9);
            }
            let classes: Vec<&str> = o.candidates.iter().map(|c| c.class.as_str()).collect();
            let got: Vec<&str> = d["classes"][i]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_str().unwrap())
                .collect();
            assert_eq!(got, classes);
        }
        n += ids.len();
    }
    assert_eq!(n, recorded.observations.len());
    std::fs::remove_dir_all(&dir).ok();
}

/// rmw_zenoh's key of `/goal_pose` (`geometry_msgs/msg/PoseStamped`) in domain 0.
fn graph_goal_key() -> String {
    Graph::new(0, "/", "cartomatic_agent")
        .unwrap()
        .topic_key("goal_pose", &cartomatic_ros::types::POSE_STAMPED)
        .unwrap()
}

/// `/tf_static` is TRANSIENT_LOCAL in ROS: rmw_zenoh's publisher (robot_state_publisher's, sent
/// once at its start) keeps it in a zenoh-ext cache. An agent that joins later fetches it.
#[test]
fn static_transforms_published_before_the_agent_joins_still_place_its_frames() {
    use cartomatic_ros::msg::{
        Header, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3,
    };
    use cartomatic_ros::types;
    use zenoh_ext::AdvancedPublisherBuilderExt;
    let robot = common::loopback_endpoint();
    let robot_session = ZenohArgs::endpoints(std::slice::from_ref(&robot), &[])
        .open()
        .unwrap();
    let graph = Graph::new(0, "/", "cartomatic_agent").unwrap();
    let stat = |parent: &str, child: &str, x: f64| TransformStamped {
        header: Header {
            stamp: Time::default(),
            frame_id: parent.to_owned().into(),
        },
        child_frame_id: child.to_owned().into(),
        transform: Transform {
            translation: Vector3 { x, y: 0.0, z: 0.0 },
            rotation: Quaternion::default(),
        },
    };
    // As rmw_zenoh declares a RELIABLE TRANSIENT_LOCAL publisher: a cache of `depth` samples,
    // sample-miss detection with heartbeats, publisher detection.
    let tf_static = robot_session
        .declare_publisher(graph.topic_key("/tf_static", &types::TF_MESSAGE).unwrap())
        .cache(zenoh_ext::CacheConfig::default().max_samples(1))
        .sample_miss_detection(cartomatic_zenoh::presets::miss_detection())
        .publisher_detection()
        .wait()
        .unwrap();
    let msg = TfMessage {
        transforms: vec![
            stat("map", "base_link", 2.5),
            stat("base_link", "camera_optical", 0.2),
        ],
    };
    tf_static
        .put(cartomatic_ros::cdr::encode(&msg))
        .wait()
        .unwrap();

    // The agent comes later.
    let agent_session = ZenohArgs::endpoints(&[], std::slice::from_ref(&robot))
        .open()
        .unwrap();
    common::wait_connected(&agent_session);
    let node = Ros2Node::join(
        &agent_session,
        graph.clone(),
        FrameConfig::cloud_with_tf("/camera/depth/points"),
    )
    .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(500));
    let cloud = cartomatic_ros::cloud::Cloud {
        width: 2,
        height: 2,
        xyz: vec![[0.0, 0.0, 1.0]; 4],
        rgb: vec![[1, 2, 3]; 4],
    };
    let payload = cartomatic_ros::cdr::encode(&cartomatic_ros::cloud::from_point_cloud(
        &cloud,
        "camera_optical",
        Time::from_ns(1_700_000_000_000_000_000),
    ));
    robot_session
        .put(
            graph
                .topic_key("/camera/depth/points", &types::POINT_CLOUD2)
                .unwrap(),
            payload,
        )
        .wait()
        .unwrap();
    let f = node
        .next_frame(std::time::Duration::from_secs(10))
        .expect("a frame with its pose");
    assert_eq!(f.pose[0], 2.5);
    assert!((f.robot_from_camera.translation.x - 0.2).abs() < 1e-12);
    assert!(node.counts().is_empty(), "{:?}", node.counts());
}
