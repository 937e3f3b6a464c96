//! `robot-agent inspect` of one real `binary_compressed` Kinect PCD (labelled mOSD scenes,
//! 640×480) as a whole process (start, read, LZF decode, pipeline, table, exit), beside the
//! in-process parts in the same run: the file read and decode (`load`) and the frame pipeline
//! (`pipeline`, floor removal, segmentation, features). Target (issue #17): the process within
//! 3× the pipeline.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use cartomatic_perception::io::read_cloud;
use cartomatic_perception::{FloorMode, Perception, PerceptionConfig};
use criterion::{Criterion, criterion_group, criterion_main};
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn inspect(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real/labeled_mosd");
    for name in ["learn0", "test0"] {
        let file = dir.join(format!("{name}.pcd"));
        let mut group = c.benchmark_group(format!("inspect/{name}"));
        group.sample_size(30);
        group.bench_function("process", |b| {
            b.iter(|| {
                let status = Command::new(env!("CARGO_BIN_EXE_robot-agent"))
                    .arg("inspect")
                    .arg(&file)
                    .stdout(Stdio::null())
                    .status()
                    .unwrap();
                assert!(status.success());
            })
        });
        group.bench_function("load", |b| b.iter(|| read_cloud(&file).unwrap()));
        let cloud = read_cloud(&file).unwrap();
        let mut perception = Perception::new(PerceptionConfig::default());
        group.bench_function("pipeline", |b| {
            b.iter(|| perception.process(std::hint::black_box(&cloud), &FloorMode::Auto))
        });
        group.finish();
    }
}

criterion_group!(benches, inspect);
criterion_main!(benches);
