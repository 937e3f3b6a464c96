//! The thesis's classifiers (chapters 3, 4 and 5), pure and offline:
//! - [`rbf`]: Gaussian RBF networks with the conventional learning of §3.4 (Algorithm 2), one
//!   network per class and feature set, and the multi-label decision of §3.3 (Algorithm 1);
//! - [`split_merge`]: the split-and-merge learning of §3.5-3.6 (Algorithms 3 and 4, eq. 3.13);
//! - [`classomatic`]: the nearest-frontier-point classifier of chapter 4 (Table 4.1, Algorithm 5);
//! - [`svm`]: the SVM baseline of §5.4 (RBF kernel, one-vs-rest);
//! - [`model`]: model files (JSON, versioned, content-hashed) with a calibration table;
//! - [`report`]: the evaluation tables of §5.3-5.4.
//!
//! Every classifier sees features normalised by [`data::Normaliser`] (z-scores from the training
//! set) and answers with a [`Prediction`]: a score per class and the candidate set.

pub mod classomatic;
pub mod data;
pub mod model;
pub mod rbf;
pub mod report;
pub mod split_merge;
pub mod svm;

pub use data::{Dataset, FeatureSets, Normaliser};

/// What a classifier says about one object.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Prediction {
    /// A score per class (index as in the model's classes): higher is more likely. For the
    /// multi-label RBF classifiers a class is a member when its score is at least 0.5.
    pub scores: Vec<f64>,
    /// The candidate set (thesis Algorithm 1): for single-label classifiers, the winner only.
    pub members: Vec<bool>,
}

impl Prediction {
    /// The best-scoring class (the single-label answer); ties go to the lower index.
    pub fn best(&self) -> Option<usize> {
        let mut best: Option<usize> = None;
        for (i, &s) in self.scores.iter().enumerate() {
            if best.is_none_or(|b| s > self.scores[b]) {
                best = Some(i);
            }
        }
        best
    }

    /// The answer to an input of the wrong length: no scores, no members.
    pub fn none(classes: usize) -> Self {
        Self {
            scores: vec![f64::NEG_INFINITY; classes],
            members: vec![false; classes],
        }
    }

    /// A single-label prediction: the best class is the only member.
    pub fn single(scores: Vec<f64>) -> Self {
        let mut p = Self {
            members: vec![false; scores.len()],
            scores,
        };
        if let Some(b) = p.best() {
            p.members[b] = true;
        }
        p
    }
}

/// Errors of data loading, parameter validation and training.
#[derive(Debug, thiserror::Error)]
pub enum ClassifyError {
    /// A hyper-parameter is out of its domain.
    #[error("parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: String,
        /// The value given.
        value: String,
        /// What it must be.
        reason: String,
    },
    /// A class has no training points.
    #[error("class {0:?} has no training points")]
    EmptyClass(String),
    /// A class has fewer training points than the algorithm needs.
    #[error("class {class:?} has {have} training points; {algorithm} needs at least {need}")]
    TooFewPoints {
        /// Class name.
        class: String,
        /// Points it has.
        have: usize,
        /// Points needed.
        need: usize,
        /// The algorithm that needs them.
        algorithm: String,
    },
    /// Feature vectors of the wrong length.
    #[error("expected {expected} features, got {got}")]
    DimensionMismatch {
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A data file could not be read or parsed.
    #[error("{path}: {message}")]
    Data {
        /// The file.
        path: String,
        /// What is wrong (with the line number where there is one).
        message: String,
    },
    /// A model file is unusable.
    #[error("model {path}: {message}")]
    Model {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

impl ClassifyError {
    /// An [`ClassifyError::InvalidParameter`].
    pub fn param(name: &str, value: impl std::fmt::Display, reason: &str) -> Self {
        Self::InvalidParameter {
            name: name.to_string(),
            value: value.to_string(),
            reason: reason.to_string(),
        }
    }
}

/// Which settings a classifier uses where the thesis chose its own for the thesis's 12
/// features (four 3-D feature sets): split-and-merge's membership radius k and its Gaussians'
/// widths (§5.3.2), the SVM's kernel width σ = 1 (§5.4).
///
/// A Mahalanobis distance grows with the square root of the dimension, so a radius and a
/// width chosen for 3-D sets admit nothing in 13 or 64 dimensions; the scaled settings follow
/// the dimension instead (see [`split_merge`] and [`svm`]). For 3-D sets the scaled radius is
/// the thesis's k itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// The thesis's settings for the thesis's feature layout (`3,3,3,3`), so that its
    /// tables reproduce; the scaled ones for any other.
    #[default]
    Auto,
    /// The thesis's settings, whatever the data.
    Thesis,
    /// Settings that scale with each feature set's dimension, whatever the data.
    Scaled,
}

impl Preset {
    /// Whether the scaled settings apply to data laid out as `sets`.
    pub fn scaled_for(self, sets: &FeatureSets) -> bool {
        match self {
            Preset::Auto => sets.0 != [3, 3, 3, 3],
            Preset::Thesis => false,
            Preset::Scaled => true,
        }
    }
}

/// A finite and positive parameter, or an error naming it.
pub fn positive(name: &str, value: f64) -> Result<f64, ClassifyError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ClassifyError::param(
            name,
            value,
            "must be finite and positive",
        ))
    }
}

/// The training points of every class, split by feature set: `[class][set]` lists of row
/// slices (thesis §3.3: one network per class and feature set). A class with fewer than
/// `min_points` points (at least one) is an error naming `algorithm`.
pub fn points_by_class_and_set<'a>(
    data: &'a Dataset,
    sets: &FeatureSets,
    min_points: usize,
    algorithm: &str,
) -> Result<Vec<Vec<Vec<&'a [f64]>>>, ClassifyError> {
    sets.check(data.dim)?;
    let ranges = sets.ranges();
    data.classes
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let rows = data.indices_of(c);
            if rows.is_empty() {
                return Err(ClassifyError::EmptyClass(name.clone()));
            }
            if rows.len() < min_points {
                return Err(ClassifyError::TooFewPoints {
                    class: name.clone(),
                    have: rows.len(),
                    need: min_points,
                    algorithm: algorithm.to_string(),
                });
            }
            Ok(ranges
                .iter()
                .map(|r| rows.iter().map(|&i| &data.row(i)[r.clone()]).collect())
                .collect())
        })
        .collect()
}
