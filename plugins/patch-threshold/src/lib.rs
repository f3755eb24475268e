//! Built-in policy `patch-threshold` ("thresholding with patches"): each patch
//! takes its argmax class; the ratio of deploy patches is compared with alpha
//! and the device drops iff `ratio > alpha` (paper's operating point 0.4).
//!
//! Two ratio definitions, selected by the setting `ratio`:
//! - `paper` (default): deploy / (no_deploy + coral) patches, as the paper defines it;
//! - `research`: deploy / all patches, as the research code computes it.
//!
//! With `paper`, a frame where every patch is `deploy` has an infinite ratio
//! (always deploys); the reported score is the ratio clamped to [0, 1].
//! Classes are found by NAME. With cameras on several sides each side gets
//! its own decision; the vessel-wide decision pools every camera's patches.
//! Coverage is the fraction of patches whose argmax is `coral`.

use rgs_policy_sdk::{
    Asset, Decision, FrameAnalysis, FrameError, Level, Metadata, Policy, SideDecision, argmax,
};
use serde::Deserialize;

/// Which ratio is compared with alpha.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Ratio {
    /// deploy / (no_deploy + coral).
    Paper,
    /// deploy / all patches.
    Research,
}

/// Settings (JSON object); every key is optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    pub ratio: Ratio,
    /// Decide per side when the analysis has cameras on several sides.
    pub per_side: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            ratio: Ratio::Paper,
            per_side: true,
        }
    }
}

const SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "patch-threshold settings",
  "type": "object",
  "additionalProperties": false,
  "properties": {
    "ratio": {"enum": ["paper", "research"], "default": "paper",
              "description": "paper: deploy/(no_deploy+coral); research: deploy/all patches"},
    "per_side": {"type": "boolean", "default": true}
  }
}"#;

/// The thresholding-with-patches policy.
#[derive(Debug, Clone)]
pub struct PatchThreshold {
    settings: Settings,
}

/// Why the patch-threshold policy cannot start or decide.
#[derive(Debug, thiserror::Error)]
pub enum PatchThresholdError {
    /// The settings text is not a [`Settings`] object.
    #[error("invalid settings: {0}")]
    Settings(serde_json::Error),
    /// The frame analysis is malformed, lacks alpha or one of the three classes.
    #[error(transparent)]
    Frame(#[from] FrameError),
}

/// Patch counts by argmax class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub no_deploy: usize,
    pub coral: usize,
    pub deploy: usize,
    pub total: usize,
}

impl Counts {
    /// The ratio of the chosen definition (may be +inf for `paper`).
    pub fn ratio(&self, r: Ratio) -> f32 {
        match r {
            Ratio::Paper => {
                let den = self.no_deploy + self.coral;
                if den == 0 {
                    if self.deploy > 0 { f32::INFINITY } else { 0.0 }
                } else {
                    self.deploy as f32 / den as f32
                }
            }
            Ratio::Research => self.deploy as f32 / self.total.max(1) as f32,
        }
    }
}

fn parse_settings(text: &str) -> Result<Settings, PatchThresholdError> {
    if text.trim().is_empty() {
        return Ok(Settings::default());
    }
    serde_json::from_str(text).map_err(PatchThresholdError::Settings)
}

struct Idx {
    no_deploy: usize,
    coral: usize,
    deploy: usize,
}

fn count(frame: &FrameAnalysis, idx: &Idx, side: Option<&str>) -> Counts {
    let n = frame.classes.len();
    let mut c = Counts::default();
    for cam in frame
        .cameras
        .iter()
        .filter(|c| side.is_none_or(|s| c.side == s))
    {
        for p in cam.patches(n) {
            c.total += 1;
            match argmax(p) {
                Some(k) if k == idx.deploy => c.deploy += 1,
                Some(k) if k == idx.coral => c.coral += 1,
                Some(k) if k == idx.no_deploy => c.no_deploy += 1,
                _ => {}
            }
        }
    }
    c
}

impl Policy for PatchThreshold {
    type Error = PatchThresholdError;

    fn metadata() -> Metadata {
        Metadata {
            name: "patch-threshold".to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            levels: vec![Level::Patch],
            settings_schema: SCHEMA.to_string(),
            needs_alpha: true,
        }
    }

    fn init(settings: &str, _assets: Vec<Asset>) -> Result<Self, PatchThresholdError> {
        Ok(PatchThreshold {
            settings: parse_settings(settings)?,
        })
    }

    fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, PatchThresholdError> {
        frame.check()?;
        let alpha = frame.require_alpha()?;
        let idx = Idx {
            no_deploy: frame.class_index("no_deploy")?,
            coral: frame.class_index("coral")?,
            deploy: frame.class_index("deploy")?,
        };
        let r = self.settings.ratio;
        let all = count(frame, &idx, None);
        let ratio = all.ratio(r);
        let deploy = ratio > alpha;
        let mut sides = Vec::new();
        let side_names = frame.sides();
        if self.settings.per_side && side_names.len() > 1 {
            for s in side_names {
                let c = count(frame, &idx, Some(s));
                let sr = c.ratio(r);
                sides.push(SideDecision {
                    side: s.to_string(),
                    deploy: sr > alpha,
                    score: sr.clamp(0.0, 1.0),
                });
            }
        }
        let name = match r {
            Ratio::Paper => "deploy/(no_deploy+coral)",
            Ratio::Research => "deploy/all",
        };
        let reason = format!(
            "{} of {} patches deploy; {name} = {:.3} {} alpha {:.3}",
            all.deploy,
            all.total,
            ratio,
            if deploy { ">" } else { "<=" },
            alpha
        );
        Ok(Decision {
            deploy,
            score: ratio.clamp(0.0, 1.0),
            sides,
            coverage: Some(all.coral as f32 / all.total.max(1) as f32),
            reason,
        })
    }
}

