//! Reads every real point cloud listed in `shared/data/real/MANIFEST.tsv` and checks it against
//! the facts recorded there (shape, point count, number of finite points, bounding box, object
//! counts of the labeled mOSD scenes); plus PLY files written to a temp dir and read back.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use cartomatic_perception::cloud::{PointCloud, is_finite};
use cartomatic_perception::io::{encode_pcd, parse_pcd, read_cloud};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real")
}

/// One MANIFEST row as column name → value.
struct Row {
    cols: Vec<(String, String)>,
}

impl Row {
    fn get(&self, name: &str) -> &str {
        self.cols
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
            .unwrap_or_else(|| panic!("MANIFEST has no column `{name}`"))
    }

    fn usize(&self, name: &str) -> usize {
        self.get(name)
            .parse()
            .unwrap_or_else(|_| panic!("column {name} = {:?}", self.get(name)))
    }

    /// A `[a, b, c]` column.
    fn vec3(&self, name: &str) -> [f32; 3] {
        let v: Vec<f32> = self
            .get(name)
            .trim_matches(|c| c == '[' || c == ']')
            .split(',')
            .map(|t| t.trim().parse().unwrap())
            .collect();
        [v[0], v[1], v[2]]
    }
}

fn manifest() -> Vec<Row> {
    let path = data_dir().join("MANIFEST.tsv");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split('\t')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| Row {
            cols: header
                .iter()
                .cloned()
                .zip(l.split('\t').map(str::to_string))
                .collect(),
        })
        .collect()
}

/// Bounding box of the finite points.
fn bbox(c: &PointCloud) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in c.xyz.iter().filter(|p| is_finite(p)) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// NaN-aware equality of two clouds.
fn same(a: &PointCloud, b: &PointCloud) -> bool {
    let bits = |c: &PointCloud| -> Vec<[u32; 3]> {
        c.xyz
            .iter()
            .map(|p| p.map(|v| if v.is_nan() { u32::MAX } else { v.to_bits() }))
            .collect()
    };
    a.width == b.width
        && a.height == b.height
        && bits(a) == bits(b)
        && a.rgb == b.rgb
        && a.labels == b.labels
}

#[test]
fn every_manifest_file_matches_its_recorded_facts() {
    let rows = manifest();
    assert!(rows.len() >= 20, "MANIFEST lists only {} files", rows.len());
    for row in &rows {
        let rel = row.get("path");
        let path = data_dir().join(rel);
        let cloud = read_cloud(&path).unwrap_or_else(|e| panic!("{e}"));
        let n = row.usize("points_hdr");
        assert_eq!(cloud.len(), n, "{rel}: point count");
        assert_eq!(cloud.rgb.len(), n, "{rel}: colour count");
        assert_eq!(cloud.width, row.usize("width"), "{rel}: width");
        assert_eq!(cloud.height, row.usize("height"), "{rel}: height");
        assert_eq!(
            cloud.finite_count(),
            row.usize("finite"),
            "{rel}: finite points"
        );
        // Missing points are normalised: either all three coordinates are finite or none is.
        assert!(
            cloud
                .xyz
                .iter()
                .all(|p| is_finite(p) || p.iter().all(|v| v.is_nan())),
            "{rel}: partially-NaN point"
        );

        // Bounding box recorded to 3 decimals.
        let (lo, hi) = bbox(&cloud);
        let (want_lo, want_hi) = (row.vec3("xyz_min"), row.vec3("xyz_max"));
        for k in 0..3 {
            assert!(
                (lo[k] - want_lo[k]).abs() < 1.5e-3,
                "{rel}: min[{k}] {} vs {}",
                lo[k],
                want_lo[k]
            );
            assert!(
                (hi[k] - want_hi[k]).abs() < 1.5e-3,
                "{rel}: max[{k}] {} vs {}",
                hi[k],
                want_hi[k]
            );
        }

        // Colours are plausible: measured points are not all black and not all one colour.
        let colours: BTreeSet<[u8; 3]> = cloud
            .xyz
            .iter()
            .zip(&cloud.rgb)
            .filter(|(p, _)| is_finite(p))
            .map(|(_, c)| *c)
            .collect();
        assert!(
            colours.len() > 50,
            "{rel}: only {} distinct colours",
            colours.len()
        );

        if rel.starts_with("labeled_mosd/") {
            let labels = cloud
                .labels
                .as_ref()
                .unwrap_or_else(|| panic!("{rel}: no labels"));
            assert_eq!(labels.len(), n, "{rel}: label count");
            // mOSD: label 0 marks NaN points, 1..9 the table, 10·k.. the parts of object k.
            for (p, &l) in cloud.xyz.iter().zip(labels) {
                assert_eq!(!is_finite(p), l == 0, "{rel}: label {l} on point {p:?}");
            }
            let parts: BTreeSet<u32> = labels.iter().copied().filter(|&l| l >= 20).collect();
            let objects: BTreeSet<u32> = parts.iter().map(|l| l / 10).collect();
            assert_eq!(objects.len(), row.usize("n_objects"), "{rel}: objects");
            assert_eq!(parts.len(), row.usize("n_obj_parts"), "{rel}: object parts");
        } else {
            assert!(cloud.labels.is_none(), "{rel}: unexpected labels");
        }
    }
}

