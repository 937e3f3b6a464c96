//! Malformed PCD/PLY input must give a clear `Err` naming the problem, never a panic or a huge
//! allocation. Inputs are built here, from scratch or by damaging real files from the shared
//! data dir.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use cartomatic_perception::cloud::PointCloud;
use cartomatic_perception::io::{
    CloudIoError, CloudIoErrorKind as Kind, encode_pcd, parse_pcd, parse_ply, read_cloud,
};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real")
}

fn real(rel: &str) -> Vec<u8> {
    std::fs::read(data_dir().join(rel)).unwrap()
}

fn pcd(bytes: &[u8]) -> Result<PointCloud, CloudIoError> {
    parse_pcd(bytes, Path::new("bad.pcd"))
}

/// Parses, expecting an error whose message contains every one of `needles`.
fn pcd_err(bytes: &[u8], needles: &[&str]) -> CloudIoError {
    // Not `expect_err`: it would print the whole accepted cloud.
    let err = match pcd(bytes) {
        Ok(c) => panic!("malformed PCD was accepted ({} points)", c.len()),
        Err(e) => e,
    };
    let msg = err.to_string();
    eprintln!("{msg}"); // shown with --nocapture, to review the wording
    assert!(
        msg.starts_with("bad.pcd: "),
        "error does not name the file: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "message {msg:?} does not mention {n:?}");
    }
    err
}

/// Offset of the first byte after the `DATA ...\n` line.
fn data_offset(bytes: &[u8]) -> usize {
    let at = bytes.windows(5).position(|w| w == b"DATA ").unwrap();
    at + bytes[at..].iter().position(|&b| b == b'\n').unwrap() + 1
}

const XYZ_RGB: &str = "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n";

