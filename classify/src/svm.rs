//! The SVM baseline of thesis §5.4: a soft-margin support-vector machine with the Gaussian RBF
//! kernel k(a, b) = exp(-|a - b|² / (2σ²)), the thesis's σ = 1 (or the "scaled" width of
//! scikit-learn's `gamma = "scale"`), one binary machine per class (that class, labelled +1,
//! against the rest, labelled -1), the class with the largest decision value winning.
//!
//! The support vectors double as Classomatic's frontier points (thesis §4.3, technique 3):
//! [`Svm::support_vectors`] lists the training rows that are support vectors of any machine.
//!
//! Training is a hand-written SMO (Platt 1998; Fan, Chen and Lin 2005): the working set is the
//! maximal violating pair chosen with second-order information (LIBSVM's WSS3), on a full
//! kernel matrix computed once and shared by the one-vs-rest machines. Why not `linfa-svm`: it
//! pulls `ndarray` and the `linfa` framework into the crate for one baseline, it would compute
//! the kernel again for each of the one-vs-rest machines, and the data sets are small (a
//! few hundred to ~1200 samples), so the whole n × n kernel matrix fits easily in memory and a
//! plain SMO over it is both short and fast. Everything is f64 and deterministic.

use super::{ClassifyError, Dataset, Prediction, positive};

/// SVM hyper-parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvmParams {
    /// RBF kernel width σ: k(a, b) = exp(-|a - b|² / (2σ²)). The thesis: σ = 1.
    pub sigma: f64,
    /// When true, σ is replaced by sqrt(dim · var(X) / 2), the width of scikit-learn's
    /// `gamma = "scale"` (γ = 1 / (dim · var(X)), γ = 1 / (2σ²)).
    pub scaled: bool,
    /// [`crate::Preset`]: `auto` (the default) scales the width as `scaled` does for any
    /// layout but the thesis's 12 features, where σ stays the thesis's 1 (§5.4).
    pub preset: crate::Preset,
    /// Soft-margin cost C.
    pub c: f64,
    /// KKT tolerance of SMO.
    pub tolerance: f64,
    /// Most SMO iterations per binary machine.
    pub max_iterations: usize,
}

impl Default for SvmParams {
    fn default() -> Self {
        Self {
            sigma: 1.0,
            scaled: false,
            preset: crate::Preset::Auto,
            c: 1.0,
            tolerance: 1e-3,
            max_iterations: 100_000,
        }
    }
}

impl SvmParams {
    /// The parameters as they apply to data laid out as `sets`: `scaled` set when the preset
    /// calls for the scaled width.
    pub fn for_sets(&self, sets: &crate::FeatureSets) -> Self {
        Self {
            scaled: self.scaled || self.preset.scaled_for(sets),
            ..self.clone()
        }
    }

    /// Checks every parameter's domain; the error names the first one out of it.
    pub fn validate(&self) -> Result<(), ClassifyError> {
        if !self.scaled {
            positive("sigma", self.sigma)?;
        }
        positive("c", self.c)?;
        positive("tolerance", self.tolerance)?;
        if self.max_iterations == 0 {
            return Err(ClassifyError::param(
                "max_iterations",
                self.max_iterations,
                "must be positive",
            ));
        }
        Ok(())
    }
}

/// A trained one-vs-rest RBF SVM (thesis §5.4).
///
/// The support vectors of all machines are stored once, as rows; each machine has a dual
/// coefficient yᵢαᵢ per stored row (zero where the row is not one of its support vectors), so
/// prediction evaluates the kernel once per stored row for all machines.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Svm {
    /// Parameters.
    pub params: SvmParams,
    /// Features per sample.
    pub dim: usize,
    /// The kernel width actually used: `params.sigma`, or the scaled width when
    /// `params.scaled`.
    pub sigma: f64,
    /// Training-set row index of each stored support vector, ascending.
    pub sv_indices: Vec<usize>,
    /// The stored support vectors, row-major (`sv_indices.len()` rows of `dim`).
    pub sv: Vec<f64>,
    /// Per machine (class), the dual coefficient yᵢαᵢ of each stored support vector.
    pub coef: Vec<Vec<f64>>,
    /// Per machine, the bias b of the decision value f(x) = Σ yᵢαᵢ k(xᵢ, x) + b.
    pub bias: Vec<f64>,
    /// Per machine, the SMO iterations it took.
    pub iterations: Vec<usize>,
    /// Per machine, whether SMO met the tolerance within `max_iterations`.
    pub converged: Vec<bool>,
}

