//! Agent recordings (MCAP): the frames, the reported poses and the observations of a run, so it
//! can be replayed (`--source mcap:FILE`) and viewed (Foxglove opens it as a 3-D scene: the
//! clouds placed in the map by the transforms) or read (the Python `mcap` reader).
//!
//! Channels, in Foxglove's own well-known schemas and protobuf encoding (the `foxglove` crate's):
//! - `/frames`: each frame as a `foxglove.PointCloud` in `<robot>/camera` (fields `x`, `y`, `z`
//!   float32 and `red`, `green`, `blue`, `alpha` uint8, plus `label` uint32 when the cloud has
//!   labels; missing points kept as NaN), the frame number as the message sequence. An
//!   organised cloud's `width` and `height` are in its channel's metadata (a new `/frames`
//!   channel when the shape changes), so that a replay gets the same organised cloud.
//! - `/tf`: `foxglove.FrameTransform`s, `map` → `<robot>/base_link` (the reported pose: the
//!   frame number as the sequence) and `<robot>/base_link` → `<robot>/camera` (the extrinsic)
//!   with each frame.
//! - `/observations`: JSON `Observation`, with the JSON Schema of `proto`.
//!
//! Chunks are zstd-compressed. Recordings of earlier versions (`/frames` as binary PCD,
//! `application/x-pcd`; `/poses` as JSON `PoseRecord`) are still read.

use cartomatic_perception::PointCloud;
use cartomatic_proto::Observation;
use prost::Message as _;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Recording errors.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created, read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What happened.
        message: String,
    },
}

/// A pose message of `/poses`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseRecord {
    /// Frame number.
    pub frame_seq: u64,
    /// Capture time (ns since the Unix epoch).
    pub stamp_ns: u64,
    /// Reported x (m).
    pub x: f64,
    /// Reported y (m).
    pub y: f64,
    /// Reported heading (rad).
    pub yaw: f64,
}

/// Writes a recording.
pub struct Recorder {
    path: PathBuf,
    robot_id: String,
    writer: mcap::Writer<BufWriter<File>>,
    cloud_schema: u16,
    /// The `/frames` channel of each cloud shape (`width`, `height`).
    frames: BTreeMap<(usize, usize), u16>,
    tf: u16,
    observations: u16,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish()
    }
}

/// The schema record of a Foxglove message type, from the `foxglove` crate.
fn foxglove_schema<T: foxglove::Encode>() -> (String, String, Vec<u8>) {
    T::get_schema().map_or_else(
        || (String::new(), String::new(), Vec::new()),
        |s| (s.name, s.encoding, s.data.into_owned()),
    )
}

fn stamp(ns: u64) -> Option<foxglove::messages::Timestamp> {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Some(foxglove::messages::Timestamp::new(
        sec,
        (ns % 1_000_000_000) as u32,
    ))
}

fn transform(
    parent: &str,
    child: &str,
    iso: &nalgebra::Isometry3<f64>,
    stamp_ns: u64,
) -> foxglove::messages::FrameTransform {
    use foxglove::messages::{Quaternion, Vector3};
    let t = iso.translation.vector;
    let q = iso.rotation.into_inner().coords; // x, y, z, w
    foxglove::messages::FrameTransform {
        timestamp: stamp(stamp_ns),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        rotation: Some(Quaternion {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        }),
    }
}

/// Bytes of a point in `/frames`: x, y, z (float32), r, g, b, a (uint8).
const POINT_STRIDE: usize = 16;

