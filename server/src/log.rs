//! The server's MCAP log (`design.md`, "MCAP log"): every observation, rejected message, object
//! update, robot status and admin action, as JSON with `jsonschema` schemas, plus Foxglove
//! well-known channels (`/scene`, `/tf`, `/log`) for viewing a run in Foxglove.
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
//! w.write(Channel::Log, 1, br#"{"timestamp":{"sec":0,"nsec":1},"level":2,"message":"hi","name":"server","file":"","line":0}"#)?;
//! w.finish()?;
//! for path in log::log_files(&cfg.dir)? {
//!     let report = log::read_file(&path, |rec| println!("{:?} {}", rec.channel, rec.log_time_ns))?;
//!     assert!(!report.truncated);
//! }
//! # Ok::<(), cartomatic_server::log::LogError>(())
//! ```

use cartomatic_proto::{FusedObject, ObjectStatus, Pose};
use mcap::records::{MessageHeader, Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, McapError, WriteOptions};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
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
    /// The file does not start with the MCAP magic: it is not an MCAP file at all.
    #[error("{}: not an MCAP file", .0.display())]
    NotMcap(PathBuf),
    /// A channel's schema is missing from `cartomatic_proto::schemas()` or
    /// `crate::records::schemas()` (a build inconsistency).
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
        }
    }
}

fn serialize_millis<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_u64(u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

fn deserialize_millis<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
    u64::deserialize(d).map(Duration::from_millis)
}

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
}

impl Channel {
    /// Every channel, in declaration order.
    pub const ALL: [Channel; 8] = [
        Channel::Observations,
        Channel::Rejected,
        Channel::Objects,
        Channel::RobotStatus,
        Channel::Admin,
        Channel::Scene,
        Channel::Tf,
        Channel::Log,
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
        }
    }

    /// The channel's JSON Schema: from `cartomatic_proto::schemas()` and
    /// `crate::records::schemas()` for ours, the Foxglove well-known schemas for `/scene`,
    /// `/tf` and `/log`.
    pub fn schema(self) -> Result<Value, LogError> {
        let find = |schemas: Vec<(&'static str, Value)>, name: &'static str| {
            schemas
                .into_iter()
                .find(|(n, _)| *n == name)
                .map(|(_, s)| s)
                .ok_or(LogError::MissingSchema(name))
        };
        match self {
            Channel::Observations => find(cartomatic_proto::schemas(), "observation"),
            Channel::Objects => find(cartomatic_proto::schemas(), "fused_object"),
            Channel::RobotStatus => find(cartomatic_proto::schemas(), "robot_status"),
            Channel::Rejected => find(crate::records::schemas(), "rejected"),
            Channel::Admin => find(crate::records::schemas(), "admin"),
            Channel::Scene => Ok(foxglove::scene_update()),
            Channel::Tf => Ok(foxglove::frame_transform()),
            Channel::Log => Ok(foxglove::log()),
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// The file being written: the MCAP writer over a counting, buffered file.
struct OpenLog {
    writer: mcap::Writer<CountingFile>,
    path: PathBuf,
    /// Bytes handed to the file so far (shared with the [`CountingFile`] inside `writer`).
    bytes: Arc<AtomicU64>,
    /// MCAP channel id of each [`Channel`] once registered in this file.
    ids: [Option<u16>; 8],
}

impl OpenLog {
    fn bytes(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    /// Writes the summary and footer, flushes, optionally `fsync`s. Returns the file's size.
    fn close(mut self, sync: bool) -> Result<u64, LogError> {
        self.writer.finish().map_err(mcap_error(&self.path))?;
        let file = self.writer.into_inner();
        let bytes = file.pos;
        let file = file
            .inner
            .into_inner()
            .map_err(|e| io_error(&self.path)(e.into_error()))?;
        if sync {
            file.sync_all().map_err(io_error(&self.path))?;
        }
        Ok(bytes)
    }
}

/// `Write + Seek` over a buffered file that counts what it is given. The MCAP writer runs with
/// `disable_seeking` (each chunk is built in memory and written in one go, so a crash never
/// leaves a chunk with a placeholder header): it only asks for the current position.
struct CountingFile {
    inner: BufWriter<File>,
    pos: u64,
    shared: Arc<AtomicU64>,
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.shared.store(self.pos, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for CountingFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        match pos {
            SeekFrom::Current(0) => Ok(self.pos),
            _ => Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "the log file is append-only",
            )),
        }
    }
}

/// Writes the log: one MCAP file at a time, rotated by size, flushed by time.
///
/// The write path does no allocation of its own: the JSON bytes go into the chunk as given.
/// After a write error the current file is abandoned (it stays readable up to its last complete
/// chunk); writes fail with [`LogError::Unavailable`] for a second, then a new file is opened.
/// Dropping the writer without [`LogWriter::finish`] still finishes the file (the MCAP writer
/// does it on drop, ignoring errors).
pub struct LogWriter {
    cfg: LogConfig,
    /// Serialised schema of each channel, by [`Channel::index`].
    schemas: [Vec<u8>; 8],
    current: Option<OpenLog>,
    /// Path of the current (or, after an error, the last) file.
    path: PathBuf,
    /// Next sequence number of each channel (continues across files).
    sequences: [u32; 8],
    last_flush: Instant,
    /// Messages written since the last flush.
    dirty: bool,
    /// Bytes of the files already finished or abandoned.
    bytes_done: u64,
    messages: u64,
    messages_flushed: u64,
    retry_at: Option<Instant>,
}

impl std::fmt::Debug for LogWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogWriter")
            .field("path", &self.path)
            .field("open", &self.current.is_some())
            .field("messages", &self.messages)
            .field("bytes", &self.bytes_written())
            .finish_non_exhaustive()
    }
}

