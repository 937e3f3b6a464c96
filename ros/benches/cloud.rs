//! A 640×480 Kinect frame into the pipeline, from a ROS 2 `PointCloud2` (CDR decode and
//! conversion, PCL's 32-byte `PointXYZRGB` layout as drivers publish it) against the PCD path
//! (parse of the same frame's `binary_compressed` file, in memory), each with and without the
//! perception frame behind it: issue #17 asks the ROS path to stay within 1 ms of the PCD
//! path's per-frame figure, measured in one run.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use cartomatic_perception::io::{parse_pcd, read_pcd};
use cartomatic_perception::{FloorMode, Perception, PerceptionConfig};
use cartomatic_ros::msg::{Header, PointCloud2, PointField, Time, datatype};
use cartomatic_ros::{cdr, cloud};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::{Path, PathBuf};

const SCENE: &str = "scenes/grabber_frame_20121214T142255.814212.pcd";

/// The frame as a driver's PointCloud2: x, y, z, 4 bytes of padding, rgb, 12 more bytes.
fn driver_cloud(c: &cartomatic_perception::PointCloud) -> Vec<u8> {
    let mut data = vec![0u8; c.len() * 32];
    for (i, (p, rgb)) in c.xyz.iter().zip(&c.rgb).enumerate() {
        let d = &mut data[32 * i..32 * i + 32];
        for k in 0..3 {
            d[4 * k..4 * k + 4].copy_from_slice(&p[k].to_le_bytes());
        }
        let v = (u32::from(rgb[0]) << 16) | (u32::from(rgb[1]) << 8) | u32::from(rgb[2]);
        d[16..20].copy_from_slice(&v.to_le_bytes());
    }
    let f = |name: &str, offset| PointField {
        name: name.to_owned().into(),
        offset,
        datatype: datatype::FLOAT32,
        count: 1,
    };
    cdr::encode(&PointCloud2 {
        header: Header {
            stamp: Time::from_ns(1),
            frame_id: "camera_rgb_optical_frame".into(),
        },
        height: c.height as u32,
        width: c.width as u32,
        fields: vec![f("x", 0), f("y", 4), f("z", 8), f("rgb", 16)],
        is_bigendian: false,
        point_step: 32,
        row_step: 32 * c.width as u32,
        data: data.into(),
        is_dense: false,
    })
}

fn bench(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/real")
        .join(SCENE);
    let pcd = std::fs::read(&path).unwrap();
    let frame = read_pcd(&path).unwrap();
    let ros = driver_cloud(&frame);
    let name = Path::new("frame.pcd");
    let mut perception = Perception::new(PerceptionConfig::default());
    let mut g = c.benchmark_group("ros");
    g.sample_size(30);
    g.bench_function("decode/pcd", |b| {
        b.iter(|| parse_pcd(black_box(&pcd), name).unwrap())
    });
    g.bench_function("decode/pointcloud2", |b| {
        b.iter(|| {
            let m: PointCloud2<'_> = cdr::decode(black_box(&ros)).unwrap();
            cloud::to_point_cloud(&m).unwrap()
        })
    });
    g.bench_function("frame/pcd", |b| {
        b.iter(|| {
            let cloud = parse_pcd(black_box(&pcd), name).unwrap();
            perception.process(&cloud, &FloorMode::Auto).objects.len()
        })
    });
    g.bench_function("frame/pointcloud2", |b| {
        b.iter(|| {
            let m: PointCloud2<'_> = cdr::decode(black_box(&ros)).unwrap();
            let c = cloud::to_point_cloud(&m).unwrap();
            // Into the pipeline's type: the vectors move, as in the agent.
            let cloud = cartomatic_perception::PointCloud {
                width: c.width,
                height: c.height,
                xyz: c.xyz,
                rgb: c.rgb,
                labels: None,
            };
            perception.process(&cloud, &FloorMode::Auto).objects.len()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
