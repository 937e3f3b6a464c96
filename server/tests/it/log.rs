//! The MCAP log (`server/src/log.rs`) with real files: every channel round-trips, file names
//! sort in creation order, rotation splits a run into files that read back in order, a file cut
//! anywhere (a crash) reads as a prefix without error, a corrupt chunk gives none of its
//! messages, a writer killed with SIGKILL keeps everything it flushed, the schemas in the file
//! are the `proto` ones and the `foxglove` crate's, and every message of a server log passes
//! `tests/python/check_mcap.py` (the Python `mcap` reader, Foxglove's own protobuf classes).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_fusion::classes::ClassList;
use cartomatic_fusion::records::{AdminAction, AdminRecord, RejectedRecord};
use cartomatic_proto::{
    Candidate, ClassProbability, FusedObject, ObjectStatus, Observation, Pose, RobotStatus,
};
use cartomatic_server::log::{
    self, Channel, FileReport, LogConfig, LogError, LogWriter, ReplayRecord, log_files, read_file,
};
use prost::Message as _;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A fresh folder under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos();
        let dir = std::env::temp_dir().join(format!(
            "cartomatic-log-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn config(dir: &Path) -> LogConfig {
    LogConfig {
        dir: dir.to_path_buf(),
        ..LogConfig::default()
    }
}

/// A deterministic value in [0, 1) for (i, k).
fn noise(i: u64, k: u64) -> f64 {
    let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

fn observation(i: u64) -> Observation {
    let n = |k| noise(i, k);
    Observation {
        robot_id: format!("r{}", i % 4),
        session: 1,
        frame_seq: i / 3,
        object_index: (i % 3) as u32,
        stamp_ns: 1_765_560_000_000_000_000 + i * 33_000_000,
        robot_pose: Pose {
            position: [n(0) * 20.0, n(1) * 20.0, 0.0],
            orientation: [0.0, 0.0, n(2) - 0.5, 0.9],
        },
        position: [n(3) * 20.0, n(4) * 20.0, n(5) * 0.5],
        position_covariance: [[0.004, 0.0, 0.0], [0.0, 0.004, 0.0], [0.0, 0.0, 0.001]],
        size: [0.2 + n(6) * 0.4, 0.2 + n(7) * 0.3, 0.1 + n(8) * 0.3],
        point_count: 500 + (n(9) * 5000.0) as u64,
        features: (0..12).map(|k| n(10 + k) - 0.3).collect(),
        candidates: vec![
            Candidate {
                class: "red_ball".into(),
                score: 0.9 + n(30) * 0.1,
                member: true,
            },
            Candidate {
                class: "orange_cylinder".into(),
                score: 0.5 + n(31) * 0.2,
                member: true,
            },
            Candidate {
                class: "fan".into(),
                score: n(32) * 0.1,
                member: false,
            },
        ],
        classifier: "rbf-split-merge".into(),
        model_id: "sha256:4f2a9c0d".into(),
    }
}

fn observation_json(i: u64) -> Vec<u8> {
    serde_json::to_vec(&observation(i)).unwrap()
}

fn fused_object(i: u64, class: Option<&str>, status: ObjectStatus) -> FusedObject {
    FusedObject {
        id: format!("obj-{i}"),
        class: class.map(str::to_owned),
        confidence: 0.41 + noise(i, 1) * 0.5,
        status,
        candidates: vec![ClassProbability {
            class: class.unwrap_or("fan").into(),
            probability: 0.41,
        }],
        position: [noise(i, 2) * 10.0, noise(i, 3) * 10.0, 0.2],
        position_covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]],
        size: [0.4, 0.3, 0.01],
        observations: 3 + i,
        robots: vec!["r1".into(), "r2".into()],
        first_seen_ns: 1_000 + i,
        last_seen_ns: 2_000 + i,
    }
}

