//! Diagnostics: what is wrong with a profile, and where.
//!
//! Every problem found in a profile, whatever pass finds it, becomes one [`Diagnostic`]
//! naming the file, the line and column, the key path (`decision.alpha`) and a message.
//! Output formats (human, JSON, GitHub annotations, SARIF) are rendered from these.

use serde::Serialize;
use std::fmt;

/// How bad a finding is. Errors make a profile invalid; warnings do not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The profile must not be used.
    Error,
    /// Worth a look; the profile is still valid.
    Warning,
}

impl fmt::Display for Severity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
        })
    }
}

/// Which pass found a problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Pass {
    /// Reading the file and parsing YAML (syntax, budgets, duplicate keys).
    Read,
    /// The profile's shape: types, enums, ranges, required and unknown keys.
    Schema,
    /// Meaning: references, hashes, consistency between sections.
    Semantic,
    /// Checks against the real model file.
    Model,
    /// Checks against the real policy plugin.
    Plugin,
}

/// A 1-based line and column in the profile file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Position {
    /// 1-based line.
    pub line: u64,
    /// 1-based column (in characters).
    pub column: u64,
}

/// One finding.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// A stable, short identifier of the kind of problem (e.g. `unknown-key`).
    pub code: &'static str,
    /// The pass that found it.
    pub pass: Pass,
    /// The key path inside the profile (`decision.alpha`, `cameras[1].id`); empty for the
    /// whole document.
    pub path: String,
    /// Where in the file, when known.
    pub position: Option<Position>,
    /// What is wrong, in one sentence an operator understands.
    pub message: String,
}

impl Diagnostic {
    /// An error.
    pub fn error(
        pass: Pass,
        code: &'static str,
        path: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Diagnostic {
            severity: Severity::Error,
            code,
            pass,
            path: path.into(),
            position: None,
            message: message.into(),
        }
    }

    /// A warning.
    pub fn warning(
        pass: Pass,
        code: &'static str,
        path: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Diagnostic {
            severity: Severity::Warning,
            ..Diagnostic::error(pass, code, path, message)
        }
    }

    /// The same finding at a known position.
    pub fn at(mut self, position: Option<Position>) -> Self {
        self.position = position;
        self
    }

    /// True for errors.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}
