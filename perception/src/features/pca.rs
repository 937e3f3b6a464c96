//! Principal component analysis of a point set by SVD (thesis appendix A).
//!
//! Appendix A takes the SVD `X = U Σ Vᵀ` of the centred n×3 data matrix: `V` rotates the base
//! frame onto the principal axes and `Σ/√n` holds the standard deviations along them. The 3×3
//! scatter matrix `XᵀX = V Σ² Vᵀ` has the same `V` and the squared singular values, so we take
//! the SVD of the covariance `XᵀX / n` (nalgebra): one pass over the points, exact same axes, and
//! a constant-size decomposition instead of an n×3 one.

use nalgebra::{Matrix3, SVD, Vector3};

/// Principal axes of a point set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pca {
    /// Centre of gravity.
    pub centroid: Vector3<f64>,
    /// Principal axes as columns, by decreasing standard deviation; right-handed, and each axis's
    /// largest component positive, so the frame is deterministic.
    pub axes: Matrix3<f64>,
    /// Standard deviation along each axis (population, divided by n), decreasing.
    pub std_dev: [f64; 3],
    /// Number of points.
    pub count: usize,
}

/// Running sums for a PCA, shifted by the first point so large coordinates lose no precision.
/// The six distinct entries of the scatter matrix are kept as scalars: this loop runs for every
/// point of every object, and plain sums are several times faster than 3×3 outer products.
#[derive(Debug, Clone, Copy, Default)]
pub struct Moments {
    origin: Option<[f64; 3]>,
    /// Σd, then Σ xx, xy, xz, yy, yz, zz of d = p − origin.
    s: [f64; 9],
    count: usize,
}

impl Moments {
    /// Empty sums about a fixed origin (a point of the set, for precision): the hot loops of
    /// the feature extraction then need no first-point check.
    pub fn with_origin(p: &[f32; 3]) -> Self {
        Self {
            origin: Some([p[0] as f64, p[1] as f64, p[2] as f64]),
            ..Self::default()
        }
    }

    /// Adds `count` points given by their sums about the origin (set by [`Self::with_origin`]):
    /// Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz.
    pub fn add_centred_sums(&mut self, sums: &[f64; 9], count: usize) {
        for k in 0..9 {
            self.s[k] += sums[k];
        }
        self.count += count;
    }

    /// Adds a block of points (a few hundred at most) about the origin set by
    /// [`Self::with_origin`]: the sums run in `f32` within the block, in registers, and are
    /// carried in `f64` between blocks, which for metre-scale coordinates is as precise as `f64`
    /// throughout and several times faster.
    #[inline]
    pub fn add_block_f32<'a>(&mut self, points: impl Iterator<Item = &'a [f32; 3]>) {
        let o = self.origin.unwrap_or_default().map(|v| v as f32);
        let mut acc = [0.0f32; 9];
        let mut count = 0usize;
        for p in points {
            let (x, y, z) = (p[0] - o[0], p[1] - o[1], p[2] - o[2]);
            acc[0] += x;
            acc[1] += y;
            acc[2] += z;
            acc[3] += x * x;
            acc[4] += x * y;
            acc[5] += x * z;
            acc[6] += y * y;
            acc[7] += y * z;
            acc[8] += z * z;
            count += 1;
        }
        if self.origin.is_none() {
            self.origin = Some([0.0; 3]);
        }
        self.add_centred_sums(&acc.map(|v| v as f64), count);
    }

    /// Adds one point.
    #[inline]
    pub fn push(&mut self, p: Vector3<f64>) {
        self.push_array([p.x, p.y, p.z]);
    }

    #[inline]
    fn push_array(&mut self, p: [f64; 3]) {
        let o = *self.origin.get_or_insert(p);
        let (x, y, z) = (p[0] - o[0], p[1] - o[1], p[2] - o[2]);
        self.add_centred_sums(&[x, y, z, x * x, x * y, x * z, y * y, y * z, z * z], 1);
    }

    /// Number of points added.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Mean and covariance (population), or `None` with no points.
    pub fn mean_cov(&self) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let o = Vector3::from(self.origin?);
        let n = self.count as f64;
        let s = &self.s;
        let m = Vector3::new(s[0], s[1], s[2]) / n;
        let scatter = Matrix3::new(s[3], s[4], s[5], s[4], s[6], s[7], s[5], s[7], s[8]);
        let cov = scatter / n - m * m.transpose();
        Some((o + m, cov))
    }

    /// The PCA of the points added, or `None` with no points or non-finite sums.
    pub fn pca(&self) -> Option<Pca> {
        let (centroid, cov) = self.mean_cov()?;
        if !cov.iter().all(|v| v.is_finite()) {
            return None;
        }
        let svd = SVD::try_new(cov, true, false, f64::EPSILON, 200)?;
        let u = svd.u?;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        let mut axes = Matrix3::zeros();
        let mut std_dev = [0.0; 3];
        for (k, &j) in order.iter().enumerate() {
            let mut a: Vector3<f64> = u.column(j).into();
            let imax = a.iamax();
            if a[imax] < 0.0 {
                a = -a;
            }
            axes.set_column(k, &a);
            std_dev[k] = svd.singular_values[j].max(0.0).sqrt();
        }
        // Right-handed: the third axis follows from the first two.
        let third = axes.column(0).cross(&axes.column(1));
        axes.set_column(2, &third);
        Some(Pca {
            centroid,
            axes,
            std_dev,
            count: self.count,
        })
    }
}

/// PCA of the given points.
pub fn pca(points: impl IntoIterator<Item = Vector3<f64>>) -> Option<Pca> {
    let mut m = Moments::default();
    for p in points {
        m.push(p);
    }
    m.pca()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_axes_of_an_elongated_cloud() {
        // A 2 × 0.5 × 0.1 grid along a rotated frame.
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 1.1);
        let mut pts = Vec::new();
        for i in 0..21 {
            for j in 0..6 {
                for k in 0..2 {
                    let local = Vector3::new(
                        i as f64 * 0.1 - 1.0,
                        j as f64 * 0.1 - 0.25,
                        k as f64 * 0.1 - 0.05,
                    );
                    pts.push(r * local + Vector3::new(5.0, -3.0, 2.0));
                }
            }
        }
        let p = pca(pts).unwrap_or_else(|| panic!("no pca"));
        assert!((p.centroid - Vector3::new(5.0, -3.0, 2.0)).norm() < 1e-9);
        let x = r * Vector3::x();
        assert!((p.axes.column(0).dot(&x).abs() - 1.0).abs() < 1e-9);
        assert!(p.std_dev[0] > p.std_dev[1] && p.std_dev[1] > p.std_dev[2]);
        assert!((p.std_dev[2] - 0.05).abs() < 1e-9);
        assert!((p.axes.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn empty_has_no_pca() {
        assert!(pca(std::iter::empty()).is_none());
    }
}