/// `cloud` as a `foxglove.PointCloud` in `frame_id`.
pub fn point_cloud(
    cloud: &PointCloud,
    frame_id: &str,
    stamp_ns: u64,
) -> foxglove::messages::PointCloud {
    use foxglove::messages::PackedElementField;
    use foxglove::messages::packed_element_field::NumericType;
    let field = |name: &str, offset: u32, t: NumericType| PackedElementField {
        name: name.into(),
        offset,
        r#type: t as i32,
    };
    let mut fields = vec![
        field("x", 0, NumericType::Float32),
        field("y", 4, NumericType::Float32),
        field("z", 8, NumericType::Float32),
        field("red", 12, NumericType::Uint8),
        field("green", 13, NumericType::Uint8),
        field("blue", 14, NumericType::Uint8),
        field("alpha", 15, NumericType::Uint8),
    ];
    let labels = cloud.labels.as_ref().filter(|l| l.len() == cloud.xyz.len());
    let stride = POINT_STRIDE + if labels.is_some() { 4 } else { 0 };
    if labels.is_some() {
        fields.push(field("label", 16, NumericType::Uint32));
    }
    let mut data = Vec::with_capacity(cloud.xyz.len() * stride);
    for (i, (p, c)) in cloud.xyz.iter().zip(&cloud.rgb).enumerate() {
        for v in p {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&[c[0], c[1], c[2], 255]);
        if let Some(l) = labels {
            data.extend_from_slice(&l[i].to_le_bytes());
        }
    }
    foxglove::messages::PointCloud {
        timestamp: stamp(stamp_ns),
        frame_id: frame_id.into(),
        pose: Some(foxglove::messages::Pose {
            position: Some(foxglove::messages::Vector3::default()),
            orientation: Some(foxglove::messages::Quaternion {
                w: 1.0,
                ..Default::default()
            }),
        }),
        point_stride: stride as u32,
        fields,
        data: data.into(),
    }
}

/// Why a `/frames` message could not be read back as a cloud.
fn cloud_of(
    m: &foxglove::messages::PointCloud,
    shape: Option<(usize, usize)>,
) -> Result<PointCloud, String> {
    use foxglove::messages::packed_element_field::NumericType;
    let stride = m.point_stride as usize;
    let offset = |name: &str, t: NumericType| {
        m.fields
            .iter()
            .find(|f| f.name == name && f.r#type == t as i32)
            .map(|f| f.offset as usize)
    };
    let f32_at = |name| offset(name, NumericType::Float32);
    let u8_at = |name| offset(name, NumericType::Uint8);
    let (Some(x), Some(y), Some(z)) = (f32_at("x"), f32_at("y"), f32_at("z")) else {
        return Err("no float32 x, y, z fields".into());
    };
    let rgb = (u8_at("red"), u8_at("green"), u8_at("blue"));
    let label = offset("label", NumericType::Uint32);
    let widest = [Some(x + 4), Some(y + 4), Some(z + 4), label.map(|l| l + 4)]
        .into_iter()
        .flatten()
        .chain([rgb.0, rgb.1, rgb.2].into_iter().flatten().map(|o| o + 1))
        .max()
        .unwrap_or(0);
    if stride == 0 || widest > stride || !m.data.len().is_multiple_of(stride) {
        return Err(format!(
            "stride {stride} does not fit the fields or the {} bytes",
            m.data.len()
        ));
    }
    let n = m.data.len() / stride;
    let f32_of = |p: &[u8], o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
    let mut xyz = Vec::with_capacity(n);
    let mut colours = Vec::with_capacity(n);
    let mut labels = label.map(|_| Vec::with_capacity(n));
    for p in m.data.chunks_exact(stride) {
        xyz.push([f32_of(p, x), f32_of(p, y), f32_of(p, z)]);
        let c = |o: Option<usize>| o.map_or(0, |o| p[o]);
        colours.push([c(rgb.0), c(rgb.1), c(rgb.2)]);
        if let (Some(ls), Some(o)) = (labels.as_mut(), label) {
            ls.push(u32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]));
        }
    }
    let mut cloud = PointCloud::unorganized(xyz, colours);
    if let Some((w, h)) = shape
        && w * h == n
    {
        (cloud.width, cloud.height) = (w, h);
    }
    cloud.labels = labels;
    Ok(cloud)
}

