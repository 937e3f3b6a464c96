//! Classomatic, the nearest-frontier-point classifier of thesis chapter 4.
//!
//! Training keeps the *frontier points* of every class (§4.3); an unknown object gets the label
//! of the closest frontier point (§4.1, Fig. 4.1b) in the distance of eq. 4.1,
//! `d(x, y) = sqrt((x - y)ᵀ S⁻¹ (x - y))`. The eight configurations of Table 4.1 combine:
//!
//! - [`Distance`]: *Mahalanobis* uses the full covariance `S`; *Euclidean* is implemented as the
//!   *normalised* Euclidean distance of eq. 4.1, `S = diag(cov)`. On z-scored data (which is what
//!   every classifier here sees, [`super::Normaliser`]) the diagonal is 1, so this equals the plain
//!   Euclidean distance; choosing the diagonal keeps the configuration meaningful when `S` is
//!   class-based, where the per-class variances differ.
//! - [`Covariance`]: *General* computes `S` on the whole training set; *ClassBased* computes one
//!   `S_c` per class, and the distance from `x` to a frontier point of class `c` uses `S_c` (the
//!   configuration the thesis finds wrong for the other nine classes, §4.2).
//! - sub-part weighting (§2.4, eq. 2.2): the squared contribution of a column of split level `L`
//!   is multiplied by `w_L = 2^(1-2L)` ([`cartomatic_perception::features::split::sub_part_weight`]), level-1
//!   columns included, so data with only level-1 columns just have every distance scaled by
//!   `sqrt(0.5)` and classify the same. With Mahalanobis the weighted metric is
//!   `(x - y)ᵀ D^½ S⁻¹ D^½ (x - y)`, `D = diag(w)`: weighting the data before estimating `S`
//!   would cancel out (`(D^½ S D^½)⁻¹` undoes it), so the weights are applied to the difference.
//!
//! Every `S` gets a ridge `λ = 1e-6 · trace(S) / dim + 1e-9` on its diagonal, so that singular
//! covariances (constant pixels of `digits`, a class of one point) still factorise; the ridge
//! grows by ×100 in the rare case that Cholesky still fails numerically.
//!
//! **Search.** Each metric is reduced to plain Euclidean distance in a transformed space:
//! `S + λI = L Lᵀ` (Cholesky) and `x' = L⁻¹ D^½ x`, so `d(x, y) = |x' - y'|` (a diagonal map
//! for the Euclidean case). Frontier points are stored transformed; a query is transformed once
//! (general `S`) or once per class (class-based). The scores need the distance to the nearest
//! frontier point of *every* class, so there is one index per class. An index is a kiddo k-d
//! tree when the class has at least [`TREE_MIN_POINTS`] points in at most [`TREE_MAX_DIM`]
//! dimensions, and otherwise a flat scan over a chunked, dimension-major copy of the points (32
//! points × dim, the inner loop runs across points and vectorises; from 24 dimensions on, a
//! chunk is abandoned once all its partial distances exceed the best so far). Measured on this machine (release,
//! uniform data, µs per nearest-one query): 12-D, 600 points: tree 3.1, scan 1.7; 12-D, 5000:
//! 17.8 vs 15.0; 64-D, 110: 3.3 vs 1.5; 4-D, 600: 0.37 vs 0.82; 4-D, 5000: 1.0 vs 6.9; the two
//! cross near 250-400 points for 2-6 D. A k-d tree does not prune in 12 D at these sizes (its
//! depth, log2(n / 32), is less than the dimension), so the 12-D object features, `wine` (13-D)
//! and `digits` (64-D) are scanned, and only large low-dimensional classes get a tree.
//!
//! **Frontier detection** (§4.3, [`Frontier`]): the whole training set (how the thesis ran its
//! own experiments), Algorithm 5 (closest dissimilar neighbour) with erosion rounds, or the
//! support vectors of an RBF SVM. Detection always runs in the *general* metric (with the
//! chosen distance and weighting), also for class-based covariance, since "closest dissimilar"
//! compares points of different classes and `S_c` only makes sense within class `c`. A class
//! left without frontier points (possible with support vectors) keeps its points closest to
//! the other classes: for every point of another class, the nearest point of this class.

use super::svm::{Svm, SvmParams};
use super::{ClassifyError, Dataset, Prediction};
use cartomatic_perception::features::split::sub_part_weight;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Cholesky, DMatrix};
use std::sync::Arc;

/// Closeness of eq. 4.1 (Table 4.1, column "Distance").
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Distance {
    /// Full covariance matrix `S`.
    Mahalanobis,
    /// Normalised Euclidean: `S` = the diagonal of the covariance (plain Euclidean on z-scores).
    Euclidean,
}

/// Which points the covariance matrix is computed from (Table 4.1, "Covariance Matrix").
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Covariance {
    /// One matrix from the whole training set.
    General,
    /// One matrix per class; distances to a point of class `c` use class `c`'s matrix.
    ClassBased,
}

/// Frontier detection, thesis §4.3.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case")]
pub enum Frontier {
    /// Every training point (the thesis's own experiments, §4.2).
    Whole,
    /// Algorithm 5, closest dissimilar neighbour, then `erosion_rounds` more passes, each on
    /// what is left after removing the frontier points found so far (Fig. 4.5: two erosions).
    /// The frontier is the union of all passes.
    ClosestDissimilar {
        /// Extra passes after the first (0 = Algorithm 5 once).
        erosion_rounds: usize,
    },
    /// The support vectors of an RBF SVM trained on the same data (Fig. 4.9).
    SupportVectors {
        /// The SVM's parameters.
        svm: SvmParams,
    },
}

