//! The thesis's four global feature sets of an isolated object (§2.3): PCA bounding-box size,
//! PCA standard deviations, mean colour and colour variance in HSV-cartesian form, each 3-D, which
//! make the 12-D vector of `design.md`. Split features (§2.4) and other colour spaces (§2.2) are
//! in [`split`] and [`colour`].

pub mod colour;
pub mod pca;
pub mod split;

use crate::cloud::PointCloud;
use nalgebra::{Matrix3, Vector3};
use pca::{Moments, Pca};

/// Number of features in the global vector.
pub const FEATURE_DIM: usize = 12;

/// Names of the 12 features, in vector order.
pub const FEATURE_NAMES: [&str; FEATURE_DIM] = [
    "size_1",
    "size_2",
    "size_3",
    "std_1",
    "std_2",
    "std_3",
    "hsv_x",
    "hsv_y",
    "hsv_v",
    "hsv_var_x",
    "hsv_var_y",
    "hsv_var_v",
];

/// The four feature sets of §2.3 plus the geometry they came from.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GlobalFeatures {
    /// Extents of the smallest PCA-aligned bounding box (m), descending.
    pub size: [f64; 3],
    /// Standard deviations along the principal axes (m), descending.
    pub std_dev: [f64; 3],
    /// Mean colour `(S·cos H, S·sin H, V)`.
    pub hsv_mean: [f64; 3],
    /// Variance of the colour along the same three axes.
    pub hsv_var: [f64; 3],
}

impl GlobalFeatures {
    /// The 12-D vector in `design.md` order.
    pub fn to_vector(&self) -> [f64; FEATURE_DIM] {
        let mut v = [0.0; FEATURE_DIM];
        v[0..3].copy_from_slice(&self.size);
        v[3..6].copy_from_slice(&self.std_dev);
        v[6..9].copy_from_slice(&self.hsv_mean);
        v[9..12].copy_from_slice(&self.hsv_var);
        v
    }
}

/// Features and geometry of one object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectFeatures {
    /// The 12 global features.
    pub features: GlobalFeatures,
    /// Centroid in the cloud's frame.
    pub centroid: Vector3<f64>,
    /// Principal axes (columns), by decreasing spread.
    pub axes: Matrix3<f64>,
    /// Points used.
    pub point_count: usize,
}

/// Features of the points `indices` of `cloud`; `None` for an empty or degenerate set.
/// Indices outside the cloud are skipped.
///
/// Compiled also for AVX2/FMA and AVX-512 and chosen at run time (`multiversion`): the colour
/// and moment loops vectorise twice as wide there, and a build stays portable to any x86-64.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl+avx2+avx+fma",
    "x86_64+avx2+avx+fma",
))]
#[allow(unsafe_code)]
pub fn extract(cloud: &PointCloud, indices: &[u32]) -> Option<ObjectFeatures> {
    let (xyz, rgb) = (&cloud.xyz[..], &cloud.rgb[..]);
    let n = xyz.len().min(rgb.len());
    // Moments over blocks of 256 points (position about the first point, then colour), then one
    // more pass for the bounding box.
    let first = indices.iter().find(|&&i| (i as usize) < n)?;
    let o = xyz[*first as usize];
    let mut m = Moments::with_origin(&o);
    let mut colour = ColourMoments::default();
    let mut block_colours: Vec<[u8; 3]> = Vec::with_capacity(256);
    let mut block_hsv: Vec<[f32; 3]> = Vec::with_capacity(256);
    for block in indices.chunks(256) {
        m.add_block_f32(
            block
                .iter()
                .filter(|&&i| (i as usize) < n)
                .map(|&i| &xyz[i as usize]),
        );
        // Gather the block's colours, convert them in one vectorised pass, then sum.
        block_colours.clear();
        block_colours.extend(
            block
                .iter()
                .filter(|&&i| (i as usize) < n)
                .map(|&i| rgb[i as usize]),
        );
        colour::hsv_cartesian_block(&block_colours, &mut block_hsv);
        let mut sum = [0.0f32; 3];
        let mut sq = [0.0f32; 3];
        for c in &block_hsv {
            for k in 0..3 {
                sum[k] += c[k];
                sq[k] += c[k] * c[k];
            }
        }
        colour.add_sums(&sum, &sq, block_hsv.len());
    }
    let pca = m.pca()?;
    let size = bounding_box_size(&pca, indices.iter().filter_map(|&i| xyz.get(i as usize)));
    let (hsv_mean, hsv_var) = colour.mean_var()?;
    Some(ObjectFeatures {
        features: GlobalFeatures {
            size,
            std_dev: pca.std_dev,
            hsv_mean,
            hsv_var,
        },
        centroid: pca.centroid,
        axes: pca.axes,
        point_count: pca.count,
    })
}

/// Running sums of HSV-cartesian colours (values in [-1, 1], so plain f64 sums are exact enough).
#[derive(Debug, Clone, Copy, Default)]
struct ColourMoments {
    sum: [f64; 3],
    sq: [f64; 3],
    n: usize,
}

impl ColourMoments {
    fn add_sums(&mut self, sum: &[f32; 3], sq: &[f32; 3], n: usize) {
        for k in 0..3 {
            self.sum[k] += sum[k] as f64;
            self.sq[k] += sq[k] as f64;
        }
        self.n += n;
    }

    fn mean_var(&self) -> Option<([f64; 3], [f64; 3])> {
        if self.n == 0 {
            return None;
        }
        let nf = self.n as f64;
        let mean = self.sum.map(|s| s / nf);
        let mut var = [0.0; 3];
        for k in 0..3 {
            var[k] = (self.sq[k] / nf - mean[k] * mean[k]).max(0.0);
        }
        Some((mean, var))
    }
}

/// Extents along the principal axes (§2.3: rotate the object onto its principal axes, then the
/// smallest box is the min and max on each axis), sorted descending.
pub fn bounding_box_size<'a>(pca: &Pca, points: impl Iterator<Item = &'a [f32; 3]>) -> [f64; 3] {
    // Projections in f32 about the centroid: millimetre-scale objects within metres of the
    // camera need no more, and the loop vectorises.
    let a = pca.axes.map(|v| v as f32);
    let c = pca.centroid.map(|v| v as f32);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        let d = [p[0] - c.x, p[1] - c.y, p[2] - c.z];
        for k in 0..3 {
            let q = a[(0, k)] * d[0] + a[(1, k)] * d[1] + a[(2, k)] * d[2];
            lo[k] = lo[k].min(q);
            hi[k] = hi[k].max(q);
        }
    }
    let mut size = [0.0; 3];
    for k in 0..3 {
        size[k] = (hi[k] - lo[k]).max(0.0) as f64;
    }
    size.sort_by(|a, b| b.total_cmp(a));
    size
}
