//! Model files: a trained classifier with everything needed to use it on a robot and to fuse
//! its answers on the server.
//!
//! JSON with a `format_version`; the classifier's name and parameters; the classes; the feature
//! names and feature-set layout; the normalisation; the trained parameters; a calibration table
//! measured on held-out data by k-fold cross-validation (for each true class: how often each class
//! is in the candidate set, how often it is the best, and the score distribution); and a content
//! hash, `model_id = "sha256:<hex>"` of the file with an empty `model_id`, checked on load.

use super::classomatic::{Classomatic, ClassomaticParams};
use super::rbf::{RbfClassifier, RbfParams};
use super::split_merge::{SplitMergeClassifier, SplitMergeParams};
use super::svm::{Svm, SvmParams};
use super::{ClassifyError, Dataset, FeatureSets, Normaliser, Prediction};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use std::path::Path;

/// The model-file format this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = cartomatic_proto::model::MODEL_FORMAT_VERSION;

/// Score histogram bins in the calibration table.
pub const SCORE_BINS: usize = 10;

/// Which classifier to train, with its parameters.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "classifier", content = "params", rename_all = "kebab-case")]
pub enum ClassifierSpec {
    /// Gaussian RBF networks, conventional learning (§3.4).
    Rbf(RbfParams),
    /// Gaussian RBF networks, split-and-merge learning (§3.5).
    RbfSplitMerge(SplitMergeParams),
    /// Nearest frontier point (chapter 4).
    Classomatic(ClassomaticParams),
    /// The SVM baseline (§5.4).
    Svm(SvmParams),
}

impl ClassifierSpec {
    /// The classifier's name as the CLI and `Observation.classifier` spell it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Rbf(_) => "rbf",
            Self::RbfSplitMerge(_) => "rbf-split-merge",
            Self::Classomatic(_) => "classomatic",
            Self::Svm(_) => "svm",
        }
    }

    /// True for the multi-label classifiers (the RBF networks).
    pub fn multi_label(&self) -> bool {
        matches!(self, Self::Rbf(_) | Self::RbfSplitMerge(_))
    }

    /// The default parameters of classifier `name`, then `params` (`key=value`, dotted keys for
    /// nested parameters such as `frontier.method=closest-dissimilar`) set on them. Values are
    /// read as JSON when they parse as JSON, else as strings; unknown keys are errors.
    pub fn parse(name: &str, params: &[String]) -> Result<Self, ClassifyError> {
        let default = match name {
            "rbf" => Self::Rbf(RbfParams::default()),
            "rbf-split-merge" => Self::RbfSplitMerge(SplitMergeParams::default()),
            "classomatic" => Self::Classomatic(ClassomaticParams::default()),
            "svm" => Self::Svm(SvmParams::default()),
            other => {
                return Err(ClassifyError::param(
                    "classifier",
                    other,
                    "must be rbf, rbf-split-merge, classomatic or svm",
                ));
            }
        };
        let mut value = serde_json::to_value(&default)
            .map_err(|e| ClassifyError::param("classifier", name, &e.to_string()))?;
        for kv in params {
            let (key, raw) = kv
                .split_once('=')
                .ok_or_else(|| ClassifyError::param("param", kv, "must be key=value"))?;
            let v: serde_json::Value = serde_json::from_str(raw)
                .unwrap_or_else(|_| serde_json::Value::String(raw.to_string()));
            let mut slot = &mut value["params"];
            for part in key.split('.') {
                if !slot.is_object() {
                    return Err(ClassifyError::param(
                        key,
                        raw,
                        "is not a parameter of this classifier",
                    ));
                }
                slot = &mut slot[part];
            }
            *slot = v;
        }
        let spec: Self = serde_json::from_value(value)
            .map_err(|e| ClassifyError::param("param", params.join(" "), &e.to_string()))?;
        spec.validate()?;
        Ok(spec)
    }

    /// Checks the parameters before any training.
    pub fn validate(&self) -> Result<(), ClassifyError> {
        match self {
            Self::Rbf(p) => p.validate(),
            Self::RbfSplitMerge(p) => p.validate(),
            Self::Svm(p) => p.validate(),
            Self::Classomatic(p) => match &p.frontier {
                super::classomatic::Frontier::SupportVectors { svm } => svm.validate(),
                _ => Ok(()),
            },
        }
    }

    /// Trains on normalised data.
    pub fn train(&self, data: &Dataset, sets: &FeatureSets) -> Result<Trained, ClassifyError> {
        Ok(match self {
            Self::Rbf(p) => Trained::Rbf(RbfClassifier::train(data, sets, p)?),
            Self::RbfSplitMerge(p) => {
                Trained::RbfSplitMerge(SplitMergeClassifier::train(data, sets, p)?)
            }
            Self::Classomatic(p) => {
                // The support-vector frontier's SVM takes the width its preset gives this
                // layout, as the SVM classifier does.
                let mut p = p.clone();
                if let super::classomatic::Frontier::SupportVectors { svm } = &mut p.frontier {
                    *svm = svm.for_sets(sets);
                }
                Trained::Classomatic(Classomatic::train(data, &p)?)
            }
            Self::Svm(p) => Trained::Svm(Svm::train(data, &p.for_sets(sets))?),
        })
    }
}