impl LogWriter {
    /// Creates `cfg.dir` if needed and a new file `cartomatic-<UTC yyyymmddThhmmss>-<counter>.mcap`
    /// whose name sorts after every existing log file there: the counter (6 digits) is one more
    /// than the largest existing one, and the time stamp is never earlier than the latest
    /// existing one (so a clock set back does not break the order).
    pub fn create(cfg: &LogConfig) -> Result<Self, LogError> {
        if cfg.chunk_size > MAX_CHUNK_SIZE {
            return Err(LogError::Config(format!(
                "chunk_size {} is above the maximum {MAX_CHUNK_SIZE}",
                cfg.chunk_size
            )));
        }
        let mut schemas: [Vec<u8>; 8] = Default::default();
        for channel in Channel::ALL {
            schemas[channel.index()] =
                serde_json::to_vec(&channel.schema()?).map_err(|source| LogError::Schema {
                    name: channel.schema_name(),
                    source,
                })?;
        }
        std::fs::create_dir_all(&cfg.dir).map_err(io_error(&cfg.dir))?;
        let current = open_log(cfg)?;
        Ok(Self {
            cfg: cfg.clone(),
            schemas,
            path: current.path.clone(),
            current: Some(current),
            sequences: [0; 8],
            last_flush: Instant::now(),
            dirty: false,
            bytes_done: 0,
            messages: 0,
            messages_flushed: 0,
            retry_at: None,
        })
    }

    /// Writes one message; `json` is already JSON and is stored as given. Log and publish time
    /// are `log_time_ns`; the sequence number counts the channel's messages from 0 (across
    /// rotations). The channel and its schema are registered on first use in each file. When
    /// the file reaches [`LogConfig::rotate_bytes`] it is finished and a new one started; when
    /// [`LogConfig::flush_period`] has passed since the last flush, the writer flushes.
    pub fn write(
        &mut self,
        channel: Channel,
        log_time_ns: u64,
        json: &[u8],
    ) -> Result<(), LogError> {
        if self.current.is_none() {
            self.reopen()?;
        }
        let Some(file) = self.current.as_mut() else {
            return Err(LogError::Unavailable);
        };
        let i = channel.index();
        let result = match file.ids[i] {
            Some(id) => Ok(id),
            None => register(file, channel, &self.schemas[i]),
        }
        .and_then(|channel_id| {
            let header = MessageHeader {
                channel_id,
                sequence: self.sequences[i],
                log_time: log_time_ns,
                publish_time: log_time_ns,
            };
            file.writer
                .write_to_known_channel(&header, json)
                .map_err(mcap_error(&file.path))
        });
        if let Err(e) = result {
            self.abandon();
            return Err(e);
        }
        self.sequences[i] = self.sequences[i].wrapping_add(1);
        self.messages += 1;
        self.dirty = true;
        if file.bytes() >= self.cfg.rotate_bytes {
            self.rotate()
        } else if self.last_flush.elapsed() >= self.cfg.flush_period {
            self.flush()
        } else {
            Ok(())
        }
    }

    /// Finishes the current chunk and hands everything written so far to the OS: it survives a
    /// crash of the process (not of the machine: there is no `fsync`).
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.last_flush = Instant::now();
        let Some(file) = self.current.as_mut() else {
            return Ok(());
        };
        if let Err(e) = file.writer.flush().map_err(mcap_error(&file.path)) {
            self.abandon();
            return Err(e);
        }
        self.dirty = false;
        self.messages_flushed = self.messages;
        Ok(())
    }

    /// Flushes if messages are waiting and [`LogConfig::flush_period`] has passed since the
    /// last flush (for an idle loop: [`LogWriter::write`] only checks when it writes).
    pub fn maybe_flush(&mut self) -> Result<(), LogError> {
        if self.dirty && self.last_flush.elapsed() >= self.cfg.flush_period {
            self.flush()
        } else {
            Ok(())
        }
    }

    /// Finishes the file (summary, footer), flushes and `fsync`s it.
    pub fn finish(mut self) -> Result<(), LogError> {
        match self.current.take() {
            Some(file) => file.close(true).map(|_| ()),
            None => Ok(()),
        }
    }

    /// The file being written (after a write error, the last one).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes written to log files by this writer, over every file.
    pub fn bytes_written(&self) -> u64 {
        self.bytes_done + self.current.as_ref().map_or(0, OpenLog::bytes)
    }

    /// Messages accepted by [`LogWriter::write`], over every file.
    pub fn messages_written(&self) -> u64 {
        self.messages
    }

    /// Messages handed to the OS by the last flush (a crash of the process keeps them all).
    pub fn messages_flushed(&self) -> u64 {
        self.messages_flushed
    }

    /// Finishes the current file and opens the next one.
    fn rotate(&mut self) -> Result<(), LogError> {
        let closed = match self.current.take() {
            Some(file) => {
                let path = file.path.clone();
                let bytes = file.bytes();
                match file.close(false) {
                    Ok(size) => {
                        self.bytes_done += size;
                        self.messages_flushed = self.messages;
                        Ok(())
                    }
                    Err(e) => {
                        self.bytes_done += bytes;
                        tracing::warn!("log: finishing {}: {e}", path.display());
                        Err(e)
                    }
                }
            }
            None => Ok(()),
        };
        self.dirty = false;
        self.last_flush = Instant::now();
        let opened = self.open_next();
        closed.and(opened)
    }

    /// After an error: open a new file, unless the retry delay has not passed yet.
    fn reopen(&mut self) -> Result<(), LogError> {
        if self.retry_at.is_some_and(|t| Instant::now() < t) {
            return Err(LogError::Unavailable);
        }
        self.open_next()
    }

    fn open_next(&mut self) -> Result<(), LogError> {
        let opened = std::fs::create_dir_all(&self.cfg.dir)
            .map_err(io_error(&self.cfg.dir))
            .and_then(|()| open_log(&self.cfg));
        match opened {
            Ok(file) => {
                self.path = file.path.clone();
                self.current = Some(file);
                self.retry_at = None;
                Ok(())
            }
            Err(e) => {
                self.retry_at = Some(Instant::now() + RETRY_AFTER);
                Err(e)
            }
        }
    }

    /// Gives up on the current file after a write error.
    fn abandon(&mut self) {
        if let Some(file) = self.current.take() {
            tracing::warn!(
                "log: abandoning {} after a write error",
                file.path.display()
            );
            self.bytes_done += file.bytes();
            // Dropping the MCAP writer tries to finish the file; with a failed writer that
            // returns at once.
            drop(file);
        }
        self.dirty = false;
        self.retry_at = Some(Instant::now() + RETRY_AFTER);
    }
}

