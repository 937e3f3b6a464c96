//! Against ROS 2's own code (tests/python/ros_peer.py in the tests' venv): rclpy's message
//! classes and CDR for the sensor, geometry, nav and visualization messages, mcap-ros2-support's
//! dynamic encoder and decoder for tf2_msgs and vision_msgs (not on PyPI), on a real Kinect frame.

use cartomatic_perception::io::read_pcd;
use cartomatic_ros::cloud::Cloud as PointCloud;
use cartomatic_ros::msg::{self, Detection3DArray, Image, MarkerArray, PointCloud2, Time};
use cartomatic_ros::{cdr, cloud, depth, tf, types};
use std::path::{Path, PathBuf};
use std::process::Command;

fn python() -> PathBuf {
    let p = std::env::var_os("CARTOMATIC_PY")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(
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

/// Runs ros_peer.py; its stdout.
fn peer(args: &[&str]) -> String {
    let out = Command::new(python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/python/ros_peer.py"
        ))
        .args(args)
        .env_remove("RMW_IMPLEMENTATION")
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "ros_peer.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

fn frame() -> PointCloud {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/real/scenes/grabber_frame_20121214T142255.814212.pcd");
    let c = read_pcd(&path).expect("a real Kinect frame");
    PointCloud {
        width: c.width,
        height: c.height,
        xyz: c.xyz,
        rgb: c.rgb,
    }
}

/// The cloud as the peer reads it: x, y, z float32 then r, g, b per point.
fn write_raw(c: &PointCloud, path: &Path) {
    let mut raw = Vec::with_capacity(c.len() * 15);
    for (p, rgb) in c.xyz.iter().zip(&c.rgb) {
        for v in p {
            raw.extend_from_slice(&v.to_le_bytes());
        }
        raw.extend_from_slice(rgb);
    }
    std::fs::write(path, raw).expect("raw written");
}

fn same_points(a: &PointCloud, b: &PointCloud, tolerance: f32) -> usize {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut finite = 0;
    for (i, (p, q)) in a.xyz.iter().zip(&b.xyz).enumerate() {
        assert_eq!(p[0].is_nan(), q[0].is_nan(), "point {i}: {p:?} {q:?}");
        if !p[0].is_nan() {
            finite += 1;
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() <= tolerance, "point {i}: {p:?} {q:?}");
            }
        }
    }
    assert_eq!(a.rgb, b.rgb);
    finite
}

#[test]
fn a_real_kinect_frame_as_rclpys_point_cloud2_and_as_its_depth_and_colour_images() {
    let dir = tempfile_dir("frame");
    let c = frame();
    let raw = dir.join("frame.raw");
    write_raw(&c, &raw);
    let (w, h) = (c.width.to_string(), c.height.to_string());
    let stamp = "1700000000123456789";

    // PointCloud2 in PCL's PointXYZRGB layout, built with sensor_msgs' classes.
    let out = dir.join("cloud.cdr");
    peer(&[
        "encode-cloud",
        raw.to_str().expect("path"),
        &w,
        &h,
        stamp,
        "camera_rgb_optical_frame",
        out.to_str().expect("path"),
    ]);
    let bytes = std::fs::read(&out).expect("cdr");
    let msg: PointCloud2<'_> = cdr::decode(&bytes).expect("rclpy's CDR decodes");
    assert_eq!(msg.header.frame_id, "camera_rgb_optical_frame");
    assert_eq!(msg.header.stamp.ns(), 1_700_000_000_123_456_789);
    assert_eq!(msg.point_step, 32);
    let back = cloud::to_point_cloud(&msg).expect("converts");
    assert!(
        same_points(&c, &back, 0.0) > 200_000,
        "every coordinate bit for bit"
    );

    // Depth (32FC1) + colour (bgr8) + CameraInfo with K fitted to the frame.
    peer(&[
        "encode-depth",
        raw.to_str().expect("path"),
        &w,
        &h,
        stamp,
        "camera_rgb_optical_frame",
        dir.to_str().expect("path"),
    ]);
    let read = |name: &str| std::fs::read(dir.join(name)).expect("cdr");
    let (d, col, inf) = (read("depth.cdr"), read("colour.cdr"), read("info.cdr"));
    let d: Image<'_> = cdr::decode(&d).expect("depth");
    let col: Image<'_> = cdr::decode(&col).expect("colour");
    let inf: msg::CameraInfo<'_> = cdr::decode(&inf).expect("camera info");
    assert_eq!(
        (d.encoding.as_ref(), col.encoding.as_ref()),
        ("32FC1", "bgr8")
    );
    let from_images = depth::to_point_cloud(&d, &col, &inf).expect("converts");
    // The Kinect's own projection gave these points: to 1 mm through the fitted intrinsics.
    assert!(same_points(&c, &from_images, 1e-3) > 200_000);
}

