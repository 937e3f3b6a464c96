//! `sensor_msgs/msg/PointCloud2` into a [`Cloud`] (the pipeline's point cloud layout).
//!
//! The layout is read from the message, as ROS's own `sensor_msgs::PointCloud2Iterator` does:
//! fields by name and offset, any `point_step` and `row_step` padding, either byte order.
//! `x`, `y`, `z` are `FLOAT32` (or `FLOAT64`); colour is a packed `rgb`/`rgba` field (`FLOAT32`
//! or `UINT32` holding `0x00RRGGBB`, PCL's convention) or separate `r`, `g`, `b` (`UINT8`, or
//! `FLOAT32` in 0–1). A cloud without colour is grey (128): the colour features then carry no
//! information, which the model treats like any grey object.
//!
//! A point with a non-finite coordinate (`is_dense` false) is missing: all three NaN, as the PCD
//! reader gives it. So is a point at exactly (0, 0, 0), which some drivers write for no depth;
//! no real point lies at the camera's centre.

use crate::msg::{PointCloud2, PointField, datatype};

/// A camera frame's points as the pipeline takes them (`cartomatic_perception::PointCloud`'s
/// layout, moved into one without a copy): row-major when `height > 1`, coordinates in metres
/// with all three NaN for a missing point, 8-bit RGB. This crate links no perception code.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cloud {
    /// Columns.
    pub width: usize,
    /// Rows (1 when unorganized).
    pub height: usize,
    /// Coordinates (m).
    pub xyz: Vec<[f32; 3]>,
    /// Colours.
    pub rgb: Vec<[u8; 3]>,
}

impl Cloud {
    /// Points, missing ones included.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// True when there is no point.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }

    /// Points with three finite coordinates.
    pub fn finite_count(&self) -> usize {
        self.xyz
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .count()
    }
}

/// Most points in one cloud (4096 × 4096): past it a message is refused, not allocated.
pub const MAX_POINTS: usize = 1 << 24;

/// Why a cloud was not converted; [`CloudError::kind`] is its counter label.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CloudError {
    /// No point (`width × height` is 0).
    #[error("empty cloud ({width} × {height})")]
    Empty {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// More points than [`MAX_POINTS`].
    #[error("cloud of {0} points: more than {MAX_POINTS}")]
    TooLarge(u64),
    /// `x`, `y` or `z` missing.
    #[error("cloud has no {0:?} field")]
    MissingField(&'static str),
    /// A field used here of a datatype it cannot have, or unknown.
    #[error("field {name:?} has datatype {datatype} (count {count}), not one this reader takes")]
    FieldType {
        /// The field.
        name: String,
        /// Its datatype.
        datatype: u8,
        /// Its count.
        count: u32,
    },
    /// A field past the end of its point, or rows shorter than their points.
    #[error("layout: {0}")]
    Layout(String),
    /// `data` shorter than `row_step × height`.
    #[error("data has {got} bytes, row_step × height is {want}")]
    ShortData {
        /// Bytes present.
        got: usize,
        /// Bytes the header promises.
        want: u64,
    },
}

impl CloudError {
    /// The counter label of this error.
    pub fn kind(&self) -> &'static str {
        match self {
            CloudError::Empty { .. } => "cloud_empty",
            CloudError::TooLarge(_) => "cloud_too_large",
            CloudError::MissingField(_) => "cloud_missing_field",
            CloudError::FieldType { .. } => "cloud_field_type",
            CloudError::Layout(_) => "cloud_layout",
            CloudError::ShortData { .. } => "cloud_short_data",
        }
    }
}

/// How one scalar is read out of a point.
#[derive(Debug, Clone, Copy)]
struct Scalar {
    offset: usize,
    datatype: u8,
}

#[derive(Debug, Clone, Copy)]
enum Colour {
    Packed(usize),
    Channels([Scalar; 3]),
    Grey,
}