/// A small valid binary PCD with `n` points.
fn binary_pcd(n: usize) -> Vec<u8> {
    let mut v =
        format!("{XYZ_RGB}WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
            .into_bytes();
    for i in 0..n {
        for c in [i as f32, 1.0, 2.0] {
            v.extend_from_slice(&c.to_le_bytes());
        }
        v.extend_from_slice(&0x00ff_8000u32.to_le_bytes());
    }
    v
}

#[test]
fn empty_file() {
    let err = pcd_err(b"", &["empty"]);
    assert!(matches!(err.kind, Kind::Empty));
    let err = parse_ply(b"", Path::new("e.ply")).unwrap_err();
    assert!(matches!(err.kind, Kind::Empty), "{err}");
}

#[test]
fn truncated_binary_data() {
    let good = binary_pcd(10);
    assert_eq!(pcd(&good).unwrap().len(), 10);
    let cut = &good[..good.len() - 5];
    let err = pcd_err(
        cut,
        &[
            "truncated binary point data",
            "expected 160 bytes",
            "found only 155",
        ],
    );
    assert!(matches!(
        err.kind,
        Kind::Truncated {
            expected: 160,
            found: 155,
            ..
        }
    ));
    // A real uncompressed Kinect frame cut in half.
    let kiwi = real("format_samples/kiwi_inputCloud0_binary.pcd");
    let err = pcd_err(&kiwi[..kiwi.len() / 2], &["truncated", "1228800 bytes"]);
    assert!(matches!(err.kind, Kind::Truncated { .. }));
    // Cut right after the DATA line.
    pcd_err(&kiwi[..data_offset(&kiwi)], &["truncated", "found only 0"]);
}

#[test]
fn truncated_compressed_data() {
    let mosd = real("labeled_mosd/learn0.pcd");
    let d = data_offset(&mosd);
    let err = pcd_err(
        &mosd[..mosd.len() / 2],
        &["truncated binary_compressed payload"],
    );
    assert!(matches!(err.kind, Kind::Truncated { unit: "bytes", .. }));
    // Cut inside the two size words.
    let err = pcd_err(
        &mosd[..d + 5],
        &[
            "truncated binary_compressed size words",
            "expected 8",
            "found only 5",
        ],
    );
    assert!(matches!(err.kind, Kind::Truncated { .. }));
    // Missing the last byte of the payload. (PCL pads the file to a page boundary after the
    // payload, so cutting the file's last byte only removes padding.)
    let compressed = u32::from_le_bytes(mosd[d..d + 4].try_into().unwrap()) as usize;
    let end = d + 8 + compressed;
    assert!(end < mosd.len());
    assert_eq!(pcd(&mosd[..end]).unwrap().len(), 307_200);
    pcd_err(
        &mosd[..end - 1],
        &["truncated binary_compressed payload", "found only"],
    );
}

#[test]
fn width_times_height_differs_from_points() {
    let text = format!("{XYZ_RGB}WIDTH 640\nHEIGHT 480\nPOINTS 1000\nDATA binary\n");
    let err = pcd_err(
        text.as_bytes(),
        &["640 × 480 = 307200", "does not match POINTS 1000"],
    );
    assert!(matches!(
        err.kind,
        Kind::CountMismatch {
            width: 640,
            height: 480,
            product: 307_200,
            points: 1000
        }
    ));
}

#[test]
fn header_without_data_line() {
    let text = format!("{XYZ_RGB}WIDTH 1\nHEIGHT 1\nPOINTS 1\n");
    let err = pcd_err(text.as_bytes(), &["without a DATA line"]);
    assert!(matches!(err.kind, Kind::BadHeader { .. }));
    // A binary file whose DATA line was lost: the bytes after the header are not header text.
    let mut bin = binary_pcd(3);
    let at = bin.windows(5).position(|w| w == b"DATA ").unwrap();
    bin.drain(at..at + "DATA binary\n".len());
    let err = pcd_err(&bin, &["bad header"]);
    assert!(matches!(err.kind, Kind::BadHeader { .. }), "{err}");
}

#[test]
fn unknown_data_kind() {
    let text = format!("{XYZ_RGB}WIDTH 1\nHEIGHT 1\nDATA binary_lz4\n");
    let err = pcd_err(
        text.as_bytes(),
        &["unknown DATA kind `binary_lz4`", "line 8"],
    );
    assert!(matches!(err.kind, Kind::BadHeader { line: 8, .. }));
    pcd_err(
        format!("{XYZ_RGB}WIDTH 1\nDATA\n").as_bytes(),
        &["DATA line names no data kind"],
    );
}

#[test]
fn fields_size_type_count_mismatch() {
    let tail = "WIDTH 1\nHEIGHT 1\nDATA ascii\n0 0 0 0\n";
    pcd_err(
        format!("FIELDS x y z rgb\nSIZE 4 4 4\nTYPE F F F U\n{tail}").as_bytes(),
        &["line 2", "SIZE lists 3 values but FIELDS lists 4 fields"],
    );
    pcd_err(
        format!("FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U U\n{tail}").as_bytes(),
        &["line 3", "TYPE lists 5 values but FIELDS lists 4 fields"],
    );
    pcd_err(
        format!("FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1\n{tail}").as_bytes(),
        &["line 4", "COUNT lists 2 values but FIELDS lists 4 fields"],
    );
    pcd_err(
        format!("FIELDS x y z\nTYPE F F F\n{tail}").as_bytes(),
        &["no SIZE line"],
    );
    pcd_err(
        format!("FIELDS x y z\nSIZE 4 4 4\nTYPE F Q F\n{tail}").as_bytes(),
        &["TYPE `Q`"],
    );
    pcd_err(
        format!("FIELDS x y z\nSIZE 4 4 3\nTYPE F F I\n{tail}").as_bytes(),
        &["SIZE 3"],
    );
}

#[test]
fn missing_x_field() {
    let text = "FIELDS y z rgb\nSIZE 4 4 4\nTYPE F F U\nWIDTH 1\nDATA ascii\n1 2 3\n";
    let err = pcd_err(
        text.as_bytes(),
        &["required field `x` is missing", "y z rgb"],
    );
    assert!(matches!(&err.kind, Kind::MissingField { field, .. } if field == "x"));
}

/// learn0.pcd with its compressed block edited by `edit(block)`; `block` starts at the
/// `compressed_size` word.
fn damaged_mosd(edit: impl FnOnce(&mut [u8])) -> Vec<u8> {
    let mut bytes = real("labeled_mosd/learn0.pcd");
    let d = data_offset(&bytes);
    edit(&mut bytes[d..]);
    bytes
}

#[test]
fn corrupt_lzf_payload() {
    // The first token of a stream cannot be a back-reference: there is nothing to refer to.
    let bytes = damaged_mosd(|b| b[8] = 0xff);
    let err = pcd_err(&bytes, &["corrupt compressed data", "back-reference"]);
    assert!(matches!(err.kind, Kind::CorruptCompression(_)));

    // A run of 0xff bytes in the middle (back-references far beyond what the tokens allow,
    // or an output overflow) must be caught, never read out of bounds.
    let bytes = damaged_mosd(|b| b[8 + 500_000..8 + 500_064].fill(0xff));
    let err = pcd_err(&bytes, &["corrupt compressed data"]);
    assert!(matches!(err.kind, Kind::CorruptCompression(_)), "{err}");

    // Wrong uncompressed size (one byte more than the header implies).
    let bytes = damaged_mosd(|b| b[4..8].copy_from_slice(&(6_144_001u32).to_le_bytes()));
    pcd_err(
        &bytes,
        &[
            "declares 6144001 uncompressed bytes",
            "307200 points × 20 bytes",
            "6144000",
        ],
    );

    // Compressed size too small: the stream stops early and produces too little.
    let bytes = damaged_mosd(|b| {
        let c = u32::from_le_bytes(b[..4].try_into().unwrap());
        b[..4].copy_from_slice(&(c / 2).to_le_bytes());
    });
    pcd_err(&bytes, &["corrupt compressed data"]);

    // Compressed size larger than the file.
    let bytes = damaged_mosd(|b| b[..4].copy_from_slice(&u32::MAX.to_le_bytes()));
    pcd_err(
        &bytes,
        &["truncated binary_compressed payload", "4294967295"],
    );
}

#[test]
fn random_damage_never_panics() {
    // Deterministic pseudo-random byte flips and cuts of a real compressed file: any outcome
    // except a panic is acceptable, and an accepted file must still have the declared shape.
    let good = real("objects/milk_color.pcd");
    let d = data_offset(&good);
    let mut state = 0x9e37_79b9_u32;
    let mut next = || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        state as usize
    };
    let mut errors = 0;
    for round in 0..200 {
        let mut bytes = good.clone();
        if round % 4 == 3 {
            bytes.truncate(next() % bytes.len());
        } else {
            for _ in 0..1 + round % 5 {
                let i = d + next() % (bytes.len() - d);
                bytes[i] ^= 1 << (next() % 8);
            }
        }
        match pcd(&bytes) {
            Ok(c) => assert_eq!(c.len(), 13_704),
            Err(e) => {
                assert!(!e.to_string().is_empty());
                errors += 1;
            }
        }
    }
    assert!(
        errors > 50,
        "only {errors} of 200 damaged files were rejected"
    );
    // Damaged headers too.
    let header_end = d;
    for i in 0..header_end {
        let mut bytes = good.clone();
        bytes[i] = b'#';
        let _ = pcd(&bytes);
        bytes[i] = 0xff;
        let _ = pcd(&bytes);
    }
}

