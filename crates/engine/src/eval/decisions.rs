//! `rgs eval decisions`: deploy precision / recall / accuracy / F1 at the profile's α
//! (Table III), the α sweep (the same figures with α from 0 to 1 by 0.05, for a policy that
//! uses α), and the PR curve over the decision score threshold (deploy iff score >= t, for
//! every distinct score the policy gave at the profile's α).
//!
//! For an image-level model and frames labelled with their class too (a CSV `class`
//! column), also the three-class metrics of the frames (the image-level card's Table IV).

use super::{EvalError, LabelledAnalysis};
use crate::decide::{self, Policies};
use crate::metrics::Confusion;
use crate::plan::RunPlan;
use rgs_policy_host::Plugin;

/// One point of the α sweep.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SweepPoint {
    /// α.
    pub alpha: f32,
    /// Deploy precision.
    pub precision: f64,
    /// Deploy recall.
    pub recall: f64,
    /// Accuracy.
    pub accuracy: f64,
    /// Deploy F1.
    pub f1: f64,
}

/// One point of the PR curve over the decision score threshold.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ThresholdPoint {
    /// The threshold: a frame counts as deploy iff its score >= it.
    pub threshold: f32,
    /// Deploy precision.
    pub precision: f64,
    /// Deploy recall.
    pub recall: f64,
    /// Accuracy.
    pub accuracy: f64,
    /// Deploy F1.
    pub f1: f64,
}

/// One frame's decision at the profile's α.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrameDecision {
    /// The frame.
    pub frame: String,
    /// Its label: deploy or not.
    pub label: bool,
    /// The policy's decision.
    pub deploy: bool,
    /// The policy's score.
    pub score: f32,
}

/// Everything `rgs eval decisions` measures.
#[derive(Debug, Clone)]
pub struct DecisionEval {
    /// Decisions at the profile's α, classes `no_deploy`, `deploy`.
    pub confusion: Confusion,
    /// Each frame's decision and score at the profile's α.
    pub frames: Vec<FrameDecision>,
    /// The α sweep (empty for a policy that does not use α).
    pub alpha_sweep: Vec<SweepPoint>,
    /// The PR curve over the score threshold, threshold falling (recall rising).
    pub pr_curve: Vec<ThresholdPoint>,
    /// Image level with a class per frame: the frames' classes against the model's argmax.
    pub classes: Option<Confusion>,
}

fn decide_all(
    plugin: &mut Plugin,
    frames: &[LabelledAnalysis],
    alpha: Option<f32>,
    context: &rgs_policy_host::FrameContext,
) -> (Confusion, Vec<FrameDecision>) {
    let mut c = Confusion::new(vec!["no_deploy".into(), "deploy".into()]);
    let mut out = Vec::with_capacity(frames.len());
    for (i, f) in frames.iter().enumerate() {
        let fa = decide::wit_analysis(i as u64, None, &f.analysis, alpha);
        let d = decide::decide(plugin, "primary", &fa, context);
        c.add(usize::from(f.deploy), usize::from(d.deploy));
        out.push(FrameDecision {
            frame: f.frame.clone(),
            label: f.deploy,
            deploy: d.deploy,
            score: d.score,
        });
    }
    (c, out)
}

/// The PR curve over the score threshold: one point per distinct score, highest first.
pub fn pr_curve(frames: &[FrameDecision]) -> Vec<ThresholdPoint> {
    let mut thresholds: Vec<f32> = frames.iter().map(|f| f.score).collect();
    thresholds.sort_by(|a, b| b.total_cmp(a));
    thresholds.dedup();
    thresholds
        .into_iter()
        .map(|t| {
            let mut c = Confusion::new(vec!["no_deploy".into(), "deploy".into()]);
            for f in frames {
                c.add(usize::from(f.label), usize::from(f.score >= t));
            }
            let d = c.class(1);
            ThresholdPoint {
                threshold: t,
                precision: d.precision,
                recall: d.recall,
                accuracy: c.accuracy(),
                f1: d.f1,
            }
        })
        .collect()
}

/// The three-class confusion of image-level frames that carry a class: truth against the
/// argmax of the frame's mean probability vector. `None` unless every frame has a class.
fn frame_classes(plan: &RunPlan, frames: &[LabelledAnalysis]) -> Option<Confusion> {
    if plan.profile.classifier.level != rgs_profile::Level::Image
        || frames.is_empty()
        || frames.iter().any(|f| f.class.is_none())
    {
        return None;
    }
    let classes = plan.inference.classes.clone();
    let n = classes.len();
    let mut c = Confusion::new(classes);
    for f in frames {
        let mut mean = vec![0.0f64; n];
        let mut count = 0usize;
        for cam in &f.analysis.cameras {
            for p in cam.probs.chunks_exact(n) {
                for (m, &x) in mean.iter_mut().zip(p) {
                    *m += f64::from(x);
                }
                count += 1;
            }
        }
        if count == 0 {
            continue;
        }
        let top = (0..n).fold(0, |best, k| if mean[k] > mean[best] { k } else { best });
        c.add(f.class.unwrap_or_default(), top);
    }
    Some(c)
}

