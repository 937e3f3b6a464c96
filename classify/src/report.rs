//! Evaluation as the thesis reports it (§5.3-5.4): per class, the items and, for multi-label
//! models, CR (correct recognition: the true class is in the candidate set) and FP (false
//! positive: correctly recognised with more than one label; `FP % = FP / CR`, Table 5.6), or, for
//! single-label models, the correct answers; totals; and the confusion matrix of the best class.

use super::model::Model;
use super::{ClassifyError, Dataset, Prediction};
use std::fmt::Write as _;

/// One class's line.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClassLine {
    /// Class name.
    pub class: String,
    /// Test items of this class.
    pub items: usize,
    /// CR (multi-label) or correct answers (single-label).
    pub correct: usize,
    /// FP: correct and multi-labelled (0 for single-label models).
    pub multi_labeled: usize,
}

/// An evaluation (the JSON of `eval --format json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Report {
    /// Classifier name.
    pub classifier: String,
    /// Classes, in the model's order.
    pub classes: Vec<String>,
    /// One line per class.
    pub per_class: Vec<ClassLine>,
    /// Test items.
    pub items: usize,
    /// Total CR or correct.
    pub correct: usize,
    /// Total FP.
    pub multi_labeled: usize,
    /// `correct / items`.
    pub correct_rate: f64,
    /// `multi_labeled / correct` (0 for single-label models).
    pub false_positive_rate: f64,
    /// True when the answers were candidate sets.
    #[serde(skip)]
    pub multi_label: bool,
    /// `confusion[t][p]`: items of true class `t` whose best class was `p`.
    #[serde(skip)]
    pub confusion: Vec<Vec<usize>>,
}

impl Report {
    /// Scores `predictions` (one per test item, in order) against `truth`.
    pub fn from_predictions(
        classifier: &str,
        classes: &[String],
        multi_label: bool,
        truth: &[usize],
        predictions: &[Prediction],
    ) -> Self {
        let n = classes.len();
        let mut per_class: Vec<ClassLine> = classes
            .iter()
            .map(|c| ClassLine {
                class: c.clone(),
                items: 0,
                correct: 0,
                multi_labeled: 0,
            })
            .collect();
        let mut confusion = vec![vec![0; n]; n];
        for (&t, p) in truth.iter().zip(predictions) {
            let Some(line) = per_class.get_mut(t) else {
                continue;
            };
            line.items += 1;
            let best = p.best();
            if let Some(b) = best.filter(|&b| b < n) {
                confusion[t][b] += 1;
            }
            if multi_label {
                if p.members.get(t).copied().unwrap_or(false) {
                    line.correct += 1;
                    if p.members.iter().filter(|&&m| m).count() > 1 {
                        line.multi_labeled += 1;
                    }
                }
            } else if best == Some(t) {
                line.correct += 1;
            }
        }
        let items = per_class.iter().map(|l| l.items).sum();
        let correct = per_class.iter().map(|l| l.correct).sum();
        let multi_labeled = per_class.iter().map(|l| l.multi_labeled).sum();
        Self {
            classifier: classifier.to_string(),
            classes: classes.to_vec(),
            per_class,
            items,
            correct,
            multi_labeled,
            correct_rate: correct as f64 / (items as f64).max(1.0),
            false_positive_rate: multi_labeled as f64 / (correct as f64).max(1.0),
            multi_label,
            confusion,
        }
    }