/// The smallest curvature SMO divides by (LIBSVM's TAU).
const TAU: f64 = 1e-12;

impl Svm {
    /// Trains one binary machine per class (that class against the rest), sharing one kernel
    /// matrix. The data should be z-score normalised (the caller does it).
    pub fn train(data: &Dataset, params: &SvmParams) -> Result<Self, ClassifyError> {
        params.validate()?;
        check_data(data)?;
        let (n, dim, k) = (data.len(), data.dim, data.classes.len());

        let sigma = if params.scaled {
            scaled_sigma(&data.x, dim)
        } else {
            params.sigma
        };
        let gamma = 1.0 / (2.0 * sigma * sigma);
        let kernel = kernel_matrix(&data.x, dim, gamma);

        let mut alphas = Vec::with_capacity(k);
        let mut bias = Vec::with_capacity(k);
        let mut iterations = Vec::with_capacity(k);
        let mut converged = Vec::with_capacity(k);
        for class in 0..k {
            let y: Vec<f64> = data
                .y
                .iter()
                .map(|&c| if c == class { 1.0 } else { -1.0 })
                .collect();
            let sol = smo(&kernel, n, &y, params);
            if !sol.converged {
                tracing::warn!(
                    class = %data.classes[class],
                    iterations = sol.iterations,
                    "SVM: SMO stopped at max_iterations before meeting the tolerance"
                );
            }
            tracing::debug!(
                class = %data.classes[class],
                iterations = sol.iterations,
                support_vectors = sol.alpha.iter().filter(|&&a| a > 0.0).count(),
                "SVM machine trained"
            );
            alphas.push(
                sol.alpha
                    .iter()
                    .zip(&y)
                    .map(|(a, y)| a * y)
                    .collect::<Vec<f64>>(),
            );
            bias.push(sol.bias);
            iterations.push(sol.iterations);
            converged.push(sol.converged);
        }

        let sv_indices: Vec<usize> = (0..n)
            .filter(|&i| alphas.iter().any(|a| a[i] != 0.0))
            .collect();
        let mut sv = Vec::with_capacity(sv_indices.len() * dim);
        for &i in &sv_indices {
            sv.extend_from_slice(data.row(i));
        }
        let coef = alphas
            .iter()
            .map(|a| sv_indices.iter().map(|&i| a[i]).collect())
            .collect();
        Ok(Self {
            params: params.clone(),
            dim,
            sigma,
            sv_indices,
            sv,
            coef,
            bias,
            iterations,
            converged,
        })
    }

    /// Decision values per class as scores; the best is the single-label answer. A vector of
    /// the wrong length gets all scores -∞ and no members.
    pub fn predict(&self, x: &[f64]) -> Prediction {
        let k = self.bias.len();
        if self.dim == 0 || x.len() != self.dim {
            return Prediction::none(k);
        }
        let gamma = 1.0 / (2.0 * self.sigma * self.sigma);
        let mut scores = self.bias.clone();
        for (s, row) in self.sv.chunks_exact(self.dim).enumerate() {
            // The RBF networks' exp (relative error < 1e-8): `f64::exp` is a library call.
            let kv = super::rbf::exp_neg(gamma * squared_distance(row, x));
            for (score, coef) in scores.iter_mut().zip(&self.coef) {
                if let Some(&a) = coef.get(s) {
                    *score += a * kv;
                }
            }
        }
        Prediction::single(scores)
    }

    /// Training-set indices that are support vectors (α > 0) of at least one machine,
    /// ascending: Classomatic's frontier points by technique 3 of thesis §4.3.
    pub fn support_vectors(&self) -> Vec<usize> {
        self.sv_indices.clone()
    }
}

