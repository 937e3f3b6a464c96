//! The server's class list and the per-class vectors of the fusion.
//!
//! The classes are the models' ([`ClassList::resolve`]): the `[classes]` table of
//! `server.toml` when it names any, else every class of the loaded model files in order of
//! first appearance, else [`THESIS_CLASSES`]. The list is fixed before the first observation
//! (a log replay builds the same one), so class indices never move. At most [`MAX_CLASSES`].
//!
//! [`ClassVector`] is a fixed-capacity vector of one number per class: no allocation on the
//! per-observation path, and every loop runs over the list's length only.

use cartomatic_proto::THESIS_CLASSES;
use cartomatic_proto::classes::{MAX_CLASS_NAME, MAX_CLASSES, check_classes};
use cartomatic_proto::model::ModelInfo;
use std::ops::{Deref, DerefMut};
use std::sync::Arc;

/// An ordered list of distinct class names, with a fast name lookup.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassList {
    names: Vec<String>,
    /// `by_len[n]`: indices of the names of `n` bytes (a name is compared with the few of its
    /// length only: one or two for the thesis's ten).
    by_len: Vec<Vec<u8>>,
}

impl Default for ClassList {
    /// [`THESIS_CLASSES`].
    fn default() -> Self {
        Self::thesis()
    }
}

impl ClassList {
    /// A list from names (checked by [`check_classes`]).
    pub fn new<S: AsRef<str>>(names: &[S]) -> Result<Self, String> {
        check_classes(names)?;
        let mut by_len = vec![Vec::new(); MAX_CLASS_NAME + 1];
        for (i, n) in names.iter().enumerate() {
            by_len[n.as_ref().len()].push(i as u8);
        }
        Ok(Self {
            names: names.iter().map(|n| n.as_ref().to_owned()).collect(),
            by_len,
        })
    }

    /// [`THESIS_CLASSES`].
    pub fn thesis() -> Self {
        match Self::new(&THESIS_CLASSES) {
            Ok(l) => l,
            Err(e) => unreachable!("the thesis classes are checked by a test: {e}"),
        }
    }

    /// The server's list: `configured` when it names any, else the classes of `models` in
    /// order of first appearance, else [`THESIS_CLASSES`].
    pub fn resolve(configured: &[String], models: &[ModelInfo]) -> Result<Self, String> {
        if !configured.is_empty() {
            return Self::new(configured).map_err(|e| format!("[classes] names: {e}"));
        }
        let mut names: Vec<&str> = Vec::new();
        for m in models {
            for c in &m.classes {
                if !names.contains(&c.as_str()) {
                    names.push(c);
                }
            }
        }
        if names.is_empty() {
            return Ok(Self::thesis());
        }
        Self::new(&names).map_err(|e| format!("the models' classes together: {e}"))
    }

    /// Index of `class`, if listed.
    #[inline]
    pub fn index(&self, class: &str) -> Option<usize> {
        let slots = self.by_len.get(class.len())?;
        slots
            .iter()
            .map(|&k| usize::from(k))
            .find(|&k| self.names[k] == class)
    }

    /// Name of class `k`.
    pub fn name(&self, k: usize) -> &str {
        &self.names[k]
    }

    /// The names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of classes.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Never true (a list has at least one class); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Display colour (rgb, 0..1) of class `k` ([`cartomatic_proto::classes::colour`]).
    pub fn colour(&self, k: usize) -> [f64; 3] {
        cartomatic_proto::classes::colour(&self.names[k], k)
    }
}

/// The thesis's list, shared.
pub fn thesis() -> Arc<ClassList> {
    Arc::new(ClassList::thesis())
}

/// One number per class of a [`ClassList`] (log-likelihoods, log-probabilities or
/// probabilities): a slice of the list's length over inline storage.
#[derive(Clone, Copy, PartialEq)]
pub struct ClassVector {
    len: u8,
    v: [f64; MAX_CLASSES],
}

impl ClassVector {
    /// `n` zeros (`n` at most [`MAX_CLASSES`]).
    pub fn zeros(n: usize) -> Self {
        Self::filled(n, 0.0)
    }

    /// `n` copies of `x`.
    pub fn filled(n: usize, x: f64) -> Self {
        let n = n.min(MAX_CLASSES);
        let mut v = [0.0; MAX_CLASSES];
        v[..n].fill(x);
        Self { len: n as u8, v }
    }
}

impl Deref for ClassVector {
    type Target = [f64];
    #[inline]
    fn deref(&self) -> &[f64] {
        &self.v[..usize::from(self.len)]
    }
}

impl DerefMut for ClassVector {
    #[inline]
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.v[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for ClassVector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn lookup_finds_every_class_and_nothing_else() {
        let l = ClassList::thesis();
        for (i, c) in THESIS_CLASSES.iter().enumerate() {
            assert_eq!(l.index(c), Some(i), "{c}");
        }
        for other in [
            "",
            "fans",
            "Fan",
            "red_bal",
            "plant ",
            "x".repeat(200).as_str(),
        ] {
            assert_eq!(l.index(other), None, "{other:?}");
        }
        let own = ClassList::new(&["mug", "kettle", "cup"]).unwrap();
        assert_eq!(
            (own.index("cup"), own.index("mug"), own.index("fan")),
            (Some(2), Some(0), None)
        );
    }

    #[test]
    fn resolve_prefers_the_table_then_the_models_then_the_thesis() {
        let info = |classes: &[&str]| ModelInfo {
            format_version: 1,
            model_id: "sha256:x".into(),
            multi_label: true,
            classes: classes.iter().map(|c| c.to_string()).collect(),
            calibration: cartomatic_proto::model::Calibration {
                folds: 0,
                items: vec![],
                member_rate: vec![],
                best_rate: vec![],
                score_edges: vec![],
                score_histogram: vec![],
            },
        };
        let models = [info(&["mug", "cup"]), info(&["cup", "kettle"])];
        assert_eq!(
            ClassList::resolve(&[], &models).unwrap().names(),
            ["mug", "cup", "kettle"]
        );
        assert_eq!(
            ClassList::resolve(&["a".into()], &models).unwrap().names(),
            ["a"]
        );
        assert_eq!(ClassList::resolve(&[], &[]).unwrap(), ClassList::thesis());
        assert!(ClassList::resolve(&["A".into()], &[]).is_err());
    }

    #[test]
    fn class_vectors_are_slices_of_their_length() {
        let mut v = ClassVector::zeros(3);
        v[2] = 1.5;
        assert_eq!(&*v, &[0.0, 0.0, 1.5]);
        assert_eq!(ClassVector::zeros(100).len(), MAX_CLASSES);
    }
}