impl Recorder {
    /// Creates `path` for robot `robot_id` (its frames are named `<robot_id>/...`).
    pub fn create(path: &Path, robot_id: &str) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let file = File::create(path).map_err(|e| err(&e))?;
        let mut writer = mcap::Writer::new(BufWriter::new(file)).map_err(|e| err(&e))?;
        let none = BTreeMap::new();
        let obs_schema = cartomatic_proto::schemas()
            .into_iter()
            .find(|(n, _)| *n == "observation")
            .map(|(_, s)| s.to_string())
            .unwrap_or_default();
        let obs_id = writer
            .add_schema(
                "cartomatic.Observation",
                "jsonschema",
                obs_schema.as_bytes(),
            )
            .map_err(|e| err(&e))?;
        let (name, encoding, data) = foxglove_schema::<foxglove::messages::PointCloud>();
        let cloud_schema = writer
            .add_schema(&name, &encoding, &data)
            .map_err(|e| err(&e))?;
        let (name, encoding, data) = foxglove_schema::<foxglove::messages::FrameTransform>();
        let tf_schema = writer
            .add_schema(&name, &encoding, &data)
            .map_err(|e| err(&e))?;
        let tf = writer
            .add_channel(tf_schema, "/tf", &encoding, &none)
            .map_err(|e| err(&e))?;
        let observations = writer
            .add_channel(obs_id, "/observations", "json", &none)
            .map_err(|e| err(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            robot_id: robot_id.to_owned(),
            writer,
            cloud_schema,
            frames: BTreeMap::new(),
            tf,
            observations,
        })
    }

    fn io(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::Io {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }

    fn write(
        &mut self,
        channel: u16,
        seq: u64,
        stamp_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: seq as u32,
                    log_time: stamp_ns,
                    publish_time: stamp_ns,
                },
                data,
            )
            .map_err(|e| self.io(e))
    }

    /// Records a frame, its pose and the camera's extrinsic (`robot_from_camera`).
    pub fn frame(
        &mut self,
        cloud: &PointCloud,
        pose: &PoseRecord,
        robot_from_camera: &nalgebra::Isometry3<f64>,
    ) -> Result<(), RecordError> {
        let shape = (cloud.width, cloud.height);
        let channel = match self.frames.get(&shape) {
            Some(c) => *c,
            None => {
                let meta = BTreeMap::from([
                    ("width".to_owned(), cloud.width.to_string()),
                    ("height".to_owned(), cloud.height.to_string()),
                ]);
                let c = self
                    .writer
                    .add_channel(self.cloud_schema, "/frames", "protobuf", &meta)
                    .map_err(|e| self.io(e))?;
                self.frames.insert(shape, c);
                c
            }
        };
        let camera = format!("{}/camera", self.robot_id);
        let base = format!("{}/base_link", self.robot_id);
        let msg = point_cloud(cloud, &camera, pose.stamp_ns);
        self.write(channel, pose.frame_seq, pose.stamp_ns, &msg.encode_to_vec())?;
        let placed = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(pose.x, pose.y, 0.0),
            nalgebra::Vector3::z() * pose.yaw,
        );
        let tf = self.tf;
        let at = transform("map", &base, &placed, pose.stamp_ns);
        self.write(tf, pose.frame_seq, pose.stamp_ns, &at.encode_to_vec())?;
        let mount = transform(&base, &camera, robot_from_camera, pose.stamp_ns);
        self.write(tf, pose.frame_seq, pose.stamp_ns, &mount.encode_to_vec())
    }

    /// Records an observation.
    pub fn observation(&mut self, o: &Observation) -> Result<(), RecordError> {
        let json = serde_json::to_vec(o).unwrap_or_default();
        self.write(self.observations, o.frame_seq, o.stamp_ns, &json)
    }

    /// Finishes the file (summary and footer).
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| RecordError::Io {
                path: self.path.clone(),
                message: e.to_string(),
            })
    }
}

/// A recording read back.
#[derive(Debug, Default)]
pub struct Recording {
    /// Frames with their poses, by frame number.
    pub frames: Vec<(PoseRecord, PointCloud)>,
    /// The observations.
    pub observations: Vec<Observation>,
    /// Messages that could not be decoded (skipped).
    pub bad_messages: usize,
}