/// The training data's consistency: a positive dimension, a row of `dim` finite values per
/// label, class indices in range, at least two classes and none of them empty.
fn check_data(data: &Dataset) -> Result<(), ClassifyError> {
    if data.dim == 0 {
        return Err(ClassifyError::param(
            "dim",
            data.dim,
            "the data must have at least one feature",
        ));
    }
    if data.x.len() != data.len() * data.dim {
        return Err(ClassifyError::DimensionMismatch {
            expected: data.len() * data.dim,
            got: data.x.len(),
        });
    }
    if let Some(&bad) = data.y.iter().find(|&&c| c >= data.classes.len()) {
        return Err(ClassifyError::param("label", bad, "is not a class index"));
    }
    if data.classes.len() < 2 {
        return Err(ClassifyError::param(
            "classes",
            data.classes.len(),
            "an SVM needs at least two classes",
        ));
    }
    let counts = data.class_counts();
    if let Some(c) = counts.iter().position(|&m| m == 0) {
        return Err(ClassifyError::EmptyClass(data.classes[c].clone()));
    }
    if let Some(v) = data.x.iter().find(|v| !v.is_finite()) {
        return Err(ClassifyError::param("x", v, "features must be finite"));
    }
    Ok(())
}

/// σ of scikit-learn's `gamma = "scale"`: γ = 1 / (dim · var(X)) with the (population)
/// variance over all entries, σ = sqrt(1 / (2γ)); γ = 1 when the variance is zero, as in
/// scikit-learn.
fn scaled_sigma(x: &[f64], dim: usize) -> f64 {
    let m = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / m;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / m;
    let gamma = if var > 0.0 {
        1.0 / (dim as f64 * var)
    } else {
        1.0
    };
    (1.0 / (2.0 * gamma)).sqrt()
}

/// |a - b|².
#[inline]
fn squared_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

/// The full symmetric kernel matrix of the rows of `x`, row-major n × n.
fn kernel_matrix(x: &[f64], dim: usize, gamma: f64) -> Vec<f64> {
    let rows: Vec<&[f64]> = x.chunks_exact(dim).collect();
    let n = rows.len();
    let mut k = vec![0.0; n * n];
    for i in 0..n {
        k[i * n + i] = 1.0;
        for j in 0..i {
            let v = (-gamma * squared_distance(rows[i], rows[j])).exp();
            k[i * n + j] = v;
            k[j * n + i] = v;
        }
    }
    k
}

/// One binary machine's solution.
struct Solution {
    alpha: Vec<f64>,
    bias: f64,
    iterations: usize,
    converged: bool,
}

