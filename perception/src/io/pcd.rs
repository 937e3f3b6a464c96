//! PCD (Point Cloud Data, PCL's format) reading and writing.
//!
//! A PCD file is a text header, one keyword per line, ending with a `DATA` line; the point data
//! follows immediately after that line's newline:
//!
//! ```text
//! # .PCD v0.7 - Point Cloud Data file format      (comments anywhere in the header)
//! VERSION 0.7                                     (optional)
//! FIELDS label x y z rgba                         (field names)
//! SIZE 4 4 4 4 4                                  (bytes per value: 1, 2, 4 or 8)
//! TYPE U F F F U                                  (I signed, U unsigned, F float)
//! COUNT 1 1 1 1 1                                 (values per field; optional, default 1)
//! WIDTH 640
//! HEIGHT 480                                      (> 1: organized, row-major)
//! VIEWPOINT 0 0 0 1 0 0 0                         (optional)
//! POINTS 307200                                   (optional if WIDTH and HEIGHT are given)
//! DATA binary_compressed                          (ascii | binary | binary_compressed)
//! ```
//!
//! - `ascii`: one line per point, whitespace-separated values in field order.
//! - `binary`: little-endian records of `Σ SIZE × COUNT` bytes, point after point.
//! - `binary_compressed`: `u32 compressed_size`, `u32 uncompressed_size`, then an LZF payload
//!   that inflates to the same bytes as `binary` but transposed field by field (all `x`, then
//!   all `y`, …; PCL's `pcd_io.cpp`), which compresses better.
//!
//! Only `x y z`, colour (`rgb` or `rgba`, `0x00RRGGBB` in the low bits of a 32-bit value whether
//! typed `F` or `U`) and `label` are kept; other fields are skipped by their sizes.

use std::fmt::Write as _;
use std::path::Path;

use super::{
    CloudIoError, CloudIoErrorKind as Kind, Scalar, float_label, lzf, normalise_missing, quote,
    read_file,
};
use crate::cloud::PointCloud;

/// Reads a PCD file (`ascii`, `binary` or `binary_compressed`).
///
/// # Errors
/// An [`CloudIoErrorKind::Io`](Kind::Io) error if the file cannot be read, otherwise whatever
/// [`parse_pcd`] reports.
pub fn read_pcd(path: &Path) -> Result<PointCloud, CloudIoError> {
    let bytes = read_file(path)?;
    parse_pcd(&bytes, path)
}

/// Parses PCD bytes already in memory; `name` is used only in error messages.
///
/// Every point whose `x`, `y` or `z` is non-finite comes back with all three set to NaN. If the
/// file has no colour field the colours are black; `labels` is `Some` exactly when the file has
/// a `label` field.
///
/// # Errors
/// A [`CloudIoError`] describing the first problem found: malformed or inconsistent header,
/// missing `x`/`y`/`z`, data shorter than the header promises, corrupt compression, or an
/// unparsable ascii value.
pub fn parse_pcd(bytes: &[u8], name: &Path) -> Result<PointCloud, CloudIoError> {
    parse(bytes).map_err(|kind| CloudIoError::new(name, kind))
}

/// Encodes `cloud` as a `DATA binary` PCD (fields `x y z rgb`, plus `label` when the cloud has
/// labels), readable by PCL and by [`parse_pcd`].
///
/// If `width × height` does not match the number of points the cloud is written unorganized
/// (`WIDTH = len`, `HEIGHT 1`) so the header stays valid; missing colours or labels (vectors
/// shorter than `xyz`) are written as 0.
pub fn encode_pcd(cloud: &PointCloud) -> Vec<u8> {
    let n = cloud.xyz.len();
    let (width, height) = if cloud.width.checked_mul(cloud.height) == Some(n) {
        (cloud.width, cloud.height)
    } else {
        (n, 1)
    };
    let labels = cloud.labels.as_deref();
    let mut header = String::from("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n");
    if labels.is_some() {
        header
            .push_str("FIELDS x y z rgb label\nSIZE 4 4 4 4 4\nTYPE F F F U U\nCOUNT 1 1 1 1 1\n");
    } else {
        header.push_str("FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n");
    }
    // Writing to a String cannot fail.
    let _ = write!(
        header,
        "WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    );
    let step = if labels.is_some() { 20 } else { 16 };
    let mut out = Vec::with_capacity(header.len() + n * step);
    out.extend_from_slice(header.as_bytes());
    for (i, p) in cloud.xyz.iter().enumerate() {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
        let [r, g, b] = cloud.rgb.get(i).copied().unwrap_or([0; 3]);
        let packed = u32::from(r) << 16 | u32::from(g) << 8 | u32::from(b);
        out.extend_from_slice(&packed.to_le_bytes());
        if let Some(labels) = labels {
            out.extend_from_slice(&labels.get(i).copied().unwrap_or(0).to_le_bytes());
        }
    }
    out
}

/// Writes `cloud` to `path` as a `DATA binary` PCD (see [`encode_pcd`]).
///
/// # Errors
/// An [`CloudIoErrorKind::Io`](Kind::Io) error if the file cannot be written.
pub fn write_pcd(path: &Path, cloud: &PointCloud) -> Result<(), CloudIoError> {
    std::fs::write(path, encode_pcd(cloud)).map_err(|e| CloudIoError::new(path, Kind::Io(e)))
}

/// How the point data after the header is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DataKind {
    Ascii,
    Binary,
    BinaryCompressed,
}

/// One `FIELDS` entry with its type and count.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    scalar: Scalar,
    count: usize,
    /// Bytes of one point's values of this field (`SIZE × COUNT`, overflow-checked).
    bytes: usize,
}

/// The validated header.
#[derive(Debug)]
struct Header {
    fields: Vec<Field>,
    width: usize,
    height: usize,
    points: usize,
    /// Bytes per point in `binary` data.
    point_step: usize,
    data: DataKind,
    /// Byte offset of the data section.
    data_offset: usize,
    /// 1-based line number of the `DATA` line.
    data_line: usize,
}

