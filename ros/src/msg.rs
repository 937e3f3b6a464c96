//! The ROS 2 messages Cartomatic reads and writes, as serde types whose field order is the
//! `.msg` definitions' (CDR is positional: a struct is its fields in order, aligned).
//!
//! Only the messages of the data flow are here (issue #17): clouds, depth and colour images
//! and their calibration, transforms and poses in; `vision_msgs` detections, `visualization_msgs`
//! markers out; the occupancy grid of the mapping team in. Field names follow the `.msg` files
//! (`k`, `d`, `p` of `CameraInfo`...). Byte arrays (`uint8[]`, `int8[]`) are read without a copy
//! (`serde_bytes`), as one length and a slice, not element by element.
//!
//! Definitions: ros2/common_interfaces, ros2/geometry2 (`tf2_msgs`), ros2/rcl_interfaces
//! (`builtin_interfaces`), ros-perception/vision_msgs (ROS 2, 4.x) for ROS 2 Kilted.

use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// A fixed-size array of `N` numbers (`float64[36]`, `float64[9]` ...): CDR writes no length.
/// serde's own arrays stop at 32 elements; this one has any length and is a tuple for serde.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixed<const N: usize>(pub [f64; N]);

impl<const N: usize> Default for Fixed<N> {
    fn default() -> Self {
        Self([0.0; N])
    }
}

impl<const N: usize> Serialize for Fixed<N> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = s.serialize_tuple(N)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de, const N: usize> Deserialize<'de> for Fixed<N> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V<const N: usize>;
        impl<'de, const N: usize> serde::de::Visitor<'de> for V<N> {
            type Value = Fixed<N>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{N} float64")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Fixed<N>, A::Error> {
                let mut out = [0.0; N];
                for (i, v) in out.iter_mut().enumerate() {
                    *v = a
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Fixed(out))
            }
        }
        d.deserialize_tuple(N, V::<N>)
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch (0 before it).
    pub fn ns(&self) -> u64 {
        (i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)).max(0) as u64
    }

    /// From nanoseconds since the epoch (saturating at the year 2038 limit of `int32`).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header<'a> {
    /// Acquisition time.
    pub stamp: Time,
    /// The frame the data is in.
    #[serde(borrow)]
    pub frame_id: Cow<'a, str>,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    /// Red, 0–1.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha.
    pub a: f32,
}

