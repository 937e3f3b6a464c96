//! Gaussian RBF networks with the split-and-merge learning algorithm (thesis §3.5-3.6).
//!
//! Each class and feature set gets a set of oriented, anisotropic Gaussians (eq. 3.13):
//! `y = exp(−Σ_i ((x − c)·r_i)² / 2σ_i²)`. `FitGauss` (Algorithm 3) fits one to a set of points
//! by SVD of the centred points: centre of gravity, rotation `V`, standard deviations `S / √n`.
//! `SplitAndMerge` (Algorithm 4) splits the points in two where their first principal
//! component is zero and recurses while both halves keep at least `min_points` points; a split
//! stands only when the halves' total volume (the product of their standard deviations) is not
//! larger than the whole's.
//!
//! Membership: a point is in a Gaussian when its output is at least `exp(−k²/2)` (§5.3.2:
//! k = 4.5 or 5.5), that is when its Mahalanobis distance `d` in the Gaussian's frame is at
//! most k. A network's output is `2^(−(d_min/k)²)` for the nearest of its Gaussians: 1 at a
//! centre, 0.5 exactly on the membership boundary, so the Algorithm 1 decision (every network
//! ≥ 0.5) and the score (the smallest of the class's networks) read as for the conventional
//! networks.
//!
//! Choices where the thesis is silent:
//! - Algorithm 4's stopping test `size(SubDist1) and size(SubDist2) ≤ Threshold` is read with
//!   the "minimum 10 points per Gaussian": a split is tried only when both halves have at
//!   least `min_points` points.
//! - Standard deviations are floored at `min_sigma` (normalised units: 0.1 of the training
//!   set's spread): a class whose points lie in a plane (a box's third size, a constant colour)
//!   would otherwise give a Gaussian of zero width and zero volume, and the small Gaussians of a
//!   deep split would accept nothing but their own points. On the simulated database, floors of
//!   0.02, 0.05, 0.1 and 0.2 give CR 75, 84, 93 and 99 % at FP 18, 28, 31 and 45 % (k = 4.5).
//!
//! Beyond the thesis's feature sets ([`crate::Preset`]: `scaled`, the default for any layout
//! but the thesis's `3,3,3,3`), three settings follow each feature set's dimension `d`:
//! - the membership radius: the distance a point of the Gaussian reaches with the probability
//!   the thesis's k gives in 3-D, `k_d = sqrt(χ²_d⁻¹(F_χ²₃(k²)))` (k = 4.5: 4.5 in 3-D, 4.76 in
//!   4-D, 6.31 in 13-D, 10.6 in 64-D), since `d²` of a Gaussian's own points is χ²_d;
//! - the fewest points per Gaussian, at least `2d` (a Gaussian fitted to fewer than `d + 1`
//!   points is flat along the missing axes, and its floor then refuses the class's own points);
//! - each Gaussian's variances shrunk towards their mean, `σ_i² ← (1 − α) σ_i² + α mean(σ²)`
//!   with `α = min(1, d / 4n)` for `n` points: the sample covariance's error grows with `d/n`
//!   (its eigenvalues spread by `(1 ± sqrt(d/n))²`), and shrinking it is the usual cure
//!   (regularised discriminant analysis). Measured on iris, wine and digits (`docs/results.md`):
//!   α = d/4n keeps the true class in the set as often as 1-NN at FP under 50 %; no shrinkage
//!   gives digits a CR of 76 %, α = d/2n an FP of 74 %, Ledoit-Wolf's intensity one of 87 %.

use super::{ClassifyError, Dataset, FeatureSets, Prediction, positive};
use nalgebra::{DMatrix, DVector};

/// Split-and-merge hyper-parameters (§5.3.2).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitMergeParams {
    /// Fewest points per Gaussian (the thesis: 10).
    pub min_points: usize,
    /// Membership threshold `exp(−k²/2)` as its k (§5.3.2: 4.5 and 5.5), for a 3-D feature set;
    /// with the scaled settings, the radius of a `d`-D set is the χ² equivalent (module doc).
    pub k: f64,
    /// Least standard deviation of a Gaussian along any axis (normalised units).
    pub min_sigma: f64,
    /// The thesis's settings or the scaled ones (module doc).
    pub preset: crate::Preset,
}

impl Default for SplitMergeParams {
    fn default() -> Self {
        Self {
            min_points: 10,
            k: 4.5,
            min_sigma: 0.1,
            preset: crate::Preset::Auto,
        }
    }
}

