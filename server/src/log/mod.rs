//! The server's MCAP log (`design.md`, "MCAP log"): every observation, rejected message, object
//! update, robot status and admin action, as JSON with `jsonschema` schemas, plus Foxglove
//! well-known channels (`/scene`, `/tf`, `/log`) for viewing a run in Foxglove, in the
//! `foxglove` crate's own protobuf schemas and encoding.
//!
//! Files are `cartomatic-<UTC yyyymmddThhmmss>-<counter>.mcap` in the log folder; name order is
//! write order. [`LogWriter`] writes chunked (zstd) files, rotates them at
//! [`LogConfig::rotate_bytes`] and flushes at least every [`LogConfig::flush_period`], so a
//! crash (even `SIGKILL`) loses at most that much. [`read_file`] reads any of them back,
//! including a file cut short by a crash, which is what the server replays on start.
//!
//! ```no_run
//! use cartomatic_server::log::{self, Channel, LogConfig, LogWriter};
//! let cfg = LogConfig::default();
//! let mut w = LogWriter::create(&cfg)?;
//! use prost::Message as _; // the Foxglove channels hold the messages' protobuf
//! w.write(Channel::Log, 1, &log::log_message(2, "server", "hi", 1).encode_to_vec())?;
//! w.finish()?;
//! for path in log::log_files(&cfg.dir)? {
//!     let report = log::read_file(&path, |rec| println!("{:?} {}", rec.channel, rec.log_time_ns))?;
//!     assert!(!report.truncated);
//! }
//! # Ok::<(), cartomatic_server::log::LogError>(())
//! ```

use mcap::records::{MessageHeader, Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, McapError, WriteOptions};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Schema encoding of the JSON channels.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of the JSON channels.
pub const MESSAGE_ENCODING: &str = "json";
/// Message (and schema) encoding of the Foxglove channels, the `foxglove` crate's.
pub const FOXGLOVE_ENCODING: &str = "protobuf";
/// File name prefix of the server's log files.
pub const FILE_PREFIX: &str = "cartomatic-";
/// File name extension of the log files.
pub const FILE_EXTENSION: &str = "mcap";
/// Largest accepted [`LogConfig::chunk_size`] (the writer keeps one chunk in memory).
pub const MAX_CHUNK_SIZE: u64 = 64 * 1024 * 1024;

/// After a write error the writer abandons its file and waits this long before opening a new
/// one (so a full disk does not produce a file per message).
const RETRY_AFTER: Duration = Duration::from_secs(1);
/// Largest record the reader accepts (a corrupt length must not allocate gigabytes).
const MAX_RECORD_BYTES: usize = 256 * 1024 * 1024;
/// Reads from the file are at least this large...
const READ_MIN: usize = 256 * 1024;
/// ... and at most this large.
const READ_MAX: usize = 8 * 1024 * 1024;
/// Buffer between the MCAP writer and the file (schemas, indexes and the summary are many
/// small writes; chunks go through in one write).
const FILE_BUFFER: usize = 64 * 1024;

/// Everything that can go wrong writing or reading the log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// A file or folder operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: io::Error,
    },
    /// The MCAP writer failed (it wraps the I/O errors of writing).
    #[error("{}: MCAP: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP error.
        #[source]
        source: McapError,
    },
    /// A log file or folder named to replay does not exist.
    #[error("{}: no such file or folder", .0.display())]
    Missing(PathBuf),
    /// The file does not start with the MCAP magic: it is not an MCAP file at all.
    #[error("{}: not an MCAP file", .0.display())]
    NotMcap(PathBuf),
    /// A channel's schema is missing from `cartomatic_proto::schemas()` or
    /// `cartomatic_fusion::records::schemas()` (a build inconsistency).
    #[error("no JSON schema named {0:?}")]
    MissingSchema(&'static str),
    /// A schema could not be serialised.
    #[error("schema {name}: {source}")]
    Schema {
        /// The schema name.
        name: &'static str,
        /// The serde error.
        #[source]
        source: serde_json::Error,
    },
    /// The configuration is unusable.
    #[error("log config: {0}")]
    Config(String),
    /// An earlier write failed; the writer opens a new file once the retry delay has passed.
    #[error("log writer unavailable after an earlier error (retrying shortly)")]
    Unavailable,
}