fn find<'f>(fields: &'f [PointField<'_>], name: &str) -> Option<&'f PointField<'f>> {
    fields.iter().find(|f| f.name == name)
}

/// Checks `f` fits in a point of `point_step` bytes and has one of `allowed` datatypes.
fn scalar(f: &PointField<'_>, allowed: &[u8], point_step: usize) -> Result<Scalar, CloudError> {
    let bad = || CloudError::FieldType {
        name: f.name.to_string(),
        datatype: f.datatype,
        count: f.count,
    };
    // count 0 is what some writers put for a scalar; more than one element is not a scalar.
    if !allowed.contains(&f.datatype) || f.count > 1 {
        return Err(bad());
    }
    let size = datatype::size(f.datatype).ok_or_else(bad)?;
    let offset = f.offset as usize;
    if offset.saturating_add(size) > point_step {
        return Err(CloudError::Layout(format!(
            "field {:?} at offset {offset} ({size} bytes) past point_step {point_step}",
            f.name
        )));
    }
    Ok(Scalar {
        offset,
        datatype: f.datatype,
    })
}

const COORDINATE: &[u8] = &[datatype::FLOAT32, datatype::FLOAT64];

/// Converts `msg` into a cloud (organized when `height > 1`).
pub fn to_point_cloud(msg: &PointCloud2<'_>) -> Result<Cloud, CloudError> {
    let (width, height) = (msg.width as usize, msg.height as usize);
    let points = u64::from(msg.width) * u64::from(msg.height);
    if points == 0 {
        return Err(CloudError::Empty {
            width: msg.width,
            height: msg.height,
        });
    }
    if points > MAX_POINTS as u64 {
        return Err(CloudError::TooLarge(points));
    }
    let point_step = msg.point_step as usize;
    let row_step = msg.row_step as usize;
    let coordinate = |name: &'static str| {
        let f = find(&msg.fields, name).ok_or(CloudError::MissingField(name))?;
        scalar(f, COORDINATE, point_step)
    };
    let xyz = [coordinate("x")?, coordinate("y")?, coordinate("z")?];
    let colour = match find(&msg.fields, "rgb").or_else(|| find(&msg.fields, "rgba")) {
        Some(f) => Colour::Packed(
            scalar(
                f,
                &[datatype::FLOAT32, datatype::UINT32, datatype::INT32],
                point_step,
            )?
            .offset,
        ),
        None => match (
            find(&msg.fields, "r"),
            find(&msg.fields, "g"),
            find(&msg.fields, "b"),
        ) {
            (Some(r), Some(g), Some(b)) => {
                let c = |f| scalar(f, &[datatype::UINT8, datatype::FLOAT32], point_step);
                Colour::Channels([c(r)?, c(g)?, c(b)?])
            }
            _ => Colour::Grey,
        },
    };
    let row_bytes = width
        .checked_mul(point_step)
        .ok_or_else(|| CloudError::Layout("width × point_step overflows".into()))?;
    if row_step < row_bytes {
        return Err(CloudError::Layout(format!(
            "row_step {row_step} shorter than width {width} × point_step {point_step}"
        )));
    }
    let want = u64::from(msg.row_step) * u64::from(msg.height);
    if (msg.data.len() as u64) < want {
        return Err(CloudError::ShortData {
            got: msg.data.len(),
            want,
        });
    }
    let mut cloud = Cloud {
        width,
        height,
        xyz: Vec::with_capacity(width * height),
        rgb: Vec::with_capacity(width * height),
    };
    if msg.is_bigendian {
        fill::<true>(&mut cloud, &msg.data, row_step, point_step, xyz, colour);
    } else {
        fill::<false>(&mut cloud, &msg.data, row_step, point_step, xyz, colour);
    }
    Ok(cloud)
}

#[inline(always)]
fn bytes<const N: usize>(p: &[u8], offset: usize) -> [u8; N] {
    let mut b = [0; N];
    if let Some(s) = p.get(offset..offset + N) {
        b.copy_from_slice(s);
    }
    b
}

