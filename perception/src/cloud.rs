//! The point cloud of one RGB-D frame: XYZ in metres (camera optical frame for Kinect data),
//! 8-bit RGB, NaN coordinates for missing points, an optional per-point label.
//!
//! A cloud is *organized* when `height > 1`: point `i` is pixel `(u, v) = (i % width, i / width)`
//! of the depth image, which segmentation exploits (thesis §1.3, §2.1).

/// One XYZRGB frame, organized (`width × height`, row-major) or unorganized (`height == 1`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Columns of the depth image; the point count when unorganized.
    pub width: usize,
    /// Rows of the depth image; 1 when unorganized.
    pub height: usize,
    /// Coordinates in metres; all three NaN for a missing point.
    pub xyz: Vec<[f32; 3]>,
    /// Colour of each point, `[r, g, b]`.
    pub rgb: Vec<[u8; 3]>,
    /// Optional per-point label (a PCD `label` field, e.g. mOSD object ids).
    pub labels: Option<Vec<u32>>,
}

impl PointCloud {
    /// An unorganized cloud from coordinates and colours of equal length.
    pub fn unorganized(xyz: Vec<[f32; 3]>, rgb: Vec<[u8; 3]>) -> Self {
        let width = xyz.len();
        Self {
            width,
            height: 1,
            xyz,
            rgb,
            labels: None,
        }
    }

    /// Number of points, missing ones included.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// True when the cloud holds no point.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }

    /// True for a depth-image-shaped cloud (`height > 1`).
    pub fn is_organized(&self) -> bool {
        self.height > 1 && self.width * self.height == self.xyz.len()
    }

    /// Number of points with finite coordinates.
    pub fn finite_count(&self) -> usize {
        self.xyz.iter().filter(|p| is_finite(p)).count()
    }
}

/// True when all three coordinates are finite (a measured point).
#[inline]
pub fn is_finite(p: &[f32; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}
