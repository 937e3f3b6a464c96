//! Gaussian RBF networks with the conventional learning algorithm (thesis §3.2-3.4).
//!
//! One network per class and feature set (§3.3), trained on that class's points only (no
//! negative reinforcement): eq. 3.2 `y = Σ_j w_j φ(X − C_j)` with the isotropic Gaussian of
//! eq. 3.3, `φ = exp(−|X − C_j|² / 2σ²)`. Learning is Bugmann's Algorithm 2: for each training
//! point whose error `1 − y` is at least `tolerance`, the nearest node moves towards it (eq. 3.4,
//! `c ← 0.8 c + 0.2 x`) and its amplitude grows by `learning_rate × error` (eq. 3.5) when it is
//! nearer than `threshold × σ`, else a node with amplitude 1 is recruited on the point. σ is
//! `coefficient ×` half the largest nearest-neighbour distance of the class's points (eq. 3.6;
//! Table 5.2 lists it per network, Table 5.3 the two coefficients 2.1 and 8).
//!
//! The decision (Algorithm 1): a class is a member when every one of its networks answers at
//! least 0.5; its score is the smallest of its networks' outputs, so `score ≥ 0.5` is the
//! membership and the single-label answer is the best score.

use super::{ClassifyError, Dataset, FeatureSets, Prediction, positive};

/// Conventional-learning hyper-parameters (thesis Table 5.3).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RbfParams {
    /// σ = coefficient × ½ max nearest-neighbour distance (eq. 3.6); Table 5.3: 2.1 or 8.
    pub sigma_coefficient: f64,
    /// No change when the error `1 − y` is below this.
    pub tolerance: f64,
    /// A point nearer than `threshold × σ` to the nearest node updates it, else is recruited.
    pub threshold: f64,
    /// Amplitude learning rate (eq. 3.5).
    pub learning_rate: f64,
    /// Passes over the training points.
    pub epochs: usize,
    /// σ is at least this (normalised units): a class whose points coincide in a feature set
    /// would otherwise have σ = 0.
    pub min_sigma: f64,
}

impl Default for RbfParams {
    fn default() -> Self {
        Self {
            sigma_coefficient: 2.1,
            tolerance: 0.15,
            threshold: 0.5,
            learning_rate: 0.51,
            epochs: 5,
            min_sigma: 1e-3,
        }
    }
}

impl RbfParams {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), ClassifyError> {
        positive("sigma_coefficient", self.sigma_coefficient)?;
        positive("tolerance", self.tolerance)?;
        positive("threshold", self.threshold)?;
        positive("learning_rate", self.learning_rate)?;
        positive("min_sigma", self.min_sigma)?;
        if self.epochs == 0 {
            return Err(ClassifyError::param("epochs", 0, "must be at least 1"));
        }
        Ok(())
    }
}

/// One Gaussian RBF network (eq. 3.2): isotropic nodes of one σ.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Network {
    /// The Gaussians' common σ.
    pub sigma: f64,
    /// Input dimension.
    pub dim: usize,
    /// Node centres, row-major (`dim` per node).
    pub centres: Vec<f64>,
    /// Node amplitudes (output weights).
    pub weights: Vec<f64>,
}

/// A node whose exponent `|x − c|² / 2σ²` exceeds this (about 5.7 σ away) contributes less than
/// 10⁻⁷ of its amplitude and is skipped.
const CUTOFF_EXPONENT: f64 = 16.1;

impl Network {
    /// Number of hidden nodes.
    pub fn nodes(&self) -> usize {
        self.weights.len()
    }

    /// The network's output for `x` (eq. 3.2 with eq. 3.3).
    pub fn output(&self, x: &[f64]) -> f64 {
        let inv = 1.0 / (2.0 * self.sigma * self.sigma);
        self.centres
            .chunks_exact(self.dim)
            .zip(&self.weights)
            .map(|(c, w)| {
                let d2: f64 = c.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum();
                let t = d2 * inv;
                if t < CUTOFF_EXPONENT {
                    w * exp_neg(t)
                } else {
                    0.0
                }
            })
            .sum()
    }