/// Deployment decisions at the profile's α, the α sweep (0 to 1 by 0.05), the PR curve over
/// the score threshold and, for image-level frames with classes, the class metrics.
pub fn evaluate_decisions(
    plan: &RunPlan,
    frames: &[LabelledAnalysis],
) -> Result<DecisionEval, EvalError> {
    let mut policies = Policies::load(plan)?;
    let primary = policies.primary();
    let (alpha, plugin) = (primary.spec.alpha, &mut primary.plugin);
    // Labelled photos carry no fix of the boat: the profile's speed and budget only.
    let context = decide::frame_context(plan, None, None, None, plan.budget_ms());
    let (confusion, decided) = decide_all(plugin, frames, alpha, &context);
    let mut alpha_sweep = Vec::new();
    if plugin.metadata().needs_alpha {
        for k in 0..=20 {
            let alpha = k as f32 * 0.05;
            let (c, _) = decide_all(plugin, frames, Some(alpha), &context);
            let d = c.class(1);
            alpha_sweep.push(SweepPoint {
                alpha,
                precision: d.precision,
                recall: d.recall,
                accuracy: c.accuracy(),
                f1: d.f1,
            });
        }
    }
    Ok(DecisionEval {
        confusion,
        pr_curve: pr_curve(&decided),
        frames: decided,
        alpha_sweep,
        classes: frame_classes(plan, frames),
    })
}

/// Deployment decisions at the profile's α and the α sweep (0 to 1 by 0.05): the first two
/// parts of [`evaluate_decisions`].
pub fn decisions(
    plan: &RunPlan,
    frames: &[LabelledAnalysis],
) -> Result<(Confusion, Vec<SweepPoint>), EvalError> {
    let e = evaluate_decisions(plan, frames)?;
    Ok((e.confusion, e.alpha_sweep))
}

/// The α sweep as CSV (`alpha-sweep.csv`).
pub fn sweep_csv(sweep: &[SweepPoint]) -> String {
    let mut s = String::from("alpha,precision,recall,accuracy,f1\n");
    for p in sweep {
        s.push_str(&format!(
            "{:.2},{:.6},{:.6},{:.6},{:.6}\n",
            p.alpha, p.precision, p.recall, p.accuracy, p.f1
        ));
    }
    s
}

/// The PR curve over the score threshold as CSV (`pr-curve.csv`).
pub fn pr_curve_csv(curve: &[ThresholdPoint]) -> String {
    let mut s = String::from("threshold,precision,recall,accuracy,f1\n");
    for p in curve {
        s.push_str(&format!(
            "{:.6},{:.6},{:.6},{:.6},{:.6}\n",
            p.threshold, p.precision, p.recall, p.accuracy, p.f1
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(label: bool, score: f32) -> FrameDecision {
        FrameDecision {
            frame: String::new(),
            label,
            deploy: score > 0.5,
            score,
        }
    }

    #[test]
    fn pr_curve_walks_the_distinct_scores_down() {
        let frames = [
            frame(true, 0.9),
            frame(false, 0.8),
            frame(true, 0.8),
            frame(true, 0.3),
            frame(false, 0.1),
        ];
        let c = pr_curve(&frames);
        let t: Vec<f32> = c.iter().map(|p| p.threshold).collect();
        assert_eq!(t, [0.9f32, 0.8, 0.3, 0.1]);
        // >= 0.9: 1 TP; >= 0.8: 2 TP 1 FP; >= 0.3: 3 TP 1 FP; >= 0.1: 3 TP 2 FP.
        let pr: Vec<(f64, f64)> = c.iter().map(|p| (p.precision, p.recall)).collect();
        assert_eq!(
            pr,
            [
                (1.0, 1.0 / 3.0),
                (2.0 / 3.0, 2.0 / 3.0),
                (0.75, 1.0),
                (0.6, 1.0)
            ]
        );
        assert!((c[2].accuracy - 0.8).abs() < 1e-12);
        let csv = pr_curve_csv(&c);
        assert_eq!(csv.lines().count(), 5);
        assert!(csv.starts_with("threshold,precision,recall,accuracy,f1\n0.900000,1.000000,"));
    }
}
