//! Agreement between two reviewers of a survey, and of each with the model, as ReefCloud
//! reports human against machine: Cohen's kappa and the confusion matrix, on what both
//! labelled (grid cells, photos, verdicts on decisions).
//!
//! κ = (p_o - p_e) / (1 - p_e), p_o the fraction of items on which the two agree, p_e the
//! agreement expected by chance from each one's own label frequencies. Undefined (`null`)
//! with no items, or when chance alone agrees on everything (both gave one and the same
//! label throughout).

use crate::ReviewError;
use crate::labels::{Labels, Verdict};
use crate::store;
use crate::survey::Survey;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One comparison.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Kappa {
    /// What is compared: `patches`, `images`, `image deploy`, `verdicts`, `decisions`.
    pub what: String,
    /// The first rater (a reviewer).
    pub a: String,
    /// The second (a reviewer, or `model`).
    pub b: String,
    /// The labels, in the confusion matrix's order.
    pub labels: Vec<String>,
    /// `confusion[i][j]`: items `a` labelled `labels[i]` and `b` `labels[j]`.
    pub confusion: Vec<Vec<u64>>,
    /// Items both labelled.
    pub items: u64,
    /// Observed agreement p_o.
    pub observed: Option<f64>,
    /// Chance agreement p_e.
    pub expected: Option<f64>,
    /// Cohen's kappa.
    pub kappa: Option<f64>,
}

/// Cohen's kappa of `pairs` (indices into `labels`: a's label, b's label).
pub fn cohen(what: &str, a: &str, b: &str, labels: &[&str], pairs: &[(usize, usize)]) -> Kappa {
    let k = labels.len();
    let mut confusion = vec![vec![0u64; k]; k];
    for &(i, j) in pairs {
        if i < k && j < k {
            confusion[i][j] += 1;
        }
    }
    let n: u64 = confusion.iter().flatten().sum();
    let (observed, expected, kappa) = if n == 0 {
        (None, None, None)
    } else {
        let nf = n as f64;
        let po = (0..k).map(|i| confusion[i][i]).sum::<u64>() as f64 / nf;
        let pe = (0..k)
            .map(|i| {
                let row: u64 = confusion[i].iter().sum();
                let col: u64 = confusion.iter().map(|r| r[i]).sum();
                (row as f64 / nf) * (col as f64 / nf)
            })
            .sum::<f64>();
        let kappa = (1.0 - pe > 1e-12).then(|| (po - pe) / (1.0 - pe));
        (Some(po), Some(pe), kappa)
    };
    Kappa {
        what: what.to_string(),
        a: a.to_string(),
        b: b.to_string(),
        labels: labels.iter().map(|s| s.to_string()).collect(),
        confusion,
        items: n,
        observed,
        expected,
        kappa,
    }
}

/// A reviewer's folder, read.
#[derive(Debug, Clone)]
pub struct Reviewed {
    /// The reviewer's name (from the journal, else the folder's).
    pub reviewer: String,
    /// The folder.
    pub dir: PathBuf,
    /// The labels in force.
    pub labels: Labels,
}

/// Reads a reviewer's folder (`SURVEY/review/NAME/`): its journal's labels and the survey
/// folder it names.
pub fn load(dir: &Path) -> Result<(PathBuf, Reviewed), ReviewError> {
    let survey = store::survey_of(dir)?;
    let (entries, _, _) = store::read_journal(&dir.join(store::JOURNAL))?;
    let mut labels = Labels::default();
    for e in &entries {
        labels.apply(e);
    }
    let reviewer = entries.first().map_or_else(
        || {
            dir.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        },
        |e| e.reviewer.clone(),
    );
    Ok((
        survey,
        Reviewed {
            reviewer,
            dir: dir.to_path_buf(),
            labels,
        },
    ))
}

const DEPLOY: [&str; 2] = ["no-deploy", "deploy"];