/// The membership radius of a `dim`-D feature set equivalent to radius `k` in 3-D: the
/// `d²` quantile of χ²_dim at the probability of χ²₃ below `k²`.
pub fn scaled_radius(k: f64, dim: usize) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    if dim == 3 {
        return k;
    }
    let (Ok(three), Ok(d)) = (ChiSquared::new(3.0), ChiSquared::new(dim as f64)) else {
        return k;
    };
    // The upper tail, so that far tails (k = 5.5: 1e-6) keep their precision.
    let tail = three.sf(k * k);
    let r2 = d.inverse_cdf(1.0 - tail);
    if r2.is_finite() && r2 > 0.0 {
        r2.sqrt()
    } else {
        k
    }
}

/// The settings actually used on one feature set of `dim` columns.
#[derive(Debug, Clone, Copy)]
struct SetRule {
    min_points: usize,
    min_sigma: f64,
    /// Shrink the variances with α = min(1, dim / 4n).
    shrink: bool,
}

impl SplitMergeParams {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), ClassifyError> {
        positive("k", self.k)?;
        positive("min_sigma", self.min_sigma)?;
        if self.min_points < 2 {
            return Err(ClassifyError::param(
                "min_points",
                self.min_points,
                "must be at least 2 (a Gaussian needs a spread)",
            ));
        }
        Ok(())
    }
}

/// One oriented Gaussian (eq. 3.13).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gauss {
    /// Centre of gravity.
    pub centre: Vec<f64>,
    /// Principal axes, row-major: row `i` is axis `r_i` (a column of `V`).
    pub axes: Vec<f64>,
    /// Standard deviation along each axis.
    pub sigma: Vec<f64>,
    /// Points it was fitted to.
    pub points: usize,
}

impl Gauss {
    /// Algorithm 3 (FitGauss) on `points` (`dim` columns each).
    pub fn fit(points: &[&[f64]], dim: usize, min_sigma: f64) -> Self {
        Self::fit_shrunk(points, dim, min_sigma, false)
    }

    /// [`Gauss::fit`], with the variances shrunk towards their mean when `shrink` (the scaled
    /// settings, module doc) before the floor.
    pub fn fit_shrunk(points: &[&[f64]], dim: usize, min_sigma: f64, shrink: bool) -> Self {
        let n = points.len().max(1);
        let mut centre = vec![0.0; dim];
        for p in points {
            for (c, v) in centre.iter_mut().zip(p.iter()) {
                *c += v / n as f64;
            }
        }
        let m = DMatrix::from_fn(points.len(), dim, |i, j| points[i][j] - centre[j]);
        let svd = m.svd(false, true);
        let mut axes = vec![0.0; dim * dim];
        let mut sigma = vec![min_sigma; dim];
        // Variances along the axes found (the others are 0: fewer points than dimensions).
        let mut var = vec![0.0; dim];
        for (v, s) in var.iter_mut().zip(svd.singular_values.iter()) {
            *v = s * s / n as f64;
        }
        if shrink {
            let alpha = (dim as f64 / (4.0 * n as f64)).min(1.0);
            let mean = var.iter().sum::<f64>() / dim as f64;
            for v in &mut var {
                *v = (1.0 - alpha) * *v + alpha * mean;
            }
        }
        match svd.v_t {
            Some(vt) => {
                for i in 0..vt.nrows().min(dim) {
                    for j in 0..dim {
                        axes[i * dim + j] = vt[(i, j)];
                    }
                }
                for (s, v) in sigma.iter_mut().zip(&var) {
                    *s = v.sqrt().max(min_sigma);
                }
                // Fewer points than dimensions: complete the basis with unit vectors
                // orthogonal to the axes found (Gram-Schmidt), at the floor width.
                let found = vt.nrows().min(dim);
                let mut next = 0;
                for i in found..dim {
                    while next < dim {
                        let mut e = DVector::<f64>::zeros(dim);
                        e[next] = 1.0;
                        next += 1;
                        for r in 0..i {
                            let row = DVector::from_row_slice(&axes[r * dim..(r + 1) * dim]);
                            let dot = e.dot(&row);
                            e -= row * dot;
                        }
                        let norm = e.norm();
                        if norm > 1e-6 {
                            e /= norm;
                            axes[i * dim..(i + 1) * dim].copy_from_slice(e.as_slice());
                            break;
                        }
                    }
                }
            }
            None => {
                for i in 0..dim {
                    axes[i * dim + i] = 1.0;
                }
            }
        }
        Self {
            centre,
            axes,
            sigma,
            points: points.len(),
        }
    }

    /// The volume Algorithm 4 compares: the determinant of the standard-deviation matrix.
    pub fn volume(&self) -> f64 {
        self.sigma.iter().product()
    }