/// A valid JSON message of `channel` (the real record types).
fn sample(channel: Channel, i: u64) -> Vec<u8> {
    let stamp = 1_765_560_000_000_000_000 + i;
    let pose = Pose {
        position: [1.0 + i as f64, 2.0, 0.0],
        orientation: [0.0, 0.0, 0.38, 0.92],
    };
    let value = match channel {
        Channel::Observations => serde_json::to_value(observation(i)).unwrap(),
        Channel::Rejected => serde_json::to_value(RejectedRecord {
            key: "cartomatic/v1/robots/r1/observations".into(),
            reason: "invalid_json".into(),
            detail: format!("expected value at line 1 column {i}"),
            received_ns: stamp,
            payload_bytes: 3,
            payload: "{x}".into(),
        })
        .unwrap(),
        Channel::Objects => {
            serde_json::to_value(fused_object(i, Some("fan"), ObjectStatus::Resolved)).unwrap()
        }
        Channel::RobotStatus => serde_json::to_value(RobotStatus {
            robot_id: "r1".into(),
            stamp_ns: stamp,
            pose: Some(pose.clone()),
            frames_processed: 10 * i,
            frames_dropped: 0,
            observations_published: 20 * i,
            observations_evicted: 0,
            frame_rate_hz: 9.5,
            processing_ms_p50: 40.0,
            processing_ms_p99: 80.0,
            errors: BTreeMap::from([("bad_frame".to_owned(), i)]),
            model_id: "sha256:00".into(),
            version: "0.1.0".into(),
        })
        .unwrap(),
        Channel::Admin => serde_json::to_value(AdminRecord {
            stamp_ns: stamp,
            actor: "token 127.0.0.1:5555".into(),
            action: AdminAction::SetClass {
                object_id: format!("obj-{i}"),
                class: "plant".into(),
            },
        })
        .unwrap(),
        Channel::Scene => {
            return log::scene_update(
                &[
                    fused_object(i, Some("red_ball"), ObjectStatus::Resolved),
                    fused_object(i + 1, None, ObjectStatus::Ambiguous),
                ],
                &[format!("obj-{}", i + 100)],
                stamp,
                &ClassList::thesis(),
            )
            .encode_to_vec();
        }
        Channel::Tf => return log::frame_transform("r1", &pose, stamp).encode_to_vec(),
        Channel::Log => {
            return log::log_message(2, "server", &format!("message {i}"), stamp).encode_to_vec();
        }
        Channel::WallMap => serde_json::to_value(cartomatic_fusion::records::WallMapRecord {
            stamp_ns: stamp,
            frame_id: "map".into(),
            origin: [-1.0, 2.5],
            yaw: 0.0,
            resolution: 0.05,
            width: 3,
            height: 2,
            data: vec![0, 100, 255, 0, 50, i as u8],
        })
        .unwrap(),
    };
    serde_json::to_vec(&value).unwrap()
}

fn read_all(path: &Path) -> (Vec<ReplayRecord>, FileReport) {
    let mut records = Vec::new();
    let report = read_file(path, |r| records.push(r)).unwrap();
    (records, report)
}

#[test]
fn channels_topics_and_schema_names() {
    let topics: Vec<&str> = Channel::ALL.iter().map(|c| c.topic()).collect();
    assert_eq!(
        topics,
        [
            "/observations",
            "/rejected",
            "/objects",
            "/robots/status",
            "/admin",
            "/scene",
            "/tf",
            "/log",
            "/wall_map"
        ]
    );
    for c in Channel::ALL {
        assert_eq!(Channel::from_topic(c.topic()), Some(c));
    }
    assert_eq!(Channel::from_topic("/frames"), None);
    assert_eq!(
        Channel::Observations.schema_name(),
        "cartomatic.Observation"
    );
    assert_eq!(Channel::Admin.schema_name(), "cartomatic.AdminRecord");
    assert_eq!(Channel::Scene.schema_name(), "foxglove.SceneUpdate");
}

#[test]
fn the_writer_is_send() {
    fn send<T: Send>() {}
    send::<LogWriter>();
}