#[test]
fn rclpy_and_mcap_ros2_decode_what_this_crate_encodes() {
    let dir = tempfile_dir("encode");
    // A MarkerArray: a box and its label.
    let mut cube = msg::Marker {
        ns: "objects".into(),
        id: 7,
        kind: msg::marker::CUBE,
        action: msg::marker::ADD,
        color: msg::ColorRgba {
            r: 1.0,
            g: 0.5,
            b: 0.25,
            a: 0.9,
        },
        text: "chair".into(),
        ..Default::default()
    };
    cube.header.frame_id = "map".into();
    cube.header.stamp = Time { sec: 5, nanosec: 6 };
    cube.pose.position = msg::Point {
        x: 1.5,
        y: -2.0,
        z: 0.25,
    };
    cube.scale = msg::Vector3 {
        x: 0.4,
        y: 0.5,
        z: 0.6,
    };
    let arr = MarkerArray {
        markers: vec![
            cube.clone(),
            msg::Marker {
                id: 8,
                action: msg::marker::DELETE,
                ..cube
            },
        ],
    };
    let path = dir.join("markers.cdr");
    std::fs::write(&path, cdr::encode(&arr)).expect("written");
    let v: serde_json::Value = serde_json::from_str(&peer(&[
        "decode",
        path.to_str().expect("path"),
        types::MARKER_ARRAY.name,
    ]))
    .expect("json");
    let m = &v["markers"][0];
    assert_eq!(m["ns"], "objects");
    assert_eq!(m["id"], 7);
    assert_eq!(m["type"], 1);
    assert_eq!(m["text"], "chair");
    assert_eq!(m["header"]["frame_id"], "map");
    assert_eq!(m["header"]["stamp"]["nanosec"], 6);
    assert_eq!(m["pose"]["position"]["x"], 1.5);
    assert_eq!(m["scale"]["z"], 0.6);
    assert_eq!(
        m["color"]["a"].as_f64().map(|a| (a - 0.9).abs() < 1e-6),
        Some(true)
    );
    assert_eq!(v["markers"][1]["action"], 2);

    // A Detection3DArray (vision_msgs 4.1) through mcap_ros2's dynamic decoder.
    let mut det = msg::Detection3D {
        id: "obj-r1-1".into(),
        ..Default::default()
    };
    det.bbox.size = msg::Vector3 {
        x: 0.3,
        y: 0.2,
        z: 0.1,
    };
    det.bbox.center.orientation = msg::Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.6,
        w: 0.8,
    };
    for (class, score) in [("chair", 0.75), ("table", 0.25)] {
        let mut h = msg::ObjectHypothesisWithPose::default();
        h.hypothesis.class_id = class.into();
        h.hypothesis.score = score;
        h.pose.covariance.0[0] = 0.01;
        det.results.push(h);
    }
    let arr = Detection3DArray {
        detections: vec![det],
        ..Default::default()
    };
    let path = dir.join("detections.cdr");
    std::fs::write(&path, cdr::encode(&arr)).expect("written");
    let v: serde_json::Value = serde_json::from_str(&peer(&[
        "decode",
        path.to_str().expect("path"),
        types::DETECTION3D_ARRAY.name,
    ]))
    .expect("json");
    let d = &v["detections"][0];
    assert_eq!(d["id"], "obj-r1-1");
    assert_eq!(d["results"][1]["hypothesis"]["class_id"], "table");
    assert_eq!(d["results"][0]["hypothesis"]["score"], 0.75);
    assert_eq!(d["results"][0]["pose"]["covariance"][0], 0.01);
    assert_eq!(d["bbox"]["center"]["orientation"]["z"], 0.6);
    assert_eq!(d["bbox"]["size"]["x"], 0.3);

    // Our own PointCloud2 of 8 rows of the frame's middle (the JSON of a whole frame is slow to
    // print), read back by rclpy.
    let full = frame();
    let rows = 8 * full.width;
    let from = 236 * full.width;
    let c = PointCloud {
        width: full.width,
        height: 8,
        xyz: full.xyz[from..from + rows].to_vec(),
        rgb: full.rgb[from..from + rows].to_vec(),
    };
    let path = dir.join("ours.cdr");
    std::fs::write(
        &path,
        cdr::encode(&cloud::from_point_cloud(&c, "cam", Time::default())),
    )
    .expect("written");
    let v: serde_json::Value = serde_json::from_str(&peer(&[
        "decode",
        path.to_str().expect("path"),
        types::POINT_CLOUD2.name,
    ]))
    .expect("json");
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(640), Some(8))
    );
    assert_eq!(v["fields"][3]["name"], "rgb");
    let data: Vec<u8> = v["data"]
        .as_array()
        .expect("bytes")
        .iter()
        .map(|b| b.as_u64().unwrap_or(0) as u8)
        .collect();
    assert_eq!(data.len(), rows * 16);
    let p = c
        .xyz
        .iter()
        .position(|p| p[0].is_finite())
        .expect("a finite point");
    assert_eq!(
        f32::from_le_bytes(data[16 * p..16 * p + 4].try_into().expect("4")),
        c.xyz[p][0]
    );
}