/// A header line's values with the line they came from, for messages.
type Entry<'a> = (usize, Vec<&'a str>);

/// Parses the header lines up to and including `DATA`, then validates them together.
fn parse_header<'a>(bytes: &'a [u8]) -> Result<Header, Kind> {
    let bad = |line: usize, reason: String| Kind::BadHeader { line, reason };
    let mut fields: Option<Entry<'a>> = None;
    let mut sizes: Option<Entry<'a>> = None;
    let mut types: Option<Entry<'a>> = None;
    let mut counts: Option<Entry<'a>> = None;
    let mut width: Option<(usize, usize)> = None;
    let mut height: Option<(usize, usize)> = None;
    let mut points: Option<(usize, usize)> = None;

    let mut pos = 0usize;
    let mut line_no = 0usize;
    let (data, data_offset) = loop {
        let Some(rest) = bytes.get(pos..).filter(|r| !r.is_empty()) else {
            return Err(bad(line_no, "header ends without a DATA line".into()));
        };
        line_no += 1;
        let (raw, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (rest.get(..i).unwrap_or(rest), pos + i + 1),
            None => (rest, bytes.len()),
        };
        pos = next;
        let text = std::str::from_utf8(raw)
            .map_err(|_| {
                bad(
                    line_no,
                    "line is not text; the header is corrupt or DATA is missing".into(),
                )
            })?
            .trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut tokens = text.split_ascii_whitespace();
        let keyword = tokens.next().unwrap_or_default();
        let args: Vec<&str> = tokens.collect();
        let set = |slot: &mut Option<Entry<'a>>, what: &str, args: Vec<&'a str>| {
            if slot.is_some() {
                return Err(bad(line_no, format!("duplicate {what} line")));
            }
            *slot = Some((line_no, args));
            Ok(())
        };
        let number = |slot: &mut Option<(usize, usize)>, what: &str, args: &[&str]| {
            if slot.is_some() {
                return Err(bad(line_no, format!("duplicate {what} line")));
            }
            let [v] = args else {
                return Err(bad(line_no, format!("{what} needs exactly one value")));
            };
            let v = v.parse::<usize>().map_err(|_| {
                bad(
                    line_no,
                    format!("{what} value `{}` is not a non-negative integer", quote(v)),
                )
            })?;
            *slot = Some((line_no, v));
            Ok(())
        };
        match keyword.to_ascii_uppercase().as_str() {
            // The version changes nothing we read (v0.6 lacks only VIEWPOINT), so it is optional.
            "VERSION" => {}
            // COLUMNS is the pre-v0.6 spelling of FIELDS.
            "FIELDS" | "COLUMNS" => set(&mut fields, "FIELDS", args)?,
            "SIZE" => set(&mut sizes, "SIZE", args)?,
            "TYPE" => set(&mut types, "TYPE", args)?,
            "COUNT" => set(&mut counts, "COUNT", args)?,
            "WIDTH" => number(&mut width, "WIDTH", &args)?,
            "HEIGHT" => number(&mut height, "HEIGHT", &args)?,
            "POINTS" => number(&mut points, "POINTS", &args)?,
            "VIEWPOINT" => {
                // Not kept (Kinect data is in the camera frame), but checked so that a damaged
                // header is noticed.
                if args.len() != 7 || args.iter().any(|a| a.parse::<f64>().is_err()) {
                    return Err(bad(
                        line_no,
                        "VIEWPOINT needs 7 numbers (tx ty tz qw qx qy qz)".into(),
                    ));
                }
            }
            "DATA" => {
                let kind = match args.as_slice() {
                    [k] if k.eq_ignore_ascii_case("ascii") => DataKind::Ascii,
                    [k] if k.eq_ignore_ascii_case("binary") => DataKind::Binary,
                    [k] if k.eq_ignore_ascii_case("binary_compressed") => {
                        DataKind::BinaryCompressed
                    }
                    [] => {
                        return Err(bad(
                            line_no,
                            "DATA line names no data kind (expected ascii, binary or \
                             binary_compressed)"
                                .into(),
                        ));
                    }
                    _ => {
                        return Err(bad(
                            line_no,
                            format!(
                                "unknown DATA kind `{}` (expected ascii, binary or \
                                 binary_compressed)",
                                quote(&args.join(" "))
                            ),
                        ));
                    }
                };
                break (kind, pos);
            }
            _ => {
                return Err(bad(
                    line_no,
                    format!("unknown header keyword `{}`", quote(keyword)),
                ));
            }
        }
    };
    let data_line = line_no;

    // Fields, sizes, types and counts must line up one to one.
    let (_, names) = fields.ok_or_else(|| bad(data_line, "no FIELDS line before DATA".into()))?;
    if names.is_empty() {
        return Err(bad(data_line, "FIELDS line lists no fields".into()));
    }
    let (size_line, sizes) =
        sizes.ok_or_else(|| bad(data_line, "no SIZE line before DATA".into()))?;
    let (type_line, types) =
        types.ok_or_else(|| bad(data_line, "no TYPE line before DATA".into()))?;
    let lists = [(size_line, "SIZE", &sizes), (type_line, "TYPE", &types)];
    for (line, what, list) in lists
        .into_iter()
        .chain(counts.as_ref().map(|(l, c)| (*l, "COUNT", c)))
    {
        if list.len() != names.len() {
            return Err(bad(
                line,
                format!(
                    "{what} lists {} values but FIELDS lists {} fields",
                    list.len(),
                    names.len()
                ),
            ));
        }
    }
    let mut parsed = Vec::with_capacity(names.len());
    let mut point_step = 0usize;
    for (i, name) in names.iter().enumerate() {
        let size_tok = sizes.get(i).copied().unwrap_or_default();
        let type_tok = types.get(i).copied().unwrap_or_default();
        let size = size_tok.parse::<usize>().map_err(|_| {
            bad(
                size_line,
                format!(
                    "SIZE `{}` of field `{name}` is not a number",
                    quote(size_tok)
                ),
            )
        })?;
        let scalar = scalar_of(type_tok, size).ok_or_else(|| {
            bad(
                type_line,
                format!(
                    "field `{name}` has TYPE `{}` with SIZE {size}; supported are I and U with \
                     size 1, 2, 4 or 8 and F with size 4 or 8",
                    quote(type_tok)
                ),
            )
        })?;
        let count = match &counts {
            None => 1,
            Some((line, c)) => {
                let tok = c.get(i).copied().unwrap_or_default();
                match tok.parse::<usize>() {
                    Ok(n) if n >= 1 => n,
                    _ => {
                        return Err(bad(
                            *line,
                            format!(
                                "COUNT `{}` of field `{name}` is not a positive integer",
                                quote(tok)
                            ),
                        ));
                    }
                }
            }
        };
        let overflow = || bad(data_line, "the fields' SIZE × COUNT overflow".into());
        let bytes = size.checked_mul(count).ok_or_else(overflow)?;
        point_step = point_step.checked_add(bytes).ok_or_else(overflow)?;
        parsed.push(Field {
            name: (*name).to_string(),
            scalar,
            count,
            bytes,
        });
    }

    // Dimensions: POINTS is optional given WIDTH and HEIGHT; HEIGHT defaults to 1 (unorganized).
    let line_of = |e: Option<(usize, usize)>| e.map_or(data_line, |(l, _)| l);
    let value = |e: Option<(usize, usize)>| e.map(|(_, v)| v);
    let (w, h, n) = match (value(width), value(height), value(points)) {
        (Some(w), h, n) => {
            let h = h.unwrap_or(1);
            let product = w.checked_mul(h).ok_or_else(|| {
                bad(
                    line_of(height),
                    format!("WIDTH × HEIGHT = {w} × {h} overflows"),
                )
            })?;
            match n {
                Some(points) if points != product => {
                    return Err(Kind::CountMismatch {
                        width: w,
                        height: h,
                        product,
                        points,
                    });
                }
                _ => (w, h, product),
            }
        }
        (None, Some(h), _) => {
            return Err(bad(
                line_of(height),
                format!("HEIGHT {h} given without WIDTH"),
            ));
        }
        (None, None, Some(n)) => (n, 1, n),
        (None, None, None) => {
            return Err(bad(
                data_line,
                "no WIDTH/HEIGHT or POINTS line before DATA".into(),
            ));
        }
    };
    Ok(Header {
        fields: parsed,
        width: w,
        height: h,
        points: n,
        point_step,
        data,
        data_offset,
        data_line,
    })
}

