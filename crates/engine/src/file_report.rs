//! The findings for one profile ([`FileReport`]): what `rgs validate` prints and what a
//! command that runs a profile refuses it with.

use rgs_profile::{Checked, Diagnostic};

/// The findings for one profile.
#[derive(Debug, Clone)]
pub struct FileReport {
    /// The name shown (path as given, or `<stdin>`).
    pub name: String,
    /// The profile's `name`, when it parsed.
    pub profile_name: Option<String>,
    /// The text, for snippets (absent when it could not be taken as text).
    pub text: Option<String>,
    /// Every finding, errors first, then by position.
    pub diagnostics: Vec<Diagnostic>,
    /// What the model and plugin checks saw (provider in use, plugin versions), for people.
    pub notes: Vec<String>,
}

impl FileReport {
    /// The report of a profile whose text or shape is wrong.
    pub fn unloadable(u: rgs_profile::Unloadable) -> FileReport {
        FileReport {
            name: u.name,
            profile_name: None,
            text: u.text,
            diagnostics: vec![u.diagnostic],
            notes: Vec::new(),
        }
    }

    /// The report of the semantic pass (and the pins) of a loaded profile.
    pub fn checked(c: &Checked) -> FileReport {
        let mut r = FileReport {
            name: c.loaded.name.clone(),
            profile_name: Some(c.loaded.profile.name.to_string()),
            text: Some(c.loaded.text.clone()),
            diagnostics: c.diagnostics.clone(),
            notes: Vec::new(),
        };
        r.sort();
        r
    }

    /// Errors first, then by position.
    pub(crate) fn sort(&mut self) {
        self.diagnostics.sort_by_key(|d| {
            (
                d.severity,
                d.position.map(|p| (p.line, p.column)).unwrap_or((0, 0)),
            )
        });
    }

    /// True when no finding is an error.
    pub fn is_valid(&self) -> bool {
        !self.diagnostics.iter().any(Diagnostic::is_error)
    }
    /// Number of errors.
    pub fn errors(&self) -> usize {
        self.diagnostics.iter().filter(|d| d.is_error()).count()
    }
    /// Number of warnings.
    pub fn warnings(&self) -> usize {
        self.diagnostics.len() - self.errors()
    }
}