fn io_error(path: &Path) -> impl FnOnce(io::Error) -> LogError + '_ {
    move |source| LogError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn mcap_error(path: &Path) -> impl FnOnce(McapError) -> LogError + '_ {
    move |source| LogError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

/// Where and how the log is written. TOML/JSON keys are the field names, with the flush period
/// as `flush_period_ms`; every key is optional, unknown keys are an error.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// The log folder (created if missing). Default `logs`.
    pub dir: PathBuf,
    /// A file is finished and a new one started once it holds this many bytes. Default
    /// 256 MiB.
    pub rotate_bytes: u64,
    /// Longest time written data waits in memory before it is handed to the OS (what a crash
    /// can lose). Default 1 s.
    #[serde(
        rename = "flush_period_ms",
        serialize_with = "serialize_millis",
        deserialize_with = "deserialize_millis"
    )]
    pub flush_period: Duration,
    /// Target uncompressed chunk size (bytes). Default 1 MiB, at most [`MAX_CHUNK_SIZE`].
    pub chunk_size: u64,
    /// Compress chunks with zstd. Default true.
    pub zstd: bool,
    /// zstd worker threads; 0 (the default) compresses on the writing thread.
    pub zstd_threads: u32,
    /// zstd level (1, the default, is the fastest; 0 is zstd's own default, 3). Measured in
    /// the load benchmark: the log write was a quarter of the core thread at level 3.
    pub zstd_level: u32,
    /// Most bytes of `/rejected` records written per second, averaged over a burst of as
    /// many (a token bucket): a robot sending garbage cannot fill the disk with it. Past the
    /// budget a rejection is still counted by reason (`cartomatic_messages_rejected_total`)
    /// and in `cartomatic_rejected_unlogged_total`, and a warning says so every 10 s; it is
    /// not written. Default 256 KiB/s.
    pub rejected_bytes_per_s: u64,
    /// Longest time written data waits before it is `fsync`ed (what a power loss can lose);
    /// admin actions are `fsync`ed before they are answered. Default 5 s.
    #[serde(
        rename = "fsync_period_ms",
        serialize_with = "serialize_millis",
        deserialize_with = "deserialize_millis"
    )]
    pub fsync_period: Duration,
    /// The retention limit: when a new file is opened, the oldest log files are deleted until
    /// the folder holds at most this many bytes with the new file; 0 keeps everything. What is
    /// deleted is no longer replayed at start. Default 32 GiB.
    pub max_dir_bytes: u64,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("logs"),
            rotate_bytes: 256 * 1024 * 1024,
            flush_period: Duration::from_secs(1),
            chunk_size: 1024 * 1024,
            zstd: true,
            zstd_threads: 0,
            zstd_level: 1,
            rejected_bytes_per_s: 256 * 1024,
            fsync_period: Duration::from_secs(5),
            max_dir_bytes: 32 << 30,
        }
    }
}

fn serialize_millis<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_u64(u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

fn deserialize_millis<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
    u64::deserialize(d).map(Duration::from_millis)
}

/// How many channels the log has.
pub const CHANNELS: usize = 9;

/// The channels of the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// `/observations`: every accepted `Observation` as received.
    Observations,
    /// `/rejected`: every refused message (`RejectedRecord`).
    Rejected,
    /// `/objects`: each `FusedObject` change.
    Objects,
    /// `/robots/status`: robot status reports (`RobotStatus`).
    RobotStatus,
    /// `/admin`: hand corrections (`AdminRecord`).
    Admin,
    /// `/scene`: `foxglove.SceneUpdate` of the object map (see [`scene_update`]).
    Scene,
    /// `/tf`: `foxglove.FrameTransform` of each robot (see [`frame_transform`]).
    Tf,
    /// `/log`: `foxglove.Log` server messages (see [`log_message`]).
    Log,
    /// `/wall_map`: each occupancy map applied as the wall mask (`WallMapRecord`).
    WallMap,
}

impl Channel {
    /// Every channel, in declaration order.
    pub const ALL: [Channel; CHANNELS] = [
        Channel::Observations,
        Channel::Rejected,
        Channel::Objects,
        Channel::RobotStatus,
        Channel::Admin,
        Channel::Scene,
        Channel::Tf,
        Channel::Log,
        Channel::WallMap,
    ];