/// A trained classifier.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Trained {
    /// Conventional RBF networks.
    Rbf(RbfClassifier),
    /// Split-and-merge RBF networks.
    RbfSplitMerge(SplitMergeClassifier),
    /// Classomatic.
    Classomatic(Classomatic),
    /// SVM.
    Svm(Svm),
}

impl Trained {
    /// Prediction on a normalised feature vector.
    pub fn predict(&self, x: &[f64]) -> Prediction {
        match self {
            Self::Rbf(m) => m.predict(x),
            Self::RbfSplitMerge(m) => m.predict(x),
            Self::Classomatic(m) => m.predict(x),
            Self::Svm(m) => m.predict(x),
        }
    }
}

pub use cartomatic_proto::model::Calibration;

/// The calibration table from held-out predictions `(true class, prediction)`.
pub fn calibrate(n_classes: usize, folds: usize, held_out: &[(usize, Prediction)]) -> Calibration {
    let mut items = vec![0usize; n_classes];
    let mut member = vec![vec![0usize; n_classes]; n_classes];
    let mut best = vec![vec![0usize; n_classes]; n_classes];
    let finite = held_out
        .iter()
        .flat_map(|(_, p)| p.scores.iter().copied())
        .filter(|s| s.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
        (lo.min(s), hi.max(s))
    });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let score_edges: Vec<f64> = (0..=SCORE_BINS)
        .map(|b| lo + (hi - lo) * b as f64 / SCORE_BINS as f64)
        .collect();
    let mut hist = vec![vec![vec![0u32; SCORE_BINS]; n_classes]; n_classes];
    for (t, p) in held_out {
        let t = *t;
        if t >= n_classes {
            continue;
        }
        items[t] += 1;
        for c in 0..n_classes.min(p.members.len()) {
            member[t][c] += usize::from(p.members[c]);
            let s = p.scores[c];
            if s.is_finite() {
                let b = (((s - lo) / (hi - lo)) * SCORE_BINS as f64) as usize;
                hist[t][c][b.min(SCORE_BINS - 1)] += 1;
            }
        }
        if let Some(b) = p.best() {
            best[t][b] += 1;
        }
    }
    let rate = |m: Vec<Vec<usize>>| -> Vec<Vec<f64>> {
        m.into_iter()
            .zip(&items)
            .map(|(row, &n)| {
                row.into_iter()
                    .map(|k| k as f64 / n.max(1) as f64)
                    .collect()
            })
            .collect()
    };
    Calibration {
        folds,
        items: items.clone(),
        member_rate: rate(member),
        best_rate: rate(best),
        score_edges,
        score_histogram: hist,
    }
}