/// The scalar type for a PCD `TYPE` letter and `SIZE`.
fn scalar_of(ty: &str, size: usize) -> Option<Scalar> {
    Some(match (ty.to_ascii_uppercase().as_str(), size) {
        ("I", 1) => Scalar::I8,
        ("I", 2) => Scalar::I16,
        ("I", 4) => Scalar::I32,
        ("I", 8) => Scalar::I64,
        ("U", 1) => Scalar::U8,
        ("U", 2) => Scalar::U16,
        ("U", 4) => Scalar::U32,
        ("U", 8) => Scalar::U64,
        ("F", 4) => Scalar::F32,
        ("F", 8) => Scalar::F64,
        _ => return None,
    })
}

/// Which fields hold the values we keep (indices into `Header::fields`).
#[derive(Debug, Clone, Copy)]
struct Layout {
    x: usize,
    y: usize,
    z: usize,
    rgb: Option<usize>,
    label: Option<usize>,
}

impl Layout {
    fn new(h: &Header) -> Result<Self, Kind> {
        let find = |name: &str| h.fields.iter().position(|f| f.name == name);
        let single = |i: usize| -> Result<usize, Kind> {
            let f = h.fields.get(i).ok_or_else(|| internal("field index"))?;
            if f.count != 1 {
                return Err(Kind::BadHeader {
                    line: h.data_line,
                    reason: format!("field `{}` must have COUNT 1, not {}", f.name, f.count),
                });
            }
            Ok(i)
        };
        let required = |name: &str| -> Result<usize, Kind> {
            let i = find(name).ok_or_else(|| {
                Kind::missing_field(name, h.fields.iter().map(|f| f.name.as_str()))
            })?;
            single(i)
        };
        let rgb = find("rgb")
            .or_else(|| find("rgba"))
            .map(single)
            .transpose()?;
        if let Some(f) = rgb.and_then(|i| h.fields.get(i))
            && f.scalar.size() != 4
        {
            return Err(Kind::Unsupported(format!(
                "colour field `{}` with SIZE {} (packed colour must be 4 bytes)",
                f.name,
                f.scalar.size()
            )));
        }
        Ok(Self {
            x: required("x")?,
            y: required("y")?,
            z: required("z")?,
            rgb,
            label: find("label").map(single).transpose()?,
        })
    }
}

/// An error for a state the validation above rules out; reported rather than panicking.
fn internal(what: &str) -> Kind {
    Kind::Unsupported(format!("internal inconsistency in PCD reader ({what})"))
}

/// The decoded per-point arrays.
type Decoded = (Vec<[f32; 3]>, Vec<[u8; 3]>, Option<Vec<u32>>);

fn parse(bytes: &[u8]) -> Result<PointCloud, Kind> {
    if bytes.is_empty() {
        return Err(Kind::Empty);
    }
    let header = parse_header(bytes)?;
    let layout = Layout::new(&header)?;
    let body = bytes.get(header.data_offset..).unwrap_or_default();
    let (xyz, rgb, labels) = match header.data {
        DataKind::Ascii => decode_ascii(body, &header, layout)?,
        DataKind::Binary => decode_binary(body, &header, layout)?,
        DataKind::BinaryCompressed => decode_compressed(body, &header, layout)?,
    };
    Ok(PointCloud {
        width: header.width,
        height: header.height,
        xyz,
        rgb,
        labels,
    })
}

