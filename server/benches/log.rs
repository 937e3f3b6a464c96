//! Write throughput of the MCAP log: one typical ~700-byte observation JSON per
//! `LogWriter::write`, zstd on (the default configuration, 1 MiB chunks, 1 s flushes, files
//! rotated at 256 MiB in a temp folder), and the same with one zstd worker thread (slower:
//! with 1 MiB chunks the writer mostly waits for the worker at each chunk's end).
//!
//! `cargo bench -p cartomatic-server --bench log`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use cartomatic_proto::{Candidate, Observation, Pose};
use cartomatic_server::log::{Channel, LogConfig, LogWriter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

/// A deterministic value in [0, 1) for (i, k).
fn noise(i: u64, k: u64) -> f64 {
    let mut x = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

/// Rounds to `d` decimals, as a float the agent computed would print after its own rounding
/// of sensor noise (keeps the JSON near the typical 700 bytes).
fn r(v: f64, d: i32) -> f64 {
    let s = 10f64.powi(d);
    (v * s).round() / s
}

fn observation_json(i: u64) -> Vec<u8> {
    let n = |k| noise(i, k);
    let o = Observation {
        robot_id: format!("r{}", i % 4),
        session: 1,
        frame_seq: 1000 + i / 3,
        object_index: (i % 3) as u32,
        stamp_ns: 1_765_560_000_123_456_789 + i * 33_000_000,
        robot_pose: Pose {
            position: [r(n(0) * 20.0, 4), r(n(1) * 20.0, 4), 0.0],
            orientation: [0.0, 0.0, r(n(2) - 0.5, 5), r(0.9 + n(3) * 0.1, 5)],
        },
        position: [r(n(4) * 20.0, 4), r(n(5) * 20.0, 4), r(n(6) * 0.5, 4)],
        position_covariance: [
            [r(0.004 + n(7) * 1e-3, 6), 0.0, 0.0],
            [0.0, r(0.004 + n(8) * 1e-3, 6), 0.0],
            [0.0, 0.0, r(0.001 + n(9) * 1e-3, 6)],
        ],
        size: [
            r(0.3 + n(10) * 0.3, 4),
            r(0.2 + n(11) * 0.2, 4),
            r(0.1 + n(12) * 0.2, 4),
        ],
        point_count: 500 + (n(13) * 5000.0) as u64,
        features: (0..12).map(|k| r(n(20 + k) - 0.3, 6)).collect(),
        candidates: vec![
            Candidate {
                class: "red_ball".into(),
                score: r(0.9 + n(40) * 0.1, 4),
                member: true,
            },
            Candidate {
                class: "orange_cylinder".into(),
                score: r(0.5 + n(41) * 0.2, 4),
                member: true,
            },
            Candidate {
                class: "fan".into(),
                score: r(n(42) * 0.1, 4),
                member: false,
            },
        ],
        classifier: "rbf-split-merge".into(),
        model_id: "sha256:4f2a9c0d51e7b3a8".into(),
    };
    serde_json::to_vec(&o).unwrap()
}

fn write_throughput(c: &mut Criterion) {
    let messages: Vec<Vec<u8>> = (0..4096).map(observation_json).collect();
    let mean = messages.iter().map(Vec::len).sum::<usize>() / messages.len();
    eprintln!("observation JSON: {mean} bytes on average");
    let mut group = c.benchmark_group("log");
    group.throughput(Throughput::Elements(1));
    for (name, zstd, zstd_threads) in [
        ("write_observation_zstd", true, 0),
        ("write_observation_zstd_1_worker", true, 1),
    ] {
        let dir = std::env::temp_dir().join(format!(
            "cartomatic-log-bench-{name}-{}",
            std::process::id()
        ));
        let cfg = LogConfig {
            dir: dir.clone(),
            zstd,
            zstd_threads,
            ..LogConfig::default()
        };
        let mut writer = LogWriter::create(&cfg).unwrap();
        let mut i = 0u64;
        group.bench_function(name, |b| {
            b.iter(|| {
                let json = &messages[(i % 4096) as usize];
                writer
                    .write(Channel::Observations, black_box(i), black_box(json))
                    .unwrap();
                i += 1;
            })
        });
        let (bytes, count) = (writer.bytes_written(), writer.messages_written());
        writer.finish().unwrap();
        eprintln!(
            "{name}: {count} messages, {:.1} MB on disk ({:.1} bytes/message)",
            bytes as f64 / 1e6,
            bytes as f64 / count.max(1) as f64
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
    group.finish();
}

criterion_group!(benches, write_throughput);
criterion_main!(benches);