    /// Index and distance of the node nearest to `x`.
    fn nearest(&self, x: &[f64]) -> Option<(usize, f64)> {
        self.centres
            .chunks_exact(self.dim)
            .map(|c| c.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>())
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, d2)| (i, d2.sqrt()))
    }

    /// Algorithm 2 on `points` (rows of `dim`), with σ already set.
    fn train(points: &[&[f64]], dim: usize, sigma: f64, p: &RbfParams) -> Self {
        let mut net = Self {
            sigma,
            dim,
            centres: Vec::new(),
            weights: Vec::new(),
        };
        for _ in 0..p.epochs {
            for x in points {
                let error = 1.0 - net.output(x);
                if error < p.tolerance {
                    continue;
                }
                match net.nearest(x) {
                    Some((j, d)) if d < p.threshold * sigma => {
                        let c = &mut net.centres[j * dim..(j + 1) * dim];
                        for (ci, xi) in c.iter_mut().zip(x.iter()) {
                            *ci = 0.8 * *ci + 0.2 * xi; // eq. 3.4
                        }
                        net.weights[j] += p.learning_rate * error; // eq. 3.5
                    }
                    _ => {
                        net.centres.extend_from_slice(x);
                        net.weights.push(1.0);
                    }
                }
            }
        }
        net
    }
}

/// `exp(−t)` for `t ≥ 0`, to a relative error below 10⁻⁸: `2^(−t·log₂e)` split into an integer
/// power (set in the exponent bits) and a fraction (a degree-8 Taylor polynomial of `exp` on
/// `[−ln 2 / 2, ln 2 / 2]`). Written out because `f64::exp` is a library
/// call of about 20 ns, and the networks evaluate one per near node.
#[inline(always)]
pub fn exp_neg(t: f64) -> f64 {
    // Rounding by the 1.5·2⁵² trick (`f64::round` is a library call on baseline x86-64, and
    // this keeps the function branch-free): the sum's low mantissa bits hold the integer.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let t = t.clamp(0.0, 700.0);
    let big = t * std::f64::consts::LOG2_E + ROUND;
    let k = big - ROUND;
    let r = k * std::f64::consts::LN_2 - t; // in [−ln2/2, ln2/2]
    let mut p = 1.0 / 40_320.0;
    for d in [5_040.0, 720.0, 120.0, 24.0, 6.0, 2.0, 1.0, 1.0] {
        p = p * r + 1.0 / d;
    }
    // 2^(−k) from the exponent bits (k ≤ 1010, so the result stays a normal number).
    let ki = big.to_bits() & 0x7ff;
    p * f64::from_bits((1023 - ki) << 52)
}

/// Half the largest nearest-neighbour distance among `points` (eq. 3.6 without its
/// coefficient); 0 for fewer than two points.
pub fn half_max_nn_distance(points: &[&[f64]]) -> f64 {
    let mut worst = 0.0f64;
    for (i, a) in points.iter().enumerate() {
        let mut best = f64::INFINITY;
        for (j, b) in points.iter().enumerate() {
            if i != j {
                let d2: f64 = a.iter().zip(b.iter()).map(|(x, y)| (x - y) * (x - y)).sum();
                best = best.min(d2);
            }
        }
        if best.is_finite() {
            worst = worst.max(best);
        }
    }
    worst.sqrt() / 2.0
}

/// The conventional-learning classifier: `networks[class][set]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RbfClassifier {
    /// Parameters.
    pub params: RbfParams,
    /// Feature-set layout.
    pub feature_sets: FeatureSets,
    /// One network per class and feature set.
    pub networks: Vec<Vec<Network>>,
    /// The nodes laid out for prediction (built on first use; not stored).
    #[serde(skip)]
    flat: std::sync::OnceLock<Vec<FlatSet>>,
}

/// All classes' nodes of one feature set, coordinate-major (`coords[k · n + j]` is coordinate
/// `k` of node `j`): one pass computes every node's distance in a loop that vectorises, then
/// each near node adds its Gaussian to its class. Ten classes' small networks cost one loop
/// instead of ten.
#[derive(Debug, Clone, PartialEq)]
struct FlatSet {
    range: std::ops::Range<usize>,
    n: usize,
    coords: Vec<f64>,
    inv: Vec<f64>,
    weights: Vec<f64>,
    class: Vec<usize>,
}

