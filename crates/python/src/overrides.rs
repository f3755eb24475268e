//! A plan with its decision policy's `alpha` or `settings` overridden (`rgs.replay(...,
//! alpha=...)`, `plan.with_decision(...)`), without writing a profile file: the profile the
//! plan was loaded from, with `decision.alpha` / `decision.settings` replaced, goes through
//! the same door as a profile file ([`rgs_profile::load_source`] for the shape,
//! [`rgs_profile::check_profile_with`] and [`rgs_engine::plan::plan`] for the semantic pass
//! and the pins, [`Policies::load`] for the plugin's own checks of its level, α and
//! settings). A value the profile could not hold is refused with the diagnostic a profile
//! file holding it gets: the same code, key path and message, at the line and column of the
//! key in the profile the plan was loaded from (of `decision` when the profile did not
//! write the key).
//!
//! The overridden profile is the loaded one's document written as JSON (JSON is YAML: every
//! key on its own line, every string quoted), so that nothing of it is re-interpreted.

use rgs_engine::decide::{Policies, PolicyLoadError};
use rgs_engine::file_report::FileReport;
use rgs_engine::plan::{PlanError, RunPlan};
use rgs_profile::yaml::Document;
use rgs_profile::{Position, SemanticOptions, SourceText};
use serde_json::{Map, Value};

/// What to override of the actuating policy (`decision.*`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DecisionOverride {
    /// `decision.alpha`, as the profile would write it (any JSON value: a profile's
    /// `alpha: high` and an override `"high"` are refused alike).
    pub alpha: Option<Value>,
    /// Keys of `decision.settings` to set; a key set to `null` is removed (the plugin's
    /// default applies). Anything but a mapping replaces `decision.settings` whole, and is
    /// refused as a profile's would be.
    pub settings: Option<Value>,
}

impl DecisionOverride {
    /// True when it overrides nothing.
    pub fn is_empty(&self) -> bool {
        self.alpha.is_none() && self.settings.is_none()
    }

    /// `self`, then `later` on top of it: a later α wins, later settings keys win.
    pub fn then(&self, later: &DecisionOverride) -> DecisionOverride {
        let settings = match (&self.settings, &later.settings) {
            (Some(Value::Object(a)), Some(Value::Object(b))) => {
                let mut m = a.clone();
                m.extend(b.iter().map(|(k, v)| (k.clone(), v.clone())));
                Some(Value::Object(m))
            }
            (a, b) => b.clone().or_else(|| a.clone()),
        };
        DecisionOverride {
            alpha: later.alpha.clone().or_else(|| self.alpha.clone()),
            settings,
        }
    }

    /// As written in messages: `alpha=0.3, settings={"ratio":"paper"}`.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(a) = &self.alpha {
            parts.push(format!("alpha={a}"));
        }
        if let Some(s) = &self.settings {
            parts.push(format!("settings={s}"));
        }
        parts.join(", ")
    }

    /// As recorded in a replay's result: `{"alpha": ..., "settings": ...}` (what was given).
    pub fn json(&self) -> Value {
        serde_json::json!({ "alpha": self.alpha, "settings": self.settings })
    }
}