/// A trained model as stored in a file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// File format version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// `sha256:<hex>` of the file written with this field empty.
    pub model_id: String,
    /// The classifier and its parameters.
    pub spec: ClassifierSpec,
    /// True when the classifier gives candidate sets (the RBF networks).
    pub multi_label: bool,
    /// Class names; predictions index them.
    pub classes: Vec<String>,
    /// Feature columns, in input order.
    pub feature_names: Vec<String>,
    /// Feature-set layout (§3.3).
    pub feature_sets: FeatureSets,
    /// Normalisation applied to inputs.
    pub normaliser: Normaliser,
    /// Training samples per class.
    pub training_items: Vec<usize>,
    /// The trained parameters.
    pub trained: Trained,
    /// Held-out behaviour.
    pub calibration: Calibration,
}

impl Model {
    /// The part of the model a consumer of its observations reads (the server's fusion).
    pub fn info(&self) -> cartomatic_proto::model::ModelInfo {
        cartomatic_proto::model::ModelInfo {
            format_version: self.format_version,
            model_id: self.model_id.clone(),
            multi_label: self.multi_label,
            classes: self.classes.clone(),
            calibration: self.calibration.clone(),
        }
    }

    /// Trains `spec` on raw (unnormalised) `data`, measures its calibration by `folds`-fold
    /// stratified cross-validation (seeded by `seed`; folds < 2 calibrates on the training set
    /// itself), and trains the final model on all of `data`. `progress` is called after each
    /// fold and after the final training with (done, total).
    pub fn train(
        data: &Dataset,
        spec: &ClassifierSpec,
        sets: &FeatureSets,
        folds: usize,
        seed: u64,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<Self, ClassifyError> {
        spec.validate()?;
        sets.check(data.dim)?;
        for (c, &n) in data.class_counts().iter().enumerate() {
            if n == 0 {
                return Err(ClassifyError::EmptyClass(data.classes[c].clone()));
            }
        }
        let total = folds.max(1) + 1;
        let mut held_out = Vec::with_capacity(data.len());
        if folds >= 2 {
            let fold_of = stratified_folds(data, folds, seed);
            for f in 0..folds {
                let train_idx: Vec<usize> = (0..data.len()).filter(|&i| fold_of[i] != f).collect();
                let test_idx: Vec<usize> = (0..data.len()).filter(|&i| fold_of[i] == f).collect();
                let part = subset(data, &train_idx);
                let norm = Normaliser::fit(&part);
                let trained = spec.train(&norm.apply(&part), sets)?;
                let mut buf = vec![0.0; data.dim];
                for &i in &test_idx {
                    norm.apply_into(data.row(i), &mut buf);
                    held_out.push((data.y[i], trained.predict(&buf)));
                }
                progress(f + 1, total);
            }
        }
        let normaliser = Normaliser::fit(data);
        let trained = spec.train(&normaliser.apply(data), sets)?;
        if folds < 2 {
            let mut buf = vec![0.0; data.dim];
            for i in 0..data.len() {
                normaliser.apply_into(data.row(i), &mut buf);
                held_out.push((data.y[i], trained.predict(&buf)));
            }
        }
        progress(total, total);
        let calibration = calibrate(data.classes.len(), folds, &held_out);
        let mut model = Self {
            format_version: FORMAT_VERSION,
            model_id: String::new(),
            spec: spec.clone(),
            multi_label: spec.multi_label(),
            classes: data.classes.clone(),
            feature_names: data.feature_names.clone(),
            feature_sets: sets.clone(),
            normaliser,
            training_items: data.class_counts(),
            trained,
            calibration,
        };
        model.model_id = model.content_hash()?;
        Ok(model)
    }

    /// The classifier's name.
    pub fn classifier(&self) -> &'static str {
        self.spec.name()
    }

    /// Number of input features.
    pub fn dim(&self) -> usize {
        self.feature_names.len()
    }

    /// Prediction for a raw feature vector.
    pub fn predict(&self, x: &[f64]) -> Result<Prediction, ClassifyError> {
        if x.len() != self.dim() {
            return Err(ClassifyError::DimensionMismatch {
                expected: self.dim(),
                got: x.len(),
            });
        }
        let mut buf = [0.0f64; 64];
        if x.len() <= buf.len() {
            let b = &mut buf[..x.len()];
            self.normaliser.apply_into(x, b);
            Ok(self.trained.predict(b))
        } else {
            let mut b = vec![0.0; x.len()];
            self.normaliser.apply_into(x, &mut b);
            Ok(self.trained.predict(&b))
        }
    }

