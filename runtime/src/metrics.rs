//! Classification metrics the way the paper reports them: per-class precision, recall and
//! F1, macro F1, accuracy and the confusion matrix (Tables III and IV).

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

    /// Mean F1 over the classes that occur.
    pub fn macro_f1(&self) -> f64 {
        let present: Vec<f64> = (0..self.classes.len())
            .filter(|k| self.class(*k).support > 0)
            .map(|k| self.class(k).f1)
            .collect();
        if present.is_empty() {
            0.0
        } else {
            present.iter().sum::<f64>() / present.len() as f64
        }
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
    }
}