/// Adds the schema and channel of `channel` to the file.
fn register(file: &mut OpenLog, channel: Channel, schema: &[u8]) -> Result<u16, LogError> {
    let schema_id = file
        .writer
        .add_schema(channel.schema_name(), SCHEMA_ENCODING, schema)
        .map_err(mcap_error(&file.path))?;
    let id = file
        .writer
        .add_channel(
            schema_id,
            channel.topic(),
            MESSAGE_ENCODING,
            &BTreeMap::new(),
        )
        .map_err(mcap_error(&file.path))?;
    file.ids[channel.index()] = Some(id);
    Ok(id)
}

/// Creates the next log file in `cfg.dir` and starts an MCAP writer on it.
fn open_log(cfg: &LogConfig) -> Result<OpenLog, LogError> {
    let (path, file) = create_next_file(&cfg.dir)?;
    let bytes = Arc::new(AtomicU64::new(0));
    let sink = CountingFile {
        inner: BufWriter::with_capacity(FILE_BUFFER, file),
        pos: 0,
        shared: bytes.clone(),
    };
    let options = WriteOptions::new()
        .compression(cfg.zstd.then_some(Compression::Zstd))
        .compression_threads(cfg.zstd_threads)
        .compression_level(cfg.zstd_level)
        .chunk_size(Some(cfg.chunk_size))
        .disable_seeking(true)
        .library(format!(
            "cartomatic-server/{} {}",
            env!("CARGO_PKG_VERSION"),
            mcap::LIBRARY_IDENTIFIER
        ));
    let writer = options.create(sink).map_err(mcap_error(&path))?;
    Ok(OpenLog {
        writer,
        path,
        bytes,
        ids: [None; 8],
    })
}

/// Picks the next file name (see [`LogWriter::create`]) and creates the file; never
/// overwrites one.
fn create_next_file(dir: &Path) -> Result<(PathBuf, File), LogError> {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut stamp = utc_stamp(now);
    let mut counter = 0u64;
    for entry in std::fs::read_dir(dir).map_err(io_error(dir))? {
        let entry = entry.map_err(io_error(dir))?;
        let name = entry.file_name();
        if let Some((s, c)) = name.to_str().and_then(parse_file_name) {
            if s > stamp.as_str() {
                stamp = s.to_owned();
            }
            counter = counter.max(c);
        }
    }
    for _ in 0..1000 {
        counter += 1;
        let path = dir.join(format!(
            "{FILE_PREFIX}{stamp}-{counter:06}.{FILE_EXTENSION}"
        ));
        match OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(file) => return Ok((path, file)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io_error(&path)(e)),
        }
    }
    Err(LogError::Io {
        path: dir.to_path_buf(),
        source: io::Error::new(
            io::ErrorKind::AlreadyExists,
            "no free log file name after 1000 tries",
        ),
    })
}

/// `(stamp, counter)` of a log file name `cartomatic-<yyyymmddThhmmss>-<digits>.mcap`.
fn parse_file_name(name: &str) -> Option<(&str, u64)> {
    let rest = name
        .strip_prefix(FILE_PREFIX)?
        .strip_suffix(FILE_EXTENSION)?
        .strip_suffix('.')?;
    let (stamp, counter) = rest.split_once('-')?;
    let stamp_ok = stamp.len() == 15
        && stamp.bytes().enumerate().all(|(i, b)| {
            if i == 8 {
                b == b'T'
            } else {
                b.is_ascii_digit()
            }
        });
    if !stamp_ok || counter.is_empty() || !counter.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((stamp, counter.parse().ok()?))
}

/// `yyyymmddThhmmss` (UTC) of a Unix time.
fn utc_stamp(unix_secs: u64) -> String {
    let days = unix_secs / 86_400;
    let secs = unix_secs % 86_400;
    // Howard Hinnant's civil_from_days, for days since 1970-01-01 (non-negative here).
    let z = days + 719_468;
    let era = z / 146_097;
    let doe = z % 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + u64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// The log files (`*.mcap`) of `dir`, in the order they were written (name order). A missing
/// folder has none.
pub fn log_files(dir: &Path) -> Result<Vec<PathBuf>, LogError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_error(dir)(e)),
    };
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io_error(dir))?;
        let path = entry.path();
        let is_mcap = path
            .extension()
            .is_some_and(|e| e == std::ffi::OsStr::new(FILE_EXTENSION));
        let is_file = entry.file_type().map_err(io_error(&path))?.is_file();
        if is_mcap && is_file {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// One message read back from the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayRecord {
    /// Its channel.
    pub channel: Channel,
    /// Log time (ns since the Unix epoch).
    pub log_time_ns: u64,
    /// Sequence number within the channel.
    pub sequence: u32,
    /// The JSON bytes as written.
    pub data: Vec<u8>,
}