#[test]
fn config_defaults_and_keys() {
    let d = LogConfig::default();
    assert_eq!(d.dir, PathBuf::from("logs"));
    assert_eq!(d.rotate_bytes, 256 * 1024 * 1024);
    assert_eq!(d.flush_period, Duration::from_secs(1));
    assert_eq!(d.chunk_size, 1024 * 1024);
    assert!(d.zstd);
    let c: LogConfig =
        serde_json::from_str(r#"{"dir": "/var/log/carto", "flush_period_ms": 250, "zstd": false}"#)
            .unwrap();
    assert_eq!(c.dir, PathBuf::from("/var/log/carto"));
    assert_eq!(c.flush_period, Duration::from_millis(250));
    assert!(!c.zstd);
    assert_eq!(c.rotate_bytes, d.rotate_bytes);
    assert!(serde_json::from_str::<LogConfig>(r#"{"flush_period": 1}"#).is_err());
    assert!(serde_json::from_str::<LogConfig>(r#"{"rotate": 1}"#).is_err());
    let back: LogConfig = serde_json::from_value(serde_json::to_value(&c).unwrap()).unwrap();
    assert_eq!(back, c);

    let tmp = TempDir::new("config");
    let huge = LogConfig {
        chunk_size: 1 << 40,
        ..config(tmp.path())
    };
    assert!(matches!(LogWriter::create(&huge), Err(LogError::Config(_))));
}

#[test]
fn every_channel_round_trips() {
    let tmp = TempDir::new("round-trip");
    let dir = tmp.path().join("nested/logs");
    let mut w = LogWriter::create(&config(&dir)).unwrap();
    let mut expected = Vec::new();
    for round in 0..3u32 {
        for (k, channel) in Channel::ALL.into_iter().enumerate() {
            let t = 1_000_000_000 * u64::from(round) + k as u64;
            let data = sample(channel, u64::from(round));
            w.write(channel, t, &data).unwrap();
            expected.push(ReplayRecord {
                channel,
                log_time_ns: t,
                sequence: round,
                data,
            });
        }
    }
    assert_eq!(w.messages_written(), 27);
    let path = w.path().to_path_buf();
    w.finish().unwrap();
    assert_eq!(log_files(&dir).unwrap(), vec![path.clone()]);
    let (records, report) = read_all(&path);
    assert_eq!(records, expected);
    assert_eq!(
        report,
        FileReport {
            path,
            messages: 27,
            skipped: 0,
            truncated: false,
            error: None
        }
    );
    // read_dir gives the same.
    let mut again = Vec::new();
    let reports = log::read_dir(&dir, |r| again.push(r)).unwrap();
    assert_eq!(reports.len(), 1);
    assert_eq!(again, expected);
}

#[test]
fn file_names_sort_in_creation_order() {
    let tmp = TempDir::new("names");
    assert!(log_files(&tmp.path().join("missing")).unwrap().is_empty());
    let mut created = Vec::new();
    for i in 0..5 {
        let mut w = LogWriter::create(&config(tmp.path())).unwrap();
        w.write(Channel::Log, i, &sample(Channel::Log, i)).unwrap();
        created.push(w.path().to_path_buf());
        w.finish().unwrap();
    }
    assert_eq!(log_files(tmp.path()).unwrap(), created);
    for (i, path) in created.iter().enumerate() {
        let name = path.file_name().unwrap().to_str().unwrap();
        // cartomatic-yyyymmddThhmmss-NNNNNN.mcap
        assert_eq!(
            name.len(),
            "cartomatic-20250101T000000-000001.mcap".len(),
            "{name}"
        );
        assert!(name.starts_with("cartomatic-20"), "{name}");
        assert_eq!(&name[19..20], "T", "{name}");
        assert!(name.ends_with(&format!("-{:06}.mcap", i + 1)), "{name}");
    }
    // A file from the future (clock set back since) still sorts before the next one.
    let future = tmp.path().join("cartomatic-29991231T235959-000041.mcap");
    std::fs::write(&future, b"").unwrap();
    // Other files are ignored by the naming, and only *.mcap files are listed.
    std::fs::write(tmp.path().join("notes.txt"), b"x").unwrap();
    let w = LogWriter::create(&config(tmp.path())).unwrap();
    let next = w.path().to_path_buf();
    w.finish().unwrap();
    assert_eq!(
        next.file_name().unwrap(),
        "cartomatic-29991231T235959-000042.mcap"
    );
    let files = log_files(tmp.path()).unwrap();
    assert_eq!(files.len(), 7);
    assert_eq!(files[..5], created[..]);
    assert_eq!(files[5..], [future.clone(), next]);
    // The empty file reads as a file cut short with nothing in it.
    let (records, report) = read_all(&future);
    assert!(records.is_empty());
    assert!(report.truncated && report.error.is_none(), "{report:?}");
}

#[test]
fn rotation_splits_the_log_and_it_reads_back_in_order() {
    for zstd in [true, false] {
        let tmp = TempDir::new("rotate");
        let cfg = LogConfig {
            rotate_bytes: 64 * 1024,
            chunk_size: 16 * 1024,
            zstd,
            ..config(tmp.path())
        };
        let mut w = LogWriter::create(&cfg).unwrap();
        let n = if zstd { 4000 } else { 1000 };
        for i in 0..n {
            w.write(Channel::Observations, i, &observation_json(i))
                .unwrap();
            if i % 7 == 0 {
                w.write(Channel::Tf, i, &sample(Channel::Tf, i)).unwrap();
            }
        }
        let written = w.bytes_written();
        w.finish().unwrap();
        let files = log_files(tmp.path()).unwrap();
        assert!(files.len() >= 3, "zstd {zstd}: {} files", files.len());
        let sizes: Vec<u64> = files
            .iter()
            .map(|f| std::fs::metadata(f).unwrap().len())
            .collect();
        for size in &sizes[..sizes.len() - 1] {
            assert!(
                *size >= cfg.rotate_bytes && *size < cfg.rotate_bytes + 4 * cfg.chunk_size,
                "zstd {zstd}: sizes {sizes:?}"
            );
        }
        assert!(written > 0 && written <= sizes.iter().sum::<u64>());

        let mut obs = Vec::new();
        let mut tf = Vec::new();
        for file in &files {
            let report = read_file(file, |r| match r.channel {
                Channel::Observations => obs.push(r),
                Channel::Tf => tf.push(r),
                other => panic!("{other:?}"),
            })
            .unwrap();
            assert!(!report.truncated && report.error.is_none(), "{report:?}");
        }
        assert_eq!(obs.len() as u64, n);
        for (i, r) in obs.iter().enumerate() {
            assert_eq!(r.sequence as usize, i);
            assert_eq!(r.log_time_ns, i as u64);
            assert_eq!(r.data, observation_json(i as u64));
        }
        let tf_times: Vec<u64> = tf.iter().map(|r| r.log_time_ns).collect();
        let expected: Vec<u64> = (0..n).filter(|i| i % 7 == 0).collect();
        assert_eq!(tf_times, expected);
        assert!(tf.iter().enumerate().all(|(i, r)| r.sequence as usize == i));
    }
}

/// `(offset, opcode, total length)` of each top-level record (test-side MCAP walk).
fn top_level_records(bytes: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut records = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bytes.len() {
        let op = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        records.push((pos, op, 9 + len));
        pos += 9 + len;
        if op == 0x02 {
            break;
        }
    }
    records
}

const CHUNK: u8 = 0x06;

/// Writes `n` observations (and a log line every 50) into a finished file; returns its bytes
/// and the records a full read gives.
fn sample_file(dir: &Path, zstd: bool, n: u64) -> (Vec<u8>, Vec<ReplayRecord>) {
    let cfg = LogConfig {
        chunk_size: 32 * 1024,
        zstd,
        ..config(dir)
    };
    let mut w = LogWriter::create(&cfg).unwrap();
    for i in 0..n {
        w.write(Channel::Observations, i, &observation_json(i))
            .unwrap();
        if i % 50 == 0 {
            w.write(Channel::Log, i, &sample(Channel::Log, i)).unwrap();
        }
    }
    let path = w.path().to_path_buf();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let (records, report) = read_all(&path);
    assert!(!report.truncated && report.error.is_none(), "{report:?}");
    assert_eq!(report.messages, n + n.div_ceil(50));
    std::fs::remove_file(&path).unwrap();
    (bytes, records)
}

#[test]
fn a_file_cut_anywhere_reads_as_a_prefix() {
    for zstd in [true, false] {
        let tmp = TempDir::new("cut");
        let (bytes, full) = sample_file(tmp.path(), zstd, 1500);
        let records = top_level_records(&bytes);
        let chunks: Vec<(usize, usize)> = records
            .iter()
            .filter(|r| r.1 == CHUNK)
            .map(|r| (r.0, r.2))
            .collect();
        assert!(chunks.len() >= 5, "{} chunks", chunks.len());
        let data_end = records.iter().find(|r| r.1 == 0x0F).unwrap().0;

        let len = bytes.len();
        let mut cuts: Vec<usize> = (0..15).map(|k| len * k * 7 / 100).collect();
        cuts.extend([1, 7, 8, 9, 20, data_end, data_end + 5, len - 9, len - 1]);
        for &(start, size) in &chunks {
            cuts.extend([
                start,
                start + 1,
                start + 9,
                start + 40,
                start + size / 2,
                start + size - 1,
            ]);
            cuts.push(start + size); // right after the chunk (its message index is missing)
        }
        cuts.sort_unstable();
        cuts.dedup();
        let mut by_cut = Vec::new();
        for &cut in &cuts {
            let path = tmp.path().join(format!("cut-{cut}.mcap"));
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let (got, report) = read_all(&path);
            assert!(report.truncated, "zstd {zstd}, cut {cut}: {report:?}");
            assert_eq!(report.error, None, "zstd {zstd}, cut {cut}");
            assert_eq!(report.messages as usize, got.len());
            assert_eq!(
                got[..],
                full[..got.len()],
                "zstd {zstd}, cut {cut}: not a prefix"
            );
            by_cut.push((cut, got.len()));
            std::fs::remove_file(&path).unwrap();
        }
        // Longer prefixes never give fewer messages; everything is there once the data
        // section is complete.
        assert!(by_cut.windows(2).all(|w| w[0].1 <= w[1].1), "{by_cut:?}");
        let at = |cut: usize| by_cut.iter().find(|(c, _)| *c == cut).unwrap().1;
        assert_eq!(at(data_end), full.len());
        assert_eq!(at(0), 0);
        // Every complete chunk is read: cutting right after chunk k gives its messages.
        assert!(at(chunks[1].0 + chunks[1].1) > at(chunks[1].0));
        if !zstd {
            // An uncompressed partial chunk is read up to the cut.
            let (start, size) = chunks[2];
            assert!(at(start + size / 2) > at(start), "{by_cut:?}");
            assert!(at(start + size / 2) < at(start + size), "{by_cut:?}");
        }
    }
}

#[test]
fn a_corrupt_chunk_gives_none_of_its_messages() {
    for zstd in [true, false] {
        let tmp = TempDir::new("corrupt");
        let (bytes, full) = sample_file(tmp.path(), zstd, 1500);
        let chunks: Vec<(usize, usize)> = top_level_records(&bytes)
            .iter()
            .filter(|r| r.1 == CHUNK)
            .map(|r| (r.0, r.2))
            .collect();
        for k in [0, 2, chunks.len() - 1] {
            let (start, size) = chunks[k];
            let mut broken = bytes.clone();
            broken[start + size / 2] ^= 0x55;
            let path = tmp.path().join(format!("corrupt-{k}.mcap"));
            std::fs::write(&path, &broken).unwrap();
            let (got, report) = read_all(&path);
            assert!(report.truncated, "zstd {zstd}, chunk {k}: {report:?}");
            assert!(report.error.is_some(), "zstd {zstd}, chunk {k}: {report:?}");
            assert!(got.len() < full.len());
            assert_eq!(got[..], full[..got.len()], "zstd {zstd}, chunk {k}");
            // Chunk k's messages are all missing: the prefix ends where chunk k starts.
            let path_cut = tmp.path().join(format!("cut-{k}.mcap"));
            std::fs::write(&path_cut, &bytes[..start]).unwrap();
            let (before, _) = read_all(&path_cut);
            assert_eq!(got.len(), before.len(), "zstd {zstd}, chunk {k}");
        }
    }
}

#[test]
fn not_an_mcap_file_is_an_error() {
    let tmp = TempDir::new("not-mcap");
    let path = tmp.path().join("x.mcap");
    std::fs::write(&path, b"this is not an MCAP file at all").unwrap();
    assert!(matches!(
        read_file(&path, |_| {}),
        Err(LogError::NotMcap(_))
    ));
    assert!(matches!(
        read_file(&tmp.path().join("missing.mcap"), |_| {}),
        Err(LogError::Io { .. })
    ));
}

#[test]
fn a_crash_after_flush_keeps_every_flushed_message() {
    let tmp = TempDir::new("crash");
    let cfg = LogConfig {
        flush_period: Duration::from_secs(3600),
        ..config(tmp.path())
    };
    // Simulated crash: the writer vanishes without any destructor (as with SIGKILL).
    let mut w = LogWriter::create(&cfg).unwrap();
    for i in 0..500 {
        w.write(Channel::Observations, i, &observation_json(i))
            .unwrap();
    }
    w.flush().unwrap();
    assert_eq!(w.messages_flushed(), 500);
    for i in 500..800 {
        w.write(Channel::Observations, i, &observation_json(i))
            .unwrap();
    }
    let path = w.path().to_path_buf();
    std::mem::forget(w);
    let (records, report) = read_all(&path);
    assert!(report.truncated && report.error.is_none(), "{report:?}");
    assert_eq!(records.len(), 500);
    for (i, r) in records.iter().enumerate() {
        assert_eq!(r.data, observation_json(i as u64));
    }

    // Dropped without finish() (a panic, say): the MCAP writer still finishes the file.
    let mut w = LogWriter::create(&cfg).unwrap();
    for i in 0..300 {
        w.write(Channel::Observations, i, &observation_json(i))
            .unwrap();
    }
    w.flush().unwrap();
    for i in 300..400 {
        w.write(Channel::Observations, i, &observation_json(i))
            .unwrap();
    }
    let path = w.path().to_path_buf();
    drop(w);
    let (records, report) = read_all(&path);
    assert!(!report.truncated, "{report:?}");
    assert_eq!(records.len(), 400);

    // maybe_flush flushes once the period has passed, and only then.
    let cfg = LogConfig {
        flush_period: Duration::from_millis(100),
        ..config(tmp.path())
    };
    let mut w = LogWriter::create(&cfg).unwrap();
    for i in 0..10 {
        w.write(Channel::Log, i, &sample(Channel::Log, i)).unwrap();
    }
    w.maybe_flush().unwrap();
    let t = Instant::now();
    std::thread::sleep(Duration::from_millis(150));
    w.maybe_flush().unwrap();
    assert!(t.elapsed() >= Duration::from_millis(100));
    assert_eq!(w.messages_flushed(), 10);
    let path = w.path().to_path_buf();
    std::mem::forget(w);
    assert_eq!(read_all(&path).0.len(), 10);
}

const CHILD_ENV: &str = "CARTOMATIC_LOG_SIGKILL_CHILD_DIR";

/// The child of `sigkill_loses_at_most_the_unflushed_tail`: writes observations as fast as it
/// can with a 20 ms flush period, printing `flushed N` after each flush, until killed. Does
/// nothing in a normal test run.
#[test]
fn sigkill_child() {
    let Some(dir) = std::env::var_os(CHILD_ENV) else {
        return;
    };
    let cfg = LogConfig {
        flush_period: Duration::from_millis(20),
        ..config(Path::new(&dir))
    };
    let mut w = LogWriter::create(&cfg).unwrap();
    println!("file {}", w.path().display());
    let start = Instant::now();
    let mut flushed = 0;
    let mut i = 0;
    while start.elapsed() < Duration::from_secs(60) {
        w.write(Channel::Observations, i, &observation_json(i))
            .unwrap();
        i += 1;
        if w.messages_flushed() != flushed {
            flushed = w.messages_flushed();
            println!("flushed {flushed}");
        }
    }
}

#[test]
fn sigkill_loses_at_most_the_unflushed_tail() {
    let tmp = TempDir::new("sigkill");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "log::sigkill_child",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, tmp.path())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut flushed = 0u64;
    let deadline = Instant::now() + Duration::from_secs(60);
    while flushed < 20_000 {
        assert!(Instant::now() < deadline, "the child is too slow");
        let line = lines.next().expect("the child stopped").unwrap();
        if let Some(n) = line.strip_prefix("flushed ") {
            flushed = n.parse().unwrap();
        }
    }
    child.kill().unwrap(); // SIGKILL
    eprintln!("killed after {flushed} flushed");
    child.wait().unwrap();
    let files = log_files(tmp.path()).unwrap();
    assert_eq!(files.len(), 1);
    let (records, report) = read_all(&files[0]);
    eprintln!("{} messages read back", records.len());
    assert!(report.truncated && report.error.is_none(), "{report:?}");
    assert!(
        records.len() as u64 >= flushed,
        "{} read, {flushed} flushed",
        records.len()
    );
    for (i, r) in records.iter().enumerate() {
        assert_eq!((r.sequence as usize, r.log_time_ns), (i, i as u64));
    }
    for i in [0, records.len() / 2, records.len() - 1] {
        assert_eq!(records[i].data, observation_json(i as u64));
    }
}

/// The JSON Schema named `name` in a `schemas()` list.
fn named(schemas: Vec<(&'static str, serde_json::Value)>, name: &str) -> serde_json::Value {
    schemas.into_iter().find(|(n, _)| *n == name).unwrap().1
}

#[test]
fn the_file_holds_the_proto_schemas_and_messages_match_them() {
    let tmp = TempDir::new("schemas");
    let mut w = LogWriter::create(&config(tmp.path())).unwrap();
    for i in 0..2 {
        for channel in Channel::ALL {
            w.write(channel, i, &sample(channel, i)).unwrap();
        }
    }
    let path = w.path().to_path_buf();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();

    let expected = |c: Channel| match c {
        Channel::Observations => named(cartomatic_proto::schemas(), "observation"),
        Channel::Objects => named(cartomatic_proto::schemas(), "fused_object"),
        Channel::RobotStatus => named(cartomatic_proto::schemas(), "robot_status"),
        Channel::Rejected => named(cartomatic_fusion::records::schemas(), "rejected"),
        Channel::Admin => named(cartomatic_fusion::records::schemas(), "admin"),
        Channel::WallMap => named(cartomatic_fusion::records::schemas(), "wall_map"),
        other => panic!("{other:?} is not a JSON channel"),
    };
    let mut seen = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = Channel::from_topic(&message.channel.topic).unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        assert_eq!(schema.name, channel.schema_name());
        *seen.entry(channel).or_insert(0) += 1;
        if channel.is_foxglove() {
            // The foxglove crate's own descriptor and encoding (Foxglove's Python package
            // checks them in `python_checks_every_message_of_a_server_log`).
            assert_eq!(message.channel.message_encoding, "protobuf");
            assert_eq!(schema.encoding, "protobuf");
            assert_eq!(schema.data.as_ref(), channel.schema_data().unwrap());
            let ok = match channel {
                Channel::Scene => foxglove::messages::SceneUpdate::decode(&*message.data).is_ok(),
                Channel::Tf => foxglove::messages::FrameTransform::decode(&*message.data).is_ok(),
                _ => foxglove::messages::Log::decode(&*message.data).is_ok(),
            };
            assert!(ok, "{channel:?}");
            continue;
        }
        assert_eq!(message.channel.message_encoding, "json");
        assert_eq!(schema.encoding, "jsonschema");
        let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(schema, expected(channel), "{channel:?}");
        let instance: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        let validator = jsonschema::validator_for(&schema).unwrap();
        let errors: Vec<String> = validator
            .iter_errors(&instance)
            .map(|e| e.to_string())
            .collect();
        assert!(errors.is_empty(), "{channel:?}: {errors:?}");
    }
    assert_eq!(seen.len(), Channel::ALL.len());
    assert!(seen.values().all(|n| *n == 2));
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    assert_eq!((stats.message_count, stats.channel_count), (18, 9));
    // The summary repeats every schema.
    assert_eq!(summary.schemas.len(), Channel::ALL.len());
}

#[test]
fn foxglove_builders() {
    let resolved = FusedObject {
        confidence: 0.97,
        size: [0.01, 0.3, 0.2],
        ..fused_object(1, Some("red_ball"), ObjectStatus::Resolved)
    };
    let ambiguous = FusedObject {
        confidence: 0.41,
        ..fused_object(2, None, ObjectStatus::Ambiguous)
    };
    let scene = log::scene_update(
        &[resolved.clone(), ambiguous.clone()],
        &["obj-9".to_owned()],
        1_700_000_000_250_000_000,
        &ClassList::thesis(),
    );
    assert_eq!(scene.entities.len(), 2);
    let e = &scene.entities[0];
    assert_eq!(e.id, "obj-1");
    assert_eq!(e.frame_id, "map");
    let t = e.timestamp.unwrap();
    assert_eq!((t.sec(), t.nsec()), (1_700_000_000, 250_000_000));
    let cube = &e.cubes[0];
    let size = cube.size.unwrap();
    assert_eq!(size.x, 0.05); // at least 5 cm a side
    assert_eq!(size.y, 0.3);
    let at = cube.pose.unwrap();
    assert_eq!(at.position.unwrap().x, resolved.position[0]);
    assert_eq!(at.orientation.unwrap().w, 1.0);
    let colour = log::class_colour(Some("red_ball"), &ClassList::thesis());
    assert_eq!(cube.color.unwrap().r, colour[0]);
    assert_eq!(cube.color.unwrap().a, 0.9);
    assert_eq!(e.texts[0].text, "red_ball 0.97");
    assert!(e.texts[0].billboard);
    assert!(e.texts[0].pose.unwrap().position.unwrap().z > resolved.position[2]);
    let meta: Vec<(&str, &str)> = e
        .metadata
        .iter()
        .map(|kv| (kv.key.as_str(), kv.value.as_str()))
        .collect();
    assert_eq!(meta[0], ("class", "red_ball"));
    assert_eq!(meta[1], ("status", "resolved"));
    let a = &scene.entities[1];
    assert_eq!(a.texts[0].text, "? 0.41");
    assert_eq!(a.cubes[0].color.unwrap().a, 0.5);
    assert_eq!(a.cubes[0].color.unwrap().r, log::UNRESOLVED_COLOUR[0]);
    assert_eq!(scene.deletions.len(), 1);
    assert_eq!(scene.deletions[0].id, "obj-9");
    assert_eq!(scene.deletions[0].r#type, 0);
    // Encoded and decoded again by the crate's own protobuf.
    let back = foxglove::messages::SceneUpdate::decode(&*scene.encode_to_vec()).unwrap();
    assert_eq!(back, scene);

    // Ten distinct class colours, grey for none or an unknown class.
    let colours: Vec<[f64; 4]> = cartomatic_proto::THESIS_CLASSES
        .iter()
        .map(|c| log::class_colour(Some(c), &ClassList::thesis()))
        .collect();
    for (i, a) in colours.iter().enumerate() {
        assert!(a.iter().all(|v| (0.0..=1.0).contains(v)));
        assert_eq!(a[3], 0.9);
        for b in &colours[i + 1..] {
            let d: f64 = (0..3).map(|k| (a[k] - b[k]).abs()).sum();
            assert!(d > 0.15, "{a:?} vs {b:?}");
        }
        let d: f64 = (0..3)
            .map(|k| (a[k] - log::UNRESOLVED_COLOUR[k]).abs())
            .sum();
        assert!(d > 0.15, "{a:?} vs grey");
    }
    assert_eq!(
        log::class_colour(None, &ClassList::thesis()),
        log::UNRESOLVED_COLOUR
    );
    assert_eq!(
        log::class_colour(Some("sofa"), &ClassList::thesis()),
        log::UNRESOLVED_COLOUR
    );

    let pose = Pose {
        position: [1.0, 2.0, 0.0],
        orientation: [0.0, 0.0, 0.38, 0.92],
    };
    let tf = log::frame_transform("r3", &pose, 5);
    assert_eq!(tf.parent_frame_id, "map");
    assert_eq!(tf.child_frame_id, "r3/base_link");
    let t = tf.translation.unwrap();
    assert_eq!((t.x, t.y, t.z), (1.0, 2.0, 0.0));
    let q = tf.rotation.unwrap();
    assert_eq!((q.x, q.y, q.z, q.w), (0.0, 0.0, 0.38, 0.92));

    let m = log::log_message(4, "server", "disk full", 1_500_000_000);
    assert_eq!(m.level, 4);
    assert_eq!(m.name, "server");
    assert_eq!(m.message, "disk full");
    let t = m.timestamp.unwrap();
    assert_eq!((t.sec(), t.nsec()), (1, 500_000_000));
    assert_eq!(log::log_message(9, "server", "?", 0).level, 0);
    assert_eq!(log::log_level(tracing::Level::WARN), 3);
}

#[test]
fn python_checks_every_message_of_a_server_log() {
    let tmp = TempDir::new("python");
    let mut w = LogWriter::create(&config(tmp.path())).unwrap();
    let mut counts = BTreeMap::new();
    for i in 0..40u64 {
        let channel = Channel::ALL[i as usize % Channel::ALL.len()];
        let repeats = if channel == Channel::Observations {
            3
        } else {
            1
        };
        for r in 0..repeats {
            w.write(channel, i * 10 + r, &sample(channel, i)).unwrap();
            *counts.entry(channel.topic()).or_insert(0u64) += 1;
        }
    }
    let path = w.path().to_path_buf();
    w.finish().unwrap();
    let doc = check_mcap(&path);
    assert_eq!(doc["error_count"], 0, "{doc}");
    let topics: BTreeMap<String, u64> = serde_json::from_value(doc["messages"].clone()).unwrap();
    let expected: BTreeMap<String, u64> =
        counts.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect();
    assert_eq!(topics, expected);
    let channels = doc["channels"].as_array().unwrap();
    assert_eq!(channels.len(), Channel::ALL.len());
    for c in channels {
        let channel = Channel::from_topic(c["topic"].as_str().unwrap()).unwrap();
        assert_eq!(c["schema"], channel.schema_name());
        assert_eq!(c["schema_encoding"], channel.schema_encoding());
        assert_eq!(c["message_encoding"], channel.message_encoding());
    }
    // Every message checked, the Foxglove ones by Foxglove's own classes.
    let checked: u64 = doc["checked"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(checked, counts.values().sum::<u64>());
    assert_eq!(doc["checked"]["foxglove.SceneUpdate"], counts["/scene"]);
    assert_eq!(
        doc["stats"]["/tf"]["children"],
        serde_json::json!(["map>r1/base_link"])
    );
}

/// `tests/python/check_mcap.py` on `path`: every message checked by a schema nobody here
/// wrote (Foxglove's own Python classes, `foxglove-schemas-protobuf`, for the Foxglove channels).
pub fn check_mcap(path: &Path) -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/python/check_mcap.py");
    let out = Command::new(crate::common::python())
        .arg(script)
        .arg(path)
        .output()
        .unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "check_mcap.py: {e}\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    eprintln!("check_mcap.py: {doc}");
    assert_eq!(out.status.success(), doc["error_count"] == 0, "{doc}");
    doc
}

/// The checker can fail: a `foxglove.SceneUpdate` channel carrying `Log` messages, and one
/// whose stored schema is not Foxglove's, are both caught.
#[test]
fn the_foxglove_check_catches_a_wrong_message_and_a_wrong_schema() {
    let tmp = TempDir::new("foxglove-negative");
    let path = tmp.path().join("wrong.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let scene = w
        .add_schema(
            "foxglove.SceneUpdate",
            "protobuf",
            &Channel::Scene.schema_data().unwrap(),
        )
        .unwrap();
    let ch = w
        .add_channel(scene, "/scene", "protobuf", &BTreeMap::new())
        .unwrap();
    // A Log where a SceneUpdate belongs: field 1 (timestamp) is not a SceneEntityDeletion
    // list, field 3 (message) is unknown to SceneUpdate.
    let wrong = log::log_message(2, "server", "not a scene", 7).encode_to_vec();
    let header = |sequence| mcap::records::MessageHeader {
        channel_id: ch,
        sequence,
        log_time: 7,
        publish_time: 7,
    };
    w.write_to_known_channel(&header(0), &wrong).unwrap();
    // A FrameTransform's descriptor stored under Foxglove's `Log` name.
    let fake = w
        .add_schema(
            "foxglove.Log",
            "protobuf",
            &Channel::Tf.schema_data().unwrap(),
        )
        .unwrap();
    let ch2 = w
        .add_channel(fake, "/log", "protobuf", &BTreeMap::new())
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch2,
            ..header(0)
        },
        &wrong,
    )
    .unwrap();
    w.finish().unwrap();
    drop(w);
    let doc = check_mcap(&path);
    let errors: Vec<&str> = doc["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap())
        .collect();
    assert!(
        errors.iter().any(|e| e.starts_with("/scene #0")),
        "{errors:?}"
    );
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("foxglove.Log: not in the schema's FileDescriptorSet")),
        "{errors:?}"
    );
}