/// Classomatic's configuration: a row of Table 4.1 plus the frontier detection of §4.3.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassomaticParams {
    /// Distance of eq. 4.1.
    pub distance: Distance,
    /// Covariance matrix from all points or per class.
    pub covariance: Covariance,
    /// Sub-part weighting of split-level columns (§2.4, eq. 2.2).
    pub weighting: bool,
    /// Frontier detection.
    pub frontier: Frontier,
}

impl Default for ClassomaticParams {
    /// Configuration 6 of Table 4.1 (normalised Euclidean, general covariance, no weighting),
    /// with the whole training set as in the thesis's experiments. The thesis found the two
    /// general, unweighted configurations (2 and 6) best and alike (Fig. 4.4); here 6 is ahead
    /// on every data set measured (simulated database 95.7 % against 94.8 %; iris, wine and
    /// digits 96.5 / 95.6 / 97.4 % against 89.5 / 85.3 / 94.9 %), so it is the default.
    fn default() -> Self {
        Self {
            distance: Distance::Euclidean,
            covariance: Covariance::General,
            weighting: false,
            frontier: Frontier::Whole,
        }
    }
}

impl ClassomaticParams {
    /// The eight numbered configurations of Table 4.1, with the whole training set as frontier.
    pub fn table_4_1() -> Vec<(u32, ClassomaticParams)> {
        let mut out = Vec::with_capacity(8);
        let mut n = 1;
        for distance in [Distance::Mahalanobis, Distance::Euclidean] {
            for covariance in [Covariance::General, Covariance::ClassBased] {
                for weighting in [true, false] {
                    out.push((
                        n,
                        Self {
                            distance,
                            covariance,
                            weighting,
                            frontier: Frontier::Whole,
                        },
                    ));
                    n += 1;
                }
            }
        }
        out
    }
}

/// A trained Classomatic: the frontier points, stored in the transformed space(s), and the
/// transforms that map a query there.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "Stored", into = "Stored")]
pub struct Classomatic {
    /// The configuration it was trained with.
    pub params: ClassomaticParams,
    dim: usize,
    n_classes: usize,
    /// One transform (general covariance) or one per class.
    transforms: Vec<Transform>,
    /// Training-row index of each frontier point, ascending.
    frontier: Vec<usize>,
    /// Class of each frontier point.
    labels: Vec<usize>,
    /// Transformed frontier points, row-major (`frontier.len() × dim`).
    points: Vec<f64>,
    /// Per-class search structures over `points` (rebuilt on deserialisation).
    index: Indexes,
}

/// The serialised form of [`Classomatic`]: everything but the search structures.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Stored {
    params: ClassomaticParams,
    dim: usize,
    n_classes: usize,
    transforms: Vec<Transform>,
    frontier: Vec<usize>,
    labels: Vec<usize>,
    points: Vec<f64>,
}

impl From<Classomatic> for Stored {
    fn from(m: Classomatic) -> Self {
        Self {
            params: m.params,
            dim: m.dim,
            n_classes: m.n_classes,
            transforms: m.transforms,
            frontier: m.frontier,
            labels: m.labels,
            points: m.points,
        }
    }
}

impl TryFrom<Stored> for Classomatic {
    type Error = ClassifyError;

    fn try_from(s: Stored) -> Result<Self, ClassifyError> {
        Self::from_parts(s)
    }
}

impl Classomatic {
    /// Trains on z-scored data: detects the frontier (§4.3) and stores it transformed for the
    /// metric of eq. 4.1 chosen by `params` (Table 4.1).
    pub fn train(data: &Dataset, params: &ClassomaticParams) -> Result<Self, ClassifyError> {
        validate(data)?;
        let (n, dim, k) = (data.len(), data.dim, data.classes.len());
        let weights: Vec<f64> = if params.weighting {
            data.levels.iter().map(|&l| sub_part_weight(l)).collect()
        } else {
            vec![1.0; dim]
        };
        let all: Vec<usize> = (0..n).collect();
        let general = Transform::fit(data, &all, params.distance, &weights)?;
        let general_rows = general.apply_rows(data, &all);
        let frontier = match &params.frontier {
            Frontier::Whole => all,
            Frontier::ClosestDissimilar { erosion_rounds } => {
                closest_dissimilar(&general_rows, dim, &data.y, k, *erosion_rounds)
            }
            Frontier::SupportVectors { svm } => {
                let mut sv: Vec<usize> = Svm::train(data, svm)?
                    .support_vectors()
                    .into_iter()
                    .filter(|&i| i < n)
                    .collect();
                sv.sort_unstable();
                sv.dedup();
                sv
            }
        };
        let frontier = with_every_class(frontier, &general_rows, dim, &data.y, k);
        let transforms = match params.covariance {
            Covariance::General => vec![general],
            Covariance::ClassBased => (0..k)
                .map(|c| Transform::fit(data, &data.indices_of(c), params.distance, &weights))
                .collect::<Result<_, _>>()?,
        };
        let labels: Vec<usize> = frontier.iter().map(|&i| data.y[i]).collect();
        let mut points = vec![0.0; frontier.len() * dim];
        for (out, &i) in points.chunks_exact_mut(dim).zip(&frontier) {
            let t = match params.covariance {
                Covariance::General => &transforms[0],
                Covariance::ClassBased => &transforms[data.y[i]],
            };
            t.apply(data.row(i), out);
        }
        Self::from_parts(Stored {
            params: params.clone(),
            dim,
            n_classes: k,
            transforms,
            frontier,
            labels,
            points,
        })
    }