#[test]
fn huge_claimed_points_is_an_error_not_an_allocation() {
    // 10^12 points with a few bytes of data behind them, in each data kind.
    let n = 1_000_000_000_000u64;
    let hdr = |kind: &str| format!("{XYZ_RGB}WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA {kind}\n");
    let mut bin = hdr("binary").into_bytes();
    bin.extend_from_slice(&[0u8; 64]);
    let err = pcd_err(
        &bin,
        &[
            "truncated binary point data",
            "expected 16000000000000 bytes",
            "found only 64",
        ],
    );
    assert!(matches!(err.kind, Kind::Truncated { .. }));

    let ascii = format!("{}1 2 3 0\n4 5 6 0\n", hdr("ascii"));
    let err = pcd_err(
        ascii.as_bytes(),
        &[
            "truncated ascii point data",
            "expected 1000000000000 points",
            "found only 2",
        ],
    );
    assert!(matches!(err.kind, Kind::Truncated { .. }));

    let mut comp = hdr("binary_compressed").into_bytes();
    comp.extend_from_slice(&4u32.to_le_bytes());
    comp.extend_from_slice(&u32::MAX.to_le_bytes());
    comp.extend_from_slice(&[0x00, 0x00, 0x20, 0x00]);
    pcd_err(&comp, &["corrupt compressed data", "16000000000000"]);

    // A plausible-looking size that the compressed bytes cannot possibly expand to.
    let mut comp =
        format!("{XYZ_RGB}WIDTH 1000000\nHEIGHT 1\nDATA binary_compressed\n").into_bytes();
    comp.extend_from_slice(&4u32.to_le_bytes());
    comp.extend_from_slice(&16_000_000u32.to_le_bytes());
    comp.extend_from_slice(&[0x00, 0x00, 0x20, 0x00]);
    pcd_err(&comp, &["impossible"]);

    // Products that overflow usize.
    let big = format!("{XYZ_RGB}WIDTH 18446744073709551615\nHEIGHT 2\nDATA binary\n");
    pcd_err(big.as_bytes(), &["overflows"]);
    let big = format!("{XYZ_RGB}WIDTH 2305843009213693952\nHEIGHT 1\nDATA binary\n");
    pcd_err(big.as_bytes(), &["overflows"]);
    let big = "FIELDS x y z h\nSIZE 4 4 4 8\nTYPE F F F F\nCOUNT 1 1 1 4611686018427387904\nWIDTH 1\nDATA binary\n";
    pcd_err(big.as_bytes(), &["overflow"]);
    // A huge COUNT on a skipped field must not be expanded into a per-value table.
    let big = "FIELDS x y z h\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1000000000000\nWIDTH 1\n\
               DATA ascii\n1 2 3 4\n";
    pcd_err(
        big.as_bytes(),
        &["line 7", "has 4 values, expected 1000000000003"],
    );
    for kind in ["binary", "binary_compressed"] {
        pcd_err(big.replace("ascii", kind).as_bytes(), &["4000000000012"]);
    }
    let big = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 99999999999999999999999\nDATA binary\n";
    pcd_err(big.as_bytes(), &["WIDTH", "not a non-negative integer"]);
}

