//! The frame assembler: clouds or images with their pose from TF or a pose topic.

use cartomatic_ros::cdr;
use cartomatic_ros::cloud::Cloud as PointCloud;
use cartomatic_ros::cloud::from_point_cloud;
use cartomatic_ros::frames::{Assembler, CameraConfig, FrameConfig, PoseConfig};
use cartomatic_ros::msg::{
    Header, PoseWithCovarianceStamped, Quaternion, TfMessage, Time, Transform, TransformStamped,
    Vector3,
};
use nalgebra::Isometry3;

const S: u64 = 1_000_000_000;

fn cloud_msg(stamp_ns: u64) -> Vec<u8> {
    let mut c = PointCloud {
        width: 2,
        height: 2,
        ..Default::default()
    };
    for i in 0..4 {
        c.xyz.push([i as f32 * 0.1, 0.0, 1.0]);
        c.rgb.push([1, 2, 3]);
    }
    cdr::encode(&from_point_cloud(
        &c,
        "camera_optical",
        Time::from_ns(stamp_ns),
    ))
}

fn yaw_q(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    }
}

fn tf(parent: &str, child: &str, stamp_ns: u64, x: f64, yaw: f64) -> Vec<u8> {
    cdr::encode(&TfMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: Time::from_ns(stamp_ns),
                frame_id: parent.to_owned().into(),
            },
            child_frame_id: child.to_owned().into(),
            transform: Transform {
                translation: Vector3 { x, y: 0.0, z: 0.0 },
                rotation: yaw_q(yaw),
            },
        }],
    })
}

#[test]
fn a_cloud_waits_for_the_tf_that_covers_its_stamp() {
    let mut a = Assembler::new(FrameConfig::cloud_with_tf("/camera/depth/points"));
    assert!(
        a.push(
            "/tf_static",
            &tf("base_link", "camera_optical", 0, 0.2, 0.0)
        )
        .is_empty()
    );
    assert!(
        a.push("/tf", &tf("map", "base_link", 10 * S, 1.0, 0.0))
            .is_empty()
    );
    // The cloud at 10.5 s: TF only up to 10 s so far.
    assert!(
        a.push("/camera/depth/points", &cloud_msg(10 * S + S / 2))
            .is_empty()
    );
    let out = a.push("/tf", &tf("map", "base_link", 11 * S, 2.0, 0.0));
    assert_eq!(out.len(), 1);
    let f = &out[0];
    assert!((f.pose[0] - 1.5).abs() < 1e-9, "{:?}", f.pose);
    assert!((f.robot_from_camera.translation.x - 0.2).abs() < 1e-12);
    assert_eq!(f.stamp_ns, 10 * S + S / 2);
    assert_eq!((f.cloud.width, f.cloud.height), (2, 2));

    // An older cloud than the last one given out.
    assert!(
        a.push("/camera/depth/points", &cloud_msg(10 * S))
            .is_empty()
    );
    assert_eq!(a.counts().get("stamp_out_of_order"), Some(&1));
    // A cloud never covered: counted at the end.
    assert!(
        a.push("/camera/depth/points", &cloud_msg(20 * S))
            .is_empty()
    );
    assert!(a.finish().is_empty());
    assert_eq!(a.counts().get("no_pose"), Some(&1));
    // Garbage on a topic.
    a.push("/camera/depth/points", &[0, 1, 0, 0, 9]);
    a.push("/tf", &[0, 1]);
    assert_eq!(a.counts().get("cdr_truncated"), Some(&2));
}

#[test]
fn a_loop_in_the_tree_is_counted_not_followed() {
    let mut a = Assembler::new(FrameConfig::cloud_with_tf("/points"));
    a.push(
        "/tf_static",
        &tf("base_link", "camera_optical", 0, 0.2, 0.0),
    );
    a.push("/tf_static", &tf("camera_optical", "map", 0, 0.0, 0.0));
    a.push("/tf_static", &tf("map", "base_link", 0, 0.0, 0.0));
    assert!(a.push("/points", &cloud_msg(S)).is_empty());
    assert_eq!(a.counts().get("tf_loop"), Some(&1));
    assert_eq!(a.counts().get("no_pose"), Some(&1));
}