impl FlatSet {
    fn build(networks: &[Vec<Network>], set: usize, range: std::ops::Range<usize>) -> Self {
        let dim = range.len();
        let nodes: Vec<(usize, &Network, usize)> = networks
            .iter()
            .enumerate()
            .filter_map(|(c, nets)| nets.get(set).map(|n| (c, n)))
            .flat_map(|(c, net)| (0..net.nodes()).map(move |j| (c, net, j)))
            .collect();
        let n = nodes.len();
        let mut coords = vec![0.0; n * dim];
        for (j, (_, net, node)) in nodes.iter().enumerate() {
            for k in 0..dim {
                coords[k * n + j] = net.centres.get(node * net.dim + k).copied().unwrap_or(0.0);
            }
        }
        Self {
            range,
            n,
            coords,
            inv: nodes
                .iter()
                .map(|(_, net, _)| 1.0 / (2.0 * net.sigma * net.sigma))
                .collect(),
            weights: nodes.iter().map(|(_, net, j)| net.weights[*j]).collect(),
            class: nodes.iter().map(|(c, _, _)| *c).collect(),
        }
    }

    /// Adds each class's network output at `x` (the whole input) to `out`.
    fn accumulate(&self, x: &[f64], out: &mut [f64]) {
        const BLOCK: usize = 64;
        let x = &x[self.range.clone()];
        let mut g = [0.0f64; BLOCK];
        for start in (0..self.n).step_by(BLOCK) {
            let len = BLOCK.min(self.n - start);
            let g = &mut g[..len];
            gaussians(
                x,
                &self.coords,
                self.n,
                start,
                &self.inv[start..start + len],
                &self.weights[start..start + len],
                g,
            );
            for (&v, &c) in g.iter().zip(&self.class[start..start + len]) {
                if let Some(o) = out.get_mut(c) {
                    *o += v;
                }
            }
        }
    }
}

/// `g[j] = w[j] · exp(−|x − c_j|² · inv[j])` for the nodes `start .. start + g.len()` of a
/// coordinate-major node table of `n` nodes, 0 beyond the cutoff. Branch-free, so it vectorises;
/// compiled for AVX2 and AVX-512 too, picked at run time.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl+avx2+avx+fma",
    "x86_64+avx2+avx+fma",
))]
#[allow(unsafe_code)]
fn gaussians(
    x: &[f64],
    coords: &[f64],
    n: usize,
    start: usize,
    inv: &[f64],
    w: &[f64],
    g: &mut [f64],
) {
    let len = g.len();
    g.fill(0.0);
    for (k, &xk) in x.iter().enumerate() {
        let Some(c) = coords.get(k * n + start..k * n + start + len) else {
            return;
        };
        for (d, &ck) in g.iter_mut().zip(c) {
            let e = ck - xk;
            *d += e * e;
        }
    }
    for ((v, &inv), &w) in g.iter_mut().zip(inv).zip(w) {
        let t = *v * inv;
        let keep = if t < CUTOFF_EXPONENT { w } else { 0.0 };
        *v = keep * exp_neg(t.min(CUTOFF_EXPONENT));
    }
}

