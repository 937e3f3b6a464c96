//! PLY (Stanford polygon format) vertex reading.
//!
//! A PLY file is a text header declaring elements and their properties, then the element data
//! in declaration order:
//!
//! ```text
//! ply
//! format binary_little_endian 1.0            (or ascii 1.0)
//! comment anything                           (comment / obj_info lines are ignored)
//! element vertex 3
//! property float x                           (x y z: any scalar type)
//! property float y
//! property float z
//! property uchar red                         (optional colour: uchar, or float in 0..1)
//! property uchar green
//! property uchar blue
//! element face 1
//! property list uchar int vertex_indices     (count type, item type, name)
//! end_header
//! ```
//!
//! Only the `vertex` element is read; elements declared before it are skipped by their sizes,
//! elements after it are not looked at. The cloud is unorganized (`height == 1`).
//! `binary_big_endian` is reported as unsupported.

use std::path::Path;

use super::{CloudIoError, CloudIoErrorKind as Kind, Scalar, normalise_missing, quote, read_file};
use crate::cloud::PointCloud;

/// Reads the vertices of a PLY file (`ascii` or `binary_little_endian`).
///
/// # Errors
/// An [`CloudIoErrorKind::Io`](Kind::Io) error if the file cannot be read, otherwise whatever
/// [`parse_ply`] reports.
pub fn read_ply(path: &Path) -> Result<PointCloud, CloudIoError> {
    let bytes = read_file(path)?;
    parse_ply(&bytes, path)
}

/// Parses PLY bytes already in memory; `name` is used only in error messages.
///
/// Vertices with any non-finite coordinate come back with all three set to NaN; without
/// `red green blue` properties the colours are black. Labels are always `None`.
///
/// # Errors
/// A [`CloudIoError`] for a malformed header, a missing `vertex` element or `x`/`y`/`z`
/// property, `binary_big_endian` data, data shorter than the header declares, or an
/// unparsable ascii value.
pub fn parse_ply(bytes: &[u8], name: &Path) -> Result<PointCloud, CloudIoError> {
    parse(bytes).map_err(|kind| CloudIoError::new(name, kind))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLe,
}

#[derive(Debug, Clone, Copy)]
enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

/// The scalar type for a PLY type name (both the classic and the sized spellings).
fn ply_scalar(name: &str) -> Option<Scalar> {
    Some(match name {
        "char" | "int8" => Scalar::I8,
        "uchar" | "uint8" => Scalar::U8,
        "short" | "int16" => Scalar::I16,
        "ushort" | "uint16" => Scalar::U16,
        "int" | "int32" => Scalar::I32,
        "uint" | "uint32" => Scalar::U32,
        "int64" => Scalar::I64,
        "uint64" => Scalar::U64,
        "float" | "float32" => Scalar::F32,
        "double" | "float64" => Scalar::F64,
        _ => return None,
    })
}

/// Parses the header; returns the format, the elements and the byte offset of the body.
fn parse_header(bytes: &[u8]) -> Result<(Format, Vec<Element>, usize), Kind> {
    let bad = |line: usize, reason: String| Kind::BadHeader { line, reason };
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    loop {
        let Some(rest) = bytes.get(pos..).filter(|r| !r.is_empty()) else {
            return Err(bad(
                line_no,
                "header ends without an end_header line".into(),
            ));
        };
        line_no += 1;
        let (raw, next) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (rest.get(..i).unwrap_or(rest), pos + i + 1),
            None => (rest, bytes.len()),
        };
        pos = next;
        let text = std::str::from_utf8(raw)
            .map_err(|_| bad(line_no, "header line is not text".into()))?
            .trim();
        if line_no == 1 {
            if text != "ply" {
                return Err(bad(
                    1,
                    "not a PLY file (the first line must be `ply`)".into(),
                ));
            }
            continue;
        }
        let mut tokens = text.split_ascii_whitespace();
        let keyword = tokens.next();
        let args: Vec<&str> = tokens.collect();
        match keyword {
            None | Some("comment" | "obj_info") => {}
            Some("format") => {
                format = Some(match args.first().copied() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::BinaryLe,
                    Some("binary_big_endian") => {
                        return Err(Kind::Unsupported(
                            "PLY format binary_big_endian (only ascii and binary_little_endian \
                             are supported)"
                                .into(),
                        ));
                    }
                    other => {
                        return Err(bad(
                            line_no,
                            format!("unknown PLY format `{}`", quote(other.unwrap_or_default())),
                        ));
                    }
                });
            }
            Some("element") => {
                let [name, count] = args.as_slice() else {
                    return Err(bad(line_no, "element line needs a name and a count".into()));
                };
                let count = count.parse::<usize>().map_err(|_| {
                    bad(
                        line_no,
                        format!("element count `{}` is not a number", quote(count)),
                    )
                })?;
                elements.push(Element {
                    name: (*name).to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let unknown =
                    |t: &str| bad(line_no, format!("unknown property type `{}`", quote(t)));
                let prop = match args.as_slice() {
                    ["list", count, item, name] => Property {
                        name: (*name).to_string(),
                        kind: PropKind::List {
                            count: ply_scalar(count).ok_or_else(|| unknown(count))?,
                            item: ply_scalar(item).ok_or_else(|| unknown(item))?,
                        },
                    },
                    [ty, name] => Property {
                        name: (*name).to_string(),
                        kind: PropKind::Scalar(ply_scalar(ty).ok_or_else(|| unknown(ty))?),
                    },
                    _ => return Err(bad(line_no, "malformed property line".into())),
                };
                let Some(element) = elements.last_mut() else {
                    return Err(bad(line_no, "property line before any element line".into()));
                };
                element.props.push(prop);
            }
            Some("end_header") => break,
            Some(other) => {
                return Err(bad(
                    line_no,
                    format!("unknown header keyword `{}`", quote(other)),
                ));
            }
        }
    }
    let format = format.ok_or_else(|| bad(line_no, "no format line before end_header".into()))?;
    Ok((format, elements, pos))
}