    /// The MCAP topic.
    pub fn topic(self) -> &'static str {
        match self {
            Channel::Observations => "/observations",
            Channel::Rejected => "/rejected",
            Channel::Objects => "/objects",
            Channel::RobotStatus => "/robots/status",
            Channel::Admin => "/admin",
            Channel::Scene => "/scene",
            Channel::Tf => "/tf",
            Channel::Log => "/log",
            Channel::WallMap => "/wall_map",
        }
    }

    /// The channel of a topic, if it is one of ours.
    pub fn from_topic(topic: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.topic() == topic)
    }

    /// The MCAP schema name (`cartomatic.Observation`, `foxglove.SceneUpdate`, ...).
    pub fn schema_name(self) -> &'static str {
        match self {
            Channel::Observations => "cartomatic.Observation",
            Channel::Rejected => "cartomatic.RejectedRecord",
            Channel::Objects => "cartomatic.FusedObject",
            Channel::RobotStatus => "cartomatic.RobotStatus",
            Channel::Admin => "cartomatic.AdminRecord",
            Channel::Scene => "foxglove.SceneUpdate",
            Channel::Tf => "foxglove.FrameTransform",
            Channel::Log => "foxglove.Log",
            Channel::WallMap => "cartomatic.WallMapRecord",
        }
    }

    /// Whether the channel is one of Foxglove's well-known messages (`/scene`, `/tf`, `/log`),
    /// stored in the `foxglove` crate's protobuf encoding; the others are JSON.
    pub fn is_foxglove(self) -> bool {
        matches!(self, Channel::Scene | Channel::Tf | Channel::Log)
    }

    /// The message encoding: `json`, or `protobuf` for the Foxglove channels.
    pub fn message_encoding(self) -> &'static str {
        if self.is_foxglove() {
            FOXGLOVE_ENCODING
        } else {
            MESSAGE_ENCODING
        }
    }

    /// The schema record's encoding: `jsonschema`, or `protobuf` for the Foxglove channels.
    pub fn schema_encoding(self) -> &'static str {
        if self.is_foxglove() {
            FOXGLOVE_ENCODING
        } else {
            SCHEMA_ENCODING
        }
    }

    /// The JSON Schema of a JSON channel (from `cartomatic_proto::schemas()` and
    /// `cartomatic_fusion::records::schemas()`); `None` for the Foxglove channels.
    pub fn json_schema(self) -> Result<Option<Value>, LogError> {
        let find = |schemas: Vec<(&'static str, Value)>, name: &'static str| {
            schemas
                .into_iter()
                .find(|(n, _)| *n == name)
                .map(|(_, s)| Some(s))
                .ok_or(LogError::MissingSchema(name))
        };
        match self {
            Channel::Observations => find(cartomatic_proto::schemas(), "observation"),
            Channel::Objects => find(cartomatic_proto::schemas(), "fused_object"),
            Channel::RobotStatus => find(cartomatic_proto::schemas(), "robot_status"),
            Channel::Rejected => find(cartomatic_fusion::records::schemas(), "rejected"),
            Channel::Admin => find(cartomatic_fusion::records::schemas(), "admin"),
            Channel::WallMap => find(cartomatic_fusion::records::schemas(), "wall_map"),
            Channel::Scene | Channel::Tf | Channel::Log => Ok(None),
        }
    }

    /// The schema record's data: the JSON Schema, or for the Foxglove channels the `foxglove`
    /// crate's own protobuf `FileDescriptorSet` of the message.
    pub fn schema_data(self) -> Result<Vec<u8>, LogError> {
        use foxglove::Encode;
        let foxglove = |schema: Option<foxglove::Schema>| {
            schema
                .map(|s| s.data.into_owned())
                .ok_or(LogError::MissingSchema(self.schema_name()))
        };
        match self {
            Channel::Scene => foxglove(foxglove::messages::SceneUpdate::get_schema()),
            Channel::Tf => foxglove(foxglove::messages::FrameTransform::get_schema()),
            Channel::Log => foxglove(foxglove::messages::Log::get_schema()),
            json => {
                let schema = json.json_schema()?.unwrap_or_default();
                serde_json::to_vec(&schema).map_err(|source| LogError::Schema {
                    name: json.schema_name(),
                    source,
                })
            }
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

mod reader;
mod scene;
mod writer;

pub use reader::*;
pub use scene::*;
pub use writer::*;