/// Bytes `points × point_step`, or an error saying the header's size is absurd.
fn data_size(h: &Header) -> Result<usize, Kind> {
    h.points
        .checked_mul(h.point_step)
        .ok_or_else(|| Kind::BadHeader {
            line: h.data_line,
            reason: format!(
                "{} points × {} bytes per point overflows the address space",
                h.points, h.point_step
            ),
        })
}

/// A strided view of one field's values: value `i` starts at `data[i * stride + offset]`.
/// Row-major (`binary`) and column-major (`binary_compressed`) data differ only in the stride.
#[derive(Debug, Clone, Copy)]
struct Column<'a> {
    data: &'a [u8],
    stride: usize,
    offset: usize,
    scalar: Scalar,
}

impl<'a> Column<'a> {
    /// Each point's bytes of this field, starting at the value. `data.len()` must be a multiple
    /// of `stride` (both decoders slice it so).
    fn values(self) -> impl ExactSizeIterator<Item = &'a [u8]> + 'a {
        // stride ≥ 1 because every field has SIZE ≥ 1 and COUNT ≥ 1; max(1) keeps
        // chunks_exact from panicking even if that invariant were broken.
        self.data
            .chunks_exact(self.stride.max(1))
            .map(move |c| c.get(self.offset..).unwrap_or_default())
    }
}

/// Decodes the kept fields from their columns into the cloud's arrays.
fn decode_columns(
    n: usize,
    x: Column<'_>,
    y: Column<'_>,
    z: Column<'_>,
    rgb: Option<Column<'_>>,
    label: Option<(Column<'_>, &str)>,
) -> Result<Decoded, Kind> {
    // Callers sized the columns to hold exactly `n` values each, so a short read here would be a
    // reader bug; NaN keeps it harmless and the length check below reports it.
    let xyz = if [x, y, z].iter().all(|c| c.scalar == Scalar::F32) {
        // The usual case gets its own monomorphized loop without the per-value type dispatch.
        coords(x, y, z, |_, b| {
            super::arr(b).map_or(f32::NAN, f32::from_le_bytes)
        })
    } else {
        coords(x, y, z, |s, b| s.read_f32(b).unwrap_or(f32::NAN))
    };
    if xyz.len() != n {
        return Err(internal("column length"));
    }
    let rgb = match rgb {
        Some(col) => col
            .values()
            .map(|b| {
                // Packed colour is the raw 32-bit pattern whether typed F or U: 0x00RRGGBB
                // (the top byte is alpha for rgba, or unused).
                let v = u32::from_le_bytes(super::arr(b).unwrap_or_default());
                unpack_rgb(v)
            })
            .collect(),
        None => vec![[0; 3]; n],
    };
    let labels = match label {
        // u32 labels (mOSD) cannot fail the conversion: no per-value Result.
        Some((col, _)) if col.scalar == Scalar::U32 => Some(
            col.values()
                .map(|b| u32::from_le_bytes(super::arr(b).unwrap_or_default()))
                .collect(),
        ),
        Some((col, name)) => Some(
            col.values()
                .enumerate()
                .map(|(i, b)| {
                    col.scalar.read_label(b).map_err(|reason| Kind::BadValue {
                        point: i,
                        field: name.to_string(),
                        reason,
                    })
                })
                .collect::<Result<Vec<u32>, Kind>>()?,
        ),
        None => None,
    };
    Ok((xyz, rgb, labels))
}

/// The coordinates of every point, read from three columns with `read(type, bytes)`.
#[inline]
fn coords(
    x: Column<'_>,
    y: Column<'_>,
    z: Column<'_>,
    read: impl Fn(Scalar, &[u8]) -> f32,
) -> Vec<[f32; 3]> {
    x.values()
        .zip(y.values())
        .zip(z.values())
        .map(|((a, b), c)| {
            normalise_missing([read(x.scalar, a), read(y.scalar, b), read(z.scalar, c)])
        })
        .collect()
}

/// `0x00RRGGBB` (alpha or padding in the top byte is ignored) as `[r, g, b]`.
#[inline]
fn unpack_rgb(v: u32) -> [u8; 3] {
    let [b, g, r, _] = v.to_le_bytes();
    [r, g, b]
}

/// `DATA binary`: `points` records of `point_step` bytes.
fn decode_binary(body: &[u8], h: &Header, layout: Layout) -> Result<Decoded, Kind> {
    let need = data_size(h)?;
    // Checked before any allocation: the header's point count must be backed by real bytes.
    let data = body.get(..need).ok_or(Kind::Truncated {
        what: "binary point data",
        unit: "bytes",
        expected: need,
        found: body.len(),
    })?;
    let mut offsets = Vec::with_capacity(h.fields.len());
    let mut off = 0usize;
    for f in &h.fields {
        offsets.push(off);
        off += f.bytes; // ≤ point_step, already overflow-checked
    }
    let col = |i: usize| -> Result<Column<'_>, Kind> {
        let f = h.fields.get(i).ok_or_else(|| internal("field index"))?;
        let offset = offsets
            .get(i)
            .copied()
            .ok_or_else(|| internal("field offset"))?;
        Ok(Column {
            data,
            stride: h.point_step,
            offset,
            scalar: f.scalar,
        })
    };
    decode_columns(
        h.points,
        col(layout.x)?,
        col(layout.y)?,
        col(layout.z)?,
        layout.rgb.map(col).transpose()?,
        layout
            .label
            .map(|i| col(i).map(|c| (c, "label")))
            .transpose()?,
    )
}

