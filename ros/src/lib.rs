//! Cartomatic's ROS 2 side, pure (no network, no runtime; Cargo keeps zenoh and tokio out):
//!
//! - [`msg`]: the ROS 2 messages of the data flow as serde types, and [`cdr`] their wire form;
//! - [`cloud`] and [`depth`]: `sensor_msgs` clouds, and depth + colour + calibration, into the
//!   organized [`cloud::Cloud`] the pipeline takes (its layout; the crate links no perception
//!   code, so the server can use it too);
//! - [`frames`] and [`bag`]: camera frames with their pose, from live topics or a ROS 2 bag;
//! - [`tf`]: a TF buffer for the camera's pose in `map`;
//! - [`types`] and [`rmw`]: the message types' names and hashes, and rmw_zenoh's keys,
//!   attachments and liveliness tokens.
//!
//! Every error names its kind ([`cloud::CloudError::kind`] ...), the label under which the agent
//! counts what it refused: bad input is counted, never a crash.

pub mod bag;
pub mod cdr;
pub mod cloud;
pub mod depth;
pub mod detections;
pub mod frames;
pub mod markers;
pub mod msg;
pub mod rmw;
pub mod tf;
pub mod types;

/// The body of the `ros_cdr` fuzz target (`fuzz/`): `data` decoded as each message the agent
/// reads, then converted as the agent would; any outcome but a panic is fine. Also run over
/// random and cut inputs by the crate's tests.
pub fn fuzz(data: &[u8]) {
    if let Ok(m) = cdr::decode::<msg::PointCloud2<'_>>(data) {
        let _ = cloud::to_point_cloud(&m);
    }
    if let Ok(m) = cdr::decode::<msg::TfMessage<'_>>(data) {
        let mut tf = tf::TfBuffer::default();
        let _ = tf.insert_message(&m, false);
        if let Some(t) = m.transforms.first() {
            let _ = tf.lookup(&t.header.frame_id, &t.child_frame_id, t.header.stamp.ns());
        }
    }
    if let Ok(m) = cdr::decode::<msg::Image<'_>>(data) {
        let info = msg::CameraInfo {
            width: m.width,
            height: m.height,
            k: msg::Fixed([500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]),
            ..Default::default()
        };
        let _ = depth::to_point_cloud(&m, &m, &info);
    }
    let _ = cdr::decode::<msg::CameraInfo<'_>>(data);
    let _ = cdr::decode::<msg::PoseWithCovarianceStamped<'_>>(data);
    let _ = cdr::decode::<msg::Odometry<'_>>(data);
    let _ = cdr::decode::<msg::OccupancyGrid<'_>>(data);
    let _ = cdr::decode::<msg::MarkerArray<'_>>(data);
    let _ = cdr::decode::<msg::Detection3DArray<'_>>(data);
}