    /// Checks the parts and builds the per-class indices.
    fn from_parts(s: Stored) -> Result<Self, ClassifyError> {
        let bad = |what: &str, reason: &str| ClassifyError::Model {
            path: "<classomatic>".into(),
            message: format!("{what}: {reason}"),
        };
        if s.dim == 0 || s.n_classes < 2 {
            return Err(bad("shape", "needs dim > 0 and at least 2 classes"));
        }
        let want_transforms = match s.params.covariance {
            Covariance::General => 1,
            Covariance::ClassBased => s.n_classes,
        };
        if s.transforms.len() != want_transforms || s.transforms.iter().any(|t| !t.fits(s.dim)) {
            return Err(bad(
                "transforms",
                "wrong number or size for the covariance mode",
            ));
        }
        if s.labels.is_empty()
            || s.labels.len() != s.frontier.len()
            || s.points.len() != s.labels.len() * s.dim
        {
            return Err(bad("frontier", "no points, or lengths disagree"));
        }
        if s.labels.iter().any(|&c| c >= s.n_classes) || s.points.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                "frontier",
                "a label out of range or a non-finite value",
            ));
        }
        let mut per_class: Vec<Vec<f64>> = vec![Vec::new(); s.n_classes];
        for (row, &c) in s.points.chunks_exact(s.dim).zip(&s.labels) {
            per_class[c].extend_from_slice(row);
        }
        let index = Indexes(
            per_class
                .iter()
                .map(|rows| ClassIndex::build(rows, s.dim, true))
                .collect(),
        );
        Ok(Self {
            params: s.params,
            dim: s.dim,
            n_classes: s.n_classes,
            transforms: s.transforms,
            frontier: s.frontier,
            labels: s.labels,
            points: s.points,
            index,
        })
    }

    /// Classifies one z-scored feature vector: `d_c` is the distance to the nearest frontier
    /// point of class `c` (infinite if it has none) and `scores[c] = (d_best + 1e-12) / (d_c +
    /// 1e-12)`, 1 for the winner and in `[0, 1]` for the others; the winner is the only member.
    /// A vector of the wrong length or with a non-finite value gets every score `-∞` and no
    /// member.
    pub fn predict(&self, x: &[f64]) -> Prediction {
        let none = || Prediction::none(self.n_classes);
        if x.len() != self.dim || x.iter().any(|v| !v.is_finite()) {
            return none();
        }
        let mut q = vec![0.0; self.dim];
        let mut d = vec![f64::INFINITY; self.n_classes];
        for (c, (index, dc)) in self.index.0.iter().zip(&mut d).enumerate() {
            let t = match self.transforms.len() {
                1 => &self.transforms[0],
                _ => &self.transforms[c],
            };
            if c == 0 || self.transforms.len() > 1 {
                t.apply(x, &mut q);
            }
            if let Some((d2, _)) = index.nearest(&q) {
                *dc = d2.sqrt();
            }
        }
        let best = d.iter().copied().fold(f64::INFINITY, f64::min);
        if !best.is_finite() {
            return none();
        }
        Prediction::single(d.iter().map(|dc| (best + 1e-12) / (dc + 1e-12)).collect())
    }

    /// Number of frontier points kept.
    pub fn frontier_size(&self) -> usize {
        self.labels.len()
    }

    /// Training-row indices of the frontier points, ascending.
    pub fn frontier(&self) -> &[usize] {
        &self.frontier
    }

    /// Frontier points per class.
    pub fn frontier_counts(&self) -> Vec<usize> {
        let mut n = vec![0; self.n_classes];
        for &c in &self.labels {
            n[c] += 1;
        }
        n
    }

    /// Features per sample.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of classes.
    pub fn n_classes(&self) -> usize {
        self.n_classes
    }
}

/// Training data must have ≥ 2 classes, none empty, `dim > 0`, consistent lengths and finite
/// values.
fn validate(data: &Dataset) -> Result<(), ClassifyError> {
    if data.dim == 0 {
        return Err(ClassifyError::param("dim", 0, "needs at least one feature"));
    }
    if data.classes.len() < 2 {
        return Err(ClassifyError::param(
            "classes",
            data.classes.len(),
            "Classomatic needs at least 2 classes",
        ));
    }
    if data.x.len() != data.len() * data.dim {
        return Err(ClassifyError::DimensionMismatch {
            expected: data.len() * data.dim,
            got: data.x.len(),
        });
    }
    if data.levels.len() != data.dim {
        return Err(ClassifyError::DimensionMismatch {
            expected: data.dim,
            got: data.levels.len(),
        });
    }
    if let Some(&bad) = data.y.iter().find(|&&c| c >= data.classes.len()) {
        return Err(ClassifyError::param("label", bad, "is not a class index"));
    }
    let counts = data.class_counts();
    if let Some(c) = counts.iter().position(|&n| n == 0) {
        return Err(ClassifyError::EmptyClass(data.classes[c].clone()));
    }
    if let Some(p) = data.x.iter().position(|v| !v.is_finite()) {
        return Err(ClassifyError::param(
            &format!("x[{}][{}]", p / data.dim, p % data.dim),
            data.x[p],
            "training features must be finite",
        ));
    }
    Ok(())
}

/// The linear map `x ↦ L⁻¹ D^½ x` into the space where eq. 4.1 is the Euclidean distance.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Transform {
    /// Normalised Euclidean: `x'_j = sqrt(w_j / (s_jj + λ)) · x_j`.
    Diagonal(Vec<f64>),
    /// Mahalanobis: `L⁻¹ D^½`, lower triangular, row-major `dim × dim`.
    Lower(Vec<f64>),
}

