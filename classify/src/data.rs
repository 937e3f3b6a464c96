//! Labelled feature data: CSV files with a `label` column and numeric feature columns (the
//! simulator's database, `../shared/data/tabular`), the feature-set layout (thesis §3.3: one RBF
//! network per class and feature set), and z-score normalisation.
//!
//! Columns named `seed`, `object`, `view`, `distance_m`, `purity` and `split` (the database's
//! bookkeeping) are not features. Split-level columns (§2.4) are named `l{L}p{P}_<feature>`;
//! the others are level 1.

use super::ClassifyError;
use std::path::Path;

/// Columns of the simulator's database that describe a sample rather than measure it.
pub const METADATA_COLUMNS: [&str; 6] = ["seed", "object", "view", "distance_m", "purity", "split"];

/// A labelled data set: one row of `dim` features per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Class names; `y` indexes them.
    pub classes: Vec<String>,
    /// Feature column names.
    pub feature_names: Vec<String>,
    /// Split level (§2.4) of each feature column: 1 for the whole object.
    pub levels: Vec<u32>,
    /// Features per sample.
    pub dim: usize,
    /// Row-major features.
    pub x: Vec<f64>,
    /// Class index of each sample.
    pub y: Vec<usize>,
}

impl Dataset {
    /// A data set from rows; every row must have `feature_names.len()` values.
    pub fn from_rows(
        classes: Vec<String>,
        feature_names: Vec<String>,
        rows: &[Vec<f64>],
        y: Vec<usize>,
    ) -> Result<Self, ClassifyError> {
        let dim = feature_names.len();
        let mut x = Vec::with_capacity(rows.len() * dim);
        for r in rows {
            if r.len() != dim {
                return Err(ClassifyError::DimensionMismatch {
                    expected: dim,
                    got: r.len(),
                });
            }
            x.extend_from_slice(r);
        }
        if let Some(&bad) = y.iter().find(|&&c| c >= classes.len()) {
            return Err(ClassifyError::param("label", bad, "is not a class index"));
        }
        let levels = feature_names.iter().map(|n| level_of(n)).collect();
        Ok(Self {
            classes,
            feature_names,
            levels,
            dim,
            x,
            y,
        })
    }

    /// Reads a CSV file: a header with a `label` column, then one sample per line. Classes are
    /// numbered in order of first appearance, or in the thesis's Table 5.1 order when they are
    /// all thesis classes.
    pub fn load_csv(path: &Path) -> Result<Self, ClassifyError> {
        let text = std::fs::read_to_string(path).map_err(|e| data_error(path, e.to_string()))?;
        Self::parse_csv(&text, path)
    }