/// What [`read_file`] found in one file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileReport {
    /// The file.
    pub path: PathBuf,
    /// Messages passed to the callback.
    pub messages: u64,
    /// Messages skipped because their topic is not one of ours (or not JSON).
    pub skipped: u64,
    /// Reading stopped before a proper end of file: the file was cut short (a crash) or is
    /// corrupt from some point on. What came before was read.
    pub truncated: bool,
    /// What was wrong when the file is corrupt (a bad chunk CRC, an unreadable record, ...);
    /// `None` for a complete file and for one that is merely cut short.
    pub error: Option<String>,
}

/// Reads every complete message of one file, in file order, passing those on our topics to `f`.
///
/// A file cut short (a crash: no footer, a partial last chunk or record) is not an error: what
/// could be read is returned with `truncated`. Messages of a partial last chunk are read up to
/// the cut (they cannot be checked against the chunk CRC, which is only known at its end);
/// messages of a complete chunk are only passed on once its CRC has checked, so a corrupt chunk
/// gives none of its messages (`truncated`, with `error`). Messages on topics that are not ours
/// are skipped. Errors are for files that cannot be read at all (I/O, not an MCAP file).
pub fn read_file(path: &Path, f: impl FnMut(ReplayRecord)) -> Result<FileReport, LogError> {
    let file = File::open(path).map_err(io_error(path))?;
    read_mcap(file, path, f)
}

/// [`read_file`] on any byte source; `path` only names it in the report and in errors. This is
/// what the MCAP fuzz target drives (`fuzz/fuzz_targets/mcap_replay.rs`).
pub fn read_mcap(
    mut file: impl Read,
    path: &Path,
    mut f: impl FnMut(ReplayRecord),
) -> Result<FileReport, LogError> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(MAX_RECORD_BYTES),
    );
    let mut report = FileReport {
        path: path.to_path_buf(),
        messages: 0,
        skipped: 0,
        truncated: false,
        error: None,
    };
    // Channel id -> our channel (None: not ours).
    let mut channels: HashMap<u16, Option<Channel>> = HashMap::new();
    // Messages read since the last record outside a chunk: held back until the chunk they came
    // from has passed its CRC check (the reader checks it on leaving the chunk, before the
    // message index that follows).
    let mut pending: Vec<ReplayRecord> = Vec::new();
    let mut deliver = |pending: &mut Vec<ReplayRecord>, report: &mut FileReport| {
        for record in pending.drain(..) {
            report.messages += 1;
            f(record);
        }
    };
    let mut any_record = false;
    let mut past_data_end = false;
    loop {
        // mcap 0.26's reader subtracts a record's length from what is left of an uncompressed
        // chunk without checking it (`sans_io/linear_reader.rs:745`): a chunk whose inner record
        // claims more bytes than the chunk holds overflows. Found by the `mcap_replay` fuzz
        // target (fuzz/regressions/mcap_replay/). The crate is built with overflow checks in
        // every profile (root Cargo.toml), so that is a panic, caught here and reported as a
        // corrupt file, as any other bad chunk: the messages of the chunk are not delivered.
        let next = {
            let reader = &mut reader;
            // Moving the borrow in makes the closure `FnOnce`, so the event may borrow from it.
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
                let reader = reader;
                reader.next_event()
            }))
        };
        let next = match next {
            Ok(next) => next,
            Err(_) => {
                report.truncated = true;
                report.error = Some("corrupt chunk: a record overruns its chunk".to_owned());
                break;
            }
        };
        let event = match next {
            None => {
                deliver(&mut pending, &mut report);
                break;
            }
            Some(Ok(event)) => event,
            Some(Err(McapError::UnexpectedEof)) => {
                deliver(&mut pending, &mut report);
                report.truncated = true;
                break;
            }
            Some(Err(McapError::BadMagic)) if !any_record => {
                return Err(LogError::NotMcap(path.to_path_buf()));
            }
            Some(Err(e)) => {
                report.truncated = true;
                report.error = Some(e.to_string());
                break;
            }
        };
        let (opcode, data) = match event {
            LinearReadEvent::ReadRequest(need) => {
                let buf = reader.insert(need.clamp(READ_MIN, READ_MAX));
                let n = read_some(&mut file, buf).map_err(io_error(path))?;
                reader.notify_read(n);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        any_record = true;
        if past_data_end {
            // The summary repeats schemas and channels: nothing more to read.
            continue;
        }
        let problem = match opcode {
            op::CHANNEL => match mcap::parse_record(opcode, data) {
                Ok(Record::Channel(c)) => {
                    let ours = Channel::from_topic(&c.topic)
                        .filter(|_| c.message_encoding == MESSAGE_ENCODING);
                    channels.insert(c.id, ours);
                    None
                }
                Ok(_) => None,
                Err(e) => Some(e.to_string()),
            },
            op::MESSAGE => match mcap::parse_record(opcode, data) {
                Ok(Record::Message { header, data }) => match channels.get(&header.channel_id) {
                    Some(Some(channel)) => {
                        pending.push(ReplayRecord {
                            channel: *channel,
                            log_time_ns: header.log_time,
                            sequence: header.sequence,
                            data: data.into_owned(),
                        });
                        None
                    }
                    Some(None) => {
                        report.skipped += 1;
                        None
                    }
                    None => Some(format!("message on unknown channel {}", header.channel_id)),
                },
                Ok(_) => None,
                Err(e) => Some(e.to_string()),
            },
            op::SCHEMA => None,
            _ => {
                // Outside a chunk: the chunk before (if any) has checked.
                deliver(&mut pending, &mut report);
                past_data_end = opcode == op::DATA_END;
                None
            }
        };
        if let Some(problem) = problem {
            report.truncated = true;
            report.error = Some(problem);
            break;
        }
    }
    Ok(report)
}

