//! Issue #17: a ROS 2 bag written by a third-party writer (mcap-ros2-support, in the tests'
//! venv) with real Kinect frames and `/tf` replays through the `rosbag:` source to the same
//! observations as the `pcd:` source gives for the same files, poses and extrinsic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use cartomatic_perception::geometry::Extrinsic;
use cartomatic_ros::frames::FrameConfig;
use cartomatic_sim::Renderer;
use robot_agent::node::{AgentConfig, FrameProcessor, Next, Source};
use std::path::PathBuf;

const FRAMES: [&str; 3] = [
    "scenes/grabber_frame_20121214T142255.814212.pcd",
    "scenes/grabber_frame_20121214T142256.068683.pcd",
    "scenes/grabber_frame_20121214T142255.814212.pcd",
];

/// All observations of `source`, through one processor, with the frames' stamps.
pub(crate) fn observe(
    mut source: Source,
    config: &AgentConfig,
) -> Vec<cartomatic_proto::Observation> {
    let mut p = FrameProcessor::new(common::sim_model(), config).unwrap();
    p.session = 1;
    let mut renderer = Renderer::default();
    let mut out = Vec::new();
    for k in 0.. {
        match source.frame(&mut renderer, k, 5.0) {
            Next::Frame(f) => {
                if let Some(rc) = f.robot_from_camera {
                    p.set_robot_from_camera(rc);
                }
                let stamp = f.stamp_ns.unwrap_or((f.time_s * 1e9) as u64);
                out.extend(
                    p.process(&f.cloud, "r1", k, stamp, f.pose)
                        .into_iter()
                        .map(|(o, _)| o),
                );
            }
            Next::Bad(kind) => panic!("frame {k}: {kind}"),
            Next::Wait => panic!("files do not wait"),
            Next::End => break,
        }
    }
    assert!(source.refused().is_empty(), "{:?}", source.refused());
    out
}

/// The test frames in `dir`: `pcd/` (the files and their `poses.csv`, for the `pcd:` source),
/// their raw points and `frames.json` (for ros_peer.py), and the camera's extrinsic.
pub(crate) fn prepare(name: &str) -> (PathBuf, PathBuf, Extrinsic) {
    let dir = std::env::temp_dir().join(format!("cartomatic-{name}-{}", std::process::id()));
    let pcd_dir = dir.join("pcd");
    std::fs::create_dir_all(&pcd_dir).unwrap();
    // The camera 0.71 m above the floor, looking down 30°, on a robot driving along x.
    let extrinsic = Extrinsic {
        xyz: [0.1, 0.0, 0.71],
        rpy: [0.0, std::f64::consts::FRAC_PI_6, 0.0],
    };
    let rc = extrinsic.robot_from_camera();
    let q = rc.rotation;
    let mut poses = String::from("stamp_ns,x,y,z,qx,qy,qz,qw\n");
    let mut frames = Vec::new();
    for (k, rel) in FRAMES.iter().enumerate() {
        let cloud = common::load(rel);
        let stamp: u64 = 1_700_000_000_000_000_000 + k as u64 * 200_000_000;
        let (x, y, yaw) = (1.0 + 0.3 * k as f64, 2.0 - 0.1 * k as f64, 0.2 * k as f64);
        let (qz, qw) = ((yaw / 2.0).sin(), (yaw / 2.0).cos());
        std::fs::copy(
            common::real_data().join(rel),
            pcd_dir.join(format!("frame_{k:03}.pcd")),
        )
        .unwrap();
        poses.push_str(&format!("{stamp},{x},{y},0,0,0,{qz},{qw}\n"));
        let raw = dir.join(format!("frame_{k}.raw"));
        let mut bytes = Vec::new();
        for (p, c) in cloud.xyz.iter().zip(&cloud.rgb) {
            for v in p {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            bytes.extend_from_slice(c);
        }
        std::fs::write(&raw, bytes).unwrap();
        frames.push(serde_json::json!({
            "raw": raw, "width": cloud.width, "height": cloud.height, "stamp_ns": stamp,
            "frame": "camera_rgb_optical_frame",
            "transforms": [
                {"parent": "map", "child": "base_link", "xyz": [x, y, 0.0], "quat": [0.0, 0.0, qz, qw]},
                {"parent": "base_link", "child": "camera_rgb_optical_frame",
                 "xyz": [rc.translation.x, rc.translation.y, rc.translation.z],
                 "quat": [q.i, q.j, q.k, q.w]},
            ],
        }));
    }
    std::fs::write(pcd_dir.join("poses.csv"), poses).unwrap();
    std::fs::write(
        dir.join("frames.json"),
        serde_json::to_vec(&frames).unwrap(),
    )
    .unwrap();
    (dir, pcd_dir, extrinsic)
}

#[test]
fn a_ros2_bag_of_real_frames_and_tf_gives_the_pcd_sources_observations() {
    let (dir, pcd_dir, extrinsic) = prepare("rosbag");
    let bag = dir.join("bag.mcap");
    common::ros_peer(&["bag".as_ref(), dir.as_os_str(), bag.as_os_str()]);

    let mut config = AgentConfig::new("r1");
    config.extrinsic = extrinsic;
    config.publish_unrecognised = true;
    let from_pcd = observe(Source::pcd_folder(&pcd_dir).unwrap(), &config);
    let from_bag = observe(
        Source::rosbag(
            &bag,
            FrameConfig::cloud_with_tf("/camera/depth/points"),
            false,
        )
        .unwrap(),
        &config,
    );
    same_observations(&from_bag, &from_pcd);
    std::fs::remove_dir_all(&dir).ok();
}

/// The same objects, positions to 1 mm and the same candidate sets.
pub(crate) fn same_observations(
    got: &[cartomatic_proto::Observation],
    want: &[cartomatic_proto::Observation],
) {
    assert!(want.len() >= 3, "{} observations", want.len());
    assert_eq!(got.len(), want.len());
    for (a, b) in got.iter().zip(want) {
        assert_eq!((a.frame_seq, a.object_index), (b.frame_seq, b.object_index));
        for k in 0..3 {
            assert!(
                (a.position[k] - b.position[k]).abs() < 1e-3,
                "{:?} {:?}",
                a.position,
                b.position
            );
        }
        let set = |o: &cartomatic_proto::Observation| -> Vec<String> {
            o.candidates
                .iter()
                .filter(|c| c.member)
                .map(|c| c.class.clone())
                .collect()
        };
        assert_eq!(set(a), set(b));
    }
}
