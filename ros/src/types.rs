//! The ROS 2 message types Cartomatic speaks: their names, the DDS names rmw_zenoh puts in keys,
//! their RIHS01 type hashes (REP-2011) and their full `.msg` definitions as `ros2 bag record`
//! stores them in an MCAP `ros2msg` schema (the type's definition, then each type it uses after a
//! line of 80 `=` and `MSG: pkg/Type`).
//!
//! The hashes are those the ROS 2 Kilted packages ship (`share/<pkg>/msg/<Type>.json`); a test
//! (`ros/tests/it/peer.rs`) reads them from the installed packages. `tf2_msgs` and `vision_msgs`
//! (4.1) are not on PyPI: theirs were computed with rosidl's own tool (`rosidl hash`, which gives
//! the shipped hashes of the other types), and agree with published tables (copper-rs'
//! `all_rihs.md`); no test here can check those two.

/// One message type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MsgType {
    /// `pkg/msg/Type`.
    pub name: &'static str,
    /// `RIHS01_` and 64 hex digits.
    pub hash: &'static str,
    /// The `ros2msg` schema text.
    pub definition: &'static str,
}

impl MsgType {
    /// `pkg::msg::dds_::Type_`: the type as rmw_zenoh writes it in key expressions.
    pub fn dds_name(&self) -> String {
        let mut parts = self.name.splitn(3, '/');
        let (pkg, kind, ty) = (
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
            parts.next().unwrap_or_default(),
        );
        format!("{pkg}::{kind}::dds_::{ty}_")
    }

    /// The MCAP schema name `ros2 bag record` writes: `pkg/msg/Type`.
    pub fn schema_name(&self) -> &'static str {
        self.name
    }

    /// The type named `name` (`pkg/msg/Type`), or its DDS name.
    pub fn find(name: &str) -> Option<&'static MsgType> {
        ALL.iter()
            .copied()
            .find(|t| t.name == name || t.dds_name() == name)
    }
}

/// `sensor_msgs/msg/PointCloud2`.
pub const POINT_CLOUD2: MsgType = MsgType {
    name: "sensor_msgs/msg/PointCloud2",
    hash: "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
    definition: include_str!("../msg/sensor_msgs__PointCloud2.msg"),
};

/// `sensor_msgs/msg/Image`.
pub const IMAGE: MsgType = MsgType {
    name: "sensor_msgs/msg/Image",
    hash: "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
    definition: include_str!("../msg/sensor_msgs__Image.msg"),
};

/// `sensor_msgs/msg/CameraInfo`.
pub const CAMERA_INFO: MsgType = MsgType {
    name: "sensor_msgs/msg/CameraInfo",
    hash: "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    definition: include_str!("../msg/sensor_msgs__CameraInfo.msg"),
};

/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: MsgType = MsgType {
    name: "tf2_msgs/msg/TFMessage",
    hash: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    definition: include_str!("../msg/tf2_msgs__TFMessage.msg"),
};

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub const POSE_WITH_COVARIANCE_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/PoseWithCovarianceStamped",
    hash: "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e",
    definition: include_str!("../msg/geometry_msgs__PoseWithCovarianceStamped.msg"),
};

/// `nav_msgs/msg/Odometry`.
pub const ODOMETRY: MsgType = MsgType {
    name: "nav_msgs/msg/Odometry",
    hash: "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    definition: include_str!("../msg/nav_msgs__Odometry.msg"),
};

/// `nav_msgs/msg/OccupancyGrid`.
pub const OCCUPANCY_GRID: MsgType = MsgType {
    name: "nav_msgs/msg/OccupancyGrid",
    hash: "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    definition: include_str!("../msg/nav_msgs__OccupancyGrid.msg"),
};

/// `visualization_msgs/msg/MarkerArray`.
pub const MARKER_ARRAY: MsgType = MsgType {
    name: "visualization_msgs/msg/MarkerArray",
    hash: "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
    definition: include_str!("../msg/visualization_msgs__MarkerArray.msg"),
};

/// `vision_msgs/msg/Detection3DArray` (vision_msgs 4.1).
pub const DETECTION3D_ARRAY: MsgType = MsgType {
    name: "vision_msgs/msg/Detection3DArray",
    hash: "RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018",
    definition: include_str!("../msg/vision_msgs__Detection3DArray.msg"),
};

/// `geometry_msgs/msg/PoseStamped` (a navigation goal: Nav2's `goal_pose`).
pub const POSE_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/PoseStamped",
    hash: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    definition: include_str!("../msg/geometry_msgs__PoseStamped.msg"),
};

/// Every type above.
pub const ALL: &[&MsgType] = &[
    &POINT_CLOUD2,
    &IMAGE,
    &CAMERA_INFO,
    &TF_MESSAGE,
    &POSE_WITH_COVARIANCE_STAMPED,
    &POSE_STAMPED,
    &ODOMETRY,
    &OCCUPANCY_GRID,
    &MARKER_ARRAY,
    &DETECTION3D_ARRAY,
];