impl Transform {
    /// The transform for the covariance of `rows` of `data` (population covariance plus the
    /// ridge of the module docs) and column weights `w`.
    fn fit(
        data: &Dataset,
        rows: &[usize],
        distance: Distance,
        w: &[f64],
    ) -> Result<Self, ClassifyError> {
        let dim = data.dim;
        let m = rows.len().max(1) as f64;
        let mut mean = vec![0.0; dim];
        for &i in rows {
            for (mu, v) in mean.iter_mut().zip(data.row(i)) {
                *mu += v / m;
            }
        }
        let mut cov = DMatrix::<f64>::zeros(dim, dim);
        let mut centred = vec![0.0; dim];
        for &i in rows {
            for ((c, v), mu) in centred.iter_mut().zip(data.row(i)).zip(&mean) {
                *c = v - mu;
            }
            for a in 0..dim {
                for b in 0..=a {
                    cov[(a, b)] += centred[a] * centred[b] / m;
                }
            }
        }
        for a in 0..dim {
            for b in 0..a {
                cov[(b, a)] = cov[(a, b)];
            }
        }
        let ridge = 1e-6 * cov.trace() / dim as f64 + 1e-9;
        match distance {
            Distance::Euclidean => Ok(Self::Diagonal(
                (0..dim)
                    .map(|j| (w[j] / (cov[(j, j)] + ridge)).sqrt())
                    .collect(),
            )),
            Distance::Mahalanobis => {
                let mut lambda = ridge;
                for _ in 0..6 {
                    let mut s = cov.clone();
                    for j in 0..dim {
                        s[(j, j)] += lambda;
                    }
                    let inv = Cholesky::new(s)
                        .and_then(|ch| ch.l().solve_lower_triangular(&DMatrix::identity(dim, dim)));
                    if let Some(linv) = inv.filter(|l| l.iter().all(|v| v.is_finite())) {
                        let mut t = vec![0.0; dim * dim];
                        for a in 0..dim {
                            for b in 0..=a {
                                t[a * dim + b] = linv[(a, b)] * w[b].sqrt();
                            }
                        }
                        return Ok(Self::Lower(t));
                    }
                    lambda *= 100.0;
                }
                Err(ClassifyError::param(
                    "covariance",
                    format!("{dim}×{dim}"),
                    "is not positive definite even with a ridge",
                ))
            }
        }
    }

    /// True when the transform is for `dim` columns and finite.
    fn fits(&self, dim: usize) -> bool {
        let (v, n) = match self {
            Self::Diagonal(v) => (v, dim),
            Self::Lower(v) => (v, dim * dim),
        };
        v.len() == n && v.iter().all(|x| x.is_finite())
    }

    /// `out = T x` (lengths checked by the callers).
    fn apply(&self, x: &[f64], out: &mut [f64]) {
        match self {
            Self::Diagonal(s) => {
                for ((o, v), s) in out.iter_mut().zip(x).zip(s) {
                    *o = v * s;
                }
            }
            Self::Lower(t) => {
                let dim = out.len();
                for (a, o) in out.iter_mut().enumerate() {
                    let row = &t[a * dim..a * dim + a + 1];
                    *o = row.iter().zip(x).map(|(t, v)| t * v).sum();
                }
            }
        }
    }

    /// The transformed `rows` of `data`, row-major.
    fn apply_rows(&self, data: &Dataset, rows: &[usize]) -> Vec<f64> {
        let mut out = vec![0.0; rows.len() * data.dim];
        for (o, &i) in out.chunks_exact_mut(data.dim).zip(rows) {
            self.apply(data.row(i), o);
        }
        out
    }
}

/// Largest dimension for which a class gets a k-d tree (see the module docs for the timings).
pub const TREE_MAX_DIM: usize = 6;
/// Fewest points for which a class gets a k-d tree.
pub const TREE_MIN_POINTS: usize = 256;

/// Points per chunk of the flat scan.
const CHUNK: usize = 32;
/// Fewest dimensions for which the flat scan checks for an early exit.
const EARLY_EXIT_MIN_DIM: usize = 24;

/// Nearest-neighbour search over the points of one class, in squared Euclidean distance (kiddo's
/// immutable trees are not `Clone`; they are shared, being immutable).
#[derive(Clone)]
enum ClassIndex {
    Empty,
    Scan(Scan),
    Tree1(Arc<ImmutableKdTree<f64, 1>>),
    Tree2(Arc<ImmutableKdTree<f64, 2>>),
    Tree3(Arc<ImmutableKdTree<f64, 3>>),
    Tree4(Arc<ImmutableKdTree<f64, 4>>),
    Tree5(Arc<ImmutableKdTree<f64, 5>>),
    Tree6(Arc<ImmutableKdTree<f64, 6>>),
}

impl std::fmt::Debug for ClassIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Empty => f.write_str("Empty"),
            Self::Scan(s) => write!(f, "Scan({} points)", s.n),
            _ => f.write_str("KdTree"),
        }
    }
}

/// The per-class indices of a model. They are a function of the stored frontier points, so
/// two models are equal when those are; comparing the trees again would add nothing.
#[derive(Debug, Clone)]
struct Indexes(Vec<ClassIndex>);