    /// First principal coordinate of `x`.
    fn first_component(&self, x: &[f64]) -> f64 {
        let dim = self.centre.len();
        x.iter()
            .zip(&self.centre)
            .zip(&self.axes[..dim])
            .map(|((v, c), a)| (v - c) * a)
            .sum()
    }

    /// Squared Mahalanobis distance of `x` in the Gaussian's frame (the exponent of eq. 3.13,
    /// times 2).
    #[inline]
    pub fn distance2(&self, x: &[f64]) -> f64 {
        let dim = self.centre.len();
        let mut d2 = 0.0;
        for (axis, s) in self.axes.chunks_exact(dim).zip(&self.sigma) {
            let mut g = 0.0;
            for ((v, c), a) in x.iter().zip(&self.centre).zip(axis) {
                g += (v - c) * a;
            }
            let z = g / s;
            d2 += z * z;
        }
        d2
    }
}

/// Algorithm 4 (SplitAndMerge): the Gaussians covering `points`, and their total volume.
fn split_and_merge(points: &[&[f64]], dim: usize, p: &SetRule, out: &mut Vec<Gauss>) -> f64 {
    let main = Gauss::fit_shrunk(points, dim, p.min_sigma, p.shrink);
    let volume = main.volume();
    let (a, b): (Vec<&[f64]>, Vec<&[f64]>) =
        points.iter().partition(|x| main.first_component(x) < 0.0);
    if a.len() < p.min_points || b.len() < p.min_points {
        out.push(main);
        return volume;
    }
    let backup = out.len();
    let sub = split_and_merge(&a, dim, p, out) + split_and_merge(&b, dim, p, out);
    if sub > volume {
        out.truncate(backup);
        out.push(main);
        volume
    } else {
        sub
    }
}

/// The Gaussians of one class and feature set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GaussNetwork {
    /// Parallel Gaussians (§3.6, Fig. 3.16).
    pub gaussians: Vec<Gauss>,
}

impl GaussNetwork {
    /// Least squared Mahalanobis distance to the network's Gaussians.
    #[inline]
    pub fn distance2(&self, x: &[f64]) -> f64 {
        self.gaussians
            .iter()
            .map(|g| g.distance2(x))
            .fold(f64::INFINITY, f64::min)
    }
}

/// The split-and-merge classifier: `networks[class][set]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SplitMergeClassifier {
    /// Parameters.
    pub params: SplitMergeParams,
    /// Feature-set layout.
    pub feature_sets: FeatureSets,
    /// One network per class and feature set.
    pub networks: Vec<Vec<GaussNetwork>>,
    /// The membership radius of each feature set (empty in model files of earlier versions:
    /// `params.k` for every set).
    #[serde(default)]
    pub radii: Vec<f64>,
}