impl RbfClassifier {
    /// Trains every network (Algorithm 2) on normalised `data`.
    pub fn train(
        data: &Dataset,
        sets: &FeatureSets,
        params: &RbfParams,
    ) -> Result<Self, ClassifyError> {
        params.validate()?;
        let points = super::points_by_class_and_set(data, sets, 1, "rbf")?;
        let networks = points
            .iter()
            .map(|per_set| {
                per_set
                    .iter()
                    .zip(sets.ranges())
                    .map(|(pts, r)| {
                        let sigma = (params.sigma_coefficient * half_max_nn_distance(pts))
                            .max(params.min_sigma);
                        Network::train(pts, r.len(), sigma, params)
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            params: params.clone(),
            feature_sets: sets.clone(),
            networks,
            flat: std::sync::OnceLock::new(),
        })
    }

    /// Scores and candidate set for a normalised feature vector (Algorithm 1).
    pub fn predict(&self, x: &[f64]) -> Prediction {
        let ranges = self.feature_sets.ranges();
        if ranges.last().map(|r| r.end) != Some(x.len()) {
            return Prediction::none(self.networks.len());
        }
        let flat = self.flat.get_or_init(|| {
            ranges
                .iter()
                .enumerate()
                .map(|(k, r)| FlatSet::build(&self.networks, k, r.clone()))
                .collect()
        });
        let classes = self.networks.len();
        let mut scores = vec![f64::INFINITY; classes];
        let mut stack = [0.0f64; 16];
        let mut heap = Vec::new();
        let out: &mut [f64] = if classes <= stack.len() {
            &mut stack[..classes]
        } else {
            heap.resize(classes, 0.0);
            &mut heap
        };
        for set in flat {
            out.fill(0.0);
            set.accumulate(x, out);
            for (s, &o) in scores.iter_mut().zip(out.iter()) {
                *s = s.min(o);
            }
        }
        let members = scores.iter().map(|&s| s >= 0.5).collect();
        Prediction { scores, members }
    }

    /// σ of every network (`[class][set]`), as in Table 5.2.
    pub fn sigmas(&self) -> Vec<Vec<f64>> {
        self.networks
            .iter()
            .map(|n| n.iter().map(|n| n.sigma).collect())
            .collect()
    }

    /// Hidden nodes in all networks.
    pub fn total_nodes(&self) -> usize {
        self.networks.iter().flatten().map(Network::nodes).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy() -> Dataset {
        // Two classes in 2-D, each a 5×5 grid of step 0.1, 3 apart.
        let mut rows = Vec::new();
        let mut y = Vec::new();
        for (c, ox) in [(0usize, 0.0), (1, 3.0)] {
            for i in 0..5 {
                for j in 0..5 {
                    rows.push(vec![ox + i as f64 * 0.1, j as f64 * 0.1]);
                    y.push(c);
                }
            }
        }
        Dataset::from_rows(
            vec!["a".into(), "b".into()],
            vec!["x".into(), "y".into()],
            &rows,
            y,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn sigma_follows_eq_3_6_and_classes_separate() {
        let d = toy();
        let m = RbfClassifier::train(&d, &FeatureSets(vec![2]), &RbfParams::default())
            .unwrap_or_else(|e| panic!("{e}"));
        // Nearest neighbours 0.1 apart: σ = 2.1 × 0.05.
        assert!((m.sigmas()[0][0] - 0.105).abs() < 1e-9);
        let inside = m.predict(&[0.2, 0.2]);
        assert_eq!(inside.members, [true, false]);
        assert!(m.predict(&[1.5, 0.2]).members.iter().all(|&b| !b));
        assert_eq!(m.predict(&[3.2, 0.1]).best(), Some(1));
        assert!(m.predict(&[1.0]).members.iter().all(|&b| !b));
    }

    #[test]
    fn fast_exp_matches_the_library() {
        for i in 0..=20_000 {
            let t = i as f64 * 0.001;
            let (a, b) = (exp_neg(t), (-t).exp());
            assert!((a - b).abs() <= 1e-8 * b, "t = {t}: {a} vs {b}");
        }
    }

    #[test]
    fn a_bigger_sigma_recruits_fewer_nodes() {
        let d = toy();
        let sets = FeatureSets(vec![2]);
        let small = RbfClassifier::train(&d, &sets, &RbfParams::default())
            .unwrap_or_else(|e| panic!("{e}"));
        let big = RbfClassifier::train(
            &d,
            &sets,
            &RbfParams {
                sigma_coefficient: 8.0,
                ..RbfParams::default()
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(big.total_nodes() < small.total_nodes());
    }

    #[test]
    fn bad_parameters_are_refused() {
        let d = toy();
        let sets = FeatureSets(vec![2]);
        for p in [
            RbfParams {
                sigma_coefficient: f64::NAN,
                ..RbfParams::default()
            },
            RbfParams {
                sigma_coefficient: 0.0,
                ..RbfParams::default()
            },
            RbfParams {
                learning_rate: -1.0,
                ..RbfParams::default()
            },
            RbfParams {
                epochs: 0,
                ..RbfParams::default()
            },
        ] {
            assert!(RbfClassifier::train(&d, &sets, &p).is_err());
        }
        assert!(RbfClassifier::train(&d, &FeatureSets(vec![3]), &RbfParams::default()).is_err());
    }
}
