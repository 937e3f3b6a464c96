//! Point-cloud file I/O: PCD (PCL's native format, as written by Kinect grabbers) and PLY.
//!
//! Every reader takes untrusted bytes: header counts are checked against the amount of data
//! actually present before anything is allocated, every offset is bounds-checked, and all
//! problems come back as a [`CloudIoError`] naming the file and saying what is wrong, never as a
//! panic. Missing points (any non-finite coordinate) are normalised to all-NaN coordinates, the
//! convention of [`PointCloud`].
//!
//! - [`read_cloud`] picks the reader from the file extension.
//! - [`read_pcd`] / [`parse_pcd`] read PCD `ascii`, `binary` and `binary_compressed` (LZF) data.
//! - [`write_pcd`] / [`encode_pcd`] write `binary` PCD that PCL and [`parse_pcd`] read back.
//! - [`read_ply`] / [`parse_ply`] read the vertices of `ascii` and `binary_little_endian` PLY.

pub mod lzf;
pub mod pcd;
pub mod ply;

use std::path::{Path, PathBuf};

use crate::cloud::PointCloud;

pub use pcd::{encode_pcd, parse_pcd, read_pcd, write_pcd};
pub use ply::{parse_ply, read_ply};

/// A failure to read or write a point-cloud file: which file, and what went wrong.
#[derive(Debug, thiserror::Error)]
#[error("{}: {}", .path.display(), .kind)]
pub struct CloudIoError {
    /// The file being read or written (for in-memory parsing, the name the caller gave).
    pub path: PathBuf,
    /// What went wrong.
    pub kind: CloudIoErrorKind,
}

impl CloudIoErrorKind {
    /// A [`CloudIoErrorKind::MissingField`] for `field`, listing the names the file declares.
    pub(crate) fn missing_field<'a>(
        field: &str,
        available: impl IntoIterator<Item = &'a str>,
    ) -> Self {
        Self::MissingField {
            field: field.to_string(),
            available: available.into_iter().collect::<Vec<_>>().join(" "),
        }
    }
}

impl CloudIoError {
    /// An error about `path`.
    pub fn new(path: &Path, kind: CloudIoErrorKind) -> Self {
        Self {
            path: path.to_path_buf(),
            kind,
        }
    }
}

/// The ways reading or writing a point-cloud file can fail.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CloudIoErrorKind {
    /// The operating system could not read or write the file.
    #[error("I/O error: {0}")]
    Io(std::io::Error),
    /// The file has no bytes at all.
    #[error("file is empty")]
    Empty,
    /// A header line is malformed, missing or inconsistent with the others.
    #[error("bad header at line {line}: {reason}")]
    BadHeader {
        /// 1-based line number in the file.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A field the reader needs (`x`, `y`, `z`, or the PLY `vertex` element) is absent.
    #[error("required field `{field}` is missing (the file has: {available})")]
    MissingField {
        /// The name of the missing field.
        field: String,
        /// The fields the file does declare, space-separated.
        available: String,
    },
    /// The PCD header's `WIDTH × HEIGHT` disagrees with its `POINTS`.
    #[error("WIDTH × HEIGHT = {width} × {height} = {product} does not match POINTS {points}")]
    CountMismatch {
        /// Declared `WIDTH`.
        width: usize,
        /// Declared `HEIGHT`.
        height: usize,
        /// `WIDTH × HEIGHT`.
        product: usize,
        /// Declared `POINTS`.
        points: usize,
    },
    /// The data section ends before the header's point count is reached.
    #[error("truncated {what}: expected {expected} {unit}, found only {found}")]
    Truncated {
        /// Which part of the file is short.
        what: &'static str,
        /// What `expected` and `found` count (`bytes`, `points`, `vertices`).
        unit: &'static str,
        /// How many the header implies.
        expected: usize,
        /// How many are present.
        found: usize,
    },
    /// An ascii data line has the wrong number of values for the declared fields.
    #[error("ascii data line {line} (point {point}) has {found} values, expected {expected}")]
    WrongValueCount {
        /// 1-based line number in the file.
        line: usize,
        /// 0-based index of the point on that line.
        point: usize,
        /// Values the header's fields and counts call for.
        expected: usize,
        /// Values present on the line.
        found: usize,
    },
    /// A binary_compressed block fails to decompress or has inconsistent sizes.
    #[error("corrupt compressed data: {0}")]
    CorruptCompression(String),
    /// The file is valid but uses a feature this reader does not implement.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// One value of one point could not be used.
    #[error("bad value for field `{field}` of point {point}: {reason}")]
    BadValue {
        /// 0-based point (vertex) index.
        point: usize,
        /// The field (property) name.
        field: String,
        /// What is wrong with the value.
        reason: String,
    },
}