#[test]
fn ascii_too_few_values_or_non_numeric_token() {
    let hdr = format!("{XYZ_RGB}WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n");
    let err = pcd_err(
        format!("{hdr}1 2 3 0\n4 5 6\n").as_bytes(),
        &["line 11", "point 1", "has 3 values, expected 4"],
    );
    assert!(matches!(
        err.kind,
        Kind::WrongValueCount {
            line: 11,
            point: 1,
            expected: 4,
            found: 3
        }
    ));
    let err = pcd_err(
        format!("{hdr}1 2 3 0\n4 five 6 0\n").as_bytes(),
        &["field `y` of point 1", "`five`", "line 11"],
    );
    assert!(matches!(err.kind, Kind::BadValue { point: 1, .. }));
    let err = pcd_err(
        format!("{hdr}1 2 3 0\n4 5 6 0xff\n").as_bytes(),
        &["field `rgb`", "`0xff`"],
    );
    assert!(matches!(err.kind, Kind::BadValue { .. }));
    // Fewer lines than points.
    pcd_err(
        format!("{hdr}1 2 3 0\n").as_bytes(),
        &[
            "truncated ascii point data",
            "expected 2 points",
            "found only 1",
        ],
    );
}

#[test]
fn all_nan_cloud_loads() {
    let hdr = format!("{XYZ_RGB}WIDTH 2\nHEIGHT 2\nDATA ascii\n");
    let cloud =
        pcd(format!("{hdr}nan nan nan 0\nNaN NaN NaN 0\nnan 1 2 0\n-nan 0 0 0\n").as_bytes())
            .unwrap();
    assert_eq!((cloud.len(), cloud.width, cloud.height), (4, 2, 2));
    assert_eq!(cloud.finite_count(), 0);
    assert!(cloud.xyz.iter().flatten().all(|v| v.is_nan()));
    // Binary and binary_compressed variants via the encoder / a real file.
    let nan = PointCloud {
        width: 3,
        height: 1,
        xyz: vec![[f32::NAN; 3]; 3],
        rgb: vec![[0; 3]; 3],
        labels: None,
    };
    let back = pcd(&encode_pcd(&nan)).unwrap();
    assert_eq!((back.len(), back.finite_count()), (3, 0));
}