#[test]
fn a_pose_topic_is_interpolated_with_the_static_extrinsic() {
    let mut cfg = FrameConfig::cloud_with_tf("/points");
    cfg.pose = PoseConfig::PoseTopic {
        topic: "/amcl_pose".into(),
        robot_from_camera: Isometry3::translation(0.1, 0.0, 0.3),
    };
    let mut a = Assembler::new(cfg);
    let pose = |t: u64, x: f64| {
        let mut p = PoseWithCovarianceStamped::default();
        p.header.stamp = Time::from_ns(t);
        p.pose.pose.position.x = x;
        p.pose.pose.orientation = yaw_q(0.5);
        cdr::encode(&p)
    };
    a.push("/amcl_pose", &pose(S, 0.0));
    assert!(a.push("/points", &cloud_msg(S + S / 4)).is_empty());
    let out = a.push("/amcl_pose", &pose(2 * S, 4.0));
    assert_eq!(out.len(), 1);
    assert!((out[0].pose[0] - 1.0).abs() < 1e-9 && (out[0].pose[2] - 0.5).abs() < 1e-9);
    assert!((out[0].robot_from_camera.translation.z - 0.3).abs() < 1e-12);
    // Out of order and bad poses are counted.
    a.push("/amcl_pose", &pose(S, 0.0));
    assert_eq!(a.counts().get("pose_out_of_order"), Some(&1));
}

#[test]
fn images_of_one_stamp_make_a_frame() {
    use cartomatic_ros::msg::{CameraInfo, Fixed, Image};
    let mut cfg = FrameConfig::cloud_with_tf("/unused");
    cfg.camera = CameraConfig::Images {
        depth: "/camera/depth/image_raw".into(),
        colour: "/camera/color/image_raw".into(),
        info: "/camera/depth/camera_info".into(),
    };
    let mut a = Assembler::new(cfg);
    a.push(
        "/tf_static",
        &tf("base_link", "camera_optical", 0, 0.0, 0.0),
    );
    a.push("/tf_static", &tf("map", "base_link", 0, 3.0, 0.0));
    let header = |t: u64| Header {
        stamp: Time::from_ns(t),
        frame_id: "camera_optical".into(),
    };
    let depth = |t| {
        cdr::encode(&Image {
            header: header(t),
            width: 4,
            height: 2,
            encoding: "16UC1".into(),
            step: 8,
            data: [0xe8, 0x03].repeat(8).into(),
            ..Default::default()
        })
    };
    let colour = |t| {
        cdr::encode(&Image {
            header: header(t),
            width: 4,
            height: 2,
            encoding: "rgb8".into(),
            step: 12,
            data: vec![9; 24].into(),
            ..Default::default()
        })
    };
    let info = |t| {
        cdr::encode(&CameraInfo {
            header: header(t),
            width: 4,
            height: 2,
            k: Fixed([2.0, 0.0, 1.5, 0.0, 2.0, 0.5, 0.0, 0.0, 1.0]),
            ..Default::default()
        })
    };
    assert!(a.push("/camera/depth/image_raw", &depth(S)).is_empty());
    assert!(a.push("/camera/color/image_raw", &colour(S)).is_empty());
    let out = a.push("/camera/depth/camera_info", &info(S));
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].cloud.xyz[0][2], 1.0);
    assert_eq!(out[0].pose[0], 3.0);
    // Mismatched stamps wait; a bad payload is counted and dropped.
    assert!(a.push("/camera/depth/image_raw", &depth(2 * S)).is_empty());
    assert!(a.push("/camera/color/image_raw", &colour(3 * S)).is_empty());
    assert!(
        a.push("/camera/depth/camera_info", &[0, 1, 0, 0])
            .is_empty()
    );
    assert_eq!(a.counts().get("cdr_truncated"), Some(&1));
}