    /// [`Self::load_csv`] from text (`path` names it in errors).
    pub fn parse_csv(text: &str, path: &Path) -> Result<Self, ClassifyError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines
            .next()
            .ok_or_else(|| data_error(path, "empty file: no header".into()))?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let label_col = names
            .iter()
            .position(|&n| n == "label")
            .ok_or_else(|| data_error(path, "no `label` column in the header".into()))?;
        let feature_cols: Vec<usize> = (0..names.len())
            .filter(|&i| i != label_col && !METADATA_COLUMNS.contains(&names[i]))
            .collect();
        if feature_cols.is_empty() {
            return Err(data_error(path, "no feature columns".into()));
        }
        let mut classes: Vec<String> = Vec::new();
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for (n, line) in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != names.len() {
                return Err(data_error(
                    path,
                    format!(
                        "line {}: {} fields, the header has {}",
                        n + 1,
                        fields.len(),
                        names.len()
                    ),
                ));
            }
            let label = fields[label_col];
            if label.is_empty() {
                return Err(data_error(path, format!("line {}: empty label", n + 1)));
            }
            let class = match classes.iter().position(|c| c == label) {
                Some(c) => c,
                None => {
                    classes.push(label.to_string());
                    classes.len() - 1
                }
            };
            for &c in &feature_cols {
                let v: f64 = fields[c].parse().map_err(|_| {
                    data_error(
                        path,
                        format!(
                            "line {}: column {}: {:?} is not a number",
                            n + 1,
                            names[c],
                            fields[c]
                        ),
                    )
                })?;
                if !v.is_finite() {
                    return Err(data_error(
                        path,
                        format!("line {}: column {}: {v} is not finite", n + 1, names[c]),
                    ));
                }
                x.push(v);
            }
            y.push(class);
        }
        if y.is_empty() {
            return Err(data_error(path, "no samples".into()));
        }
        // The thesis's classes keep their Table 5.1 order (as in the simulator and `design.md`).
        let known = cartomatic_proto::THESIS_CLASSES;
        if classes.iter().all(|c| known.contains(&c.as_str())) {
            let order: Vec<String> = known
                .iter()
                .filter(|k| classes.iter().any(|c| c == *k))
                .map(|k| k.to_string())
                .collect();
            let map: Vec<usize> = classes
                .iter()
                .map(|c| order.iter().position(|o| o == c).unwrap_or(0))
                .collect();
            y.iter_mut().for_each(|v| *v = map[*v]);
            classes = order;
        }
        let feature_names: Vec<String> =
            feature_cols.iter().map(|&c| names[c].to_string()).collect();
        let levels = feature_names.iter().map(|n| level_of(n)).collect();
        Ok(Self {
            classes,
            dim: feature_names.len(),
            feature_names,
            levels,
            x,
            y,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.y.len()
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    /// Features of sample `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.x[i * self.dim..(i + 1) * self.dim]
    }

    /// Indices of the samples of class `c`.
    pub fn indices_of(&self, c: usize) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.y[i] == c).collect()
    }

    /// Samples per class.
    pub fn class_counts(&self) -> Vec<usize> {
        let mut n = vec![0; self.classes.len()];
        for &c in &self.y {
            n[c] += 1;
        }
        n
    }

    /// The same samples with classes renumbered to `classes` (a model's list); a label not in
    /// it is an error, classes of `classes` missing here are fine.
    pub fn with_classes(mut self, classes: &[String]) -> Result<Self, ClassifyError> {
        let map: Vec<usize> = self
            .classes
            .iter()
            .map(|c| {
                classes.iter().position(|m| m == c).ok_or_else(|| {
                    ClassifyError::param("label", c, "is not one of the model's classes")
                })
            })
            .collect::<Result<_, _>>()?;
        for y in &mut self.y {
            *y = map[*y];
        }
        self.classes = classes.to_vec();
        Ok(self)
    }

    /// The columns named `names`, in that order (a model's inputs from a file with more).
    pub fn select(&self, names: &[String]) -> Result<Self, ClassifyError> {
        let cols: Vec<usize> = names
            .iter()
            .map(|n| {
                self.feature_names
                    .iter()
                    .position(|f| f == n)
                    .ok_or_else(|| {
                        ClassifyError::param("features", n, "is not a column of the data")
                    })
            })
            .collect::<Result<_, _>>()?;
        Ok(self.columns(&cols))
    }

    /// Columns of split level at most `max_level` (1: the whole-object features only).
    pub fn up_to_level(&self, max_level: u32) -> Self {
        let cols: Vec<usize> = (0..self.dim)
            .filter(|&c| self.levels[c] <= max_level)
            .collect();
        self.columns(&cols)
    }

    /// The data restricted to `cols`.
    pub fn columns(&self, cols: &[usize]) -> Self {
        let mut x = Vec::with_capacity(self.len() * cols.len());
        for i in 0..self.len() {
            let r = self.row(i);
            x.extend(cols.iter().map(|&c| r[c]));
        }
        Self {
            classes: self.classes.clone(),
            feature_names: cols
                .iter()
                .map(|&c| self.feature_names[c].clone())
                .collect(),
            levels: cols.iter().map(|&c| self.levels[c]).collect(),
            dim: cols.len(),
            x,
            y: self.y.clone(),
        }
    }

    /// The data with every row mapped by `f` (the same length).
    pub fn map_rows(&self, mut f: impl FnMut(&[f64]) -> Vec<f64>) -> Self {
        let mut out = self.clone();
        out.x.clear();
        for i in 0..self.len() {
            out.x.extend(f(self.row(i)));
        }
        out
    }
}

fn data_error(path: &Path, message: String) -> ClassifyError {
    ClassifyError::Data {
        path: path.display().to_string(),
        message,
    }
}

/// Split level of a column from its name: `l{L}p{P}_...` is level L, anything else level 1.
pub fn level_of(name: &str) -> u32 {
    name.strip_prefix('l')
        .and_then(|rest| rest.split_once('p'))
        .and_then(|(l, rest)| {
            rest.split_once('_')
                .filter(|(p, _)| p.parse::<u32>().is_ok())
                .and_then(|_| l.parse::<u32>().ok())
        })
        .unwrap_or(1)
}

/// The feature-set layout: consecutive column groups (thesis §3.3: size, spread, colour mean,
/// colour variance for the 12 features).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FeatureSets(pub Vec<usize>);

impl FeatureSets {
    /// The default for `dim` columns: `3,3,3,3` for the 12 global features, else one set.
    pub fn default_for(dim: usize) -> Self {
        if dim == cartomatic_perception::features::FEATURE_DIM {
            Self(vec![3, 3, 3, 3])
        } else {
            Self(vec![dim])
        }
    }

