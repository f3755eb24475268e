//! Classification metrics the way the paper reports them: per-class precision, recall and
//! F1, macro F1, accuracy and the confusion matrix (Tables III and IV).
//!
//! One definition, shared with the training toolkit (`training/rgs_train/metrics.py`):
//! precision, recall and F1 are 0 where undefined, and the macro F1 is the mean F1 over
//! every class of the profile, a class absent from both the truth and the predictions
//! counting 0 (the table and the JSON name such classes).

use serde::Serialize;

/// A confusion matrix over named classes: `counts[truth][predicted]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Confusion {
    /// Class names.
    pub classes: Vec<String>,
    /// `counts[truth][predicted]`.
    pub counts: Vec<Vec<u64>>,
}

/// Precision, recall and F1 of one class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClassScores {
    /// TP / (TP + FP); 0 when nothing was predicted as the class.
    pub precision: f64,
    /// TP / (TP + FN); 0 when the class never occurs.
    pub recall: f64,
    /// Harmonic mean of precision and recall.
    pub f1: f64,
    /// Samples whose truth is this class.
    pub support: u64,
}

impl Confusion {
    /// An empty matrix.
    pub fn new(classes: Vec<String>) -> Confusion {
        let n = classes.len();
        Confusion {
            classes,
            counts: vec![vec![0; n]; n],
        }
    }

    /// Counts one sample.
    pub fn add(&mut self, truth: usize, predicted: usize) {
        if truth < self.counts.len() && predicted < self.counts.len() {
            self.counts[truth][predicted] += 1;
        }
    }

    /// Number of samples.
    pub fn total(&self) -> u64 {
        self.counts.iter().flatten().sum()
    }

    /// Scores of class `k`.
    pub fn class(&self, k: usize) -> ClassScores {
        let tp = self.counts[k][k] as f64;
        let predicted: u64 = self.counts.iter().map(|r| r[k]).sum();
        let support: u64 = self.counts[k].iter().sum();
        let precision = if predicted > 0 {
            tp / predicted as f64
        } else {
            0.0
        };
        let recall = if support > 0 {
            tp / support as f64
        } else {
            0.0
        };
        let f1 = if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        };
        ClassScores {
            precision,
            recall,
            f1,
            support,
        }
    }

    /// Mean F1 over every class, as `training/rgs_train/metrics.py`: a class that never
    /// occurs, in the truth or the predictions, counts 0 ([`Confusion::absent`] names them).
    pub fn macro_f1(&self) -> f64 {
        let n = self.classes.len();
        if n == 0 {
            return 0.0;
        }
        (0..n).map(|k| self.class(k).f1).sum::<f64>() / n as f64
    }

    /// The classes absent from both the truth and the predictions (F1 0 in the macro F1).
    pub fn absent(&self) -> Vec<&str> {
        (0..self.classes.len())
            .filter(|&k| {
                self.counts[k].iter().sum::<u64>() == 0
                    && self.counts.iter().map(|r| r[k]).sum::<u64>() == 0
            })
            .map(|k| self.classes[k].as_str())
            .collect()
    }

    /// Fraction of samples on the diagonal.
    pub fn accuracy(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            return 0.0;
        }
        (0..self.classes.len())
            .map(|k| self.counts[k][k])
            .sum::<u64>() as f64
            / t as f64
    }

    /// A readable table: per-class rows, macro F1, accuracy, then the matrix.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let w = self
            .classes
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(5)
            .max(9);
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:w$}  {:>9}  {:>9}  {:>9}  {:>8}",
            "class", "precision", "recall", "F1", "support"
        );
        for (k, c) in self.classes.iter().enumerate() {
            let x = self.class(k);
            let _ = writeln!(
                s,
                "{c:w$}  {:>8.2}%  {:>8.2}%  {:>8.2}%  {:>8}",
                x.precision * 100.0,
                x.recall * 100.0,
                x.f1 * 100.0,
                x.support
            );
        }
        let _ = writeln!(s, "{:w$}  {:>31.2}%", "macro F1", self.macro_f1() * 100.0);
        let absent = self.absent();
        if !absent.is_empty() {
            let _ = writeln!(
                s,
                "(macro F1 over all {} classes; {} never occur{} in truth or predictions: F1 0)",
                self.classes.len(),
                absent.join(", "),
                if absent.len() == 1 { "s" } else { "" }
            );
        }
        let _ = writeln!(s, "{:w$}  {:>31.2}%", "accuracy", self.accuracy() * 100.0);
        let _ = writeln!(s, "\nconfusion (rows: truth, columns: predicted)");
        let _ = write!(s, "{:w$}", "");
        for c in &self.classes {
            let _ = write!(s, "  {c:>w$}");
        }
        s.push('\n');
        for (k, c) in self.classes.iter().enumerate() {
            let _ = write!(s, "{c:w$}");
            for v in &self.counts[k] {
                let _ = write!(s, "  {v:>w$}");
            }
            s.push('\n');
        }
        s
    }

    /// The JSON shape: classes, per-class scores, macro F1, accuracy, matrix.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "classes": self.classes,
            "per_class": (0..self.classes.len()).map(|k| {
                let x = self.class(k);
                serde_json::json!({"class": self.classes[k], "precision": x.precision, "recall": x.recall, "f1": x.f1, "support": x.support})
            }).collect::<Vec<_>>(),
            "macro_f1": self.macro_f1(),
            "absent": self.absent(),
            "accuracy": self.accuracy(),
            "confusion": self.counts,
            "samples": self.total(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_scores() {
        // truth \ predicted: a: 3 right, 1 as b; b: 2 as a, 4 right.
        let mut c = Confusion::new(vec!["a".into(), "b".into()]);
        for (t, p, n) in [(0, 0, 3), (0, 1, 1), (1, 0, 2), (1, 1, 4)] {
            for _ in 0..n {
                c.add(t, p);
            }
        }
        let a = c.class(0);
        assert!((a.precision - 3.0 / 5.0).abs() < 1e-12);
        assert!((a.recall - 3.0 / 4.0).abs() < 1e-12);
        assert!((a.f1 - 2.0 * 0.6 * 0.75 / 1.35).abs() < 1e-12);
        assert!((c.accuracy() - 0.7).abs() < 1e-12);
        let b = c.class(1);
        assert!((c.macro_f1() - (a.f1 + b.f1) / 2.0).abs() < 1e-12);
        assert!(c.absent().is_empty());
    }

    #[test]
    fn macro_f1_counts_every_class_as_the_training_toolkit() {
        // The image-level card's test frames: no `no_deploy` frame, none predicted.
        let mut c = Confusion::new(vec!["no_deploy".into(), "coral".into(), "deploy".into()]);
        for (t, p, n) in [(1, 1, 38), (1, 2, 42), (2, 1, 29), (2, 2, 87)] {
            for _ in 0..n {
                c.add(t, p);
            }
        }
        let (coral, deploy) = (c.class(1).f1, c.class(2).f1);
        assert_eq!(c.class(0).f1, 0.0);
        assert!((c.macro_f1() - (coral + deploy) / 3.0).abs() < 1e-12);
        assert!((c.macro_f1() - 0.40907029478458057).abs() < 1e-12);
        assert_eq!(c.absent(), ["no_deploy"]);
        assert!(
            c.table()
                .contains("no_deploy never occurs in truth or predictions: F1 0")
        );
        assert_eq!(c.json()["absent"], serde_json::json!(["no_deploy"]));
        // A class that is predicted but never true is not absent: F1 0 all the same.
        c.add(1, 0);
        assert!(c.absent().is_empty());
        assert_eq!(c.class(0).f1, 0.0);
    }
}