    /// `sha256:<hex>` of the model's JSON with an empty `model_id`.
    pub fn content_hash(&self) -> Result<String, ClassifyError> {
        use sha2::Digest;
        let mut copy = self.clone();
        copy.model_id = String::new();
        let bytes = serde_json::to_vec(&copy).map_err(|e| ClassifyError::Model {
            path: String::new(),
            message: format!("cannot serialise: {e}"),
        })?;
        let digest = sha2::Sha256::digest(&bytes);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        Ok(format!("sha256:{hex}"))
    }

    /// Writes the model as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<(), ClassifyError> {
        let err = |message: String| ClassifyError::Model {
            path: path.display().to_string(),
            message,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| err(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| err(format!("cannot write: {e}")))
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Self, ClassifyError> {
        let bytes = std::fs::read(path).map_err(|e| ClassifyError::Model {
            path: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_json(&bytes).map_err(|message| ClassifyError::Model {
            path: path.display().to_string(),
            message,
        })
    }

    /// Parses and checks a model from JSON bytes.
    pub fn from_json(bytes: &[u8]) -> Result<Self, String> {
        let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| {
            if e.is_eof() {
                format!("truncated: the JSON ends early ({e})")
            } else {
                format!("not a model file: not JSON ({e})")
            }
        })?;
        let version = value
            .get("format_version")
            .and_then(serde_json::Value::as_u64)
            .ok_or("not a Cartomatic model file: no format_version")?;
        if version > u64::from(FORMAT_VERSION) {
            return Err(format!(
                "written by a newer version (format {version}); this build reads format {FORMAT_VERSION} and older"
            ));
        }
        let model: Self =
            serde_json::from_value(value).map_err(|e| format!("malformed model: {e}"))?;
        model.check()?;
        let hash = model.content_hash().map_err(|e| e.to_string())?;
        if hash != model.model_id {
            return Err(format!(
                "content does not match its model_id {} (edited or corrupt; its content hashes to {hash})",
                model.model_id
            ));
        }
        Ok(model)
    }

    /// Internal consistency: sizes of the layout, normaliser, classes and trained parameters.
    fn check(&self) -> Result<(), String> {
        let dim = self.dim();
        let n = self.classes.len();
        if n == 0 || dim == 0 {
            return Err("no classes or no features".into());
        }
        if self.normaliser.mean.len() != dim || self.normaliser.std.len() != dim {
            return Err(format!(
                "normaliser for {} features, the model has {dim}",
                self.normaliser.mean.len()
            ));
        }
        self.feature_sets.check(dim).map_err(|e| e.to_string())?;
        let networks = match &self.trained {
            Trained::Rbf(m) => Some(m.networks.len()),
            Trained::RbfSplitMerge(m) => Some(m.networks.len()),
            _ => None,
        };
        if networks.is_some_and(|k| k != n) {
            return Err(format!(
                "networks for {networks:?} classes, the model has {n}"
            ));
        }
        if self.calibration.member_rate.len() != n {
            return Err("calibration table does not match the classes".into());
        }
        Ok(())
    }
}

/// Fold of each sample: within each class, a seeded shuffle dealt round-robin.
fn stratified_folds(data: &Dataset, folds: usize, seed: u64) -> Vec<usize> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut fold_of = vec![0; data.len()];
    for c in 0..data.classes.len() {
        let mut idx = data.indices_of(c);
        idx.shuffle(&mut rng);
        for (k, i) in idx.into_iter().enumerate() {
            fold_of[i] = k % folds;
        }
    }
    fold_of
}

/// The samples `idx` of `data`.
fn subset(data: &Dataset, idx: &[usize]) -> Dataset {
    let mut out = data.clone();
    out.x = idx
        .iter()
        .flat_map(|&i| data.row(i).iter().copied())
        .collect();
    out.y = idx.iter().map(|&i| data.y[i]).collect();
    out
}