impl Recording {
    /// Reads `path`. A message that does not decode is counted and skipped; a file that is not
    /// MCAP is an error.
    pub fn read(path: &Path) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let bytes = std::fs::read(path).map_err(|e| err(&e))?;
        let mut clouds: BTreeMap<u64, PointCloud> = BTreeMap::new();
        let mut poses: BTreeMap<u64, PoseRecord> = BTreeMap::new();
        let mut out = Self::default();
        for message in mcap::MessageStream::new(&bytes).map_err(|e| err(&e))? {
            let Ok(m) = message else {
                out.bad_messages += 1;
                continue;
            };
            match (
                m.channel.topic.as_str(),
                m.channel.message_encoding.as_str(),
            ) {
                ("/frames", "protobuf") => {
                    let shape = m
                        .channel
                        .metadata
                        .get("width")
                        .zip(m.channel.metadata.get("height"))
                        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)));
                    match foxglove::messages::PointCloud::decode(&*m.data)
                        .map_err(|e| e.to_string())
                        .and_then(|pc| cloud_of(&pc, shape))
                    {
                        Ok(c) => {
                            clouds.insert(u64::from(m.sequence), c);
                        }
                        Err(_) => out.bad_messages += 1,
                    }
                }
                ("/tf", "protobuf") => {
                    match foxglove::messages::FrameTransform::decode(&*m.data) {
                        // The pose is the transform from `map`; the camera's mount is not read.
                        Ok(t) if t.parent_frame_id == "map" => {
                            let p = t.translation.unwrap_or_default();
                            let q = t.rotation.unwrap_or_default();
                            let ns = t.timestamp.map_or(0, |s| s.total_nanos());
                            let seq = u64::from(m.sequence);
                            poses.insert(
                                seq,
                                PoseRecord {
                                    frame_seq: seq,
                                    stamp_ns: ns,
                                    x: p.x,
                                    y: p.y,
                                    // A rotation about z: (0, 0, sin(yaw/2), cos(yaw/2)).
                                    yaw: 2.0 * q.z.atan2(q.w),
                                },
                            );
                        }
                        Ok(_) => {}
                        Err(_) => out.bad_messages += 1,
                    }
                }
                // Recordings of earlier versions.
                ("/frames", _) => match cartomatic_perception::io::parse_pcd(&m.data, path) {
                    Ok(c) => {
                        clouds.insert(u64::from(m.sequence), c);
                    }
                    Err(_) => out.bad_messages += 1,
                },
                ("/poses", _) => match serde_json::from_slice::<PoseRecord>(&m.data) {
                    Ok(p) => {
                        poses.insert(p.frame_seq, p);
                    }
                    Err(_) => out.bad_messages += 1,
                },
                ("/observations", _) => match serde_json::from_slice::<Observation>(&m.data) {
                    Ok(o) => out.observations.push(o),
                    Err(_) => out.bad_messages += 1,
                },
                _ => {}
            }
        }
        for (seq, cloud) in clouds {
            if let Some(p) = poses.remove(&seq) {
                out.frames.push((p, cloud));
            } else {
                out.bad_messages += 1;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cartomatic-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn organised(w: usize, h: usize, labels: bool) -> PointCloud {
        let n = w * h;
        let xyz = (0..n)
            .map(|i| {
                if i % 7 == 3 {
                    [f32::NAN; 3] // a missing point
                } else {
                    [i as f32 * 0.01, -(i as f32) * 0.02, 1.5 + i as f32 * 1e-3]
                }
            })
            .collect();
        let rgb = (0..n).map(|i| [i as u8, (i * 3) as u8, 200]).collect();
        let mut c = PointCloud::unorganized(xyz, rgb);
        (c.width, c.height) = (w, h);
        c.labels = labels.then(|| (0..n as u32).map(|i| i % 4).collect());
        c
    }

    fn same(a: &PointCloud, b: &PointCloud) {
        assert_eq!((a.width, a.height), (b.width, b.height));
        assert_eq!(a.rgb, b.rgb);
        assert_eq!(a.labels, b.labels);
        for (p, q) in a.xyz.iter().zip(&b.xyz) {
            for k in 0..3 {
                assert!(p[k] == q[k] || (p[k].is_nan() && q[k].is_nan()));
            }
        }
    }

    #[test]
    fn frames_and_poses_round_trip_through_foxglove_messages() {
        let path = tmp("round-trip.mcap");
        let mut r = Recorder::create(&path, "r2").unwrap();
        let mount = nalgebra::Isometry3::new(
            nalgebra::Vector3::new(0.1, 0.0, 0.4),
            nalgebra::Vector3::new(-1.2, 0.0, -1.5),
        );
        let clouds = [
            organised(8, 6, false),
            organised(8, 6, true),
            organised(5, 1, false),
        ];
        for (k, c) in clouds.iter().enumerate() {
            let pose = PoseRecord {
                frame_seq: k as u64,
                stamp_ns: 1_765_000_000_123_456_789 + k as u64,
                x: 1.25 + k as f64,
                y: -3.5,
                yaw: [0.3, -2.9, 3.1][k],
            };
            r.frame(c, &pose, &mount).unwrap();
        }
        r.finish().unwrap();
        let back = Recording::read(&path).unwrap();
        assert_eq!(back.bad_messages, 0);
        assert_eq!(back.frames.len(), 3);
        for (k, (pose, cloud)) in back.frames.iter().enumerate() {
            same(cloud, &clouds[k]);
            assert_eq!(pose.frame_seq, k as u64);
            assert_eq!(pose.stamp_ns, 1_765_000_000_123_456_789 + k as u64);
            assert_eq!((pose.x, pose.y), (1.25 + k as f64, -3.5));
            assert!((pose.yaw - [0.3, -2.9, 3.1][k]).abs() < 1e-12, "{pose:?}");
        }
        // Two shapes, two `/frames` channels; the transforms name the robot's frames.
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let frames: Vec<_> = summary
            .channels
            .values()
            .filter(|c| c.topic == "/frames")
            .collect();
        assert_eq!(frames.len(), 2);
        assert!(
            frames
                .iter()
                .all(|c| c.schema.as_ref().unwrap().name == "foxglove.PointCloud")
        );
        let mut children = std::collections::BTreeSet::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == "/tf" {
                use prost::Message;
                let t = foxglove::messages::FrameTransform::decode(&*m.data).unwrap();
                children.insert(format!("{}>{}", t.parent_frame_id, t.child_frame_id));
                if t.parent_frame_id == "r2/base_link" {
                    assert_eq!(t.translation.unwrap().z, 0.4);
                }
            }
        }
        assert_eq!(
            children.into_iter().collect::<Vec<_>>(),
            ["map>r2/base_link", "r2/base_link>r2/camera"]
        );
    }

    /// Recordings of earlier versions (PCD frames, JSON poses) still read.
    #[test]
    fn recordings_of_earlier_versions_still_read() {
        let path = tmp("old.mcap");
        let mut w = mcap::Writer::new(BufWriter::new(File::create(&path).unwrap())).unwrap();
        let none = BTreeMap::new();
        let frames = w
            .add_channel(0, "/frames", "application/x-pcd", &none)
            .unwrap();
        let poses = w.add_channel(0, "/poses", "json", &none).unwrap();
        let cloud = organised(4, 3, false);
        let pose = PoseRecord {
            frame_seq: 0,
            stamp_ns: 42,
            x: 1.0,
            y: 2.0,
            yaw: 0.5,
        };
        let header = |channel_id| mcap::records::MessageHeader {
            channel_id,
            sequence: 0,
            log_time: 42,
            publish_time: 42,
        };
        let pcd = cartomatic_perception::io::encode_pcd(&cloud);
        w.write_to_known_channel(&header(frames), &pcd).unwrap();
        let json = serde_json::to_vec(&pose).unwrap();
        w.write_to_known_channel(&header(poses), &json).unwrap();
        w.finish().unwrap();
        drop(w);
        let back = Recording::read(&path).unwrap();
        assert_eq!(back.bad_messages, 0);
        assert_eq!(back.frames.len(), 1);
        assert_eq!(back.frames[0].0, pose);
        same(&back.frames[0].1, &cloud);
    }

    #[test]
    fn a_bad_point_cloud_is_counted_not_fatal() {
        use foxglove::messages::PointCloud as Pc;
        let good = point_cloud(&organised(2, 2, false), "c", 0);
        for bad in [
            Pc {
                point_stride: 8, // narrower than the fields
                ..good.clone()
            },
            Pc {
                data: good.data.slice(..good.data.len() - 3), // not a whole number of points
                ..good.clone()
            },
            Pc {
                fields: Vec::new(),
                ..good.clone()
            },
        ] {
            assert!(cloud_of(&bad, None).is_err());
        }
        assert_eq!(cloud_of(&good, Some((2, 2))).unwrap().width, 2);
        // A shape that does not match the points leaves the cloud unorganised.
        assert_eq!(cloud_of(&good, Some((3, 3))).unwrap().height, 1);
    }
}