    /// Evaluates `model` on raw `test` data (its classes renumbered to the model's).
    /// `single_label` reads a multi-label model's best score only.
    pub fn evaluate(
        model: &Model,
        test: &Dataset,
        single_label: bool,
    ) -> Result<Self, ClassifyError> {
        let test = test.clone().with_classes(&model.classes)?;
        if test.dim != model.dim() {
            return Err(ClassifyError::DimensionMismatch {
                expected: model.dim(),
                got: test.dim,
            });
        }
        let predictions: Vec<Prediction> = (0..test.len())
            .map(|i| {
                model.predict(test.row(i)).map(|p| {
                    if single_label {
                        Prediction::single(p.scores)
                    } else {
                        p
                    }
                })
            })
            .collect::<Result<_, _>>()?;
        let multi = model.multi_label && !single_label;
        let name = if single_label && model.multi_label {
            format!("{} (single-label)", model.classifier())
        } else {
            model.classifier().to_string()
        };
        Ok(Self::from_predictions(
            &name,
            &model.classes,
            multi,
            &test.y,
            &predictions,
        ))
    }

    /// Aligned text table.
    pub fn table(&self) -> String {
        let w = self
            .classes
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(5)
            .max(7);
        let mut s = String::new();
        if self.multi_label {
            let _ = writeln!(
                s,
                "{:w$}  {:>5}  {:>5}  {:>5}",
                "class", "items", "CR", "FP"
            );
            for l in &self.per_class {
                let _ = writeln!(
                    s,
                    "{:w$}  {:>5}  {:>5}  {:>5}",
                    l.class, l.items, l.correct, l.multi_labeled
                );
            }
            let _ = writeln!(
                s,
                "{:w$}  {:>5}  {:>5}  {:>5}",
                "TOTAL", self.items, self.correct, self.multi_labeled
            );
            let _ = writeln!(
                s,
                "correct recognition {:.2} %, false positive {:.2} % (FP / CR)",
                100.0 * self.correct_rate,
                100.0 * self.false_positive_rate
            );
        } else {
            let _ = writeln!(s, "{:w$}  {:>5}  {:>7}", "class", "items", "correct");
            for l in &self.per_class {
                let _ = writeln!(s, "{:w$}  {:>5}  {:>7}", l.class, l.items, l.correct);
            }
            let _ = writeln!(s, "{:w$}  {:>5}  {:>7}", "TOTAL", self.items, self.correct);
            let _ = writeln!(s, "correct {:.2} %", 100.0 * self.correct_rate);
        }
        let _ = writeln!(s, "\nconfusion (rows: true class, columns: best class)");
        let _ = write!(s, "{:w$}", "");
        for k in 0..self.classes.len() {
            let _ = write!(s, " {k:>4}");
        }
        let _ = writeln!(s);
        for (t, row) in self.confusion.iter().enumerate() {
            let _ = write!(s, "{:w$}", format!("{t} {}", self.classes[t]));
            for v in row {
                let _ = write!(s, " {v:>4}");
            }
            let _ = writeln!(s);
        }
        s
    }