#[test]
fn known_colour_values() {
    // The apple file packs colours as floats printed in ascii (e.g. `4.5107335e-39`).
    let apple = read_cloud(&data_dir().join("objects/wrgbd_apple_1_1_1.pcd")).unwrap();
    // Parsed from the text as printed in the file (a subnormal literal would trip clippy).
    let bits = "4.5107335e-39".parse::<f32>().unwrap().to_bits();
    let want = [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8];
    assert_eq!(apple.rgb[0], want);
    // An apple is reddish on average.
    let mean =
        |k: usize| apple.rgb.iter().map(|c| f64::from(c[k])).sum::<f64>() / apple.len() as f64;
    assert!(mean(0) > mean(2), "r {} b {}", mean(0), mean(2));

    // office1 stores colour as TYPE F (float-packed), the mOSD scenes as TYPE U rgba.
    for rel in [
        "scenes/office1.pcd",
        "labeled_mosd/test0.pcd",
        "format_samples/colored_cloud_binary.pcd",
    ] {
        let c = read_cloud(&data_dir().join(rel)).unwrap();
        let nonblack = c.rgb.iter().filter(|c| **c != [0, 0, 0]).count();
        assert!(
            nonblack > c.len() / 2,
            "{rel}: {nonblack} of {} non-black",
            c.len()
        );
    }
}

#[test]
fn real_files_round_trip_through_encode_pcd() {
    for rel in [
        "labeled_mosd/learn0.pcd",
        "objects/wrgbd_apple_1_1_1.pcd",
        "format_samples/colored_cloud_binary.pcd",
        "scenes/office1.pcd",
    ] {
        let cloud = read_cloud(&data_dir().join(rel)).unwrap();
        let back = parse_pcd(&encode_pcd(&cloud), Path::new("roundtrip.pcd")).unwrap();
        assert!(same(&cloud, &back), "{rel}: round trip differs");
    }
}

#[test]
fn write_pcd_then_read_cloud() {
    let cloud = read_cloud(&data_dir().join("objects/milk_color.pcd")).unwrap();
    let path = temp_path("milk.PCD");
    cartomatic_perception::io::write_pcd(&path, &cloud).unwrap();
    let back = read_cloud(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert!(same(&cloud, &back));
}

/// Parse time of one 640×480 binary_compressed mOSD frame (run with `--release --nocapture`).
#[test]
fn mosd_parse_time() {
    let path = data_dir().join("labeled_mosd/learn0.pcd");
    let bytes = std::fs::read(&path).unwrap();
    let mut best = f64::INFINITY;
    for _ in 0..10 {
        let t = Instant::now();
        let cloud = parse_pcd(&bytes, &path).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
        assert_eq!(cloud.len(), 640 * 480);
    }
    eprintln!(
        "parse_pcd(learn0.pcd, {} bytes, binary_compressed 640x480): best of 10 = {:.2} ms",
        bytes.len(),
        best * 1e3
    );
}

/// A unique path in the system temp dir.
fn temp_path(name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    std::env::temp_dir().join(format!(
        "robot_agent_io_{}_{nanos}_{name}",
        std::process::id()
    ))
}

#[test]
fn ascii_ply_with_faces_reads_back() {
    let text = "ply\nformat ascii 1.0\ncomment written by io_real\nobj_info test\n\
                element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
                property float nx\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n\
                element face 2\nproperty list uchar int vertex_indices\nend_header\n\
                0 0 1 0.5 255 0 0\n1 0 1 0.5 0 255 0\n0 1 1 0.5 0 0 255\nnan nan nan 0 1 2 3\n\
                3 0 1 2\n3 1 2 3\n";
    let path = temp_path("mesh_ascii.ply");
    std::fs::write(&path, text).unwrap();
    let cloud = read_cloud(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!((cloud.width, cloud.height, cloud.len()), (4, 1, 4));
    assert_eq!(
        cloud.xyz[..3],
        [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]
    );
    assert_eq!(
        cloud.rgb,
        vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 2, 3]]
    );
    assert_eq!(cloud.finite_count(), 3);
    assert!(cloud.labels.is_none());
}

#[test]
fn binary_ply_with_faces_reads_back() {
    let mut data = b"ply\nformat binary_little_endian 1.0\ncomment binary test\n\
                     element vertex 3\nproperty double x\nproperty double y\nproperty double z\n\
                     property ushort quality\nproperty float red\nproperty float green\n\
                     property float blue\nelement face 1\nproperty list uchar int vertex_indices\n\
                     end_header\n"
        .to_vec();
    let verts = [
        ([0.5f64, -0.25, 2.0], [1.0f32, 0.5, 0.0]),
        ([1.0, 1.0, 1.0], [0.0, 0.0, 1.0]),
        ([f64::NAN, 0.0, 0.0], [0.2, 0.2, 0.2]),
    ];
    for (p, c) in verts {
        for v in p {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&7u16.to_le_bytes());
        for v in c {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    data.push(3);
    for i in 0..3i32 {
        data.extend_from_slice(&i.to_le_bytes());
    }
    let path = temp_path("mesh_binary.PLY");
    std::fs::write(&path, &data).unwrap();
    let cloud = read_cloud(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(cloud.len(), 3);
    assert_eq!(cloud.xyz[0], [0.5, -0.25, 2.0]);
    assert_eq!(cloud.xyz[1], [1.0, 1.0, 1.0]);
    assert!(cloud.xyz[2].iter().all(|v| v.is_nan()));
    assert_eq!(cloud.rgb[..2], [[255, 128, 0], [0, 0, 255]]);
    assert_eq!(cloud.rgb[2], [51, 51, 51]);
}
