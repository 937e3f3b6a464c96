//! Writing the log: [`LogWriter`] (chunked, rotated, flushed files) and the log folder's file
//! names ([`log_files`]).

use super::*;

/// The file being written: the MCAP writer over a counting, buffered file.
pub(super) struct OpenLog {
    writer: mcap::Writer<CountingFile>,
    path: PathBuf,
    /// Bytes handed to the file so far (shared with the [`CountingFile`] inside `writer`).
    bytes: Arc<AtomicU64>,
    /// MCAP channel id of each [`Channel`] once registered in this file.
    ids: [Option<u16>; CHANNELS],
    /// A second handle on the file, for `fsync` while the writer owns the first.
    sync: File,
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
pub(super) struct CountingFile {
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
    schemas: [Vec<u8>; CHANNELS],
    current: Option<OpenLog>,
    /// Path of the current (or, after an error, the last) file.
    path: PathBuf,
    /// Next sequence number of each channel (continues across files).
    sequences: [u32; CHANNELS],
    last_flush: Instant,
    /// Messages written since the last flush.
    dirty: bool,
    /// Bytes of the files already finished or abandoned.
    bytes_done: u64,
    messages: u64,
    messages_flushed: u64,
    retry_at: Option<Instant>,
    /// A file was abandoned after an error and what it held since its last flush is lost:
    /// [`LogWriter::flush`] fails until a flush on a new file succeeds.
    broken: bool,
    last_sync: Instant,
    /// The periodic `fsync` running on its own thread, with its file.
    background_sync: Option<(PathBuf, std::thread::JoinHandle<io::Result<()>>)>,
    /// Files deleted by the retention limit.
    pruned: u64,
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
        let mut schemas: [Vec<u8>; CHANNELS] = Default::default();
        for channel in Channel::ALL {
            schemas[channel.index()] = channel.schema_data()?;
        }
        std::fs::create_dir_all(&cfg.dir).map_err(io_error(&cfg.dir))?;
        let pruned = prune(&cfg.dir, cfg.max_dir_bytes, cfg.rotate_bytes, None);
        let current = open_log(cfg)?;
        Ok(Self {
            cfg: cfg.clone(),
            schemas,
            path: current.path.clone(),
            current: Some(current),
            sequences: [0; CHANNELS],
            last_flush: Instant::now(),
            dirty: false,
            bytes_done: 0,
            messages: 0,
            messages_flushed: 0,
            retry_at: None,
            broken: false,
            last_sync: Instant::now(),
            background_sync: None,
            pruned,
        })
    }

    /// Writes one message; `data` is already encoded (JSON, or protobuf for the Foxglove
    /// channels: the `foxglove` message's `prost::Message::encode_to_vec`) and is stored as given. Log and publish time
    /// are `log_time_ns`; the sequence number counts the channel's messages from 0 (across
    /// rotations). The channel and its schema are registered on first use in each file. When
    /// the file reaches [`LogConfig::rotate_bytes`] it is finished and a new one started; when
    /// [`LogConfig::flush_period`] has passed since the last flush, the writer flushes.
    pub fn write(
        &mut self,
        channel: Channel,
        log_time_ns: u64,
        data: &[u8],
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
                .write_to_known_channel(&header, data)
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
    /// crash of the process (a power loss only once [`LogWriter::sync`]ed). After a file was
    /// abandoned (a write error) this fails until a new file is open and flushed: what the
    /// abandoned file held since its last flush is lost, and a caller waiting for durability
    /// must hear it.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.last_flush = Instant::now();
        if self.current.is_none() && self.broken {
            self.reopen()?;
        }
        let Some(file) = self.current.as_mut() else {
            return Ok(());
        };
        if let Err(e) = file.writer.flush().map_err(mcap_error(&file.path)) {
            self.abandon();
            return Err(e);
        }
        self.dirty = false;
        self.messages_flushed = self.messages;
        if self.broken {
            self.broken = false;
            return Err(LogError::Unavailable);
        }
        Ok(())
    }

    /// [`LogWriter::flush`], then `fsync` the file: what was written survives a power loss.
    pub fn sync(&mut self) -> Result<(), LogError> {
        self.flush()?;
        self.last_sync = Instant::now();
        match &self.current {
            Some(file) => file.sync.sync_data().map_err(io_error(&file.path)),
            None => Ok(()),
        }
    }