/// Reads a `.pcd` or `.ply` file (extension matched case-insensitively).
///
/// # Errors
/// [`CloudIoErrorKind::Unsupported`] for any other extension, otherwise whatever [`read_pcd`] or
/// [`read_ply`] reports.
pub fn read_cloud(path: &Path) -> Result<PointCloud, CloudIoError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("pcd") => read_pcd(path),
        Some("ply") => read_ply(path),
        Some(other) => Err(CloudIoError::new(
            path,
            CloudIoErrorKind::Unsupported(format!(
                "file extension `.{other}` (expected .pcd or .ply)"
            )),
        )),
        None => Err(CloudIoError::new(
            path,
            CloudIoErrorKind::Unsupported(
                "file has no extension (expected .pcd or .ply)".to_string(),
            ),
        )),
    }
}

/// Reads a whole file, tagging an OS error with the path.
fn read_file(path: &Path) -> Result<Vec<u8>, CloudIoError> {
    std::fs::read(path).map_err(|e| CloudIoError::new(path, CloudIoErrorKind::Io(e)))
}

/// A fixed-size little-endian number type shared by the PCD and PLY readers.
///
/// Both formats describe each field by a type and a size; decoding through this one enum keeps
/// the per-value work to a single predictable branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scalar {
    I8,
    I16,
    I32,
    I64,
    U8,
    U16,
    U32,
    U64,
    F32,
    F64,
}

/// The first `N` bytes of `b` as an array (`None` if `b` is shorter).
#[inline]
fn arr<const N: usize>(b: &[u8]) -> Option<[u8; N]> {
    b.get(..N)?.try_into().ok()
}

impl Scalar {
    /// Bytes one value occupies.
    pub(crate) const fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    /// True for the floating-point types.
    pub(crate) const fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }

    /// The value at the start of `b` as `f32` (`None` if `b` is too short).
    #[inline]
    pub(crate) fn read_f32(self, b: &[u8]) -> Option<f32> {
        // F32 is by far the common case for coordinates; keep it exact and cheap.
        match self {
            Self::F32 => arr(b).map(f32::from_le_bytes),
            _ => self.read_f64(b).map(|v| v as f32),
        }
    }

    /// The value at the start of `b` as `f64` (`None` if `b` is too short). Exact for all
    /// integers up to 2^53, which covers every colour and coordinate encoding in practice.
    #[inline]
    pub(crate) fn read_f64(self, b: &[u8]) -> Option<f64> {
        Some(match self {
            Self::F32 => f64::from(f32::from_le_bytes(arr(b)?)),
            Self::F64 => f64::from_le_bytes(arr(b)?),
            _ => self.read_int(b)? as f64,
        })
    }

    /// An integer value at the start of `b`, widened to `i128` so every signed and unsigned
    /// type fits without loss (`None` if `b` is too short or the type is a float).
    #[inline]
    pub(crate) fn read_int(self, b: &[u8]) -> Option<i128> {
        Some(match self {
            Self::I8 => i128::from(i8::from_le_bytes(arr(b)?)),
            Self::I16 => i128::from(i16::from_le_bytes(arr(b)?)),
            Self::I32 => i128::from(i32::from_le_bytes(arr(b)?)),
            Self::I64 => i128::from(i64::from_le_bytes(arr(b)?)),
            Self::U8 => i128::from(u8::from_le_bytes(arr(b)?)),
            Self::U16 => i128::from(u16::from_le_bytes(arr(b)?)),
            Self::U32 => i128::from(u32::from_le_bytes(arr(b)?)),
            Self::U64 => i128::from(u64::from_le_bytes(arr(b)?)),
            Self::F32 | Self::F64 => return None,
        })
    }

    /// The value at the start of `b` as a label: integers must fit `u32`, floats must be
    /// integral and in range. The error says why a value was refused.
    pub(crate) fn read_label(self, b: &[u8]) -> Result<u32, String> {
        let short = || "value is cut short".to_string();
        if self.is_float() {
            float_label(self.read_f64(b).ok_or_else(short)?)
        } else {
            let v = self.read_int(b).ok_or_else(short)?;
            u32::try_from(v).map_err(|_| format!("label {v} does not fit in 0..=4294967295"))
        }
    }
}

/// A float label as `u32`, refusing NaN, fractions and out-of-range values rather than
/// silently rounding them into a wrong object id.
pub(crate) fn float_label(v: f64) -> Result<u32, String> {
    if v.is_finite() && v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&v) {
        Ok(v as u32)
    } else {
        Err(format!("label {v} is not an integer in 0..=4294967295"))
    }
}

/// A point with any non-finite coordinate becomes the canonical missing point (all NaN).
#[inline]
pub(crate) fn normalise_missing(p: [f32; 3]) -> [f32; 3] {
    // Non-short-circuit `&` so the test compiles to a select rather than data-dependent branches.
    let [x, y, z] = p;
    if x.is_finite() & y.is_finite() & z.is_finite() {
        p
    } else {
        [f32::NAN; 3]
    }
}

/// `s` cut to a readable length for quoting in an error message.
pub(crate) fn quote(s: &str) -> String {
    const MAX: usize = 40;
    match s.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}…", s.get(..i).unwrap_or(s)),
        None => s.to_string(),
    }
}

