//! `rgs eval coverage`: predicted coral coverage per frame against the point-count coverage
//! of CoralNet-style annotations, and the mean absolute error.

use super::{EvalError, analyse_in_order, column, read_csv};
use crate::plan::RunPlan;
use std::collections::BTreeMap;
use std::path::Path;

/// One frame's coverage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CoverageRow {
    /// The frame.
    pub frame: String,
    /// Fraction of patches classified coral.
    pub predicted: f64,
    /// Fraction of annotated points that are coral.
    pub points: f64,
    /// Points used.
    pub n_points: usize,
}

/// Point-count coral coverage per image from CoralNet-style annotations (`Name`, `Label`)
/// and a labelset (`Short_Code`, `Functional_Group`): coral = functional group `Hard coral`;
/// labels in `ignore` (e.g. `Off`) are not counted.
pub fn point_coverage(
    points: &Path,
    labelset: &Path,
    ignore: &[String],
) -> Result<BTreeMap<String, (f64, usize)>, EvalError> {
    let (lh, lrows) = read_csv(labelset)?;
    let (code, group) = (
        column(labelset, &lh, &["short_code"])?,
        column(labelset, &lh, &["functional_group"])?,
    );
    let hard: Vec<String> = lrows
        .iter()
        .filter(|r| r.get(group).is_some_and(|g| g.trim() == "Hard coral"))
        .filter_map(|r| r.get(code).cloned())
        .collect();
    let (ph, prows) = read_csv(points)?;
    let (name, label) = (
        column(points, &ph, &["name", "image"])?,
        column(points, &ph, &["label"])?,
    );
    let mut per: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for r in &prows {
        let l = r.get(label).map(String::as_str).unwrap_or("");
        if ignore.iter().any(|i| i == l) {
            continue;
        }
        let e = per
            .entry(r.get(name).cloned().unwrap_or_default())
            .or_default();
        e.1 += 1;
        if hard.iter().any(|h| h == l) {
            e.0 += 1;
        }
    }
    Ok(per
        .into_iter()
        .map(|(k, (c, n))| (k, (if n > 0 { c as f64 / n as f64 } else { 0.0 }, n)))
        .collect())
}

/// Predicted vs point-count coverage for each annotated image in `images`.
pub fn coverage(
    progress: crate::progress::Mode,
    plan: &RunPlan,
    images: &Path,
    truth: &BTreeMap<String, (f64, usize)>,
) -> Result<Vec<CoverageRow>, EvalError> {
    let cfg = plan.inference.clone();
    let coral = cfg.classes.iter().position(|c| c == "coral");
    let mut engine = rgs_infer::Engine::new(cfg).map_err(EvalError::Model)?;
    let mut out = Vec::new();
    let bar = crate::progress::Progress::new(progress, Some(truth.len() as u64), "images");
    let present: Vec<(&String, &(f64, usize))> = truth
        .iter()
        .filter(|(name, _)| images.join(name).exists())
        .collect();
    bar.inc((truth.len() - present.len()) as u64);
    let paths = present.iter().map(|(name, _)| images.join(name)).collect();
    analyse_in_order(&mut engine, paths, |i, a| {
        let (name, (pts, n)) = present[i];
        bar.inc(1);
        let hits = a.patches.iter().filter(|x| Some(x.argmax) == coral).count();
        out.push(CoverageRow {
            frame: name.clone(),
            predicted: hits as f64 / a.patches.len().max(1) as f64,
            points: *pts,
            n_points: *n,
        });
        Ok(())
    })?;
    bar.finish();
    Ok(out)
}

/// Mean absolute error of predicted against point coverage.
pub fn coverage_mae(rows: &[CoverageRow]) -> f64 {
    if rows.is_empty() {
        return 0.0;
    }
    rows.iter()
        .map(|r| (r.predicted - r.points).abs())
        .sum::<f64>()
        / rows.len() as f64
}
