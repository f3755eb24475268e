//! Checks on what a plugin returns, and on a profile's use of a plugin.

use crate::error::{FailureCause, MetadataError};
use crate::settings::check_schema;
use crate::text::{bounded, has_control};
use crate::{Decision, FrameAnalysis, PluginMetadata};

/// Longest reason accepted (an operator reads it on the boat).
pub const MAX_REASON_BYTES: usize = 512;

fn check_score(what: &str, s: f32) -> Result<(), FailureCause> {
    if s.is_nan() {
        return Err(FailureCause::Malformed(format!("{what} is NaN")));
    }
    if !(0.0..=1.0).contains(&s) {
        return Err(FailureCause::Malformed(format!(
            "{what} {s} is outside [0, 1]"
        )));
    }
    Ok(())
}

/// Checks a decision against the analysis it answers.
pub(crate) fn check_decision(d: &Decision, analysis: &FrameAnalysis) -> Result<(), FailureCause> {
    check_score("score", d.score)?;
    if let Some(c) = d.coverage {
        check_score("coverage", c)?;
    }
    if d.reason.len() > MAX_REASON_BYTES {
        return Err(FailureCause::Malformed(format!(
            "reason is {} bytes long (at most {MAX_REASON_BYTES})",
            d.reason.len()
        )));
    }
    for (i, s) in d.sides.iter().enumerate() {
        if !analysis.cameras.iter().any(|c| c.side == s.side) {
            let known: Vec<&str> = analysis.cameras.iter().map(|c| c.side.as_str()).collect();
            return Err(FailureCause::Malformed(format!(
                "side decision for `{}`, a side with no camera in this frame (sides: [{}])",
                truncate(&s.side, 64),
                known.join(", ")
            )));
        }
        if d.sides[..i].iter().any(|o| o.side == s.side) {
            return Err(FailureCause::Malformed(format!(
                "two side decisions for `{}`",
                s.side
            )));
        }
        check_score(&format!("score of side `{}`", s.side), s.score)?;
    }
    Ok(())
}

fn truncate(s: &str, n: usize) -> &str {
    let mut cut = s.len().min(n);
    while !s.is_char_boundary(cut) {
        cut -= 1;
    }
    &s[..cut]
}

/// Longest plugin name or version accepted (both are logged with every failure).
pub const MAX_NAME_BYTES: usize = 64;

/// Checks the metadata a plugin gives about itself. Its name and version are printed in
/// log lines, so they must be short and free of control characters.
pub(crate) fn check_metadata(m: &PluginMetadata) -> Result<(), MetadataError> {
    for (what, v) in [("name", &m.name), ("version", &m.version)] {
        if v.trim().is_empty() || v.len() > MAX_NAME_BYTES || has_control(v) {
            return Err(MetadataError::Name {
                what,
                value: bounded(v, MAX_NAME_BYTES + 2 * MAX_NAME_BYTES),
                max: MAX_NAME_BYTES,
            });
        }
    }
    if m.levels.is_empty() {
        return Err(MetadataError::NoLevel);
    }
    Ok(check_schema(&m.settings_schema)?)
}

/// A profile asks something of a plugin that it does not offer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileCheckError {
    #[error("policy `{plugin}` does not support the {level} level (it supports: {supported})")]
    Level {
        plugin: String,
        level: &'static str,
        supported: String,
    },
    #[error("policy `{plugin}` needs alpha, and the profile sets none")]
    AlphaMissing { plugin: String },
    #[error("policy `{plugin}`: alpha {alpha} is outside [0, 1]")]
    AlphaRange { plugin: String, alpha: f32 },
}