/// Body of the `pcd` and `ply` fuzz targets (`fuzz/`, RELIABILITY.md "Fuzzing"), also run over
/// the seed corpus and the saved crash inputs by `robot-agent/tests/fuzz_regressions.rs`.
///
/// Parses `data` as the file `name` (the extension picks the reader). A cloud that parses must
/// hold together: one colour (and label) per point, `width × height` points, every point either
/// finite or all-NaN, and it must survive [`encode_pcd`] then [`parse_pcd`] bit for bit.
///
/// # Panics
/// When an invariant does not hold (the fuzzing oracle). Errors are fine: they are what bad
/// input must give.
pub fn fuzz_cloud(data: &[u8], name: &str) {
    let path = Path::new(name);
    let parsed = if name.ends_with(".ply") {
        parse_ply(data, path)
    } else {
        parse_pcd(data, path)
    };
    let Ok(cloud) = parsed else {
        return;
    };
    let n = cloud.xyz.len();
    assert_eq!(cloud.rgb.len(), n, "one colour per point");
    if let Some(labels) = &cloud.labels {
        assert_eq!(labels.len(), n, "one label per point");
    }
    assert_eq!(
        cloud.width.checked_mul(cloud.height),
        Some(n),
        "width × height points"
    );
    for p in &cloud.xyz {
        let finite = p.iter().filter(|v| v.is_finite()).count();
        assert!(
            finite == 3 || p.iter().all(|v| v.is_nan()),
            "half-missing point {p:?}"
        );
    }
    let back = match parse_pcd(&encode_pcd(&cloud), Path::new("roundtrip.pcd")) {
        Ok(back) => back,
        Err(e) => panic!("a parsed cloud does not read back: {e}"),
    };
    let bits =
        |c: &PointCloud| -> Vec<[u32; 3]> { c.xyz.iter().map(|p| p.map(f32::to_bits)).collect() };
    assert_eq!(
        bits(&back),
        bits(&cloud),
        "coordinates survive a round trip"
    );
    assert_eq!(back.rgb, cloud.rgb, "colours survive a round trip");
    assert_eq!(back.labels, cloud.labels, "labels survive a round trip");
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn dispatches_on_extension_case_insensitively() {
        let err = read_cloud(Path::new("/nonexistent/cloud.XYZ")).unwrap_err();
        assert!(
            matches!(err.kind, CloudIoErrorKind::Unsupported(_)),
            "{err}"
        );
        assert!(err.to_string().contains(".xyz"), "{err}");
        let err = read_cloud(Path::new("/nonexistent/cloud.PCD")).unwrap_err();
        assert!(matches!(err.kind, CloudIoErrorKind::Io(_)), "{err}");
        let err = read_cloud(Path::new("/nonexistent/cloud.Ply")).unwrap_err();
        assert!(matches!(err.kind, CloudIoErrorKind::Io(_)), "{err}");
        let err = read_cloud(Path::new("/nonexistent/cloud")).unwrap_err();
        assert!(
            matches!(err.kind, CloudIoErrorKind::Unsupported(_)),
            "{err}"
        );
    }

    #[test]
    fn error_display_names_file_and_problem() {
        let e = CloudIoError::new(
            Path::new("a/b.pcd"),
            CloudIoErrorKind::CountMismatch {
                width: 2,
                height: 3,
                product: 6,
                points: 7,
            },
        );
        assert_eq!(
            e.to_string(),
            "a/b.pcd: WIDTH × HEIGHT = 2 × 3 = 6 does not match POINTS 7"
        );
    }

    #[test]
    fn scalars_decode_little_endian() {
        assert_eq!(Scalar::I16.read_int(&[0xfe, 0xff]), Some(-2));
        assert_eq!(Scalar::U16.read_int(&[0xfe, 0xff]), Some(65534));
        assert_eq!(Scalar::F32.read_f32(&1.5f32.to_le_bytes()), Some(1.5));
        assert_eq!(Scalar::F64.read_f32(&2.25f64.to_le_bytes()), Some(2.25));
        assert_eq!(Scalar::U8.read_f32(&[200]), Some(200.0));
        assert_eq!(Scalar::F32.read_f32(&[0, 0]), None);
        assert_eq!(
            Scalar::I8.read_label(&[0xff]),
            Err("label -1 does not fit in 0..=4294967295".into())
        );
        assert_eq!(Scalar::F32.read_label(&7.0f32.to_le_bytes()), Ok(7));
        assert!(Scalar::F32.read_label(&7.5f32.to_le_bytes()).is_err());
        assert!(Scalar::F32.read_label(&f32::NAN.to_le_bytes()).is_err());
    }

    #[test]
    fn quote_shortens_long_text() {
        assert_eq!(quote("abc"), "abc");
        let long = "x".repeat(100);
        assert_eq!(quote(&long).chars().count(), 41);
    }
}