/// What one vertex property is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Coord(usize),
    Colour(usize),
    Skip,
}

/// Roles of the vertex properties; errors if `x`, `y` or `z` is absent or a list.
fn vertex_roles(vertex: &Element) -> Result<Vec<Role>, Kind> {
    let find = |name: &str| {
        vertex
            .props
            .iter()
            .position(|p| p.name == name && matches!(p.kind, PropKind::Scalar(_)))
    };
    let mut roles = vec![Role::Skip; vertex.props.len()];
    for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
        let i = find(axis).ok_or_else(|| {
            Kind::missing_field(axis, vertex.props.iter().map(|p| p.name.as_str()))
        })?;
        if let Some(r) = roles.get_mut(i) {
            *r = Role::Coord(k);
        }
    }
    // Colour only when all three channels are present; a lone `red` is treated as unknown data.
    if let (Some(r), Some(g), Some(b)) = (find("red"), find("green"), find("blue")) {
        for (k, i) in [r, g, b].into_iter().enumerate() {
            if let Some(role) = roles.get_mut(i) {
                *role = Role::Colour(k);
            }
        }
    }
    Ok(roles)
}

/// A colour channel: integers are clamped to 0..=255, floats are taken as 0..1.
fn channel(v: f64, scalar: Scalar) -> u8 {
    if scalar.is_float() {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    } else {
        v.clamp(0.0, 255.0) as u8
    }
}

fn parse(bytes: &[u8]) -> Result<PointCloud, Kind> {
    if bytes.is_empty() {
        return Err(Kind::Empty);
    }
    let (format, elements, body_offset) = parse_header(bytes)?;
    let vi = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| {
            Kind::missing_field("vertex (element)", elements.iter().map(|e| e.name.as_str()))
        })?;
    let (before, vertex) = (elements.get(..vi).unwrap_or_default(), elements.get(vi));
    let vertex = vertex.ok_or(Kind::Unsupported("internal: vertex element index".into()))?;
    let roles = vertex_roles(vertex)?;
    let body = bytes.get(body_offset..).unwrap_or_default();
    let (xyz, rgb) = match format {
        Format::BinaryLe => decode_binary(body, before, vertex, &roles)?,
        Format::Ascii => decode_ascii(body, before, vertex, &roles)?,
    };
    Ok(PointCloud::unorganized(xyz, rgb))
}

/// A bounds-checked little-endian cursor over the binary body.
struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    /// The next `len` bytes, or `None` (cursor unchanged) if fewer remain.
    fn take(&mut self, len: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(len)?;
        let b = self.data.get(self.pos..end)?;
        self.pos = end;
        Some(b)
    }

    /// A list's element count.
    fn list_len(&mut self, count: Scalar) -> Option<usize> {
        let b = self.take(count.size())?;
        usize::try_from(count.read_int(b)?).ok()
    }

    /// Skips one value of property kind `kind`; `None` if the data ends.
    fn skip(&mut self, kind: PropKind) -> Option<()> {
        match kind {
            PropKind::Scalar(s) => self.take(s.size()).map(drop),
            PropKind::List { count, item } => {
                let n = self.list_len(count)?;
                self.take(n.checked_mul(item.size())?).map(drop)
            }
        }
    }

    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }
}

/// Fewest bytes one element instance can occupy (lists count only their length prefix).
fn min_bytes(e: &Element) -> usize {
    e.props
        .iter()
        .map(|p| match p.kind {
            PropKind::Scalar(s) => s.size(),
            PropKind::List { count, .. } => count.size(),
        })
        .sum()
}

