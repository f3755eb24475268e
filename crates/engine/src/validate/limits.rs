//! Pass 3 (plugins), the cost of a policy: when its component has a cases file beside it
//! (`<stem>.cases.yaml`, else `cases.yaml`, the file `rgs plugin new` writes), the cases
//! run under roomy limits ([`rgs_policy_host::cases::roomy`]), and their peak memory and
//! slowest call are compared with the profile's `decision.limits`. Going over is a warning,
//! not an error: the profile is valid, but under it those frames would get the fail-safe
//! decision (a Python plugin, whose CPython needs ~128 MiB, at `memory_mib: 16`).

use crate::plan::PolicySpec;
use rgs_policy_host::cases::{self, CasesError, CasesFile};
use rgs_policy_host::{PluginConfig, PolicyHost};
use rgs_profile::yaml::Document;
use rgs_profile::{Diagnostic, Pass};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What a plugin's own cases cost under roomy limits.
#[derive(Debug, Clone)]
pub(crate) struct Measured {
    /// The plugin's name (its metadata's).
    plugin: String,
    /// The case that asked for the most memory, and how many bytes (one linear memory).
    peak: (String, usize),
    /// The slowest case, and its call's time.
    slowest: (String, Duration),
}

/// Measurements of this `rgs validate` run, by component, cases file and its bytes.
pub(crate) type Measurements = HashMap<String, Measured>;

/// The cases file of the component at `wasm`: `<stem>.cases.yaml` beside it, else
/// `cases.yaml` beside it.
pub(crate) fn cases_beside(wasm: &Path) -> Option<PathBuf> {
    let dir = wasm.parent()?;
    let stem = wasm.file_stem()?.to_string_lossy();
    [
        dir.join(format!("{stem}.cases.yaml")),
        dir.join("cases.yaml"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

/// Why a policy's cases could not be measured.
#[derive(Debug, thiserror::Error)]
enum MeasureError {
    /// The cases file could not be read, or a case not run.
    #[error(transparent)]
    Cases(#[from] CasesError),
    /// The file holds no case.
    #[error("cases file {0}: no case")]
    Empty(PathBuf),
}

fn measure(host: &PolicyHost, spec: &PolicySpec, file: &Path) -> Result<Measured, MeasureError> {
    let cases = CasesFile::load(file)?;
    let wasm = &spec.config.wasm_path;
    let base = cases::roomy(PluginConfig::new(wasm, String::new()));
    let report = cases::run(host, wasm, &cases, &base)?;
    match (report.peak_memory(), report.slowest()) {
        (Some((m_case, m)), Some((t_case, t))) => Ok(Measured {
            plugin: report.plugin.clone(),
            peak: (m_case.to_string(), m),
            slowest: (t_case.to_string(), t),
        }),
        _ => Err(MeasureError::Empty(file.to_path_buf())),
    }
}

/// The warnings of a policy whose own cases need more than the profile's limits give
/// (none without a cases file beside its component). `loaded`: whether it loaded under
/// the profile's limits; when it did not, its error is reported already and a cases file
/// that cannot run says nothing more.
pub(crate) fn diagnostics(
    doc: &Document,
    host: &PolicyHost,
    spec: &PolicySpec,
    loaded: bool,
    measured: &mut Measurements,
) -> Vec<Diagnostic> {
    let Some(file) = cases_beside(&spec.config.wasm_path) else {
        return Vec::new();
    };
    let key = {
        let bytes = std::fs::read(&file).unwrap_or_default();
        let sha = spec.config.sha256.to_ascii_lowercase();
        let parts = [sha.as_bytes(), file.as_os_str().as_encoded_bytes(), &bytes];
        super::sha256_hex(&parts)
    };
    let m = match measured.get(&key) {
        Some(m) => m.clone(),
        None => {
            tracing::debug!(plugin = %spec.config.wasm_path.display(), cases = %file.display(), "validate: measuring the plugin in its own cases");
            match measure(host, spec, &file) {
                Ok(m) => {
                    measured.insert(key, m.clone());
                    m
                }
                // cases of another plugin that shares the folder: not this one's
                Err(MeasureError::Cases(CasesError::OtherPlugin { .. })) => return Vec::new(),
                Err(_) if !loaded => return Vec::new(),
                Err(e) => {
                    let at = format!("{}.policy", spec.key);
                    return vec![
                        Diagnostic::warning(
                            Pass::Plugin,
                            "plugin-cases",
                            &at,
                            format!(
                                "policy {}: its cases ({}) were not measured against the profile's limits: {e}",
                                spec.name,
                                file.display()
                            ),
                        )
                        .at(doc.position_of(&at)),
                    ];
                }
            }
        }
    };
    let mut out = Vec::new();
    let at = |key: &str| {
        doc.position_of(key)
            .or_else(|| doc.position_of(&format!("{}.policy", spec.key)))
    };
    let cfg = &spec.config;
    let who = format!("policy {} ({})", spec.name, m.plugin);
    let consequence = "under this profile such a frame gets the fail-safe decision";
    if m.peak.1 > cfg.memory_limit_bytes {
        let key = "decision.limits.memory_mib";
        out.push(
            Diagnostic::warning(
                Pass::Plugin,
                "plugin-memory",
                key,
                format!(
                    "{who}: its own cases ({}) need {} of memory (case `{}`), more than `memory_mib: {}`: {consequence}",
                    file.display(),
                    cases::mib(m.peak.1),
                    m.peak.0,
                    cfg.memory_limit_bytes >> 20
                ),
            )
            .at(at(key)),
        );
    }
    if m.slowest.1 > cfg.time_per_call {
        let key = "decision.limits.time_per_call_ms";
        out.push(
            Diagnostic::warning(
                Pass::Plugin,
                "plugin-time",
                key,
                format!(
                    "{who}: its own cases ({}) take {:.1} ms per call on this machine (case `{}`), more than `time_per_call_ms: {}`: {consequence}",
                    file.display(),
                    m.slowest.1.as_secs_f64() * 1e3,
                    m.slowest.0,
                    cfg.time_per_call.as_millis()
                ),
            )
            .at(at(key)),
        );
    }
    out
}
