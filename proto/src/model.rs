//! What a consumer of observations needs to know of a model file (`robot-agent train`
//! output): its id, its classes, whether it gives candidate sets, and its calibration table
//! (thesis ch. 5's held-out behaviour, which the server's fusion turns into likelihoods).
//!
//! [`ModelInfo`] reads those fields of a model file *leniently*: the classifier's parameters,
//! normaliser and feature layout are skipped, so the server reads model files without linking
//! the classifiers (`cartomatic-classify` writes and fully checks them). It checks what it
//! reads: the format version, a non-empty list of distinct class names that fit the wire
//! ([`crate::classes::check_classes`]), and a calibration table whose rows and columns match the classes. It
//! does not recompute the content hash (that needs the whole model, typed): the classifier
//! crate's `Model::load` does.

use crate::classes::check_classes;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Model file format version this build reads and writes.
pub const MODEL_FORMAT_VERSION: u32 = 1;

/// What the classifier said on held-out data, per true class (the server's fusion reads it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Cross-validation folds it was measured with.
    pub folds: usize,
    /// Held-out items per true class.
    pub items: Vec<usize>,
    /// `member_rate[t][c]`: share of items of true class `t` with `c` in the candidate set.
    pub member_rate: Vec<Vec<f64>>,
    /// `best_rate[t][c]`: share of items of true class `t` whose best class is `c`.
    pub best_rate: Vec<Vec<f64>>,
    /// Edges of the score histogram bins (from the lowest to the highest held-out score).
    pub score_edges: Vec<f64>,
    /// `score_histogram[t][c][b]`: items of true class `t` whose score for `c` fell in bin `b`.
    pub score_histogram: Vec<Vec<Vec<u32>>>,
}

impl Calibration {
    /// Whether the table's rows and columns match `n` classes and its rates are in [0, 1].
    pub fn check(&self, n: usize) -> Result<(), String> {
        if self.items.len() != n || self.member_rate.len() != n || self.best_rate.len() != n {
            return Err(format!(
                "calibration table has {} rows for {n} classes",
                self.member_rate.len()
            ));
        }
        for (t, (m, b)) in self.member_rate.iter().zip(&self.best_rate).enumerate() {
            if m.len() != n || b.len() != n {
                return Err(format!("calibration row {t} has the wrong length"));
            }
            if let Some(v) = m.iter().chain(b).find(|v| !(0.0..=1.0).contains(*v)) {
                return Err(format!("calibration row {t}: rate {v} is not in [0, 1]"));
            }
        }
        Ok(())
    }
}

/// Errors of reading a model file's [`ModelInfo`].
#[derive(Debug, thiserror::Error)]
pub enum ModelInfoError {
    /// The file could not be read.
    #[error("model file {path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a model file this build reads.
    #[error("model file {path}: {message}")]
    Invalid {
        /// The file (empty for bytes not read from a file).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The consumer's part of a model file (see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// File format version ([`MODEL_FORMAT_VERSION`]).
    pub format_version: u32,
    /// `sha256:<hex>` of the file written with this field empty: the observations'
    /// `model_id`.
    pub model_id: String,
    /// True when the classifier gives candidate sets (the RBF networks).
    pub multi_label: bool,
    /// Class names, in the order of the calibration table's rows and columns.
    pub classes: Vec<String>,
    /// Held-out behaviour.
    pub calibration: Calibration,
}

impl ModelInfo {
    /// Reads and checks a model file's consumer fields.
    pub fn load(path: &Path) -> Result<Self, ModelInfoError> {
        let bytes = std::fs::read(path).map_err(|source| ModelInfoError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json(&bytes).map_err(|e| match e {
            ModelInfoError::Invalid { message, .. } => ModelInfoError::Invalid {
                path: path.to_owned(),
                message,
            },
            other => other,
        })
    }

    /// Parses and checks a model's consumer fields from JSON bytes (other fields ignored).
    pub fn from_json(bytes: &[u8]) -> Result<Self, ModelInfoError> {
        let invalid = |message: String| ModelInfoError::Invalid {
            path: PathBuf::new(),
            message,
        };
        let info: Self = serde_json::from_slice(bytes).map_err(|e| {
            invalid(if e.is_eof() {
                format!("truncated: the JSON ends early ({e})")
            } else {
                format!("not a Cartomatic model file ({e})")
            })
        })?;
        if info.format_version > MODEL_FORMAT_VERSION {
            return Err(invalid(format!(
                "written by a newer version (format {}); this build reads format \
                 {MODEL_FORMAT_VERSION} and older",
                info.format_version
            )));
        }
        if info.model_id.is_empty() {
            return Err(invalid("empty model_id".into()));
        }
        check_classes(&info.classes).map_err(invalid)?;
        info.calibration
            .check(info.classes.len())
            .map_err(invalid)?;
        Ok(info)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(classes: &[&str]) -> serde_json::Value {
        let n = classes.len();
        serde_json::json!({
            "format_version": 1, "model_id": "sha256:ab", "multi_label": true,
            "classes": classes, "spec": {"ignored": true},
            "calibration": {"folds": 5, "items": vec![3; n],
                "member_rate": vec![vec![0.5; n]; n], "best_rate": vec![vec![0.2; n]; n],
                "score_edges": [0.0, 1.0], "score_histogram": vec![vec![vec![0; 1]; n]; n]}
        })
    }

    #[test]
    fn reads_the_consumer_fields_and_skips_the_rest() {
        let bytes = serde_json::to_vec(&info(&["mug", "kettle"])).unwrap_or_default();
        let m = ModelInfo::from_json(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(m.classes, ["mug", "kettle"]);
        assert!(m.multi_label);
    }

    #[test]
    fn refuses_what_the_server_could_not_use() {
        let cases = [
            (info(&[]), "no classes"),
            (info(&["mug", "mug"]), "twice"),
            (info(&["Mug"]), "[a-z0-9_-]"),
            (
                {
                    let mut v = info(&["a", "b"]);
                    v["calibration"]["member_rate"] = serde_json::json!([[0.5, 0.5]]);
                    v
                },
                "1 rows for 2 classes",
            ),
            (
                {
                    let mut v = info(&["a"]);
                    v["format_version"] = serde_json::json!(2);
                    v
                },
                "newer version",
            ),
        ];
        for (v, want) in cases {
            let bytes = serde_json::to_vec(&v).unwrap_or_default();
            let e = match ModelInfo::from_json(&bytes) {
                Ok(_) => panic!("accepted; should say {want}"),
                Err(e) => e.to_string(),
            };
            assert!(e.contains(want), "{e} should say {want}");
        }
        let many: Vec<String> = (0..=crate::classes::MAX_CLASSES)
            .map(|i| format!("c{i}"))
            .collect();
        assert!(check_classes(&many).is_err());
        assert!(check_classes(&many[..crate::classes::MAX_CLASSES]).is_ok());
    }
}