impl PartialEq for Indexes {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Points in chunks of [`CHUNK`], each chunk dimension-major (`data[(chunk · dim + j) · CHUNK +
/// o]`), zero-padded; only the first `n` slots are points.
#[derive(Clone)]
struct Scan {
    n: usize,
    dim: usize,
    data: Vec<f64>,
}

impl Scan {
    fn new(rows: &[f64], dim: usize) -> Self {
        let n = rows.len() / dim;
        let mut data = vec![0.0; n.div_ceil(CHUNK) * CHUNK * dim];
        for (i, row) in rows.chunks_exact(dim).enumerate() {
            let (chunk, o) = (i / CHUNK, i % CHUNK);
            for (j, &v) in row.iter().enumerate() {
                data[(chunk * dim + j) * CHUNK + o] = v;
            }
        }
        Self { n, dim, data }
    }

    /// Squared distance and index of the nearest point (the lowest index among ties).
    fn nearest(&self, q: &[f64]) -> Option<(f64, usize)> {
        let mut best = (f64::INFINITY, usize::MAX);
        for (chunk, block) in self.data.chunks_exact(self.dim * CHUNK).enumerate() {
            let valid = (self.n - chunk * CHUNK).min(CHUNK);
            let mut acc = [0.0f64; CHUNK];
            let mut pruned = false;
            for (j, (col, &qj)) in block.chunks_exact(CHUNK).zip(q).enumerate() {
                for (a, &v) in acc.iter_mut().zip(col) {
                    let d = qj - v;
                    *a += d * d;
                }
                // Partial-distance early exit every 8 dimensions, where it can pay (in 12-D the
                // check costs more than it saves).
                if self.dim >= EARLY_EXIT_MIN_DIM
                    && j % 8 == 7
                    && j + 1 < self.dim
                    && acc[..valid].iter().all(|&a| a > best.0)
                {
                    pruned = true;
                    break;
                }
            }
            if pruned {
                continue;
            }
            for (o, &a) in acc[..valid].iter().enumerate() {
                if a < best.0 {
                    best = (a, chunk * CHUNK + o);
                }
            }
        }
        (best.1 != usize::MAX).then_some(best)
    }
}

fn tree<const K: usize>(rows: &[f64]) -> Option<ImmutableKdTree<f64, K>> {
    let pts: Vec<[f64; K]> = rows
        .chunks_exact(K)
        .map(|r| r.try_into().ok())
        .collect::<Option<_>>()?;
    ImmutableKdTree::new_from_slice(&pts).ok()
}

fn tree_nearest<const K: usize>(t: &ImmutableKdTree<f64, K>, q: &[f64]) -> Option<(f64, usize)> {
    let q: [f64; K] = q.try_into().ok()?;
    let r = t.query(&q).nearest_one::<SquaredEuclidean<f64>>().execute();
    Some((r.distance, r.item as usize))
}

impl ClassIndex {
    /// An index over `rows` (row-major, `dim` columns): a k-d tree where it pays and
    /// `allow_tree`, else the flat scan.
    fn build(rows: &[f64], dim: usize, allow_tree: bool) -> Self {
        let n = rows.len() / dim;
        if n == 0 {
            return Self::Empty;
        }
        if allow_tree && dim <= TREE_MAX_DIM && n >= TREE_MIN_POINTS {
            let t = match dim {
                1 => tree::<1>(rows).map(|t| Self::Tree1(Arc::new(t))),
                2 => tree::<2>(rows).map(|t| Self::Tree2(Arc::new(t))),
                3 => tree::<3>(rows).map(|t| Self::Tree3(Arc::new(t))),
                4 => tree::<4>(rows).map(|t| Self::Tree4(Arc::new(t))),
                5 => tree::<5>(rows).map(|t| Self::Tree5(Arc::new(t))),
                6 => tree::<6>(rows).map(|t| Self::Tree6(Arc::new(t))),
                _ => None,
            };
            if let Some(t) = t {
                return t;
            }
        }
        Self::Scan(Scan::new(rows, dim))
    }