/// SMO for the C-SVC dual: minimise ½ αᵀQα - eᵀα subject to 0 ≤ αᵢ ≤ C and yᵀα = 0, with
/// Qᵢⱼ = yᵢyⱼKᵢⱼ, the working pair chosen as in LIBSVM's WSS3 (maximal violating `i`, then the
/// `j` of the largest second-order decrease of the objective). `kernel` is n × n, `y` ±1.
fn smo(kernel: &[f64], n: usize, y: &[f64], params: &SvmParams) -> Solution {
    let c = params.c;
    let eps = params.tolerance;
    let mut alpha = vec![0.0; n];
    // Gradient of the objective, Qα - e; α = 0 at the start.
    let mut grad = vec![-1.0; n];
    let upper = |a: f64| a >= c;
    let lower = |a: f64| a <= 0.0;
    let diag = |i: usize| kernel[i * n + i];

    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iterations {
        // i: the largest -yₜ∇ₜ over I_up = {yₜ = +1, αₜ < C} ∪ {yₜ = -1, αₜ > 0}.
        let mut gmax = f64::NEG_INFINITY;
        let mut sel_i = None;
        for t in 0..n {
            let up = if y[t] > 0.0 {
                !upper(alpha[t])
            } else {
                !lower(alpha[t])
            };
            if up {
                let v = -y[t] * grad[t];
                if v >= gmax {
                    gmax = v;
                    sel_i = Some(t);
                }
            }
        }
        let Some(i) = sel_i else {
            converged = true;
            break;
        };
        // j: over I_low = {yₜ = +1, αₜ > 0} ∪ {yₜ = -1, αₜ < C}, the violator with the best
        // second-order decrease -b²/a; gmax2 tracks the largest yₜ∇ₜ there.
        let ki = &kernel[i * n..(i + 1) * n];
        let kii = diag(i);
        let mut gmax2 = f64::NEG_INFINITY;
        let mut sel_j = None;
        let mut best = f64::INFINITY;
        for t in 0..n {
            let low = if y[t] > 0.0 {
                !lower(alpha[t])
            } else {
                !upper(alpha[t])
            };
            if !low {
                continue;
            }
            let v = y[t] * grad[t];
            if v >= gmax2 {
                gmax2 = v;
            }
            let b = gmax + v;
            if b > 0.0 {
                let a = kii + diag(t) - 2.0 * ki[t];
                let a = if a > 0.0 { a } else { TAU };
                let obj = -(b * b) / a;
                if obj <= best {
                    best = obj;
                    sel_j = Some(t);
                }
            }
        }
        let Some(j) = sel_j.filter(|_| gmax + gmax2 >= eps) else {
            converged = true;
            break;
        };
        iterations += 1;

        // The analytic two-variable update with clipping to the box (LIBSVM's).
        let kj = &kernel[j * n..(j + 1) * n];
        let (old_i, old_j) = (alpha[i], alpha[j]);
        let a = kii + diag(j) - 2.0 * ki[j];
        let a = if a > 0.0 { a } else { TAU };
        let (mut ai, mut aj) = (old_i, old_j);
        if y[i] != y[j] {
            let delta = (-grad[i] - grad[j]) / a;
            let diff = ai - aj;
            ai += delta;
            aj += delta;
            if diff > 0.0 {
                if aj < 0.0 {
                    aj = 0.0;
                    ai = diff;
                }
            } else if ai < 0.0 {
                ai = 0.0;
                aj = -diff;
            }
            if diff > 0.0 {
                if ai > c {
                    ai = c;
                    aj = c - diff;
                }
            } else if aj > c {
                aj = c;
                ai = c + diff;
            }
        } else {
            let delta = (grad[i] - grad[j]) / a;
            let sum = ai + aj;
            ai -= delta;
            aj += delta;
            if sum > c {
                if ai > c {
                    ai = c;
                    aj = sum - c;
                }
            } else if aj < 0.0 {
                aj = 0.0;
                ai = sum;
            }
            if sum > c {
                if aj > c {
                    aj = c;
                    ai = sum - c;
                }
            } else if ai < 0.0 {
                ai = 0.0;
                aj = sum;
            }
        }
        alpha[i] = ai.clamp(0.0, c);
        alpha[j] = aj.clamp(0.0, c);
        // ∇ₖ += Qₖᵢ Δαᵢ + Qₖⱼ Δαⱼ, Qₖᵢ = yₖyᵢKₖᵢ.
        let di = y[i] * (alpha[i] - old_i);
        let dj = y[j] * (alpha[j] - old_j);
        for (((g, &yk), &kik), &kjk) in grad.iter_mut().zip(y).zip(ki).zip(kj) {
            *g += yk * (kik * di + kjk * dj);
        }
    }

    Solution {
        bias: -rho(&alpha, &grad, y, c),
        alpha,
        iterations,
        converged,
    }
}