/// Why an override does not give a plan.
#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    /// The overridden profile is refused: the findings, positioned in the original profile.
    #[error("{} is not a valid profile with the override ({} error(s))", .0.name, .0.errors())]
    Rejected(Box<FileReport>),
    /// The policy host could not start.
    #[error(transparent)]
    Host(PolicyLoadError),
    /// The plan keeps no profile text to override (a profile always has one).
    #[error("the plan of {0} keeps no profile text to override")]
    NoText(String),
    /// The profile's document is not a mapping with a `decision` mapping.
    #[error("{0}: the profile has no `decision` mapping to override")]
    NoDecision(String),
    /// A file the profile names could not be read.
    #[error(transparent)]
    Read(#[from] rgs_profile::ReadError),
    /// The document could not be written as JSON.
    #[error("the overridden profile could not be written: {0}")]
    Write(#[from] serde_json::Error),
}

/// The profile of `plan` with `o` applied, loaded, checked and planned, and its policies
/// loaded and admitted (returned with it, ready to decide).
pub fn apply(plan: &RunPlan, o: &DecisionOverride) -> Result<(RunPlan, Policies), OverrideError> {
    let original = plan
        .report
        .text
        .clone()
        .ok_or_else(|| OverrideError::NoText(plan.source.clone()))?;
    let mut value = plan.document.value.clone();
    let decision = value
        .get_mut("decision")
        .and_then(Value::as_object_mut)
        .ok_or_else(|| OverrideError::NoDecision(plan.source.clone()))?;
    if let Some(alpha) = &o.alpha {
        decision.insert("alpha".to_string(), alpha.clone());
    }
    if let Some(settings) = &o.settings {
        let merged = match settings {
            Value::Object(keys) => {
                let mut m = match decision.get("settings") {
                    Some(Value::Object(m)) => m.clone(),
                    _ => Map::new(),
                };
                for (k, v) in keys {
                    if v.is_null() {
                        m.remove(k);
                    } else {
                        m.insert(k.clone(), v.clone());
                    }
                }
                Value::Object(m)
            }
            other => other.clone(),
        };
        decision.insert("settings".to_string(), merged);
    }
    let text = serde_json::to_string_pretty(&value)?;
    // Where each key path was written in the JSON text, to find the original's positions.
    let written = rgs_profile::yaml::parse(&text).ok();
    let relocate = |report: FileReport| -> OverrideError {
        OverrideError::Rejected(Box::new(relocated(
            report,
            written.as_ref(),
            &plan.document,
            &original,
        )))
    };
    let src = SourceText {
        name: plan.source.clone(),
        base_dir: plan.base.clone(),
        text: Ok(text),
    };
    let loaded = rgs_profile::load_source(src).map_err(|u| relocate(FileReport::unloadable(*u)))?;
    // The options of `rgs_engine::plan::prepare` (what `rgs.load` ran): sources unchecked.
    let checked = rgs_profile::check_profile_with(loaded, SemanticOptions::default());
    let new = match rgs_engine::plan::plan(checked, plan.profile_path.clone()) {
        Ok(p) => p,
        Err(PlanError::Rejected(report)) => return Err(relocate(*report)),
        Err(PlanError::Read(e)) => return Err(OverrideError::Read(e)),
    };
    let policies = match Policies::load(&new) {
        Ok(p) => p,
        Err(PolicyLoadError::Refused(report)) => return Err(relocate(*report)),
        Err(e) => return Err(OverrideError::Host(e)),
    };
    Ok((new, policies))
}

/// `report` (of the JSON text) with each finding placed where its key is in the original
/// profile, and the original's text for snippets.
fn relocated(
    mut report: FileReport,
    written: Option<&Document>,
    original: &Document,
    text: &str,
) -> FileReport {
    for d in &mut report.diagnostics {
        let at_value = match (written, d.position) {
            (Some(w), Some(p)) => w.value_positions.get(&d.path) == Some(&p),
            _ => false,
        };
        d.position = if at_value {
            original.value_position_of(&d.path)
        } else {
            original.position_of(&d.path)
        }
        .or(Some(Position { line: 1, column: 1 }).filter(|_| d.position.is_some()));
    }
    report.text = Some(text.to_string());
    report
}

/// The override of Python values: each is taken as the profile would hold it (through
/// `json.dumps`, so a string stays a string and a bool a bool; a numpy scalar is its
/// Python value). A value JSON cannot hold (NaN, an object) raises `ValueError` /
/// `TypeError`.
pub fn from_py(
    py: pyo3::Python<'_>,
    alpha: Option<&pyo3::Bound<'_, pyo3::PyAny>>,
    settings: Option<&pyo3::Bound<'_, pyo3::PyAny>>,
) -> pyo3::PyResult<DecisionOverride> {
    use pyo3::prelude::*;
    let json = py.import("json")?;
    let value = |v: &Bound<'_, PyAny>| -> PyResult<Value> {
        // a numpy scalar or 0-d array: its Python value
        let zero_dim = v.hasattr("ndim")? && v.getattr("ndim")?.extract::<usize>().ok() == Some(0);
        let v = if zero_dim {
            v.call_method0("item")?
        } else {
            v.clone()
        };
        let kw = pyo3::types::PyDict::new(py);
        kw.set_item("allow_nan", false)?;
        let text: String = json.call_method("dumps", (v,), Some(&kw))?.extract()?;
        serde_json::from_str(&text)
            .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
    };
    Ok(DecisionOverride {
        alpha: alpha.filter(|a| !a.is_none()).map(value).transpose()?,
        settings: settings.filter(|s| !s.is_none()).map(value).transpose()?,
    })
}
