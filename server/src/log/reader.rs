//! Reading the log back: any file, including one cut short by a crash ([`read_file`],
//! [`read_dir`]).

use super::*;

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
                        .filter(|ch| c.message_encoding == ch.message_encoding());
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
pub(super) fn read_some(file: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    loop {
        match file.read(buf) {
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}