    /// Squared distance and index (among the rows it was built from) of the nearest point.
    fn nearest(&self, q: &[f64]) -> Option<(f64, usize)> {
        match self {
            Self::Empty => None,
            Self::Scan(s) => s.nearest(q),
            Self::Tree1(t) => tree_nearest(t, q),
            Self::Tree2(t) => tree_nearest(t, q),
            Self::Tree3(t) => tree_nearest(t, q),
            Self::Tree4(t) => tree_nearest(t, q),
            Self::Tree5(t) => tree_nearest(t, q),
            Self::Tree6(t) => tree_nearest(t, q),
        }
    }
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Gathers `members` of row-major `rows` into one row-major block.
fn gather(rows: &[f64], dim: usize, members: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(members.len() * dim);
    for &i in members {
        out.extend_from_slice(&rows[i * dim..(i + 1) * dim]);
    }
    out
}

/// Thesis Algorithm 5 (closest dissimilar neighbour) with erosion (§4.3, Fig. 4.5), on the
/// transformed rows `g`: point `a` of class `i` is a frontier point when, with `b` its nearest
/// point of another class, `a` is the nearest point of class `i` to `b` (ties count, so that
/// duplicate points do not hide each other). After each pass the points found are removed and
/// the algorithm runs again on what is left, `erosion_rounds` more times. Returns the union,
/// ascending.
fn closest_dissimilar(
    g: &[f64],
    dim: usize,
    y: &[usize],
    k: usize,
    erosion_rounds: usize,
) -> Vec<usize> {
    let n = y.len();
    let mut remaining: Vec<Vec<usize>> = vec![Vec::new(); k];
    for (i, &c) in y.iter().enumerate() {
        remaining[c].push(i);
    }
    let mut frontier = vec![false; n];
    let row = |i: usize| &g[i * dim..(i + 1) * dim];
    for _ in 0..=erosion_rounds {
        if remaining.iter().filter(|r| !r.is_empty()).count() < 2 {
            break;
        }
        let index: Vec<ClassIndex> = remaining
            .iter()
            .map(|r| ClassIndex::build(&gather(g, dim, r), dim, true))
            .collect();
        let mut found = Vec::new();
        for i in 0..k {
            for &a in &remaining[i] {
                let mut b: Option<(f64, usize)> = None;
                for (j, idx) in index.iter().enumerate() {
                    if j == i {
                        continue;
                    }
                    if let Some((d2, local)) = idx.nearest(row(a))
                        && b.is_none_or(|(bd, _)| d2 < bd)
                    {
                        b = Some((d2, remaining[j][local]));
                    }
                }
                let Some((_, b)) = b else { continue };
                let Some((dc, local)) = index[i].nearest(row(b)) else {
                    continue;
                };
                if remaining[i][local] == a || sq_dist(row(a), row(b)) <= dc * (1.0 + 1e-12) {
                    found.push(a);
                }
            }
        }
        if found.is_empty() {
            break;
        }
        for &a in &found {
            frontier[a] = true;
        }
        for r in &mut remaining {
            r.retain(|&i| !frontier[i]);
        }
    }
    (0..n).filter(|&i| frontier[i]).collect()
}

/// `frontier` (ascending) plus, for each class without frontier points, its points closest to
/// the other classes: the nearest point of that class to each point of another class (at
/// least one, since every class is non-empty and there are ≥ 2 classes).
fn with_every_class(
    frontier: Vec<usize>,
    g: &[f64],
    dim: usize,
    y: &[usize],
    k: usize,
) -> Vec<usize> {
    let mut has = vec![false; k];
    for &i in &frontier {
        has[y[i]] = true;
    }
    if has.iter().all(|&h| h) {
        return frontier;
    }
    let mut keep = vec![false; y.len()];
    for &i in &frontier {
        keep[i] = true;
    }
    for c in (0..k).filter(|&c| !has[c]) {
        let members: Vec<usize> = (0..y.len()).filter(|&i| y[i] == c).collect();
        let index = ClassIndex::build(&gather(g, dim, &members), dim, true);
        for b in (0..y.len()).filter(|&b| y[b] != c) {
            if let Some((_, local)) = index.nearest(&g[b * dim..(b + 1) * dim]) {
                keep[members[local]] = true;
            }
        }
    }
    (0..y.len()).filter(|&i| keep[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok<T>(r: Result<T, ClassifyError>) -> T {
        r.unwrap_or_else(|e| panic!("{e}"))
    }

    /// Two 2-D classes: a 6 × 6 grid left of x = 0 and one right of it, 0.5 apart.
    fn toy() -> Dataset {
        let mut rows = Vec::new();
        let mut y = Vec::new();
        for c in 0..2 {
            for i in 0..6 {
                for j in 0..6 {
                    let x = if c == 0 {
                        -0.25 - i as f64 * 0.5
                    } else {
                        0.25 + i as f64 * 0.5
                    };
                    rows.push(vec![x, j as f64 * 0.5 - 1.25]);
                    y.push(c);
                }
            }
        }
        ok(Dataset::from_rows(
            vec!["left".into(), "right".into()],
            vec!["x".into(), "y".into()],
            &rows,
            y,
        ))
    }

    const TOY_TESTS: [([f64; 2], usize); 6] = [
        ([-0.3, 0.0], 0),
        ([-2.0, 1.0], 0),
        ([-0.1, -1.0], 0),
        ([0.3, 0.2], 1),
        ([2.5, -1.0], 1),
        ([0.05, 0.9], 1),
    ];

    #[test]
    fn table_4_1_has_eight_distinct_numbered_configs() {
        let t = ClassomaticParams::table_4_1();
        assert_eq!(t.len(), 8);
        assert_eq!(
            t.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
            (1..=8).collect::<Vec<_>>()
        );
        for (i, (_, a)) in t.iter().enumerate() {
            assert_eq!(a.frontier, Frontier::Whole);
            for (_, b) in &t[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(t[5].1, ClassomaticParams::default());
        assert_eq!(t[0].1.distance, Distance::Mahalanobis);
        assert!(t[0].1.weighting && !t[1].1.weighting);
        assert_eq!(t[2].1.covariance, Covariance::ClassBased);
        assert_eq!(t[5].1.distance, Distance::Euclidean);
        assert_eq!(t[5].1.covariance, Covariance::General);
    }

    #[test]
    fn every_config_classifies_the_toy_points() {
        let d = toy();
        for (n, p) in ClassomaticParams::table_4_1() {
            let m = ok(Classomatic::train(&d, &p));
            assert_eq!(m.frontier_size(), d.len());
            for (x, want) in TOY_TESTS {
                let pr = m.predict(&x);
                assert_eq!(pr.best(), Some(want), "config {n}: {x:?} -> {pr:?}");
                assert_eq!(pr.members.iter().filter(|&&b| b).count(), 1);
                assert_eq!(pr.scores[want], 1.0);
                assert!(pr.scores.iter().all(|&s| s > 0.0 && s <= 1.0), "{pr:?}");
            }
        }
    }

    #[test]
    fn algorithm_5_frontier_is_a_strict_subset_that_still_classifies() {
        let d = toy();
        let mut sizes = Vec::new();
        for rounds in [0, 1, 2] {
            let p = ClassomaticParams {
                frontier: Frontier::ClosestDissimilar {
                    erosion_rounds: rounds,
                },
                ..ClassomaticParams::default()
            };
            let m = ok(Classomatic::train(&d, &p));
            assert!(m.frontier_size() < d.len(), "{}", m.frontier_size());
            assert!(m.frontier_counts().iter().all(|&c| c > 0));
            assert!(m.frontier().windows(2).all(|w| w[0] < w[1]));
            assert!(m.frontier().iter().all(|&i| i < d.len()));
            for (x, want) in TOY_TESTS {
                assert_eq!(m.predict(&x).best(), Some(want), "rounds {rounds}: {x:?}");
            }
            sizes.push(m.frontier_size());
        }
        // One pass finds the facing columns (x = ±0.25), each erosion one column more.
        assert_eq!(sizes, [12, 24, 36]);
        let m = ok(Classomatic::train(
            &d,
            &ClassomaticParams {
                frontier: Frontier::ClosestDissimilar { erosion_rounds: 0 },
                ..ClassomaticParams::default()
            },
        ));
        for &i in m.frontier() {
            assert!((d.row(i)[0].abs() - 0.25).abs() < 1e-12, "{:?}", d.row(i));
        }
    }

    #[test]
    fn support_vector_frontier_runs_and_is_a_subset() {
        let d = toy();
        let p = ClassomaticParams {
            frontier: Frontier::SupportVectors {
                svm: SvmParams::default(),
            },
            ..ClassomaticParams::default()
        };
        let m = ok(Classomatic::train(&d, &p));
        assert!(m.frontier_size() >= 2 && m.frontier_size() <= d.len());
        assert!(m.frontier_counts().iter().all(|&c| c > 0));
        assert!(m.frontier().iter().all(|&i| i < d.len()));
        assert_eq!(m.predict(&[-2.0, 0.0]).best(), Some(0));
        assert_eq!(m.predict(&[2.0, 0.0]).best(), Some(1));
    }

    #[test]
    fn wrong_length_or_non_finite_input_has_no_members() {
        let m = ok(Classomatic::train(&toy(), &ClassomaticParams::default()));
        for x in [&[1.0][..], &[1.0, 2.0, 3.0], &[], &[f64::NAN, 0.0]] {
            let p = m.predict(x);
            assert_eq!(p.scores, [f64::NEG_INFINITY; 2]);
            assert_eq!(p.members, [false, false]);
        }
    }

    #[test]
    fn bad_training_data_is_rejected() {
        let d = toy();
        let one = ok(Dataset::from_rows(
            vec!["a".into()],
            vec!["x".into()],
            &[vec![1.0], vec![2.0]],
            vec![0, 0],
        ));
        assert!(Classomatic::train(&one, &ClassomaticParams::default()).is_err());
        let mut empty = d.clone();
        empty.classes.push("ghost".into());
        assert!(matches!(
            Classomatic::train(&empty, &ClassomaticParams::default()),
            Err(ClassifyError::EmptyClass(c)) if c == "ghost"
        ));
        let mut nan = d.clone();
        nan.x[3] = f64::INFINITY;
        assert!(Classomatic::train(&nan, &ClassomaticParams::default()).is_err());
        let mut none = d;
        none.dim = 0;
        none.x.clear();
        none.levels.clear();
        none.feature_names.clear();
        assert!(Classomatic::train(&none, &ClassomaticParams::default()).is_err());
    }

    #[test]
    fn mahalanobis_follows_the_covariance_and_weighting_scales_levels() {
        // Strongly correlated data: two parallel lines along the diagonal, 0.85 apart across
        // it; class a runs to t = 6, class b only to t = 4.
        let mut rows = Vec::new();
        let mut y = Vec::new();
        for i in 0..45 {
            let t = i as f64 / 4.0 - 5.0;
            let e = if i % 2 == 0 { 0.1 } else { -0.1 };
            rows.push(vec![t + e, t - e]);
            y.push(0);
            if t <= 4.0 {
                rows.push(vec![t + e + 0.6, t - e - 0.6]);
                y.push(1);
            }
        }
        let d = ok(Dataset::from_rows(
            vec!["a".into(), "b".into()],
            vec!["x".into(), "y".into()],
            &rows,
            y,
        ));
        let maha = ok(Classomatic::train(
            &d,
            &ClassomaticParams {
                distance: Distance::Mahalanobis,
                ..ClassomaticParams::default()
            },
        ));
        let eucl = ok(Classomatic::train(&d, &ClassomaticParams::default()));
        // At t = 6 on b's line: Euclidean picks a's nearby end point; Mahalanobis discounts
        // the large spread along the diagonal and picks b's line.
        let x = [6.0 + 0.45, 6.0 - 0.45];
        assert_eq!(eucl.predict(&x).best(), Some(0));
        assert_eq!(maha.predict(&x).best(), Some(1));
        assert_eq!(maha.predict(&[6.1, 5.9]).best(), Some(0));

        // A split column (level 2, weight 1/8) against a level-1 column (weight 1/2).
        let d2 = ok(Dataset::from_rows(
            vec!["a".into(), "b".into()],
            vec!["size".into(), "l2p0_size".into()],
            &[vec![0.0, 0.0], vec![1.0, 3.0]],
            vec![0, 1],
        ));
        for distance in [Distance::Euclidean, Distance::Mahalanobis] {
            let p = |weighting| ClassomaticParams {
                distance,
                weighting,
                ..ClassomaticParams::default()
            };
            // (0.8, 0.5): unweighted nearer a in column 2, weighted column 1 dominates -> b.
            let x = [0.8, 0.5];
            let plain = ok(Classomatic::train(&d2, &p(false)));
            let weighted = ok(Classomatic::train(&d2, &p(true)));
            if distance == Distance::Euclidean {
                assert_eq!(plain.predict(&x).best(), Some(0));
            }
            assert_eq!(weighted.predict(&x).best(), Some(1), "{distance:?}");
        }
    }

    #[test]
    fn transforms_reproduce_eq_4_1() {
        // Correlated 3-D data with a level-2 column: |T (x - y)|² must equal
        // (x - y)ᵀ D^½ (S + λI)⁻¹ D^½ (x - y), resp. Σ w_j (x_j - y_j)² / (s_jj + λ).
        let rows: Vec<Vec<f64>> = (0..30)
            .map(|i| {
                let t = i as f64 * 0.37 % 3.0;
                let u = (i * i) as f64 * 0.11 % 1.7;
                vec![t, 0.8 * t + 0.3 * u, u - 0.5 * t]
            })
            .collect();
        let d = ok(Dataset::from_rows(
            vec!["a".into(), "b".into()],
            vec!["p".into(), "q".into(), "l2p1_r".into()],
            &rows,
            (0..30).map(|i| i % 2).collect(),
        ));
        let w = [0.5, 0.5, 0.125];
        let all: Vec<usize> = (0..30).collect();
        let n = 30.0;
        let mean: Vec<f64> = (0..3)
            .map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / n)
            .collect();
        let s = DMatrix::from_fn(3, 3, |a, b| {
            rows.iter()
                .map(|r| (r[a] - mean[a]) * (r[b] - mean[b]))
                .sum::<f64>()
                / n
        });
        let ridge = 1e-6 * s.trace() / 3.0 + 1e-9;
        let sr = &s + DMatrix::identity(3, 3) * ridge;
        let sinv = sr
            .clone()
            .try_inverse()
            .unwrap_or_else(|| panic!("singular"));
        let sqrt_d = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            3,
            w.iter().map(|v: &f64| v.sqrt()),
        ));
        let metric = &sqrt_d * sinv * &sqrt_d;
        let (x, y) = ([0.3, -1.2, 0.7], [1.1, 0.4, -0.2]);
        let diff = nalgebra::DVector::from_iterator(3, (0..3).map(|j| x[j] - y[j]));
        let want_m = (diff.transpose() * &metric * &diff)[(0, 0)];
        let want_e: f64 = (0..3).map(|j| w[j] * diff[j] * diff[j] / sr[(j, j)]).sum();
        for (distance, want) in [
            (Distance::Mahalanobis, want_m),
            (Distance::Euclidean, want_e),
        ] {
            let t = ok(Transform::fit(&d, &all, distance, &w));
            let (mut tx, mut ty) = ([0.0; 3], [0.0; 3]);
            t.apply(&x, &mut tx);
            t.apply(&y, &mut ty);
            let got = sq_dist(&tx, &ty);
            assert!(
                (got - want).abs() <= 1e-9 * want,
                "{distance:?}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn serde_round_trip_rebuilds_the_index() {
        let d = toy();
        let p = ClassomaticParams {
            distance: Distance::Euclidean,
            covariance: Covariance::ClassBased,
            weighting: true,
            frontier: Frontier::ClosestDissimilar { erosion_rounds: 1 },
        };
        let m = ok(Classomatic::train(&d, &p));
        let json = serde_json::to_string(&m).unwrap_or_default();
        let back: Classomatic = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, m);
        for (x, _) in TOY_TESTS {
            assert_eq!(back.predict(&x), m.predict(&x));
        }
        let params: ClassomaticParams = serde_json::from_str(
            r#"{"frontier":{"method":"closest-dissimilar","erosion_rounds":2}}"#,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            params.frontier,
            Frontier::ClosestDissimilar { erosion_rounds: 2 }
        );
        assert_eq!(params.distance, Distance::Euclidean);
        assert!(serde_json::from_str::<ClassomaticParams>(r#"{"bogus":1}"#).is_err());
        let broken = json.replace("\"n_classes\":2", "\"n_classes\":1");
        assert!(serde_json::from_str::<Classomatic>(&broken).is_err());
    }

    #[test]
    fn tree_and_scan_agree() {
        // Deterministic pseudo-random 3-D and 6-D points (an LCG), enough for a tree.
        let mut s: u64 = 12345;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        for dim in [1, 3, 6] {
            let rows: Vec<f64> = (0..600 * dim).map(|_| next()).collect();
            let tree = ClassIndex::build(&rows, dim, true);
            let scan = ClassIndex::build(&rows, dim, false);
            assert!(!matches!(tree, ClassIndex::Scan(_)), "{tree:?}");
            assert!(matches!(scan, ClassIndex::Scan(_)));
            for _ in 0..200 {
                let q: Vec<f64> = (0..dim).map(|_| next()).collect();
                let (Some((dt, it)), Some((ds, is))) = (tree.nearest(&q), scan.nearest(&q)) else {
                    panic!("no neighbour");
                };
                assert!((dt - ds).abs() <= 1e-12 * (1.0 + ds), "{dt} vs {ds}");
                let row = |i: usize| &rows[i * dim..(i + 1) * dim];
                assert!((sq_dist(row(it), &q) - sq_dist(row(is), &q)).abs() <= 1e-12);
            }
        }
        // The scan's early exit must not lose the nearest point in high dimensions.
        let dim = 40;
        let rows: Vec<f64> = (0..300 * dim).map(|_| next()).collect();
        let scan = ClassIndex::build(&rows, dim, true);
        for _ in 0..50 {
            let q: Vec<f64> = (0..dim).map(|_| next()).collect();
            let brute = (0..300)
                .map(|i| sq_dist(&rows[i * dim..(i + 1) * dim], &q))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(scan.nearest(&q).map(|r| r.0), Some(brute));
        }
    }
}