#[test]
fn poses_odometry_grids_and_tf_from_ros_decode_here() {
    let dir = tempfile_dir("misc");
    peer(&["encode-misc", dir.to_str().expect("path")]);
    let read = |name: &str| std::fs::read(dir.join(name)).expect("cdr");
    let bytes = read("pose.cdr");
    let p: msg::PoseWithCovarianceStamped<'_> = cdr::decode(&bytes).expect("pose");
    assert_eq!(p.header.frame_id, "map");
    assert_eq!(
        (p.pose.pose.position.x, p.pose.pose.position.y),
        (3.25, -1.5)
    );
    assert_eq!(
        (p.pose.pose.orientation.z, p.pose.pose.orientation.w),
        (0.6, 0.8)
    );
    assert_eq!(p.pose.covariance.0[35], 35.0);
    let bytes = read("odom.cdr");
    let o: msg::Odometry<'_> = cdr::decode(&bytes).expect("odometry");
    assert_eq!(
        (o.header.frame_id.as_ref(), o.child_frame_id.as_ref()),
        ("odom", "base_link")
    );
    assert_eq!(o.twist.twist.linear.x, 0.2);
    let bytes = read("grid.cdr");
    let g: msg::OccupancyGrid<'_> = cdr::decode(&bytes).expect("grid");
    assert_eq!((g.info.width, g.info.height), (4, 3));
    assert_eq!(g.info.resolution, 0.05);
    assert_eq!((g.cell(1, 0), g.cell(2, 0), g.cell(3, 2)), (100, -1, 50));
    let bytes = read("tf.cdr");
    let t: msg::TfMessage<'_> = cdr::decode(&bytes).expect("tf");
    assert_eq!(t.transforms.len(), 2);
    let mut buf = tf::TfBuffer::default();
    assert!(buf.insert_message(&t, false).is_empty());
    let m = buf
        .lookup("odom", "camera_depth_optical_frame", 0)
        .expect("chain");
    let o = m * nalgebra::Point3::origin();
    // base_link at (1, 2) turned by atan2(0.96, 0.28); the camera 0.1 m ahead of it, 0.5 up.
    let yaw = 2.0 * 0.6f64.atan2(0.8);
    assert!(
        (o.x - (1.0 + 0.1 * yaw.cos())).abs() < 1e-9
            && (o.y - (2.0 + 0.1 * yaw.sin())).abs() < 1e-9
    );
    assert!((o.z - 0.5).abs() < 1e-9);
}

fn tempfile_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cartomatic-ros-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

#[test]
fn the_type_hashes_are_those_the_ros_packages_ship() {
    let names: Vec<&str> = types::ALL.iter().map(|t| t.name).collect();
    let mut args = vec!["hashes"];
    args.extend(&names);
    let shipped: std::collections::BTreeMap<String, Option<String>> =
        serde_json::from_str(&peer(&args)).expect("json");
    let mut checked = 0;
    for t in types::ALL {
        match &shipped[t.name] {
            Some(h) => {
                assert_eq!(h, t.hash, "{}", t.name);
                checked += 1;
            }
            // Not on PyPI.
            None => assert!(
                t.name.starts_with("tf2_msgs/") || t.name.starts_with("vision_msgs/"),
                "{}",
                t.name
            ),
        }
    }
    assert_eq!(checked, 8);
}