/// Reads every log file of `dir` in order ([`log_files`], [`read_file`]).
pub fn read_dir(dir: &Path, mut f: impl FnMut(ReplayRecord)) -> Result<Vec<FileReport>, LogError> {
    log_files(dir)?
        .iter()
        .map(|path| read_file(path, &mut f))
        .collect()
}

/// `read`, retrying on `Interrupted`.
fn read_some(file: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    loop {
        match file.read(buf) {
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}

/// Foxglove `time` / `duration` of a ns count.
fn foxglove_time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A finite number (non-finite values would serialise as `null`).
fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

fn xyz(v: [f64; 3]) -> Value {
    json!({"x": finite(v[0]), "y": finite(v[1]), "z": finite(v[2])})
}

fn quaternion_xyzw(q: [f64; 4]) -> Value {
    json!({"x": finite(q[0]), "y": finite(q[1]), "z": finite(q[2]), "w": finite(q[3])})
}

/// Smallest drawn cube side (m), so that a point-like object stays visible.
pub const MIN_CUBE_SIDE: f64 = 0.05;

/// Colour of an unresolved object (or of a class outside [`cartomatic_proto::CLASSES`]).
pub const UNRESOLVED_COLOUR: [f64; 4] = [0.5, 0.5, 0.5, 0.5];

/// One colour per class of [`cartomatic_proto::CLASSES`], in that order (rgb, 0..1).
const CLASS_RGB: [[f64; 3]; 10] = [
    [0.690, 0.478, 0.631], // black_chair: purple (black would not show on a dark background)
    [0.612, 0.459, 0.373], // wheeled_chair: brown
    [0.929, 0.788, 0.282], // yellow_chair: yellow
    [0.960, 0.960, 0.940], // white_box: white
    [0.306, 0.475, 0.655], // blue_box: blue
    [0.949, 0.557, 0.169], // orange_cylinder: orange
    [0.349, 0.631, 0.310], // green_cylinder: green
    [0.463, 0.718, 0.698], // fan: teal
    [0.882, 0.341, 0.349], // red_ball: red
    [1.000, 0.616, 0.655], // plant: pink
];

/// Display colour (rgba, 0..1) of a class: a fixed, distinct colour for each of
/// [`cartomatic_proto::CLASSES`] with alpha 0.9; [`UNRESOLVED_COLOUR`] (grey, alpha 0.5) for
/// `None` or another class.
pub fn class_colour(class: Option<&str>) -> [f64; 4] {
    class
        .and_then(|c| cartomatic_proto::CLASSES.iter().position(|k| *k == c))
        .and_then(|i| CLASS_RGB.get(i))
        .map_or(UNRESOLVED_COLOUR, |[r, g, b]| [*r, *g, *b, 0.9])
}

/// The label drawn over an object: `"red_ball 0.97"`, or `"? 0.41"` while unresolved.
pub fn object_label(object: &FusedObject) -> String {
    let confidence = finite(object.confidence);
    match &object.class {
        Some(class) => format!("{class} {confidence:.2}"),
        None => format!("? {confidence:.2}"),
    }
}

fn status_name(status: ObjectStatus) -> &'static str {
    match status {
        ObjectStatus::Tentative => "tentative",
        ObjectStatus::Ambiguous => "ambiguous",
        ObjectStatus::Resolved => "resolved",
    }
}

/// A `foxglove.SceneUpdate` of the object map (frame `map`): one entity per object, with the
/// object's id, holding a cube at its position sized by its `size` (at least
/// [`MIN_CUBE_SIDE`] a side; axis-aligned, since a fused object has no orientation) in its
/// class colour (alpha 0.9 when resolved, 0.5 otherwise), a camera-facing label
/// ([`object_label`]) above it and its status, confidence, observations and robots as
/// metadata; and a deletion for each of `deleted_ids`.
pub fn scene_update(objects: &[FusedObject], deleted_ids: &[String], stamp_ns: u64) -> Value {
    serde_json::to_value(scene(objects.iter(), deleted_ids, stamp_ns)).unwrap_or_default()
}

/// [`scene_update`] serialised: what the core thread logs once a second for every object
/// changed, written straight from typed records (building `serde_json::Value` trees for a
/// thousand objects was 4 % of the server under load).
pub fn scene_update_json<'a>(
    objects: impl IntoIterator<Item = &'a FusedObject>,
    deleted_ids: &'a [String],
    stamp_ns: u64,
) -> Vec<u8> {
    serde_json::to_vec(&scene(objects, deleted_ids, stamp_ns)).unwrap_or_default()
}

/// The records of a `foxglove.SceneUpdate`, as [`Channel::Scene`]'s schema spells them.
mod scene_json {
    use serde::Serialize;

    #[derive(Serialize)]
    pub struct Time {
        pub sec: u64,
        pub nsec: u64,
    }

    impl Time {
        pub fn of(ns: u64) -> Self {
            Self {
                sec: ns / 1_000_000_000,
                nsec: ns % 1_000_000_000,
            }
        }
    }

    #[derive(Serialize)]
    pub struct Xyz {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }

    #[derive(Serialize)]
    pub struct Quat {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }

    #[derive(Serialize)]
    pub struct Rgba {
        pub r: f64,
        pub g: f64,
        pub b: f64,
        pub a: f64,
    }

    #[derive(Serialize)]
    pub struct PoseJ {
        pub position: Xyz,
        pub orientation: Quat,
    }