    /// Once [`LogConfig::fsync_period`] has passed since the last `fsync`: flushes, and
    /// `fsync`s the file on a thread of its own, so that writing goes on meanwhile (an `fsync`
    /// of seconds of data stalled the log thread, and the core thread behind it, in the load
    /// benchmark). The outcome of that `fsync` is returned by the next call.
    pub fn maybe_sync(&mut self) -> Result<(), LogError> {
        if self.last_sync.elapsed() < self.cfg.fsync_period {
            return Ok(());
        }
        if let Some((path, handle)) = self.background_sync.take() {
            if !handle.is_finished() {
                // Still at it (a slow disk): let it finish first.
                self.background_sync = Some((path, handle));
                return Ok(());
            }
            match handle.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(io_error(&path)(e)),
                Err(_) => return Err(LogError::Unavailable),
            }
        }
        self.flush()?;
        self.last_sync = Instant::now();
        if let Some(file) = &self.current {
            let f = file.sync.try_clone().map_err(io_error(&file.path))?;
            let handle = std::thread::Builder::new()
                .name("cartomatic-fsync".into())
                .spawn(move || f.sync_data())
                .map_err(io_error(&file.path))?;
            self.background_sync = Some((file.path.clone(), handle));
        }
        Ok(())
    }

    /// Files deleted so far by [`LogConfig::max_dir_bytes`].
    pub fn files_pruned(&self) -> u64 {
        self.pruned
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
        self.pruned += prune(
            &self.cfg.dir,
            self.cfg.max_dir_bytes,
            self.cfg.rotate_bytes,
            self.current.as_ref().map(|f| f.path.as_path()),
        );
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
        self.broken = true;
        self.dirty = false;
        self.retry_at = Some(Instant::now() + RETRY_AFTER);
    }
}

/// Adds the schema and channel of `channel` to the file.
pub(super) fn register(
    file: &mut OpenLog,
    channel: Channel,
    schema: &[u8],
) -> Result<u16, LogError> {
    let schema_id = file
        .writer
        .add_schema(channel.schema_name(), channel.schema_encoding(), schema)
        .map_err(mcap_error(&file.path))?;
    let id = file
        .writer
        .add_channel(
            schema_id,
            channel.topic(),
            channel.message_encoding(),
            &BTreeMap::new(),
        )
        .map_err(mcap_error(&file.path))?;
    file.ids[channel.index()] = Some(id);
    Ok(id)
}

/// Creates the next log file in `cfg.dir` and starts an MCAP writer on it.
pub(super) fn open_log(cfg: &LogConfig) -> Result<OpenLog, LogError> {
    let (path, file) = create_next_file(&cfg.dir)?;
    let sync = file.try_clone().map_err(io_error(&path))?;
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
        ids: [None; CHANNELS],
        sync,
    })
}

/// The retention limit ([`LogConfig::max_dir_bytes`]; 0: none): deletes the oldest log files
/// of `dir` (name order), never `keep`, until they and a new file of `room` bytes fit.
/// Returns how many it deleted. Errors are logged, not returned: retention must not stop the
/// log.
pub(super) fn prune(dir: &Path, max_dir_bytes: u64, room: u64, keep: Option<&Path>) -> u64 {
    if max_dir_bytes == 0 {
        return 0;
    }
    let files = match log_files(dir) {
        Ok(f) => f,
        Err(e) => {
            tracing::warn!("log retention: {e}");
            return 0;
        }
    };
    let mut sized: Vec<(PathBuf, u64)> = files
        .into_iter()
        .map(|p| {
            let len = std::fs::metadata(&p).map_or(0, |m| m.len());
            (p, len)
        })
        .collect();
    let mut total: u64 = sized.iter().map(|(_, n)| n).sum();
    let budget = max_dir_bytes.saturating_sub(room.min(max_dir_bytes / 2));
    let mut deleted = 0;
    for (path, len) in sized.drain(..) {
        if total <= budget {
            break;
        }
        if keep == Some(path.as_path()) {
            continue;
        }
        match std::fs::remove_file(&path) {
            Ok(()) => {
                total = total.saturating_sub(len);
                deleted += 1;
                tracing::warn!(
                    "log retention: deleted {} ({len} bytes; [log].max_dir_bytes = {max_dir_bytes})",
                    path.display()
                );
            }
            Err(e) => tracing::warn!("log retention: deleting {}: {e}", path.display()),
        }
    }
    deleted
}

/// Picks the next file name (see [`LogWriter::create`]) and creates the file; never
/// overwrites one.
pub(super) fn create_next_file(dir: &Path) -> Result<(PathBuf, File), LogError> {
    let mut stamp = utc_stamp(cartomatic_zenoh::now_ns() / 1_000_000_000);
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
pub(super) fn parse_file_name(name: &str) -> Option<(&str, u64)> {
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
pub(super) fn utc_stamp(unix_secs: u64) -> String {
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