/// `DATA binary_compressed`: size words, LZF payload, then field-major columns.
fn decode_compressed(body: &[u8], h: &Header, layout: Layout) -> Result<Decoded, Kind> {
    if h.points == 0 {
        // Nothing to decode; PCL writers differ on whether an empty block is present at all.
        return Ok((Vec::new(), Vec::new(), layout.label.map(|_| Vec::new())));
    }
    let sizes = body.get(..8).ok_or(Kind::Truncated {
        what: "binary_compressed size words",
        unit: "bytes",
        expected: 8,
        found: body.len(),
    })?;
    let word = |r: std::ops::Range<usize>| {
        sizes
            .get(r)
            .and_then(super::arr)
            .map_or(0, |a| u32::from_le_bytes(a) as usize)
    };
    let (compressed, uncompressed) = (word(0..4), word(4..8));
    let need = data_size(h)?;
    if uncompressed != need {
        return Err(Kind::CorruptCompression(format!(
            "block declares {uncompressed} uncompressed bytes, but the header's {} points × {} \
             bytes per point need {need}",
            h.points, h.point_step
        )));
    }
    let payload = body.get(8..).unwrap_or_default();
    let payload = payload.get(..compressed).ok_or(Kind::Truncated {
        what: "binary_compressed payload",
        unit: "bytes",
        expected: compressed,
        found: payload.len(),
    })?;
    // Streamed: each decompressed block goes straight into the points (see `Columns`).
    let mut columns = Columns::new(h, layout);
    lzf::decompress_to(payload, need, |block| columns.feed(block))
        .map_err(|e| Kind::CorruptCompression(e.to_string()))?;
    columns.finish()
}

/// What one column of a `binary_compressed` block becomes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    Coord(usize),
    Rgb,
    Label,
    Skip,
}

/// The points of a `binary_compressed` block, filled column by column as the LZF stream is
/// decompressed, block by block ([`lzf::decompress_to`]): the field-major data is never held
/// whole. The stream's bytes are each field's values for every point, in FIELDS order; a value
/// cut by a block boundary waits in `carry` for the rest of its bytes.
struct Columns<'h> {
    /// The header's fields, and what each becomes.
    fields: &'h [Field],
    targets: Vec<Target>,
    points: usize,
    field: usize,
    in_field: usize,
    carry: [u8; 8],
    carry_len: usize,
    xyz: Vec<[f32; 3]>,
    rgb: Vec<[u8; 3]>,
    labels: Option<Vec<u32>>,
    /// The first label that did not convert.
    bad: Option<Kind>,
}

impl<'h> Columns<'h> {
    fn new(h: &'h Header, layout: Layout) -> Self {
        let n = h.points;
        let target = |i: usize| {
            if i == layout.x {
                Target::Coord(0)
            } else if i == layout.y {
                Target::Coord(1)
            } else if i == layout.z {
                Target::Coord(2)
            } else if Some(i) == layout.rgb {
                Target::Rgb
            } else if Some(i) == layout.label {
                Target::Label
            } else {
                Target::Skip
            }
        };
        Self {
            fields: &h.fields,
            targets: (0..h.fields.len()).map(target).collect(),
            points: n,
            field: 0,
            in_field: 0,
            carry: [0; 8],
            carry_len: 0,
            // Sizes from the header, already checked against the stream's declared size.
            xyz: vec![[f32::NAN; 3]; n],
            rgb: vec![[0; 3]; n],
            labels: layout.label.map(|_| vec![0; n]),
            bad: None,
        }
    }

    /// The next bytes of the stream.
    fn feed(&mut self, mut block: &[u8]) {
        while !block.is_empty() {
            let fields = self.fields;
            let (Some(f), Some(&target)) = (fields.get(self.field), self.targets.get(self.field))
            else {
                return; // past the last field: the stream's size check reports it
            };
            // A field's column: its values (`bytes`: SIZE × COUNT) for every point.
            let len = f.bytes * self.points;
            let take = block.len().min(len - self.in_field);
            let (part, rest) = block.split_at(take);
            if target != Target::Skip {
                self.values(target, f.scalar, f.bytes, &f.name, part);
            }
            self.in_field += take;
            if self.in_field == len {
                self.field += 1;
                self.in_field = 0;
                self.carry_len = 0;
            }
            block = rest;
        }
    }

    /// `part`, the column's bytes from `self.in_field` on, into the points.
    fn values(&mut self, target: Target, scalar: Scalar, width: usize, name: &str, part: &[u8]) {
        let mut point = self.in_field / width.max(1);
        let mut part = part;
        if self.carry_len > 0 {
            // The rest of a value the last block cut.
            let need = (width - self.carry_len).min(part.len());
            let (head, rest) = part.split_at(need);
            if let Some(dst) = self.carry.get_mut(self.carry_len..self.carry_len + need) {
                dst.copy_from_slice(head);
            }
            self.carry_len += need;
            part = rest;
            if self.carry_len < width {
                return;
            }
            let value = self.carry;
            self.write(
                target,
                scalar,
                name,
                point,
                value.get(..width).unwrap_or_default(),
            );
            self.carry_len = 0;
            point += 1;
        }
        let whole = part.len() / width.max(1) * width;
        let (bulk, tail) = part.split_at(whole);
        self.write(target, scalar, name, point, bulk);
        if let Some(dst) = self.carry.get_mut(..tail.len()) {
            dst.copy_from_slice(tail);
            self.carry_len = tail.len();
        }
    }