    /// Markdown table (as Tables 5.4-5.7).
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        if self.multi_label {
            let _ = writeln!(s, "| class | items | CR | FP |\n|---|---:|---:|---:|");
            for l in &self.per_class {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} |",
                    l.class, l.items, l.correct, l.multi_labeled
                );
            }
            let _ = writeln!(
                s,
                "| **TOTAL** | **{}** | **{}** | **{}** |\n| correct recognition | | {:.2} % | |\n| false positive (FP / CR) | | | {:.2} % |",
                self.items,
                self.correct,
                self.multi_labeled,
                100.0 * self.correct_rate,
                100.0 * self.false_positive_rate
            );
        } else {
            let _ = writeln!(s, "| class | items | correct |\n|---|---:|---:|");
            for l in &self.per_class {
                let _ = writeln!(s, "| {} | {} | {} |", l.class, l.items, l.correct);
            }
            let _ = writeln!(
                s,
                "| **TOTAL** | **{}** | **{}** |\n| correct | | {:.2} % |",
                self.items,
                self.correct,
                100.0 * self.correct_rate
            );
        }
        s
    }

    /// CSV: one line per class, then the total.
    pub fn csv(&self) -> String {
        let mut s = String::from("class,items,correct,multi_labeled\n");
        for l in &self.per_class {
            let (items, correct, multi) = (l.items, l.correct, l.multi_labeled);
            let numbers = [items, correct, multi].map(|v| v.to_string());
            cartomatic_proto::csv::line(&mut s, &[&l.class, &numbers[0], &numbers[1], &numbers[2]]);
        }
        let totals = [self.items, self.correct, self.multi_labeled].map(|v| v.to_string());
        cartomatic_proto::csv::line(&mut s, &["TOTAL", &totals[0], &totals[1], &totals[2]]);
        s
    }

    /// The confusion matrix as an SVG heat map. Written by hand: a grid of rectangles and
    /// labels, where a plotting crate would add a dependency tree for one picture.
    pub fn confusion_svg(&self) -> String {
        let n = self.classes.len();
        let (cell, left, top) = (36.0, 150.0, 150.0);
        let size = (left + cell * n as f64 + 20.0, top + cell * n as f64 + 40.0);
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" font-size=\"11\">\n",
            size.0, size.1
        );
        let _ = writeln!(
            s,
            "<text x=\"{left}\" y=\"20\" font-size=\"14\">{} — confusion (rows: true, columns: best)</text>",
            escape(&self.classifier)
        );
        for (k, name) in self.classes.iter().enumerate() {
            let y = top + cell * (k as f64 + 0.6);
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{y}\" text-anchor=\"end\">{}</text>",
                left - 6.0,
                escape(name)
            );
            let x = left + cell * (k as f64 + 0.6);
            let _ = writeln!(
                s,
                "<text x=\"{x}\" y=\"{}\" transform=\"rotate(-60 {x} {})\">{}</text>",
                top - 6.0,
                top - 6.0,
                escape(name)
            );
        }
        for (t, row) in self.confusion.iter().enumerate() {
            let total = row.iter().sum::<usize>().max(1) as f64;
            for (p, &v) in row.iter().enumerate() {
                let f = v as f64 / total;
                let shade = (255.0 * (1.0 - f)) as u8;
                let (x, y) = (left + cell * p as f64, top + cell * t as f64);
                let _ = writeln!(
                    s,
                    "<rect x=\"{x}\" y=\"{y}\" width=\"{cell}\" height=\"{cell}\" fill=\"rgb({shade},{shade},255)\" stroke=\"#ccc\"/>"
                );
                if v > 0 {
                    let colour = if f > 0.5 { "white" } else { "black" };
                    let _ = writeln!(
                        s,
                        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" fill=\"{colour}\">{v}</text>",
                        x + cell / 2.0,
                        y + cell * 0.62
                    );
                }
            }
        }
        s.push_str("</svg>\n");
        s
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cr_and_fp_as_in_table_5_6() {
        let classes = vec!["a".to_string(), "b".to_string()];
        let p = |m: [bool; 2], s: [f64; 2]| Prediction {
            scores: s.to_vec(),
            members: m.to_vec(),
        };
        let preds = vec![
            p([true, false], [0.9, 0.1]),  // a: correct, single
            p([true, true], [0.6, 0.7]),   // a: correct, multi
            p([false, false], [0.2, 0.3]), // a: missed
            p([false, true], [0.1, 0.8]),  // b: correct
        ];
        let r = Report::from_predictions("rbf", &classes, true, &[0, 0, 0, 1], &preds);
        assert_eq!((r.items, r.correct, r.multi_labeled), (4, 3, 1));
        assert!((r.false_positive_rate - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(r.confusion, vec![vec![1, 2], vec![0, 1]]);
        let json = serde_json::to_value(&r).unwrap_or_default();
        for key in [
            "classifier",
            "classes",
            "per_class",
            "items",
            "correct",
            "multi_labeled",
            "correct_rate",
            "false_positive_rate",
        ] {
            assert!(json.get(key).is_some(), "{key}");
        }
        assert!(r.confusion_svg().starts_with("<svg"));
        assert!(
            r.markdown()
                .contains("| **TOTAL** | **4** | **3** | **1** |")
        );
    }
}