#[test]
fn zero_points_is_an_empty_cloud() {
    for kind in ["ascii", "binary", "binary_compressed"] {
        let text = format!("{XYZ_RGB}WIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA {kind}\n");
        let cloud = pcd(text.as_bytes()).unwrap_or_else(|e| panic!("{kind}: {e}"));
        assert!(cloud.is_empty(), "{kind}");
        assert_eq!(cloud.finite_count(), 0);
        // Also without the final newline.
        let cloud = pcd(text.trim_end().as_bytes()).unwrap_or_else(|e| panic!("{kind}: {e}"));
        assert!(cloud.is_empty());
    }
    let cloud = pcd(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 0\nDATA binary\n").unwrap();
    assert!(cloud.is_empty());
}

#[test]
fn unknown_extension_and_missing_file() {
    let err = read_cloud(Path::new("cloud.xyz")).unwrap_err();
    assert!(matches!(err.kind, Kind::Unsupported(_)), "{err}");
    let err = read_cloud(&data_dir().join("no_such_file.pcd")).unwrap_err();
    assert!(matches!(err.kind, Kind::Io(_)), "{err}");
    assert!(err.to_string().contains("no_such_file.pcd"), "{err}");
}

const PLY_BIN_HDR: &str = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n\
                           property float x\nproperty float y\nproperty float z\n\
                           property uchar red\nproperty uchar green\nproperty uchar blue\n\
                           element face 1\nproperty list uchar int vertex_indices\nend_header\n";

fn ply_err(bytes: &[u8], needles: &[&str]) -> CloudIoError {
    let err = match parse_ply(bytes, Path::new("bad.ply")) {
        Ok(c) => panic!("malformed PLY was accepted ({} points)", c.len()),
        Err(e) => e,
    };
    let msg = err.to_string();
    eprintln!("{msg}");
    assert!(msg.starts_with("bad.ply: "), "{msg}");
    for n in needles {
        assert!(msg.contains(n), "message {msg:?} does not mention {n:?}");
    }
    err
}

#[test]
fn ply_truncated_binary() {
    let mut data = PLY_BIN_HDR.as_bytes().to_vec();
    for i in 0..3u8 {
        for v in [1.0f32, 2.0, 3.0] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        data.extend_from_slice(&[i, i, i]);
    }
    assert_eq!(parse_ply(&data, Path::new("ok.ply")).unwrap().len(), 3);
    let err = ply_err(
        &data[..data.len() - 1],
        &[
            "truncated PLY binary vertex data",
            "expected 45 bytes",
            "found only 44",
        ],
    );
    assert!(matches!(err.kind, Kind::Truncated { .. }));
    // A huge vertex count is refused before allocating.
    let huge = PLY_BIN_HDR.replace("vertex 3", "vertex 1000000000000");
    let mut huge = huge.into_bytes();
    huge.extend_from_slice(&[0; 30]);
    ply_err(&huge, &["truncated", "15000000000000 bytes"]);
    // ascii variant: runs out of values.
    let ascii = PLY_BIN_HDR.replace("binary_little_endian", "ascii");
    ply_err(
        format!("{ascii}1 2 3 4 5 6\n1 2 3\n").as_bytes(),
        &[
            "truncated PLY ascii vertex data",
            "expected 3 vertices",
            "found only 1",
        ],
    );
}

#[test]
fn ply_bad_header() {
    ply_err(
        b"PLY?\nformat ascii 1.0\nend_header\n",
        &["line 1", "not a PLY file"],
    );
    ply_err(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n",
        &["end_header"],
    );
    ply_err(
        b"ply\nformat ascii 1.0\nelement vertex lots\nend_header\n",
        &["line 3", "element count `lots`"],
    );
    ply_err(
        b"ply\nformat ascii 1.0\nproperty float x\nend_header\n",
        &["property line before any element"],
    );
    ply_err(
        b"ply\nformat utf16 1.0\nend_header\n",
        &["unknown PLY format `utf16`"],
    );
    ply_err(b"ply\nelement vertex 0\nend_header\n", &["no format line"]);
    ply_err(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n", &["required field `z`", "x y"]);
    ply_err(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar half x\nend_header\n",
        &["unknown property type `half`"],
    );
    ply_err(
        b"ply\nformat ascii 1.0\nelement point 1\nproperty float x\nend_header\n1\n",
        &["`vertex (element)`", "point"],
    );
    let err = ply_err(
        b"ply\nformat binary_big_endian 1.0\nelement vertex 0\nend_header\n",
        &["binary_big_endian"],
    );
    assert!(matches!(err.kind, Kind::Unsupported(_)));
}
