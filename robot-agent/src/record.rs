//! Agent recordings (MCAP): the frames, the reported poses and the observations of a run, so it
//! can be replayed (`--source mcap:FILE`) and inspected (Foxglove, the Python `mcap` reader).
//!
//! Channels: `/frames` (binary PCD of each frame, message encoding `application/x-pcd`, the
//! frame number as the message sequence), `/poses` (JSON `{"frame_seq", "stamp_ns", "x", "y",
//! "yaw"}`) and `/observations` (JSON `Observation`, with the JSON Schema of `proto`). Chunks are
//! zstd-compressed.

use cartomatic_perception::PointCloud;
use cartomatic_proto::Observation;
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
    writer: mcap::Writer<BufWriter<File>>,
    frames: u16,
    poses: u16,
    observations: u16,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish()
    }
}

impl Recorder {
    /// Creates `path` with the three channels.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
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
        let frames = writer
            .add_channel(0, "/frames", "application/x-pcd", &none)
            .map_err(|e| err(&e))?;
        let poses = writer
            .add_channel(0, "/poses", "json", &none)
            .map_err(|e| err(&e))?;
        let observations = writer
            .add_channel(obs_id, "/observations", "json", &none)
            .map_err(|e| err(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            frames,
            poses,
            observations,
        })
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
            .map_err(|e| RecordError::Io {
                path: self.path.clone(),
                message: e.to_string(),
            })
    }

    /// Records a frame and its pose.
    pub fn frame(&mut self, cloud: &PointCloud, pose: &PoseRecord) -> Result<(), RecordError> {
        let pcd = cartomatic_perception::io::encode_pcd(cloud);
        self.write(self.frames, pose.frame_seq, pose.stamp_ns, &pcd)?;
        let json = serde_json::to_vec(pose).unwrap_or_default();
        self.write(self.poses, pose.frame_seq, pose.stamp_ns, &json)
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
            match m.channel.topic.as_str() {
                "/frames" => match cartomatic_perception::io::parse_pcd(&m.data, path) {
                    Ok(c) => {
                        clouds.insert(u64::from(m.sequence), c);
                    }
                    Err(_) => out.bad_messages += 1,
                },
                "/poses" => match serde_json::from_slice::<PoseRecord>(&m.data) {
                    Ok(p) => {
                        poses.insert(p.frame_seq, p);
                    }
                    Err(_) => out.bad_messages += 1,
                },
                "/observations" => match serde_json::from_slice::<Observation>(&m.data) {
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