    /// Whole values `bytes` of one column, from point `first` on.
    fn write(&mut self, target: Target, scalar: Scalar, name: &str, first: usize, bytes: &[u8]) {
        let width = scalar.size();
        match target {
            Target::Coord(axis) => {
                let dst = self.xyz.get_mut(first..).unwrap_or_default();
                if scalar == Scalar::F32 {
                    // The usual case: its own loop, without the per-value type dispatch.
                    for (p, b) in dst.iter_mut().zip(bytes.chunks_exact(4)) {
                        if let (Some(v), Some(c)) = (super::arr(b), p.get_mut(axis)) {
                            *c = f32::from_le_bytes(v);
                        }
                    }
                } else {
                    for (p, b) in dst.iter_mut().zip(bytes.chunks_exact(width)) {
                        if let Some(c) = p.get_mut(axis) {
                            *c = scalar.read_f32(b).unwrap_or(f32::NAN);
                        }
                    }
                }
            }
            Target::Rgb => {
                let dst = self.rgb.get_mut(first..).unwrap_or_default();
                for (p, b) in dst.iter_mut().zip(bytes.chunks_exact(4)) {
                    // Packed colour is the raw 32-bit pattern whether typed F or U.
                    *p = unpack_rgb(u32::from_le_bytes(super::arr(b).unwrap_or_default()));
                }
            }
            Target::Label => {
                let Some(labels) = self.labels.as_mut() else {
                    return;
                };
                let dst = labels.get_mut(first..).unwrap_or_default();
                if scalar == Scalar::U32 {
                    for (p, b) in dst.iter_mut().zip(bytes.chunks_exact(4)) {
                        *p = u32::from_le_bytes(super::arr(b).unwrap_or_default());
                    }
                } else {
                    for (i, (p, b)) in dst.iter_mut().zip(bytes.chunks_exact(width)).enumerate() {
                        match scalar.read_label(b) {
                            Ok(v) => *p = v,
                            Err(reason) => {
                                if self.bad.is_none() {
                                    self.bad = Some(Kind::BadValue {
                                        point: first + i,
                                        field: name.to_string(),
                                        reason,
                                    });
                                }
                            }
                        }
                    }
                }
            }
            Target::Skip => {}
        }
    }

    fn finish(mut self) -> Result<Decoded, Kind> {
        if let Some(bad) = self.bad {
            return Err(bad);
        }
        for p in &mut self.xyz {
            *p = normalise_missing(*p);
        }
        Ok((self.xyz, self.rgb, self.labels))
    }
}

/// What one ascii value is used for.
#[derive(Debug, Clone, Copy)]
enum Role {
    Coord(usize),
    Rgb(Scalar),
    Label(Scalar),
    Skip,
}

/// `DATA ascii`: one line per point, values in field order (`COUNT` values per field).
fn decode_ascii(body: &[u8], h: &Header, layout: Layout) -> Result<Decoded, Kind> {
    let roles: Vec<Role> = h
        .fields
        .iter()
        .enumerate()
        .map(|(i, f)| {
            if i == layout.x {
                Role::Coord(0)
            } else if i == layout.y {
                Role::Coord(1)
            } else if i == layout.z {
                Role::Coord(2)
            } else if Some(i) == layout.rgb {
                Role::Rgb(f.scalar)
            } else if Some(i) == layout.label {
                Role::Label(f.scalar)
            } else {
                Role::Skip
            }
        })
        .collect();
    // The values of one line in order: (role, field name), COUNT times per field. Lazy rather
    // than a per-value table, because a corrupt COUNT could be huge; a short line simply ends
    // the walk early.
    let slots = || {
        h.fields
            .iter()
            .zip(&roles)
            .flat_map(|(f, &r)| std::iter::repeat_n((r, f.name.as_str()), f.count))
    };
    let per_line = h
        .fields
        .iter()
        .fold(0usize, |acc, f| acc.saturating_add(f.count));
    let n = h.points;
    // A point needs at least one character and one separator per value, so a lying POINTS
    // cannot make us reserve more than the data could hold.
    let cap = n.min(body.len() / per_line.saturating_mul(2).max(1) + 1);
    let mut xyz = Vec::with_capacity(cap);
    let mut rgb = Vec::with_capacity(cap);
    let mut labels = layout.label.map(|_| Vec::with_capacity(cap));
    // File line numbers of the data lines, for messages.
    let lines = (h.data_line + 1..).zip(body.split(|&b| b == b'\n'));
    for (line, raw) in lines {
        if xyz.len() == n {
            break;
        }
        let point = xyz.len();
        let mut tokens = raw
            .split(|b| b.is_ascii_whitespace())
            .filter(|t| !t.is_empty());
        let mut p = [f32::NAN; 3];
        let mut colour = [0u8; 3];
        let mut label = 0u32;
        let mut found = 0usize;
        for (role, field) in slots() {
            let Some(tok) = tokens.next() else { break };
            found += 1;
            let bad = |reason: String| Kind::BadValue {
                point,
                field: field.to_string(),
                reason,
            };
            let text = std::str::from_utf8(tok)
                .map_err(|_| bad(format!("line {line} contains a non-text byte")))?;
            match role {
                Role::Coord(k) => {
                    // Rust's parser accepts `nan`, `NaN`, `-nan`, `inf`, as PCL writes them.
                    let v = text.parse::<f32>().map_err(|_| {
                        bad(format!("`{}` on line {line} is not a number", quote(text)))
                    })?;
                    if let Some(slot) = p.get_mut(k) {
                        *slot = v;
                    }
                }
                Role::Rgb(scalar) => {
                    colour = unpack_rgb(
                        ascii_packed_rgb(text, scalar)
                            .map_err(|r| bad(format!("{r} on line {line}")))?,
                    );
                }
                Role::Label(scalar) => {
                    label = ascii_label(text, scalar)
                        .map_err(|r| bad(format!("{r} on line {line}")))?;
                }
                Role::Skip => {}
            }
        }
        if found == 0 {
            continue; // blank line (PCL skips these too)
        }
        let extra = tokens.count();
        if found < per_line || extra > 0 {
            return Err(Kind::WrongValueCount {
                line,
                point,
                expected: per_line,
                found: found + extra,
            });
        }
        xyz.push(normalise_missing(p));
        rgb.push(colour);
        if let Some(l) = labels.as_mut() {
            l.push(label);
        }
    }
    if xyz.len() < n {
        return Err(Kind::Truncated {
            what: "ascii point data",
            unit: "points",
            expected: n,
            found: xyz.len(),
        });
    }
    Ok((xyz, rgb, labels))
}