#[inline(always)]
fn read<const BE: bool>(p: &[u8], s: Scalar) -> f64 {
    macro_rules! num {
        ($t:ty, $n:literal) => {{
            let b = bytes::<$n>(p, s.offset);
            if BE {
                <$t>::from_be_bytes(b) as f64
            } else {
                <$t>::from_le_bytes(b) as f64
            }
        }};
    }
    match s.datatype {
        datatype::FLOAT32 => num!(f32, 4),
        datatype::FLOAT64 => num!(f64, 8),
        datatype::UINT8 => f64::from(p.get(s.offset).copied().unwrap_or(0)),
        _ => f64::NAN,
    }
}

fn channel<const BE: bool>(p: &[u8], s: Scalar) -> u8 {
    let v = read::<BE>(p, s);
    if s.datatype == datatype::FLOAT32 {
        (v * 255.0).round().clamp(0.0, 255.0) as u8
    } else {
        v.clamp(0.0, 255.0) as u8
    }
}

fn fill<const BE: bool>(
    cloud: &mut Cloud,
    data: &[u8],
    row_step: usize,
    point_step: usize,
    xyz: [Scalar; 3],
    colour: Colour,
) {
    let (width, height) = (cloud.width, cloud.height);
    for row in 0..height {
        let start = row * row_step;
        let row_data = &data[start..start + width * point_step];
        for p in row_data.chunks_exact(point_step) {
            let x = read::<BE>(p, xyz[0]) as f32;
            let y = read::<BE>(p, xyz[1]) as f32;
            let z = read::<BE>(p, xyz[2]) as f32;
            let missing = !(x.is_finite() && y.is_finite() && z.is_finite())
                || (x == 0.0 && y == 0.0 && z == 0.0);
            cloud
                .xyz
                .push(if missing { [f32::NAN; 3] } else { [x, y, z] });
            cloud.rgb.push(match colour {
                Colour::Packed(offset) => {
                    let b = bytes::<4>(p, offset);
                    let v = if BE {
                        u32::from_be_bytes(b)
                    } else {
                        u32::from_le_bytes(b)
                    };
                    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
                }
                Colour::Channels([r, g, b]) => [
                    channel::<BE>(p, r),
                    channel::<BE>(p, g),
                    channel::<BE>(p, b),
                ],
                Colour::Grey => [128; 3],
            });
        }
    }
}

/// The `PointCloud2` of `cloud` in `frame_id` at `stamp`: `x`, `y`, `z` `FLOAT32` and a packed
/// `rgb` `FLOAT32` (PCL's `PointXYZRGB` layout, 16 bytes a point), little endian. What the
/// agent writes into its recordings and the tests' peer reads.
pub fn from_point_cloud<'a>(
    cloud: &Cloud,
    frame_id: &'a str,
    stamp: crate::msg::Time,
) -> PointCloud2<'a> {
    let field = |name: &'static str, offset: u32| PointField {
        name: name.into(),
        offset,
        datatype: datatype::FLOAT32,
        count: 1,
    };
    let mut data = Vec::with_capacity(cloud.len() * 16);
    for (p, c) in cloud.xyz.iter().zip(&cloud.rgb) {
        for v in p {
            data.extend_from_slice(&v.to_le_bytes());
        }
        let rgb = (u32::from(c[0]) << 16) | (u32::from(c[1]) << 8) | u32::from(c[2]);
        data.extend_from_slice(&rgb.to_le_bytes());
    }
    let (width, height) = (cloud.width as u32, cloud.height as u32);
    PointCloud2 {
        header: crate::msg::Header {
            stamp,
            frame_id: frame_id.into(),
        },
        height,
        width,
        fields: vec![
            field("x", 0),
            field("y", 4),
            field("z", 8),
            field("rgb", 12),
        ],
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * width,
        data: data.into(),
        is_dense: cloud.finite_count() == cloud.len(),
    }
}
