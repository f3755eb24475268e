//! Built-in policy `image-level`: the image classifier's verdict decides, the
//! way an ecologist would: deploy iff the predicted class (argmax) is the
//! deploy class, found by NAME in the analysis' class list (never by index).
//!
//! With cameras on several sides, each side gets its own decision (argmax of
//! the mean probability vector of that side's cameras) and the vessel-wide
//! decision is the argmax of the mean over all cameras.

use rgs_policy_sdk::{
    Asset, Decision, FrameAnalysis, FrameError, Level, Metadata, Policy, SideDecision, argmax,
};
use serde::Deserialize;

/// Settings (JSON object); every key is optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Name of the class that means "deploy here".
    pub deploy_class: String,
    /// Name of the class counted as coral cover (coverage is omitted when absent).
    pub coral_class: String,
    /// Decide per side when the analysis has cameras on several sides.
    pub per_side: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            deploy_class: "deploy".to_string(),
            coral_class: "coral".to_string(),
            per_side: true,
        }
    }
}

const SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "image-level settings",
  "type": "object",
  "additionalProperties": false,
  "properties": {
    "deploy_class": {"type": "string", "minLength": 1, "default": "deploy"},
    "coral_class": {"type": "string", "minLength": 1, "default": "coral"},
    "per_side": {"type": "boolean", "default": true}
  }
}"#;

/// The image-level policy.
#[derive(Debug, Clone)]
pub struct ImageLevel {
    settings: Settings,
}

/// Why the image-level policy cannot start or decide.
#[derive(Debug, thiserror::Error)]
pub enum ImageLevelError {
    /// The settings text is not a [`Settings`] object.
    #[error("invalid settings: {0}")]
    Settings(serde_json::Error),
    /// The frame analysis is malformed or lacks a class the settings name.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A mean probability vector without values.
    #[error("empty probability vector")]
    EmptyProbabilities,
}

/// Parses a settings text: empty means all defaults.
pub fn parse_settings<T: for<'de> Deserialize<'de> + Default>(
    text: &str,
) -> Result<T, ImageLevelError> {
    if text.trim().is_empty() {
        return Ok(T::default());
    }
    serde_json::from_str(text).map_err(ImageLevelError::Settings)
}

fn mean_vector(frame: &FrameAnalysis, side: Option<&str>) -> Vec<f32> {
    let n = frame.classes.len();
    let mut sum = vec![0.0f64; n];
    let mut count = 0usize;
    for cam in frame
        .cameras
        .iter()
        .filter(|c| side.is_none_or(|s| c.side == s))
    {
        for p in cam.patches(n) {
            for (acc, &x) in sum.iter_mut().zip(p) {
                *acc += f64::from(x);
            }
            count += 1;
        }
    }
    sum.iter()
        .map(|s| (s / count.max(1) as f64) as f32)
        .collect()
}

impl Policy for ImageLevel {
    type Error = ImageLevelError;

    fn metadata() -> Metadata {
        Metadata {
            name: "image-level".to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            levels: vec![Level::Image],
            settings_schema: SCHEMA.to_string(),
            needs_alpha: false,
        }
    }

    fn init(settings: &str, _assets: Vec<Asset>) -> Result<Self, ImageLevelError> {
        let settings: Settings = parse_settings(settings)?;
        Ok(ImageLevel { settings })
    }

    fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, ImageLevelError> {
        frame.check()?;
        let k_deploy = frame.class_index(&self.settings.deploy_class)?;
        let k_coral = frame.class_index(&self.settings.coral_class).ok();
        let verdict = |v: &[f32]| -> Result<(bool, f32, usize), ImageLevelError> {
            let top = argmax(v).ok_or(ImageLevelError::EmptyProbabilities)?;
            Ok((top == k_deploy, v[k_deploy].clamp(0.0, 1.0), top))
        };
        let all = mean_vector(frame, None);
        let (deploy, score, top) = verdict(&all)?;
        let mut sides = Vec::new();
        let side_names = frame.sides();
        if self.settings.per_side && side_names.len() > 1 {
            for s in side_names {
                let (d, sc, _) = verdict(&mean_vector(frame, Some(s)))?;
                sides.push(SideDecision {
                    side: s.to_string(),
                    deploy: d,
                    score: sc,
                });
            }
        }
        let coverage = k_coral.map(|kc| {
            let n = frame.classes.len();
            let (mut coral, mut total) = (0usize, 0usize);
            for cam in &frame.cameras {
                for p in cam.patches(n) {
                    total += 1;
                    if argmax(p) == Some(kc) {
                        coral += 1;
                    }
                }
            }
            coral as f32 / total.max(1) as f32
        });
        let reason = format!(
            "image class `{}` (p={:.2}){}",
            frame.classes[top],
            all[top],
            if deploy { ": deploy" } else { ": hold" }
        );
        Ok(Decision {
            deploy,
            score,
            sides,
            coverage,
            reason,
        })
    }
}

rgs_policy_sdk::register_policy!(ImageLevel);

#[cfg(test)]
mod tests {
    use super::*;
    use rgs_policy_sdk::Camera;

    fn frame(classes: &[&str], cams: &[(&str, [f32; 3])]) -> FrameAnalysis {
        FrameAnalysis {
            frame_index: 3,
            timestamp_ns: Some(1),
            level: Level::Image,
            classes: classes.iter().map(|s| s.to_string()).collect(),
            alpha: None,
            cameras: cams
                .iter()
                .enumerate()
                .map(|(i, (side, p))| Camera {
                    id: format!("cam{i}"),
                    side: side.to_string(),
                    rows: 1,
                    cols: 1,
                    probs: p.to_vec(),
                })
                .collect(),
        }
    }

    #[test]
    fn deploy_found_by_name_not_index() {
        let mut p = ImageLevel::init("", vec![]).unwrap();
        // Research order 0=coral, 1=deploy, 2=no_deploy: index 1 is deploy here.
        let f = frame(
            &["coral", "deploy", "no_deploy"],
            &[("port", [0.1, 0.7, 0.2])],
        );
        let d = p.decide(&f).unwrap();
        assert!(d.deploy);
        assert!((d.score - 0.7).abs() < 1e-6);
        assert_eq!(d.coverage, Some(0.0));
        // Same numbers, paper order: argmax is coral -> hold.
        let f = frame(
            &["no_deploy", "coral", "deploy"],
            &[("port", [0.1, 0.7, 0.2])],
        );
        let d = p.decide(&f).unwrap();
        assert!(!d.deploy);
        assert_eq!(d.coverage, Some(1.0));
        assert!(d.reason.contains("`coral`"), "{}", d.reason);
    }

    #[test]
    fn per_side_decisions() {
        let mut p = ImageLevel::init("{}", vec![]).unwrap();
        let f = frame(
            &["no_deploy", "coral", "deploy"],
            &[("port", [0.1, 0.1, 0.8]), ("starboard", [0.8, 0.1, 0.1])],
        );
        let d = p.decide(&f).unwrap();
        assert_eq!(d.sides.len(), 2);
        assert!(d.sides[0].deploy && d.sides[0].side == "port");
        assert!(!d.sides[1].deploy && d.sides[1].side == "starboard");
        let mut p = ImageLevel::init(r#"{"per_side": false}"#, vec![]).unwrap();
        assert!(p.decide(&f).unwrap().sides.is_empty());
    }

    #[test]
    fn bad_settings_and_missing_class_are_errors() {
        let e = ImageLevel::init(r#"{"threshold": 1}"#, vec![])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("invalid settings: ") && e.contains("threshold"),
            "{e}"
        );
        let mut p = ImageLevel::init("", vec![]).unwrap();
        let f = frame(&["a", "b", "c"], &[("port", [0.1, 0.1, 0.8])]);
        let e = p.decide(&f).unwrap_err().to_string();
        assert!(e.contains("`deploy`"), "{e}");
    }
}