/// A packed colour written as text: for `F` the float whose bit pattern is the colour (PCL
/// prints it like `4.808e+06` or `9.18e-41`), for `U`/`I` the integer itself.
fn ascii_packed_rgb(text: &str, scalar: Scalar) -> Result<u32, String> {
    if scalar.is_float() {
        text.parse::<f32>()
            .map(f32::to_bits)
            .map_err(|_| format!("`{}` is not a number", quote(text)))
    } else if let Ok(v) = text.parse::<u32>() {
        Ok(v)
    } else {
        // Signed packed colours (TYPE I) use the same bits.
        text.parse::<i32>()
            .map(|v| v as u32)
            .map_err(|_| format!("`{}` is not a 32-bit integer colour", quote(text)))
    }
}

/// A label written as text, converted like a binary one.
fn ascii_label(text: &str, scalar: Scalar) -> Result<u32, String> {
    if scalar.is_float() {
        float_label(
            text.parse::<f64>()
                .map_err(|_| format!("`{}` is not a number", quote(text)))?,
        )
    } else {
        let v = text
            .parse::<i128>()
            .map_err(|_| format!("`{}` is not an integer", quote(text)))?;
        u32::try_from(v).map_err(|_| format!("label {v} does not fit in 0..=4294967295"))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<PointCloud, CloudIoError> {
        parse_pcd(s.as_bytes(), Path::new("test.pcd"))
    }

    /// A NaN-aware cloud comparison (PartialEq treats NaN ≠ NaN).
    fn same(a: &PointCloud, b: &PointCloud) -> bool {
        let bits = |c: &PointCloud| -> Vec<[u32; 3]> {
            c.xyz
                .iter()
                .map(|p| p.map(|v| if v.is_nan() { 0x7fc0_0000 } else { v.to_bits() }))
                .collect()
        };
        a.width == b.width
            && a.height == b.height
            && bits(a) == bits(b)
            && a.rgb == b.rgb
            && a.labels == b.labels
    }

    #[test]
    fn ascii_with_packed_float_colour_and_no_version() {
        let f = 9.18e-41f32; // bits 0x0000ffe7
        let cloud = parse_str(&format!(
            "# comment\nFIELDS x y z rgb imX\nSIZE 4 4 4 4 4\nTYPE F F F F F\nCOUNT 1 1 1 1 1\n\
             WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n\
             1 2 3 {f:e} 7\r\n\n nan 0 1 4.808e+06 8\n-1.5 2.5 NaN 0 9"
        ))
        .unwrap();
        assert_eq!(cloud.len(), 3);
        assert_eq!(cloud.xyz[0], [1.0, 2.0, 3.0]);
        assert_eq!(cloud.rgb[0], unpack_rgb(f.to_bits()));
        assert_eq!(cloud.rgb[0], [0, 0xff, 0xe7]);
        assert!(cloud.xyz[1].iter().all(|v| v.is_nan()));
        assert_eq!(cloud.rgb[1], unpack_rgb(4.808e6f32.to_bits()));
        assert!(
            cloud.xyz[2].iter().all(|v| v.is_nan()),
            "one NaN makes all NaN"
        );
        assert_eq!(cloud.finite_count(), 1);
        assert_eq!(cloud.labels, None);
    }

    #[test]
    fn ascii_integer_colour_label_and_multi_count_fields() {
        let cloud = parse_str(
            "VERSION .7\nFIELDS x hist y z rgba label\nSIZE 4 2 4 4 4 2\nTYPE F U F F U U\n\
             COUNT 1 3 1 1 1 1\nWIDTH 2\nHEIGHT 1\nDATA ascii\n\
             1 9 9 9 2 3 16711680 42\n4 0 0 0 5 6 4278190335 7\n",
        )
        .unwrap();
        assert_eq!(cloud.xyz, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(cloud.rgb, vec![[255, 0, 0], [0, 0, 255]]);
        assert_eq!(cloud.labels, Some(vec![42, 7]));
    }

    #[test]
    fn binary_skips_fields_with_offsets() {
        // Fields: u8 pad, x f64, y f32, z f32, normal (f32 × 3), rgb U, label U16.
        let mut data =
            b"FIELDS pad x y z normal rgb label\nSIZE 1 8 4 4 4 4 2\nTYPE U F F F F U U\n\
             COUNT 1 1 1 1 3 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA binary\n"
                .to_vec();
        for i in 0..2u16 {
            data.push(0xee);
            data.extend_from_slice(&(f64::from(i) + 0.5).to_le_bytes());
            data.extend_from_slice(&1.25f32.to_le_bytes());
            data.extend_from_slice(&(if i == 1 { f32::INFINITY } else { 2.0f32 }).to_le_bytes());
            for _ in 0..3 {
                data.extend_from_slice(&9.0f32.to_le_bytes());
            }
            data.extend_from_slice(&0xff12_3456u32.to_le_bytes());
            data.extend_from_slice(&(i + 300).to_le_bytes());
        }
        let cloud = parse_pcd(&data, Path::new("b.pcd")).unwrap();
        assert_eq!(cloud.xyz[0], [0.5, 1.25, 2.0]);
        assert!(cloud.xyz[1].iter().all(|v| v.is_nan()));
        assert_eq!(cloud.rgb, vec![[0x12, 0x34, 0x56]; 2]);
        assert_eq!(cloud.labels, Some(vec![300, 301]));
    }

    #[test]
    fn compressed_columns_are_field_major() {
        // 2 points, fields x y z rgb; the payload is one literal run per 32 bytes.
        let cols: Vec<u8> = [
            1.0f32.to_le_bytes(),
            2.0f32.to_le_bytes(), // x
            3.0f32.to_le_bytes(),
            4.0f32.to_le_bytes(), // y
            5.0f32.to_le_bytes(),
            6.0f32.to_le_bytes(), // z
            0x00ff_0000u32.to_le_bytes(),
            0x0000_00ffu32.to_le_bytes(), // rgb
        ]
        .concat();
        let mut payload = Vec::new();
        for chunk in cols.chunks(32) {
            payload.push((chunk.len() - 1) as u8);
            payload.extend_from_slice(chunk);
        }
        let mut data = b"FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nWIDTH 2\nHEIGHT 1\n\
                         DATA binary_compressed\n"
            .to_vec();
        data.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        data.extend_from_slice(&(cols.len() as u32).to_le_bytes());
        data.extend_from_slice(&payload);
        let cloud = parse_pcd(&data, Path::new("c.pcd")).unwrap();
        assert_eq!(cloud.xyz, vec![[1.0, 3.0, 5.0], [2.0, 4.0, 6.0]]);
        assert_eq!(cloud.rgb, vec![[255, 0, 0], [0, 0, 255]]);
    }

    #[test]
    fn encode_parse_round_trip() {
        let mut cloud = PointCloud {
            width: 2,
            height: 2,
            xyz: vec![
                [0.1, -0.2, 1.5],
                [f32::NAN; 3],
                [1e-30, 3.0, f32::MAX],
                [0.0, -0.0, 2.0],
            ],
            rgb: vec![[1, 2, 3], [0, 0, 0], [255, 128, 0], [9, 8, 7]],
            labels: None,
        };
        let back = parse_pcd(&encode_pcd(&cloud), Path::new("r.pcd")).unwrap();
        assert!(same(&cloud, &back), "{back:?}");
        cloud.labels = Some(vec![0, 21, 4_000_000_000, 7]);
        let back = parse_pcd(&encode_pcd(&cloud), Path::new("r.pcd")).unwrap();
        assert!(same(&cloud, &back), "{back:?}");
        let empty = PointCloud::default();
        let back = parse_pcd(&encode_pcd(&empty), Path::new("e.pcd")).unwrap();
        assert!(same(&empty, &back));
    }

    #[test]
    fn inconsistent_shape_is_written_unorganized() {
        let cloud = PointCloud {
            width: 5,
            height: 5,
            xyz: vec![[1.0; 3]; 3],
            rgb: vec![],
            labels: None,
        };
        let back = parse_pcd(&encode_pcd(&cloud), Path::new("u.pcd")).unwrap();
        assert_eq!((back.width, back.height, back.len()), (3, 1, 3));
        assert_eq!(back.rgb, vec![[0; 3]; 3]);
    }

    #[test]
    fn header_rules() {
        let base = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";
        // POINTS alone is enough; WIDTH alone too (HEIGHT defaults to 1).
        let c = parse_str(&format!("{base}POINTS 1\nDATA ascii\n1 2 3\n")).unwrap();
        assert_eq!((c.width, c.height), (1, 1));
        let c = parse_str(&format!("{base}WIDTH 1\nDATA ascii\n1 2 3\n")).unwrap();
        assert_eq!((c.width, c.height), (1, 1));
        let e = parse_str(&format!("{base}HEIGHT 2\nDATA ascii\n")).unwrap_err();
        assert!(e.to_string().contains("without WIDTH"), "{e}");
        let e = parse_str(&format!("{base}WIDTH 2\nWIDTH 2\nDATA ascii\n")).unwrap_err();
        assert!(e.to_string().contains("duplicate WIDTH"), "{e}");
        let e = parse_str(&format!("{base}WIDTH 1\nFOO 3\nDATA ascii\n")).unwrap_err();
        assert!(
            e.to_string().contains("unknown header keyword `FOO`"),
            "{e}"
        );
        let e = parse_str(&format!("{base}WIDTH -1\nDATA ascii\n")).unwrap_err();
        assert!(e.to_string().contains("not a non-negative integer"), "{e}");
        let e =
            parse_str("FIELDS x y z\nSIZE 4 4 2\nTYPE F F F\nWIDTH 1\nDATA ascii\n").unwrap_err();
        assert!(e.to_string().contains("TYPE `F` with SIZE 2"), "{e}");
        let e =
            parse_str("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 0 1\nWIDTH 1\nDATA ascii\n")
                .unwrap_err();
        assert!(e.to_string().contains("positive integer"), "{e}");
        let e =
            parse_str("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 2 1\nWIDTH 1\nDATA ascii\n")
                .unwrap_err();
        assert!(e.to_string().contains("COUNT 1"), "{e}");
        let e = parse_str(&format!("{base}WIDTH 1\nVIEWPOINT 0 0\nDATA ascii\n")).unwrap_err();
        assert!(e.to_string().contains("VIEWPOINT"), "{e}");
    }

    #[test]
    fn ascii_bad_label_and_colour_values() {
        let h = "FIELDS x y z rgb label\nSIZE 4 4 4 4 4\nTYPE F F F U I\nWIDTH 1\nDATA ascii\n";
        let e = parse_str(&format!("{h}1 2 3 1.5 0\n")).unwrap_err();
        assert!(
            matches!(&e.kind, Kind::BadValue { field, .. } if field == "rgb"),
            "{e}"
        );
        let e = parse_str(&format!("{h}1 2 3 0 -4\n")).unwrap_err();
        assert!(
            matches!(&e.kind, Kind::BadValue { field, .. } if field == "label"),
            "{e}"
        );
        let e = parse_str(&format!("{h}1 2 3 0 4 5\n")).unwrap_err();
        assert!(
            matches!(
                e.kind,
                Kind::WrongValueCount {
                    expected: 5,
                    found: 6,
                    line: 6,
                    point: 0
                }
            ),
            "{e}"
        );
    }
}