impl SplitMergeClassifier {
    /// Trains every network (Algorithms 3 and 4) on normalised `data`.
    pub fn train(
        data: &Dataset,
        sets: &FeatureSets,
        params: &SplitMergeParams,
    ) -> Result<Self, ClassifyError> {
        params.validate()?;
        let scaled = params.preset.scaled_for(sets);
        let rules: Vec<SetRule> = sets
            .ranges()
            .iter()
            .map(|r| SetRule {
                min_points: if scaled {
                    params.min_points.max(2 * r.len())
                } else {
                    params.min_points
                },
                min_sigma: params.min_sigma,
                shrink: scaled,
            })
            .collect();
        let radii = sets
            .ranges()
            .iter()
            .map(|r| {
                if scaled {
                    scaled_radius(params.k, r.len())
                } else {
                    params.k
                }
            })
            .collect();
        // A class needs `min_points` points to train at all (a Gaussian of its own).
        let points = super::points_by_class_and_set(
            data,
            sets,
            params.min_points,
            "split-and-merge (min_points)",
        )?;
        let networks = points
            .iter()
            .map(|per_set| {
                per_set
                    .iter()
                    .zip(sets.ranges())
                    .zip(&rules)
                    .map(|((pts, r), rule)| {
                        let mut gaussians = Vec::new();
                        split_and_merge(pts, r.len(), rule, &mut gaussians);
                        GaussNetwork { gaussians }
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            params: params.clone(),
            feature_sets: sets.clone(),
            networks,
            radii,
        })
    }

    /// Scores and candidate set for a normalised feature vector (Algorithm 1).
    pub fn predict(&self, x: &[f64]) -> Prediction {
        let ranges = self.feature_sets.ranges();
        if ranges.last().map(|r| r.end) != Some(x.len()) {
            return Prediction::none(self.networks.len());
        }
        let inv_k2: Vec<f64> = (0..ranges.len())
            .map(|s| {
                let k = self.radii.get(s).copied().unwrap_or(self.params.k);
                1.0 / (k * k)
            })
            .collect();
        let scores: Vec<f64> = self
            .networks
            .iter()
            .map(|nets| {
                // The class's score is its worst network's: the largest distance, in units of
                // its set's radius.
                let d2 = nets
                    .iter()
                    .zip(&ranges)
                    .zip(&inv_k2)
                    .map(|((n, r), inv)| n.distance2(&x[r.clone()]) * inv)
                    .fold(0.0, f64::max);
                (-d2 * std::f64::consts::LN_2).exp()
            })
            .collect();
        let members = scores.iter().map(|&s| s >= 0.5).collect();
        Prediction { scores, members }
    }

    /// Gaussians in all networks.
    pub fn total_gaussians(&self) -> usize {
        self.networks
            .iter()
            .flatten()
            .map(|n| n.gaussians.len())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An elongated class along a diagonal, and a round one.
    fn data() -> Dataset {
        let mut rows = Vec::new();
        let mut y = Vec::new();
        for i in 0..60 {
            let t = i as f64 / 60.0 * 4.0;
            let w = ((i * 7) % 5) as f64 * 0.02;
            rows.push(vec![t + w, t - w]);
            y.push(0);
        }
        for i in 0..40 {
            let a = i as f64 * 0.7;
            rows.push(vec![
                4.0 + 0.3 * a.cos(),
                -1.0 + 0.3 * a.sin() * (i % 3) as f64 / 2.0,
            ]);
            y.push(1);
        }
        Dataset::from_rows(
            vec!["line".into(), "blob".into()],
            vec!["x".into(), "y".into()],
            &rows,
            y,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn fit_gauss_finds_the_principal_axis() {
        let pts: Vec<Vec<f64>> = (0..50).map(|i| vec![i as f64, 2.0 * i as f64]).collect();
        let refs: Vec<&[f64]> = pts.iter().map(Vec::as_slice).collect();
        let g = Gauss::fit(&refs, 2, 1e-3);
        let axis = [g.axes[0], g.axes[1]];
        let expect = [1.0 / 5f64.sqrt(), 2.0 / 5f64.sqrt()];
        assert!(
            (axis[0].abs() - expect[0]).abs() < 1e-9 && (axis[1].abs() - expect[1]).abs() < 1e-9
        );
        assert!(
            (g.sigma[1] - 1e-3).abs() < 1e-12,
            "the second axis is degenerate: floored"
        );
    }

    #[test]
    fn split_and_merge_covers_an_elongated_class_and_rejects_the_gap() {
        let d = data();
        let m =
            SplitMergeClassifier::train(&d, &FeatureSets(vec![2]), &SplitMergeParams::default())
                .unwrap_or_else(|e| panic!("{e}"));
        assert!(m.networks[0][0].gaussians.len() >= 2, "the line is split");
        assert!(m.networks[0][0].gaussians.iter().all(|g| g.points >= 10));
        assert_eq!(m.predict(&[2.0, 2.0]).members, [true, false]);
        assert_eq!(m.predict(&[4.0, -1.0]).best(), Some(1));
        assert!(m.predict(&[-3.0, 3.0]).members.iter().all(|&b| !b));
        // A larger k accepts more.
        let wide = SplitMergeClassifier::train(
            &d,
            &FeatureSets(vec![2]),
            &SplitMergeParams {
                k: 5.5,
                ..SplitMergeParams::default()
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let x = [2.3, 1.6];
        assert!(wide.predict(&x).scores[0] >= m.predict(&x).scores[0]);
    }

    #[test]
    fn too_few_points_and_bad_parameters() {
        let d = data();
        let few = SplitMergeClassifier::train(
            &d,
            &FeatureSets(vec![2]),
            &SplitMergeParams {
                min_points: 50,
                ..SplitMergeParams::default()
            },
        );
        assert!(matches!(
            few,
            Err(ClassifyError::TooFewPoints { have: 40, .. })
        ));
        for p in [
            SplitMergeParams {
                k: 0.0,
                ..SplitMergeParams::default()
            },
            SplitMergeParams {
                min_sigma: f64::NAN,
                ..SplitMergeParams::default()
            },
            SplitMergeParams {
                min_points: 1,
                ..SplitMergeParams::default()
            },
        ] {
            assert!(SplitMergeClassifier::train(&d, &FeatureSets(vec![2]), &p).is_err());
        }
    }
}
