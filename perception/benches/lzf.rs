//! LZF decoding of the real `binary_compressed` PCD payloads (the labelled mOSD Kinect scenes,
//! 640×480, about 6 MB decompressed each) by this crate's decoder and, in the same run, by the
//! `lzf` crate (a pure-Rust port of liblzf), the peer. Throughput is in decompressed bytes.
//! Target (issue #17): ≥ 1 GB/s.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::path::PathBuf;

/// The LZF payload of a `binary_compressed` PCD: after the `DATA binary_compressed` line, the
/// compressed and uncompressed sizes (u32 LE), then the stream.
fn payload(bytes: &[u8]) -> (Vec<u8>, usize) {
    let marker = b"DATA binary_compressed\n";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .expect("a binary_compressed PCD")
        + marker.len();
    let word = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
    let (compressed, raw) = (word(at), word(at + 4));
    (bytes[at + 8..at + 8 + compressed].to_vec(), raw)
}

fn files() -> Vec<(String, Vec<u8>, usize)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real/labeled_mosd");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "pcd"))
        .collect();
    files.sort();
    files
        .into_iter()
        .take(3)
        .map(|p| {
            let (stream, raw) = payload(&std::fs::read(&p).unwrap());
            (
                p.file_stem().unwrap().to_string_lossy().into_owned(),
                stream,
                raw,
            )
        })
        .collect()
}

fn decode(c: &mut Criterion) {
    for (name, stream, raw) in files() {
        // Both decoders agree before either is timed.
        let ours = cartomatic_perception::io::lzf::decompress(&stream, raw).unwrap();
        assert_eq!(ours, lzf::decompress(&stream, raw).unwrap());
        let mut group = c.benchmark_group(format!("lzf/{name}"));
        group.throughput(Throughput::Bytes(raw as u64));
        group.sample_size(30);
        group.bench_function("cartomatic", |b| {
            b.iter(|| {
                cartomatic_perception::io::lzf::decompress(std::hint::black_box(&stream), raw)
            })
        });
        // Streaming into the consumer as a PCD reader does: no whole output buffer.
        group.bench_function("cartomatic-streaming", |b| {
            b.iter(|| {
                let mut n = 0usize;
                cartomatic_perception::io::lzf::decompress_to(
                    std::hint::black_box(&stream),
                    raw,
                    |block| n += std::hint::black_box(block).len(),
                )
                .unwrap();
                n
            })
        });
        group.bench_function("lzf-crate", |b| {
            b.iter(|| lzf::decompress(std::hint::black_box(&stream), raw))
        });
        group.finish();
    }
}

criterion_group!(benches, decode);
criterion_main!(benches);