/// Every comparison of two reviewers of `survey`, and of each with the model.
pub fn compare(survey: &Survey, a: &Reviewed, b: &Reviewed) -> Vec<Kappa> {
    let classes: Vec<&str> = survey.classes.iter().map(String::as_str).collect();
    let class = |l: &str| classes.iter().position(|c| *c == l);
    let model_cell = |seq: u64, cam: &str, r: u32, c: u32| {
        let cam = survey.item(seq)?.camera(cam)?;
        cam.model.get((r * cam.cols + c) as usize).copied()
    };
    let (an, bn) = (a.reviewer.as_str(), b.reviewer.as_str());
    let mut out = Vec::new();
    // Grid cells.
    let both: Vec<(usize, usize)> = a
        .labels
        .cells
        .iter()
        .filter_map(|(k, st)| Some((class(&st.label)?, class(&b.labels.cells.get(k)?.label)?)))
        .collect();
    out.push(cohen("patches", an, bn, &classes, &both));
    for r in [a, b] {
        let pairs: Vec<(usize, usize)> = r
            .labels
            .cells
            .iter()
            .filter_map(|((s, cam, row, col), st)| {
                Some((class(&st.label)?, model_cell(*s, cam, *row, *col)?))
            })
            .collect();
        out.push(cohen("patches", &r.reviewer, "model", &classes, &pairs));
    }
    // Photos.
    let both: Vec<(usize, usize)> = a
        .labels
        .images
        .iter()
        .filter_map(|(k, l)| Some((class(l)?, class(b.labels.images.get(k)?)?)))
        .collect();
    out.push(cohen("images", an, bn, &classes, &both));
    for r in [a, b] {
        let pairs: Vec<(usize, usize)> = r
            .labels
            .images
            .iter()
            .filter_map(|((s, cam), l)| {
                let side = survey.item(*s)?.camera(cam)?.side_deploy;
                Some((usize::from(l == "deploy"), usize::from(side)))
            })
            .collect();
        out.push(cohen("image deploy", &r.reviewer, "model", &DEPLOY, &pairs));
    }
    // Verdicts (skips left out).
    let word = |v: Verdict| match v {
        Verdict::Agree => Some(0),
        Verdict::Disagree => Some(1),
        Verdict::Skip => None,
    };
    let both: Vec<(usize, usize)> = a
        .labels
        .verdicts
        .iter()
        .filter_map(|(s, (v, _))| Some((word(*v)?, word(b.labels.verdicts.get(s)?.0)?)))
        .collect();
    out.push(cohen("verdicts", an, bn, &["agree", "disagree"], &both));
    // The decision each reviewer would have taken (the model's, or its opposite).
    for r in [a, b] {
        let pairs: Vec<(usize, usize)> = r
            .labels
            .verdicts
            .iter()
            .filter_map(|(s, (v, _))| {
                let model = survey.item(*s)?.deploy;
                let theirs = match v {
                    Verdict::Agree => model,
                    Verdict::Disagree => !model,
                    Verdict::Skip => return None,
                };
                Some((usize::from(theirs), usize::from(model)))
            })
            .collect();
        out.push(cohen("decisions", &r.reviewer, "model", &DEPLOY, &pairs));
    }
    out
}

/// The comparisons as tables for people.
pub fn table(pairs: &[Kappa]) -> String {
    let pct = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.1}%", v * 100.0));
    let num = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<14} {:<24} {:>6} {:>8} {:>8}",
        "what", "raters", "items", "agree", "kappa"
    );
    for k in pairs {
        let _ = writeln!(
            s,
            "{:<14} {:<24} {:>6} {:>8} {:>8}",
            k.what,
            format!("{} vs {}", k.a, k.b),
            k.items,
            pct(k.observed),
            num(k.kappa)
        );
    }
    for k in pairs.iter().filter(|k| k.items > 0) {
        let _ = writeln!(s, "\n{} ({} in rows, {} in columns)", k.what, k.a, k.b);
        let w = k.labels.iter().map(String::len).max().unwrap_or(4).max(6);
        let _ = write!(s, "{:w$}", "");
        for l in &k.labels {
            let _ = write!(s, " {l:>w$}");
        }
        s.push('\n');
        for (l, r) in k.labels.iter().zip(&k.confusion) {
            let _ = write!(s, "{l:w$}");
            for v in r {
                let _ = write!(s, " {v:>w$}");
            }
            s.push('\n');
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook example (Wikipedia, "Cohen's kappa"): 50 proposals, both yes on 20,
    /// both no on 15, A yes and B no on 5, A no and B yes on 10. p_o = 35/50 = 0.7;
    /// A says yes 25 times, B 30: p_e = 0.5 * 0.6 + 0.5 * 0.4 = 0.5; κ = 0.2 / 0.5 = 0.4.
    #[test]
    fn kappa_of_the_textbook_example() {
        let mut pairs = vec![(0, 0); 20];
        pairs.extend(vec![(1, 1); 15]);
        pairs.extend(vec![(0, 1); 5]);
        pairs.extend(vec![(1, 0); 10]);
        let k = cohen("x", "a", "b", &["yes", "no"], &pairs);
        assert_eq!(k.items, 50);
        assert_eq!(k.confusion, vec![vec![20, 5], vec![10, 15]]);
        assert!((k.observed.expect("p_o") - 0.7).abs() < 1e-12);
        assert!((k.expected.expect("p_e") - 0.5).abs() < 1e-12);
        assert!((k.kappa.expect("kappa") - 0.4).abs() < 1e-12);
    }

    /// Three classes, by hand: a = d c n c, b = d c c c. p_o = 3/4; a's frequencies
    /// (n 1, c 2, d 1), b's (n 0, c 3, d 1): p_e = (0 + 6 + 1) / 16 = 7/16;
    /// κ = (12/16 - 7/16) / (9/16) = 5/9.
    #[test]
    fn kappa_of_three_classes_by_hand() {
        let (n, c, d) = (0, 1, 2);
        let k = cohen(
            "images",
            "ana",
            "ben",
            &["no_deploy", "coral", "deploy"],
            &[(d, d), (c, c), (n, c), (c, c)],
        );
        assert!((k.kappa.expect("kappa") - 5.0 / 9.0).abs() < 1e-12);
        assert_eq!(k.confusion[n][c], 1);
    }

    #[test]
    fn kappa_is_undefined_without_items_or_chance_disagreement() {
        assert_eq!(cohen("x", "a", "b", &["y", "n"], &[]).kappa, None);
        let same = cohen("x", "a", "b", &["y", "n"], &[(0, 0), (0, 0)]);
        assert_eq!((same.observed, same.kappa), (Some(1.0), None));
    }
}
