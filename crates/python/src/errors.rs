//! Python exceptions: `rgs.RgsError` (the base, with the Rust error chain in its message),
//! `rgs.ProfileError` (a profile the validator refuses, with its diagnostics as objects) and
//! `rgs.FrameError` (a frame that could not be analysed).

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use rgs_engine::file_report::FileReport;

create_exception!(rgs, RgsError, PyException, "An error of the RGS runtime.");
create_exception!(
    rgs,
    ProfileError,
    RgsError,
    "A profile that does not load or that the validator refuses: `diagnostics` holds what `rgs validate` reports."
);
create_exception!(
    rgs,
    FrameError,
    RgsError,
    "A frame that could not be read, decoded or analysed."
);

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("RgsError", py.get_type::<RgsError>())?;
    m.add("ProfileError", py.get_type::<ProfileError>())?;
    m.add("FrameError", py.get_type::<FrameError>())?;
    Ok(())
}

/// The message of an error and its sources, as `rgs` prints them (`a: b: c`), each cause
/// once.
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        let t = s.to_string();
        if !out.contains(&t) {
            out.push_str(": ");
            out.push_str(&t);
        }
        src = s.source();
    }
    out
}

/// An [`RgsError`] carrying an error's chain.
pub fn rgs_err(e: &(dyn std::error::Error + 'static)) -> PyErr {
    RgsError::new_err(chain(e))
}

/// One finding of the validator.
#[pyclass(frozen, get_all, module = "rgs")]
#[derive(Debug, Clone)]
pub struct Diagnostic {
    /// `error` or `warning`.
    pub severity: String,
    /// Stable identifier of the kind of problem (`unknown-key`, `sha256-mismatch`, ...).
    pub code: String,
    /// The profile as named (its path, or `<stdin>`).
    pub file: String,
    /// 1-based line, when known.
    pub line: Option<u64>,
    /// 1-based column, when known.
    pub column: Option<u64>,
    /// Key path in the profile (`decision.alpha`), empty for the whole document.
    pub path: String,
    /// What is wrong.
    pub message: String,
}

#[pymethods]
impl Diagnostic {
    fn __str__(&self) -> String {
        let at = match (self.line, self.column) {
            (Some(l), Some(c)) => format!("{}:{l}:{c}", self.file),
            _ => self.file.clone(),
        };
        let key = if self.path.is_empty() {
            String::new()
        } else {
            format!(" at `{}`", self.path)
        };
        format!(
            "{at}: {}[{}]{key}: {}",
            self.severity, self.code, self.message
        )
    }

    fn __repr__(&self) -> String {
        format!("<rgs.Diagnostic {}>", self.__str__())
    }
}

/// A [`ProfileError`] for a refused profile: the message names the profile and its first
/// error; `diagnostics` holds every finding, `report` the validator's human report.
pub fn profile_error(py: Python<'_>, report: &FileReport) -> PyErr {
    refused_profile(py, report, &report.name)
}

/// The error of an override (`with_decision`, `rgs.replay(alpha=..., settings=...)`): a
/// refusal is a [`ProfileError`] whose diagnostics are those a profile holding the values
/// gets, its message naming the override.
pub fn override_error(
    py: Python<'_>,
    e: &crate::overrides::OverrideError,
    o: &crate::overrides::DecisionOverride,
) -> PyErr {
    match e {
        crate::overrides::OverrideError::Rejected(report) => refused_profile(
            py,
            report,
            &format!("{} with the override {}", report.name, o.describe()),
        ),
        other => rgs_err(other),
    }
}

fn refused_profile(py: Python<'_>, report: &FileReport, what: &str) -> PyErr {
    let diags: Vec<Diagnostic> = report
        .diagnostics
        .iter()
        .map(|d| Diagnostic {
            severity: d.severity.to_string(),
            code: d.code.to_string(),
            file: report.name.clone(),
            line: d.position.map(|p| p.line),
            column: d.position.map(|p| p.column),
            path: d.path.clone(),
            message: d.message.clone(),
        })
        .collect();
    let first = diags
        .iter()
        .find(|d| d.severity == "error")
        .or(diags.first())
        .map(Diagnostic::__str__)
        .unwrap_or_default();
    let msg = format!(
        "{what} is not a valid profile ({} error(s)); first: {first}",
        report.errors()
    );
    let err = ProfileError::new_err(msg);
    let text = rgs_engine::report::render(
        rgs_engine::report::Format::Human,
        std::slice::from_ref(report),
        false,
    );
    let value = err.value(py);
    let set = value
        .setattr("diagnostics", diags)
        .and_then(|_| value.setattr("report", text));
    match set {
        Ok(()) => err,
        Err(e) => e,
    }
}

/// A [`ProfileError`] for a profile that could not be read at all (no diagnostics).
pub fn unreadable_profile(py: Python<'_>, message: &str) -> PyErr {
    let err = ProfileError::new_err(message.to_string());
    let value = err.value(py);
    let set = value
        .setattr("diagnostics", Vec::<Diagnostic>::new())
        .and_then(|_| value.setattr("report", message));
    match set {
        Ok(()) => err,
        Err(e) => e,
    }
}