    #[derive(Serialize)]
    pub struct KeyValue<'a> {
        pub key: &'static str,
        pub value: std::borrow::Cow<'a, str>,
    }

    #[derive(Serialize)]
    pub struct Cube {
        pub pose: PoseJ,
        pub size: Xyz,
        pub color: Rgba,
    }

    #[derive(Serialize)]
    pub struct Text {
        pub pose: PoseJ,
        pub billboard: bool,
        pub font_size: f64,
        pub scale_invariant: bool,
        pub color: Rgba,
        pub text: String,
    }

    /// The primitive lists this map does not use (always empty).
    pub const NONE: [u8; 0] = [];

    #[derive(Serialize)]
    pub struct Entity<'a> {
        pub timestamp: Time,
        pub frame_id: &'static str,
        pub id: &'a str,
        pub lifetime: Time,
        pub frame_locked: bool,
        pub metadata: [KeyValue<'a>; 5],
        pub arrows: [u8; 0],
        pub cubes: [Cube; 1],
        pub spheres: [u8; 0],
        pub cylinders: [u8; 0],
        pub lines: [u8; 0],
        pub triangles: [u8; 0],
        pub texts: [Text; 1],
        pub models: [u8; 0],
    }

    #[derive(Serialize)]
    pub struct Deletion<'a> {
        pub timestamp: Time,
        #[serde(rename = "type")]
        pub kind: u8,
        pub id: &'a str,
    }

    #[derive(Serialize)]
    pub struct SceneUpdate<'a> {
        pub deletions: Vec<Deletion<'a>>,
        pub entities: Vec<Entity<'a>>,
    }
}

fn scene<'a>(
    objects: impl IntoIterator<Item = &'a FusedObject>,
    deleted_ids: &'a [String],
    stamp_ns: u64,
) -> scene_json::SceneUpdate<'a> {
    use scene_json::*;
    let xyz = |v: [f64; 3]| Xyz {
        x: finite(v[0]),
        y: finite(v[1]),
        z: finite(v[2]),
    };
    let identity = || Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
    let rgba = |c: [f64; 4]| Rgba {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    };
    let entities = objects
        .into_iter()
        .map(|o| {
            let size = o.size.map(|s| finite(s).max(MIN_CUBE_SIDE));
            let mut colour = class_colour(o.class.as_deref());
            colour[3] = if o.status == ObjectStatus::Resolved {
                0.9
            } else {
                0.5
            };
            let label_at = [
                o.position[0],
                o.position[1],
                finite(o.position[2]) + size[2] / 2.0 + 0.1,
            ];
            Entity {
                timestamp: Time::of(stamp_ns),
                frame_id: "map",
                id: &o.id,
                lifetime: Time::of(0),
                frame_locked: false,
                metadata: [
                    KeyValue {
                        key: "class",
                        value: o.class.as_deref().unwrap_or("").into(),
                    },
                    KeyValue {
                        key: "status",
                        value: status_name(o.status).into(),
                    },
                    KeyValue {
                        key: "confidence",
                        value: format!("{:.3}", finite(o.confidence)).into(),
                    },
                    KeyValue {
                        key: "observations",
                        value: o.observations.to_string().into(),
                    },
                    KeyValue {
                        key: "robots",
                        value: o.robots.join(",").into(),
                    },
                ],
                arrows: NONE,
                cubes: [Cube {
                    pose: PoseJ {
                        position: xyz(o.position),
                        orientation: identity(),
                    },
                    size: xyz(size),
                    color: rgba(colour),
                }],
                spheres: NONE,
                cylinders: NONE,
                lines: NONE,
                triangles: NONE,
                texts: [Text {
                    pose: PoseJ {
                        position: xyz(label_at),
                        orientation: identity(),
                    },
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: rgba([1.0, 1.0, 1.0, 1.0]),
                    text: object_label(o),
                }],
                models: NONE,
            }
        })
        .collect();
    let deletions = deleted_ids
        .iter()
        .map(|id| Deletion {
            timestamp: Time::of(stamp_ns),
            kind: 0,
            id,
        })
        .collect();
    SceneUpdate {
        deletions,
        entities,
    }
}

/// A `foxglove.FrameTransform` placing `<robot_id>/base_link` in `map` at `pose`.
pub fn frame_transform(robot_id: &str, pose: &Pose, stamp_ns: u64) -> Value {
    json!({
        "timestamp": foxglove_time(stamp_ns),
        "parent_frame_id": "map",
        "child_frame_id": format!("{robot_id}/base_link"),
        "translation": xyz(pose.position),
        "rotation": quaternion_xyzw(pose.orientation),
    })
}

/// Foxglove log level of a `tracing` level (1 debug, 2 info, 3 warning, 4 error).
pub fn log_level(level: tracing::Level) -> u8 {
    match level {
        tracing::Level::TRACE | tracing::Level::DEBUG => 1,
        tracing::Level::INFO => 2,
        tracing::Level::WARN => 3,
        tracing::Level::ERROR => 4,
    }
}

/// A `foxglove.Log` message. `level` is Foxglove's: 1 debug, 2 info, 3 warning, 4 error,
/// 5 fatal (anything else becomes 0, unknown); `name` is the emitter (e.g. `server`).
pub fn log_message(level: u8, name: &str, message: &str, stamp_ns: u64) -> Value {
    json!({
        "timestamp": foxglove_time(stamp_ns),
        "level": if level <= 5 { level } else { 0 },
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    })
}

/// The Foxglove well-known JSON schemas used here (`foxglove.SceneUpdate`,
/// `foxglove.FrameTransform`, `foxglove.Log`), after the `schemas/jsonschema` files of the
/// Foxglove SDK: the same titles, fields, types, enumerations and required lists (the optional
/// `message_id`/`lineage` fields of recent versions are left out).
mod foxglove {
    use serde_json::{Map, Value, json};

    fn number(description: &str) -> Value {
        json!({"type": "number", "description": description})
    }