/// LIBSVM's ρ (the decision value is Σ yᵢαᵢk(xᵢ, x) - ρ): the mean of yᵢ∇ᵢ over the free
/// αᵢ, or the middle of the feasible interval when none is free.
fn rho(alpha: &[f64], grad: &[f64], y: &[f64], c: f64) -> f64 {
    let (mut ub, mut lb) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut free, mut sum) = (0usize, 0.0);
    for ((&a, &g), &yi) in alpha.iter().zip(grad).zip(y) {
        let yg = yi * g;
        if a >= c {
            if yi < 0.0 {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else if a <= 0.0 {
            if yi > 0.0 {
                ub = ub.min(yg);
            } else {
                lb = lb.max(yg);
            }
        } else {
            free += 1;
            sum += yg;
        }
    }
    if free > 0 {
        sum / free as f64
    } else if ub.is_finite() && lb.is_finite() {
        (ub + lb) / 2.0
    } else if ub.is_finite() {
        ub
    } else if lb.is_finite() {
        lb
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dataset(rows: &[Vec<f64>], y: Vec<usize>, classes: &[&str]) -> Dataset {
        let dim = rows.first().map_or(0, Vec::len);
        Dataset::from_rows(
            classes.iter().map(|c| c.to_string()).collect(),
            (0..dim).map(|d| format!("f{d}")).collect(),
            rows,
            y,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    /// Two well-separated 2-D blobs on a deterministic grid: class 0 around (-2, -2), class 1
    /// around (2, 2).
    fn blobs() -> Dataset {
        let mut rows = Vec::new();
        let mut y = Vec::new();
        for (class, centre) in [(0usize, -2.0), (1, 2.0)] {
            for a in 0..5 {
                for b in 0..5 {
                    rows.push(vec![
                        centre + 0.25 * (a as f64 - 2.0),
                        centre + 0.25 * (b as f64 - 2.0),
                    ]);
                    y.push(class);
                }
            }
        }
        dataset(&rows, y, &["neg", "pos"])
    }

    #[test]
    fn separable_toy_problem_is_perfect_with_few_support_vectors() {
        let data = blobs();
        for scaled in [false, true] {
            let params = SvmParams {
                scaled,
                ..SvmParams::default()
            };
            let svm = Svm::train(&data, &params).unwrap_or_else(|e| panic!("{e}"));
            assert!(svm.converged.iter().all(|&c| c));
            for i in 0..data.len() {
                let p = svm.predict(data.row(i));
                assert_eq!(p.best(), Some(data.y[i]), "row {i} scaled={scaled}");
                assert_eq!(p.members.iter().filter(|&&m| m).count(), 1);
            }
            // Points near each blob, never seen.
            assert_eq!(svm.predict(&[-1.5, -2.5]).best(), Some(0));
            assert_eq!(svm.predict(&[2.5, 1.5]).best(), Some(1));
            let sv = svm.support_vectors();
            assert!(!sv.is_empty() && sv.len() < data.len() / 2, "{sv:?}");
            assert!(sv.windows(2).all(|w| w[0] < w[1]));
            // The blobs' facing corners are frontier points.
            assert!(sv.contains(&24) && sv.contains(&25), "{sv:?}");
        }
    }

    #[test]
    fn dual_solution_satisfies_the_equality_constraint_and_kkt() {
        let data = blobs();
        let params = SvmParams {
            c: 0.5,
            ..SvmParams::default()
        };
        let svm = Svm::train(&data, &params).unwrap_or_else(|e| panic!("{e}"));
        for coef in &svm.coef {
            // Σ yᵢαᵢ = 0 and 0 ≤ αᵢ ≤ C.
            let s: f64 = coef.iter().sum();
            assert!(s.abs() < 1e-9, "{s}");
            assert!(coef.iter().all(|a| a.abs() <= params.c + 1e-12));
        }
        // Free support vectors (0 < α < C) lie on the margin: yᵢf(xᵢ) = 1 up to the tolerance.
        let mut free = 0;
        for (m, coef) in svm.coef.iter().enumerate() {
            for (s, &a) in coef.iter().enumerate() {
                if a != 0.0 && a.abs() < params.c - 1e-9 {
                    let i = svm.sv_indices[s];
                    let yi = if data.y[i] == m { 1.0 } else { -1.0 };
                    let f = svm.predict(data.row(i)).scores[m];
                    assert!(
                        (yi * f - 1.0).abs() < 1e-2,
                        "machine {m} row {i}: {}",
                        yi * f
                    );
                    free += 1;
                }
            }
        }
        assert!(free > 0);
        // Two classes: the two machines are mirror images.
        for i in 0..data.len() {
            let p = svm.predict(data.row(i));
            assert!((p.scores[0] + p.scores[1]).abs() < 1e-2, "{:?}", p.scores);
        }
    }

    #[test]
    fn invalid_parameters_name_the_parameter() {
        let data = blobs();
        let d = SvmParams::default();
        for (params, name) in [
            (
                SvmParams {
                    sigma: 0.0,
                    ..d.clone()
                },
                "sigma",
            ),
            (
                SvmParams {
                    sigma: f64::NAN,
                    ..d.clone()
                },
                "sigma",
            ),
            (
                SvmParams {
                    c: -1.0,
                    ..d.clone()
                },
                "c ",
            ),
            (
                SvmParams {
                    c: f64::INFINITY,
                    ..d.clone()
                },
                "c ",
            ),
            (
                SvmParams {
                    tolerance: 0.0,
                    ..d.clone()
                },
                "tolerance",
            ),
            (
                SvmParams {
                    max_iterations: 0,
                    ..d.clone()
                },
                "max_iterations",
            ),
        ] {
            let e = Svm::train(&data, &params).err().map(|e| e.to_string());
            let e = e.unwrap_or_else(|| panic!("{params:?} was accepted"));
            assert!(e.contains(&format!("parameter {name}")), "{e}");
        }
        // σ does not matter when scaled.
        let scaled = SvmParams {
            sigma: 0.0,
            scaled: true,
            ..d
        };
        assert!(Svm::train(&data, &scaled).is_ok());
    }

    #[test]
    fn bad_data_is_rejected() {
        let p = SvmParams::default();
        let one = dataset(&[vec![0.0], vec![1.0]], vec![0, 0], &["a"]);
        assert!(Svm::train(&one, &p).is_err());
        let empty = dataset(&[vec![0.0], vec![1.0]], vec![0, 0], &["a", "b"]);
        match Svm::train(&empty, &p) {
            Err(ClassifyError::EmptyClass(c)) => assert_eq!(c, "b"),
            other => panic!("{other:?}"),
        }
        let no_features = dataset(&[vec![], vec![]], vec![0, 1], &["a", "b"]);
        assert!(Svm::train(&no_features, &p).is_err());
        let mut ragged = dataset(&[vec![0.0], vec![1.0]], vec![0, 1], &["a", "b"]);
        ragged.x.pop();
        assert!(Svm::train(&ragged, &p).is_err());
        let mut bad_label = dataset(&[vec![0.0], vec![1.0]], vec![0, 1], &["a", "b"]);
        bad_label.y[1] = 7;
        assert!(Svm::train(&bad_label, &p).is_err());
    }

    #[test]
    fn wrong_length_input_scores_minus_infinity() {
        let svm = Svm::train(&blobs(), &SvmParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let p = svm.predict(&[1.0, 2.0, 3.0]);
        assert_eq!(p.scores, [f64::NEG_INFINITY; 2]);
        assert_eq!(p.members, [false; 2]);
    }

    #[test]
    fn scaled_sigma_matches_sklearn_gamma_scale() {
        // var over all entries of [[0, 2], [2, 0]] is 1; dim 2: γ = 1/2, σ = 1.
        let s = scaled_sigma(&[0.0, 2.0, 2.0, 0.0], 2);
        assert!((s - 1.0).abs() < 1e-12, "{s}");
        // Constant data: γ = 1, σ = sqrt(1/2).
        let s = scaled_sigma(&[3.0; 4], 2);
        assert!((s - 0.5f64.sqrt()).abs() < 1e-12, "{s}");
    }

    #[test]
    fn serde_round_trip() {
        let svm = Svm::train(&blobs(), &SvmParams::default()).unwrap_or_else(|e| panic!("{e}"));
        let json = serde_json::to_string(&svm).unwrap_or_else(|e| panic!("{e}"));
        let back: Svm = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.predict(&[0.3, -0.2]), svm.predict(&[0.3, -0.2]));
        let p: SvmParams =
            serde_json::from_str(r#"{"scaled": true}"#).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            p,
            SvmParams {
                scaled: true,
                ..SvmParams::default()
            }
        );
        assert!(serde_json::from_str::<SvmParams>(r#"{"gamma": 1}"#).is_err());
    }
}