    /// Parses `3,3,3,3`; the sizes must be positive and add up to `dim`.
    pub fn parse(s: &str, dim: usize) -> Result<Self, ClassifyError> {
        let sizes: Vec<usize> = s
            .split(',')
            .map(|p| p.trim().parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|_| ClassifyError::param("feature-sets", s, "must be sizes like 3,3,3,3"))?;
        let f = Self(sizes);
        f.check(dim)?;
        Ok(f)
    }

    /// Checks the layout against `dim` columns.
    pub fn check(&self, dim: usize) -> Result<(), ClassifyError> {
        if self.0.is_empty() || self.0.contains(&0) {
            return Err(ClassifyError::param(
                "feature-sets",
                format!("{:?}", self.0),
                "sizes must be positive",
            ));
        }
        let total: usize = self.0.iter().sum();
        if total != dim {
            return Err(ClassifyError::param(
                "feature-sets",
                format!("{:?}", self.0),
                &format!("sizes add up to {total}, the data has {dim} features"),
            ));
        }
        Ok(())
    }

    /// Column ranges of the sets.
    pub fn ranges(&self) -> Vec<std::ops::Range<usize>> {
        let mut start = 0;
        self.0
            .iter()
            .map(|&n| {
                let r = start..start + n;
                start += n;
                r
            })
            .collect()
    }
}

/// Z-score normalisation with the training set's mean and standard deviation per column (a
/// constant column keeps a scale of 1).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normaliser {
    /// Column means.
    pub mean: Vec<f64>,
    /// Column standard deviations.
    pub std: Vec<f64>,
}

impl Normaliser {
    /// Fitted on `data`.
    pub fn fit(data: &Dataset) -> Self {
        let n = data.len().max(1) as f64;
        let mut mean = vec![0.0; data.dim];
        for i in 0..data.len() {
            for (m, v) in mean.iter_mut().zip(data.row(i)) {
                *m += v / n;
            }
        }
        let mut var = vec![0.0; data.dim];
        for i in 0..data.len() {
            for ((s, v), m) in var.iter_mut().zip(data.row(i)).zip(&mean) {
                *s += (v - m) * (v - m) / n;
            }
        }
        let std = var
            .into_iter()
            .map(|v| if v > 1e-24 { v.sqrt() } else { 1.0 })
            .collect();
        Self { mean, std }
    }

    /// One row normalised into `out`.
    pub fn apply_into(&self, x: &[f64], out: &mut [f64]) {
        for (((o, v), m), s) in out.iter_mut().zip(x).zip(&self.mean).zip(&self.std) {
            *o = (v - m) / s;
        }
    }

    /// A whole data set normalised.
    pub fn apply(&self, data: &Dataset) -> Dataset {
        data.map_rows(|r| {
            let mut out = vec![0.0; r.len()];
            self.apply_into(r, &mut out);
            out
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_with_metadata_and_split_levels() {
        let text = "label,size_1,l2p0_size_1,seed,split\nfan,1.0,0.5,3,train\nball,2,1,3,test\n";
        let d = Dataset::parse_csv(text, Path::new("t.csv")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(d.classes, ["fan", "ball"]);
        assert_eq!(d.feature_names, ["size_1", "l2p0_size_1"]);
        assert_eq!(d.levels, [1, 2]);
        assert_eq!(d.row(1), [2.0, 1.0]);
    }

    #[test]
    fn bad_csv_lines_name_the_fault() {
        for (text, want) in [
            ("", "no header"),
            ("size,x\n1,2\n", "no `label`"),
            ("label,x\na,1,2\n", "line 2: 3 fields"),
            ("label,x\na,abc\n", "not a number"),
            ("label,x\na,NaN\n", "not finite"),
            ("label,x\n", "no samples"),
        ] {
            let e = Dataset::parse_csv(text, Path::new("t.csv"))
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn feature_sets_and_normaliser() {
        assert_eq!(FeatureSets::default_for(12).0, [3, 3, 3, 3]);
        assert_eq!(FeatureSets::default_for(4).0, [4]);
        assert!(FeatureSets::parse("3,3", 12).is_err());
        assert!(FeatureSets::parse("3,0,9", 12).is_err());
        assert_eq!(
            FeatureSets::parse("6,6", 12).map(|f| f.ranges()).ok(),
            Some(vec![0..6, 6..12])
        );
        let d = Dataset::from_rows(
            vec!["a".into()],
            vec!["x".into(), "c".into()],
            &[vec![1.0, 5.0], vec![3.0, 5.0]],
            vec![0, 0],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let n = Normaliser::fit(&d);
        assert_eq!(n.mean, [2.0, 5.0]);
        assert_eq!(n.std, [1.0, 1.0]);
        assert_eq!(n.apply(&d).row(0), [-1.0, 0.0]);
    }
}