type Decoded = (Vec<[f32; 3]>, Vec<[u8; 3]>);

fn decode_binary(
    body: &[u8],
    before: &[Element],
    vertex: &Element,
    roles: &[Role],
) -> Result<Decoded, Kind> {
    let mut cur = Cursor { data: body, pos: 0 };
    for e in before {
        if e.props.is_empty() {
            continue; // occupies no bytes, however large its count
        }
        for i in 0..e.count {
            // Each instance consumes at least one byte, so this loop ends with the data.
            if e.props.iter().try_for_each(|p| cur.skip(p.kind)).is_none() {
                return Err(Kind::Truncated {
                    what: "PLY binary data before the vertex element",
                    unit: "elements",
                    expected: e.count,
                    found: i,
                });
            }
        }
    }
    let n = vertex.count;
    // Refuse a count the remaining bytes cannot hold before reserving memory for it.
    let need = n.saturating_mul(min_bytes(vertex));
    if need > cur.remaining() {
        return Err(Kind::Truncated {
            what: "PLY binary vertex data",
            unit: "bytes",
            expected: need,
            found: cur.remaining(),
        });
    }
    let mut xyz = Vec::with_capacity(n);
    let mut rgb = Vec::with_capacity(n);
    let truncated = |found| Kind::Truncated {
        what: "PLY binary vertex data",
        unit: "vertices",
        expected: n,
        found,
    };
    for i in 0..n {
        let mut p = [f32::NAN; 3];
        let mut c = [0u8; 3];
        for (prop, role) in vertex.props.iter().zip(roles) {
            match (prop.kind, *role) {
                (PropKind::Scalar(s), Role::Coord(k)) => {
                    let v = cur
                        .take(s.size())
                        .and_then(|b| s.read_f32(b))
                        .ok_or_else(|| truncated(i))?;
                    if let Some(slot) = p.get_mut(k) {
                        *slot = v;
                    }
                }
                (PropKind::Scalar(s), Role::Colour(k)) => {
                    let v = cur
                        .take(s.size())
                        .and_then(|b| s.read_f64(b))
                        .ok_or_else(|| truncated(i))?;
                    if let Some(slot) = c.get_mut(k) {
                        *slot = channel(v, s);
                    }
                }
                (kind, _) => cur.skip(kind).ok_or_else(|| truncated(i))?,
            }
        }
        xyz.push(normalise_missing(p));
        rgb.push(c);
    }
    Ok((xyz, rgb))
}