    fn string(description: &str) -> Value {
        json!({"type": "string", "description": description})
    }

    fn boolean(description: &str) -> Value {
        json!({"type": "boolean", "description": description})
    }

    fn array(items: Value, description: &str) -> Value {
        json!({"type": "array", "items": items, "description": description})
    }

    /// An object type whose properties are all required.
    fn object(title: &str, description: &str, properties: Vec<(&str, Value)>) -> Value {
        let required: Vec<&str> = properties.iter().map(|(k, _)| *k).collect();
        let properties: Map<String, Value> = properties
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v))
            .collect();
        json!({
            "title": title,
            "description": description,
            "type": "object",
            "properties": properties,
            "required": required,
        })
    }

    fn enumeration(title: &str, description: &str, values: &[(&str, u8, &str)]) -> Value {
        let one_of: Vec<Value> = values
            .iter()
            .map(|(t, v, d)| json!({"title": t, "const": v, "description": d}))
            .collect();
        json!({"title": title, "description": description, "oneOf": one_of})
    }

    fn time(description: &str) -> Value {
        json!({
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
            },
            "description": description,
        })
    }

    fn duration(description: &str) -> Value {
        json!({
            "type": "object",
            "title": "duration",
            "properties": {
                "sec": {"type": "integer"},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
            },
            "description": description,
        })
    }

    fn vector3(description: &str) -> Value {
        object(
            "foxglove.Vector3",
            description,
            vec![
                ("x", number("x length")),
                ("y", number("y length")),
                ("z", number("z length")),
            ],
        )
    }

    fn point3(description: &str) -> Value {
        object(
            "foxglove.Point3",
            description,
            vec![
                ("x", number("x position")),
                ("y", number("y position")),
                ("z", number("z position")),
            ],
        )
    }

    fn quaternion(description: &str) -> Value {
        object(
            "foxglove.Quaternion",
            description,
            vec![
                ("x", number("x component")),
                ("y", number("y component")),
                ("z", number("z component")),
                ("w", number("w component")),
            ],
        )
    }

    fn pose(description: &str) -> Value {
        object(
            "foxglove.Pose",
            description,
            vec![
                ("position", vector3("Position in 3D space")),
                ("orientation", quaternion("Orientation in 3D space")),
            ],
        )
    }

    fn color(description: &str) -> Value {
        object(
            "foxglove.Color",
            description,
            vec![
                ("r", number("Red, 0 to 1")),
                ("g", number("Green, 0 to 1")),
                ("b", number("Blue, 0 to 1")),
                ("a", number("Alpha, 0 to 1")),
            ],
        )
    }

    fn indices() -> Value {
        array(
            json!({"type": "integer", "minimum": 0}),
            "Indices into `points` and `colors`; empty means 0, 1, ..., N-1",
        )
    }

    fn arrow() -> Value {
        object(
            "foxglove.ArrowPrimitive",
            "An arrow",
            vec![
                (
                    "pose",
                    pose("Tail position and direction (identity points along +x)"),
                ),
                ("shaft_length", number("Shaft length")),
                ("shaft_diameter", number("Shaft diameter")),
                ("head_length", number("Head length")),
                ("head_diameter", number("Head diameter")),
                ("color", color("Arrow colour")),
            ],
        )
    }

    fn cube() -> Value {
        object(
            "foxglove.CubePrimitive",
            "A cube or rectangular box",
            vec![
                ("pose", pose("Centre and orientation of the box")),
                ("size", vector3("Extent along each axis")),
                ("color", color("Box colour")),
            ],
        )
    }

    fn sphere() -> Value {
        object(
            "foxglove.SpherePrimitive",
            "A sphere or ellipsoid",
            vec![
                ("pose", pose("Centre and orientation of the sphere")),
                ("size", vector3("Diameter along each axis")),
                ("color", color("Sphere colour")),
            ],
        )
    }

    fn cylinder() -> Value {
        object(
            "foxglove.CylinderPrimitive",
            "A cylinder, elliptic cylinder or truncated cone",
            vec![
                (
                    "pose",
                    pose("Centre and orientation; the flat faces are perpendicular to z"),
                ),
                ("size", vector3("Size of the bounding box")),
                (
                    "bottom_scale",
                    number("0-1, bottom face diameter over the box's"),
                ),
                ("top_scale", number("0-1, top face diameter over the box's")),
                ("color", color("Cylinder colour")),
            ],
        )
    }

    fn line() -> Value {
        object(
            "foxglove.LinePrimitive",
            "Points joined by lines",
            vec![
                (
                    "type",
                    enumeration(
                        "foxglove.LineType",
                        "How the points are joined",
                        &[
                            ("LINE_STRIP", 0, "0-1, 1-2, ..., (n-1)-n"),
                            ("LINE_LOOP", 1, "0-1, 1-2, ..., (n-1)-n, n-0"),
                            ("LINE_LIST", 2, "0-1, 2-3, 4-5, ..."),
                        ],
                    ),
                ),
                ("pose", pose("Origin of the points in the frame")),
                ("thickness", number("Line thickness")),
                (
                    "scale_invariant",
                    boolean("Thickness in screen pixels (true) or in world units (false)"),
                ),
                ("points", array(point3("A point in 3D space"), "The points")),
                (
                    "color",
                    color("Colour of the whole line, unless `colors` is non-empty"),
                ),
                (
                    "colors",
                    array(color("An RGBA colour"), "Colour of each point (or empty)"),
                ),
                ("indices", indices()),
            ],
        )
    }

    fn triangles() -> Value {
        object(
            "foxglove.TriangleListPrimitive",
            "A set of triangles",
            vec![
                ("pose", pose("Origin of the vertices in the frame")),
                (
                    "points",
                    array(
                        point3("A point in 3D space"),
                        "Vertices, three per triangle",
                    ),
                ),
                (
                    "color",
                    color("Colour of the whole shape, unless `colors` is non-empty"),
                ),
                (
                    "colors",
                    array(color("An RGBA colour"), "Colour of each vertex (or empty)"),
                ),
                ("indices", indices()),
            ],
        )
    }

    fn text() -> Value {
        object(
            "foxglove.TextPrimitive",
            "A text label",
            vec![
                (
                    "pose",
                    pose("Centre of the text and its orientation (text in the xy-plane)"),
                ),
                (
                    "billboard",
                    boolean("Always face the camera (true) or follow `pose.orientation` (false)"),
                ),
                ("font_size", number("Height of one line of text")),
                (
                    "scale_invariant",
                    boolean("Font size in screen pixels (true) or in world units (false)"),
                ),
                ("color", color("Text colour")),
                ("text", string("The text")),
            ],
        )
    }

    fn model() -> Value {
        object(
            "foxglove.ModelPrimitive",
            "A 3D model from a URL or embedded data",
            vec![
                ("pose", pose("Origin of the model in the frame")),
                ("scale", vector3("Scale factor along each axis")),
                (
                    "color",
                    color("Colour of the whole model when `override_color` is set"),
                ),
                (
                    "override_color",
                    boolean("Use `color` instead of the model's materials"),
                ),
                ("url", string("URL of the model file (this or `data`)")),
                (
                    "media_type",
                    string("Media type of the model (needed with `data`)"),
                ),
                (
                    "data",
                    json!({
                        "type": "string",
                        "contentEncoding": "base64",
                        "description": "The embedded model (this or `url`)",
                    }),
                ),
            ],
        )
    }

    fn top_level(mut schema: Value) -> Value {
        if let Some(map) = schema.as_object_mut() {
            map.insert(
                "$comment".into(),
                json!("Foxglove well-known schema (after github.com/foxglove/foxglove-sdk)"),
            );
        }
        schema
    }

    /// `foxglove.SceneUpdate`.
    pub(super) fn scene_update() -> Value {
        let deletion = object(
            "foxglove.SceneEntityDeletion",
            "Removes entities shown before",
            vec![
                (
                    "timestamp",
                    time("Only matching entities older than this are removed"),
                ),
                (
                    "type",
                    enumeration(
                        "foxglove.SceneEntityDeletionType",
                        "What to remove",
                        &[
                            ("MATCHING_ID", 0, "The entity of this topic with `id`"),
                            ("ALL", 1, "Every entity of this topic"),
                        ],
                    ),
                ),
                ("id", string("Entity id, for MATCHING_ID")),
            ],
        );
        let key_value = object(
            "foxglove.KeyValuePair",
            "A key and its value",
            vec![("key", string("Key")), ("value", string("Value"))],
        );
        let entity = object(
            "foxglove.SceneEntity",
            "A visual element of a 3D scene, made of primitives sharing one frame",
            vec![
                ("timestamp", time("Time of the entity")),
                ("frame_id", string("Frame of reference")),
                (
                    "id",
                    string("Entity id; replaces an earlier entity of this topic with it"),
                ),
                (
                    "lifetime",
                    duration("Removed this long after `timestamp`; zero: never"),
                ),
                (
                    "frame_locked",
                    boolean("Follow `frame_id` as it moves (true) or stay put (false)"),
                ),
                (
                    "metadata",
                    array(key_value, "Extra key/value pairs (unique keys)"),
                ),
                ("arrows", array(arrow(), "Arrows")),
                ("cubes", array(cube(), "Cubes")),
                ("spheres", array(sphere(), "Spheres")),
                ("cylinders", array(cylinder(), "Cylinders")),
                ("lines", array(line(), "Lines")),
                ("triangles", array(triangles(), "Triangle lists")),
                ("texts", array(text(), "Texts")),
                ("models", array(model(), "Models")),
            ],
        );
        top_level(object(
            "foxglove.SceneUpdate",
            "Changes to the entities of a 3D scene",
            vec![
                ("deletions", array(deletion, "Entities to remove")),
                ("entities", array(entity, "Entities to add or replace")),
            ],
        ))
    }

    /// `foxglove.FrameTransform`.
    pub(super) fn frame_transform() -> Value {
        top_level(object(
            "foxglove.FrameTransform",
            "Pose of a child frame in its parent frame (translation applied first, then rotation)",
            vec![
                ("timestamp", time("Time of the transform")),
                ("parent_frame_id", string("Parent frame")),
                ("child_frame_id", string("Child frame")),
                (
                    "translation",
                    vector3("Position of the child frame's origin in the parent frame"),
                ),
                (
                    "rotation",
                    quaternion("Orientation of the child frame in the parent frame"),
                ),
            ],
        ))
    }

    /// `foxglove.Log`.
    pub(super) fn log() -> Value {
        let properties: Vec<(&str, Value)> = vec![
            ("timestamp", time("Time of the message")),
            (
                "level",
                enumeration(
                    "foxglove.LogLevel",
                    "Log level",
                    &[
                        ("UNKNOWN", 0, "Unknown"),
                        ("DEBUG", 1, "Debug"),
                        ("INFO", 2, "Info"),
                        ("WARNING", 3, "Warning"),
                        ("ERROR", 4, "Error"),
                        ("FATAL", 5, "Fatal"),
                    ],
                ),
            ),
            ("message", string("The message")),
            ("name", string("Process or node name")),
            ("file", string("Source file")),
            (
                "line",
                json!({"type": "integer", "minimum": 0, "description": "Line in the file"}),
            ),
        ];
        top_level(object("foxglove.Log", "A log message", properties))
    }
}