rgs_policy_sdk::register_policy!(PatchThreshold);

#[cfg(test)]
mod tests {
    use super::*;
    use rgs_policy_sdk::Camera;

    const ND: [f32; 3] = [0.8, 0.1, 0.1];
    const CO: [f32; 3] = [0.1, 0.8, 0.1];
    const DE: [f32; 3] = [0.1, 0.1, 0.8];

    /// A 4x7 grid with `d` deploy, `c` coral and the rest no_deploy patches.
    fn grid(side: &str, d: usize, c: usize) -> Camera {
        let mut probs = Vec::new();
        for i in 0..28 {
            let p = if i < d {
                DE
            } else if i < d + c {
                CO
            } else {
                ND
            };
            probs.extend_from_slice(&p);
        }
        Camera {
            id: format!("{side}-0"),
            side: side.to_string(),
            rows: 4,
            cols: 7,
            probs,
        }
    }

    fn frame(alpha: f32, cams: Vec<Camera>) -> FrameAnalysis {
        FrameAnalysis {
            frame_index: 0,
            timestamp_ns: None,
            level: Level::Patch,
            classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
            alpha: Some(alpha),
            cameras: cams,
        }
    }

    #[test]
    fn paper_ratio_at_alpha_boundary() {
        let mut p = PatchThreshold::init("", vec![]).unwrap();
        // 8 deploy / 20 others = 0.4: not > 0.4 -> hold.
        let d = p.decide(&frame(0.4, vec![grid("port", 8, 5)])).unwrap();
        assert!(!d.deploy, "{}", d.reason);
        assert!((d.score - 0.4).abs() < 1e-6);
        assert!((d.coverage.unwrap() - 5.0 / 28.0).abs() < 1e-6);
        // 9 / 19 = 0.47 -> deploy.
        let d = p.decide(&frame(0.4, vec![grid("port", 9, 5)])).unwrap();
        assert!(d.deploy, "{}", d.reason);
    }

    #[test]
    fn research_ratio_counts_all_patches() {
        let mut p = PatchThreshold::init(r#"{"ratio": "research"}"#, vec![]).unwrap();
        // 9 / 28 = 0.32 -> hold at 0.4 (the paper ratio would deploy).
        let d = p.decide(&frame(0.4, vec![grid("port", 9, 5)])).unwrap();
        assert!(!d.deploy);
        assert!((d.score - 9.0 / 28.0).abs() < 1e-6);
    }

    #[test]
    fn all_deploy_is_infinite_paper_ratio() {
        let mut p = PatchThreshold::init("", vec![]).unwrap();
        let d = p.decide(&frame(0.99, vec![grid("port", 28, 0)])).unwrap();
        assert!(d.deploy);
        assert_eq!(d.score, 1.0);
    }

    #[test]
    fn classes_by_name_in_any_order() {
        let mut p = PatchThreshold::init("", vec![]).unwrap();
        let mut f = frame(0.4, vec![grid("port", 9, 5)]);
        // Reorder to coral, deploy, no_deploy and permute every patch vector alike.
        f.classes = vec!["coral".into(), "deploy".into(), "no_deploy".into()];
        for ch in f.cameras[0].probs.chunks_exact_mut(3) {
            let (nd, co, de) = (ch[0], ch[1], ch[2]);
            ch.copy_from_slice(&[co, de, nd]);
        }
        assert!(p.decide(&f).unwrap().deploy);
    }

    #[test]
    fn per_side_decisions() {
        let mut p = PatchThreshold::init("", vec![]).unwrap();
        let d = p
            .decide(&frame(
                0.4,
                vec![grid("port", 14, 0), grid("starboard", 2, 2)],
            ))
            .unwrap();
        assert_eq!(d.sides.len(), 2);
        assert!(d.sides[0].deploy && d.sides[0].side == "port");
        assert!(!d.sides[1].deploy && d.sides[1].side == "starboard");
        // Pooled: 16 / 40 = 0.4 -> hold.
        assert!(!d.deploy, "{}", d.reason);
    }

    #[test]
    fn errors_name_the_problem() {
        let e = PatchThreshold::init(r#"{"ratio": "median"}"#, vec![])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("invalid settings: ") && e.contains("median"),
            "{e}"
        );
        let mut p = PatchThreshold::init("", vec![]).unwrap();
        let mut f = frame(0.4, vec![grid("port", 9, 5)]);
        f.alpha = None;
        assert!(matches!(
            p.decide(&f),
            Err(PatchThresholdError::Frame(FrameError::NoAlpha))
        ));
    }
}