fn decode_ascii(
    body: &[u8],
    before: &[Element],
    vertex: &Element,
    roles: &[Role],
) -> Result<Decoded, Kind> {
    // Values are whitespace-separated; line breaks carry no meaning we need.
    let mut tokens = body
        .split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty());
    let list_len = |tok: &[u8]| {
        std::str::from_utf8(tok)
            .ok()
            .and_then(|t| t.parse::<usize>().ok())
    };
    for e in before {
        if e.props.is_empty() {
            continue;
        }
        for i in 0..e.count {
            let truncated = || Kind::Truncated {
                what: "PLY ascii data before the vertex element",
                unit: "elements",
                expected: e.count,
                found: i,
            };
            for p in &e.props {
                let tok = tokens.next().ok_or_else(truncated)?;
                if let PropKind::List { .. } = p.kind {
                    let len = list_len(tok).ok_or_else(|| Kind::BadValue {
                        point: i,
                        field: format!("{}.{}", e.name, p.name),
                        reason: "list length is not a non-negative integer".into(),
                    })?;
                    // Each skipped item consumes a token, so a huge length just runs out.
                    for _ in 0..len {
                        tokens.next().ok_or_else(truncated)?;
                    }
                }
            }
        }
    }
    let n = vertex.count;
    let per_vertex = vertex.props.len().max(1);
    // Each value needs a character and a separator: cap the reservation by what the text holds.
    let cap = n.min(body.len() / (2 * per_vertex) + 1);
    let mut xyz = Vec::with_capacity(cap);
    let mut rgb = Vec::with_capacity(cap);
    for i in 0..n {
        let truncated = || Kind::Truncated {
            what: "PLY ascii vertex data",
            unit: "vertices",
            expected: n,
            found: i,
        };
        let mut p = [f32::NAN; 3];
        let mut c = [0u8; 3];
        for (prop, role) in vertex.props.iter().zip(roles) {
            let tok = tokens.next().ok_or_else(truncated)?;
            let bad = |reason: String| Kind::BadValue {
                point: i,
                field: prop.name.clone(),
                reason,
            };
            let text = std::str::from_utf8(tok).map_err(|_| bad("value is not text".into()))?;
            let number = || {
                text.parse::<f64>()
                    .map_err(|_| bad(format!("`{}` is not a number", quote(text))))
            };
            match (prop.kind, *role) {
                (PropKind::Scalar(_), Role::Coord(k)) => {
                    let v = text
                        .parse::<f32>()
                        .map_err(|_| bad(format!("`{}` is not a number", quote(text))))?;
                    if let Some(slot) = p.get_mut(k) {
                        *slot = v;
                    }
                }
                (PropKind::Scalar(s), Role::Colour(k)) => {
                    let v = number()?;
                    if let Some(slot) = c.get_mut(k) {
                        *slot = channel(v, s);
                    }
                }
                (PropKind::List { .. }, _) => {
                    let len = list_len(tok)
                        .ok_or_else(|| bad("list length is not a non-negative integer".into()))?;
                    for _ in 0..len {
                        tokens.next().ok_or_else(truncated)?;
                    }
                }
                (PropKind::Scalar(_), Role::Skip) => {}
            }
        }
        xyz.push(normalise_missing(p));
        rgb.push(c);
    }
    Ok((xyz, rgb))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<PointCloud, CloudIoError> {
        parse_ply(s.as_bytes(), Path::new("t.ply"))
    }

    #[test]
    fn ascii_with_face_before_and_after_vertices() {
        let cloud = parse_str(
            "ply\nformat ascii 1.0\ncomment hi\nelement camera 1\nproperty list uchar float m\n\
             element vertex 2\nproperty double x\nproperty float y\nproperty int z\n\
             property float red\nproperty float green\nproperty float blue\nproperty uchar alpha\n\
             element face 1\nproperty list uchar int vertex_indices\nend_header\n\
             2 0.5 0.25\n1.5 2 3 1.0 0.5 0 255\nnan 1 1 0 0 2 9\n3 0 1 1\n",
        )
        .unwrap();
        assert_eq!((cloud.width, cloud.height), (2, 1));
        assert_eq!(cloud.xyz[0], [1.5, 2.0, 3.0]);
        assert_eq!(cloud.rgb[0], [255, 128, 0]);
        assert!(cloud.xyz[1].iter().all(|v| v.is_nan()));
        assert_eq!(cloud.rgb[1], [0, 0, 255]);
    }

    #[test]
    fn binary_without_colour() {
        let mut data = b"ply\r\nformat binary_little_endian 1.0\r\nelement vertex 2\r\n\
                         property float x\r\nproperty float y\r\nproperty float z\r\n\
                         property list uchar int extra\r\nend_header\r\n"
            .to_vec();
        for i in 0..2u8 {
            for v in [1.0f32, 2.0, f32::from(i)] {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.push(i);
            for _ in 0..i {
                data.extend_from_slice(&7i32.to_le_bytes());
            }
        }
        let cloud = parse_ply(&data, Path::new("b.ply")).unwrap();
        assert_eq!(cloud.xyz, vec![[1.0, 2.0, 0.0], [1.0, 2.0, 1.0]]);
        assert_eq!(cloud.rgb, vec![[0; 3]; 2]);
        // Cut inside the second vertex's list.
        let err = parse_ply(data.get(..data.len() - 2).unwrap(), Path::new("b.ply")).unwrap_err();
        assert!(
            matches!(
                err.kind,
                Kind::Truncated {
                    unit: "vertices",
                    found: 1,
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn header_errors() {
        let e = parse_str("plx\n").unwrap_err();
        assert!(e.to_string().contains("not a PLY file"), "{e}");
        let e = parse_str("ply\nformat binary_big_endian 1.0\nend_header\n").unwrap_err();
        assert!(matches!(e.kind, Kind::Unsupported(_)), "{e}");
        let e =
            parse_str("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n").unwrap_err();
        assert!(e.to_string().contains("end_header"), "{e}");
        let e = parse_str("ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n")
            .unwrap_err();
        assert!(
            e.to_string().contains("unknown property type `half`"),
            "{e}"
        );
        let e =
            parse_str("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n")
                .unwrap_err();
        assert!(
            matches!(&e.kind, Kind::MissingField { field, .. } if field == "y"),
            "{e}"
        );
        let e = parse_str("ply\nformat ascii 1.0\nelement face 1\nend_header\n").unwrap_err();
        assert!(e.to_string().contains("vertex"), "{e}");
    }

    #[test]
    fn ascii_bad_values() {
        let h = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                 property float z\nend_header\n";
        let e = parse_str(&format!("{h}1 2 3\n4 five 6\n")).unwrap_err();
        assert!(
            matches!(&e.kind, Kind::BadValue { point: 1, field, .. } if field == "y"),
            "{e}"
        );
        let e = parse_str(&format!("{h}1 2 3\n4 5\n")).unwrap_err();
        assert!(
            matches!(
                e.kind,
                Kind::Truncated {
                    expected: 2,
                    found: 1,
                    ..
                }
            ),
            "{e}"
        );
    }
}