/// `geometry_msgs/msg/Vector3` (and `Point`, the same layout).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Point`.
pub type Point = Vector3;

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity (as ROS's own default).
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance of (x, y, z, rotation about x, y, z).
    pub covariance: Fixed<36>,
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped` (what AMCL publishes on `/amcl_pose`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped<'a> {
    /// Stamp, and the frame the pose is in (`map`).
    #[serde(borrow)]
    pub header: Header<'a>,
    /// The pose.
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/PoseStamped` (a navigation goal on Nav2's `goal_pose`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped<'a> {
    /// Stamp, and the frame the pose is in (`map`).
    #[serde(borrow)]
    pub header: Header<'a>,
    /// The pose.
    pub pose: Pose,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6×6 covariance.
    pub covariance: Fixed<36>,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry<'a> {
    /// Stamp, and the frame of the pose (`odom`, or `map` for a localiser).
    #[serde(borrow)]
    pub header: Header<'a>,
    /// The moving frame (`base_link`).
    #[serde(borrow)]
    pub child_frame_id: Cow<'a, str>,
    /// Pose of `child_frame_id` in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Velocity in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: `child_frame_id`'s pose in `header.frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped<'a> {
    /// Stamp and parent frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Child frame.
    #[serde(borrow)]
    pub child_frame_id: Cow<'a, str>,
    /// Parent from child.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage` (`/tf`, `/tf_static`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage<'a> {
    /// The transforms.
    #[serde(borrow)]
    pub transforms: Vec<TransformStamped<'a>>,
}

/// `sensor_msgs/msg/PointField`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointField<'a> {
    /// Field name (`x`, `rgb` ...).
    #[serde(borrow)]
    pub name: Cow<'a, str>,
    /// Byte offset in the point.
    pub offset: u32,
    /// One of the `PointField` datatype constants ([`datatype`]).
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}

/// `sensor_msgs/msg/PointField` datatype constants.
pub mod datatype {
    /// `INT8`.
    pub const INT8: u8 = 1;
    /// `UINT8`.
    pub const UINT8: u8 = 2;
    /// `INT16`.
    pub const INT16: u8 = 3;
    /// `UINT16`.
    pub const UINT16: u8 = 4;
    /// `INT32`.
    pub const INT32: u8 = 5;
    /// `UINT32`.
    pub const UINT32: u8 = 6;
    /// `FLOAT32`.
    pub const FLOAT32: u8 = 7;
    /// `FLOAT64`.
    pub const FLOAT64: u8 = 8;

    /// Bytes of one element, `None` for an unknown datatype.
    pub fn size(d: u8) -> Option<usize> {
        match d {
            INT8 | UINT8 => Some(1),
            INT16 | UINT16 => Some(2),
            INT32 | UINT32 | FLOAT32 => Some(4),
            FLOAT64 => Some(8),
            _ => None,
        }
    }
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2<'a> {
    /// Stamp and the sensor's frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Rows (1 for an unorganized cloud).
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// The layout of one point.
    #[serde(borrow)]
    pub fields: Vec<PointField<'a>>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    #[serde(borrow, with = "serde_bytes")]
    pub data: Cow<'a, [u8]>,
    /// True when no point is invalid.
    pub is_dense: bool,
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image<'a> {
    /// Stamp and the camera's optical frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`16UC1`, `32FC1`, `rgb8`, `bgr8` ...).
    #[serde(borrow)]
    pub encoding: Cow<'a, str>,
    /// Byte order of multi-byte pixels (0 little, 1 big).
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// The pixels.
    #[serde(borrow, with = "serde_bytes")]
    pub data: Cow<'a, [u8]>,
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Left column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether to rectify the region.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo<'a> {
    /// Stamp and the camera's optical frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial` ...
    #[serde(borrow)]
    pub distortion_model: Cow<'a, str>,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major: `fx 0 cx / 0 fy cy / 0 0 1`.
    pub k: Fixed<9>,
    /// Rectification rotation.
    pub r: Fixed<9>,
    /// Projection matrix, 3×4 row-major.
    pub p: Fixed<12>,
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// `nav_msgs/msg/MapMetaData`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MapMetaData {
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell size (m).
    pub resolution: f32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of cell (0, 0)'s corner in the map frame.
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid` (`/map` of slam_toolbox, cartographer, map_server).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid<'a> {
    /// Stamp and frame (`map`).
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Size, resolution, origin.
    pub info: MapMetaData,
    /// Row-major occupancy, 0–100, −1 unknown (`int8[]`, read as bytes: the same wire format).
    #[serde(borrow, with = "serde_bytes")]
    pub data: Cow<'a, [u8]>,
}

impl OccupancyGrid<'_> {
    /// Occupancy of cell (`col`, `row`): 0–100, −1 unknown or outside.
    pub fn cell(&self, col: u32, row: u32) -> i8 {
        if col >= self.info.width || row >= self.info.height {
            return -1;
        }
        let i = row as usize * self.info.width as usize + col as usize;
        self.data.get(i).map_or(-1, |&b| b as i8)
    }
}

/// `vision_msgs/msg/ObjectHypothesis`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesis<'a> {
    /// The class.
    #[serde(borrow)]
    pub class_id: Cow<'a, str>,
    /// Its score.
    pub score: f64,
}

/// `vision_msgs/msg/ObjectHypothesisWithPose`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesisWithPose<'a> {
    /// Class and score.
    #[serde(borrow)]
    pub hypothesis: ObjectHypothesis<'a>,
    /// The object's pose under this hypothesis.
    pub pose: PoseWithCovariance,
}

/// `vision_msgs/msg/BoundingBox3D`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox3D {
    /// Centre and orientation of the box.
    pub center: Pose,
    /// Edge lengths along the box's own axes (m).
    pub size: Vector3,
}

/// `vision_msgs/msg/Detection3D`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3D<'a> {
    /// Stamp and frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Class hypotheses.
    #[serde(borrow)]
    pub results: Vec<ObjectHypothesisWithPose<'a>>,
    /// The box.
    pub bbox: BoundingBox3D,
    /// The object's id.
    #[serde(borrow)]
    pub id: Cow<'a, str>,
}

/// `vision_msgs/msg/Detection3DArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3DArray<'a> {
    /// Stamp and frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// The detections.
    #[serde(borrow)]
    pub detections: Vec<Detection3D<'a>>,
}

/// `sensor_msgs/msg/CompressedImage` (a `Marker`'s texture).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage<'a> {
    /// Stamp and frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// `jpeg`, `png`.
    #[serde(borrow)]
    pub format: Cow<'a, str>,
    /// The image file.
    #[serde(borrow, with = "serde_bytes")]
    pub data: Cow<'a, [u8]>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile<'a> {
    /// File name.
    #[serde(borrow)]
    pub filename: Cow<'a, str>,
    /// File contents.
    #[serde(borrow, with = "serde_bytes")]
    pub data: Cow<'a, [u8]>,
}

/// `visualization_msgs/msg/Marker`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker<'a> {
    /// Stamp and frame.
    #[serde(borrow)]
    pub header: Header<'a>,
    /// Namespace: with `id`, the marker's identity.
    #[serde(borrow)]
    pub ns: Cow<'a, str>,
    /// Id within the namespace.
    pub id: i32,
    /// Shape ([`marker`] constants).
    #[serde(rename = "type")]
    pub kind: i32,
    /// Add or modify, delete, delete all.
    pub action: i32,
    /// Pose of the shape.
    pub pose: Pose,
    /// Size of the shape (for text, `z` is the letters' height).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// How long the marker stays (0: forever).
    pub lifetime: Duration,
    /// Whether the marker follows its frame.
    pub frame_locked: bool,
    /// Points of lists and strips.
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRgba>,
    /// Texture resource.
    #[serde(borrow)]
    pub texture_resource: Cow<'a, str>,
    /// Texture image.
    #[serde(borrow)]
    pub texture: CompressedImage<'a>,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UvCoordinate>,
    /// The text of a `TEXT_VIEW_FACING` marker.
    #[serde(borrow)]
    pub text: Cow<'a, str>,
    /// Mesh resource.
    #[serde(borrow)]
    pub mesh_resource: Cow<'a, str>,
    /// Embedded mesh.
    #[serde(borrow)]
    pub mesh_file: MeshFile<'a>,
    /// Whether the mesh's own materials are used.
    pub mesh_use_embedded_materials: bool,
}

/// `visualization_msgs/msg/Marker` type and action constants.
pub mod marker {
    /// `CUBE`.
    pub const CUBE: i32 = 1;
    /// `TEXT_VIEW_FACING`.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// `ADD` (also modifies).
    pub const ADD: i32 = 0;
    /// `DELETE`.
    pub const DELETE: i32 = 2;
    /// `DELETEALL`.
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray<'a> {
    /// The markers.
    #[serde(borrow)]
    pub markers: Vec<Marker<'a>>,
}
